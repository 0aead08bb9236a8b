"""The ideal depth sensor's quantisation and the sonar's equivalent label grid."""

from __future__ import annotations

import math

import numpy as np
import pytest

from focusnav import ConfigError, InputError, PaperController, Rig
from focusnav.control.sonar import SonarController, column_azimuths_rad, quantise_depth
from focusnav.sim.primitives import Box, Scene
from focusnav.sim.sensors import IdealSensor, SonarSensor, camera_rays, make_sensor
from focusnav.sim.sonar import SonarReading, SonarRing

FLOOR = Box(x=0.0, y=0.0, lx=30.0, ly=30.0, z0=-0.2, z1=0.0, kind="floor")
RNG = np.random.default_rng(0)


def dropoff_scene(edge_x: float) -> Scene:
    upper = Box(x=edge_x - 10.0, y=0.0, lx=20.0, ly=20.0, z0=-1.0, z1=0.0, kind="floor")
    lower = Box(x=edge_x + 10.0, y=0.0, lx=20.0, ly=20.0, z0=-1.0, z1=-0.5, kind="floor")
    return Scene((upper, lower))


# ------------------------------------------------------------------ ideal
def test_quantise_table() -> None:
    c = [0.569, 1.332]
    d = np.array([0.0, 0.5689, 0.569, 1.0, 1.3319, 1.332, 5.0, np.inf])
    assert quantise_depth(d, c).tolist() == [2, 2, 1, 1, 1, 0, 0, 0]
    # Four cameras: three crossovers, labels 3..0.
    assert quantise_depth(np.array([0.1, 0.5, 1.0, 3.0]), [0.3, 0.7, 2.0]).tolist() == [3, 2, 1, 0]
    with pytest.raises(InputError, match="NaN"):
        quantise_depth(np.array([np.nan]), c)


@pytest.mark.parametrize(("height", "rows"), [(0.82, [0, 0, 0, 1, 1]), (0.70, [0, 0, 1, 1, 1])])
def test_bare_floor_reads_the_paper_pattern(height: float, rows: list[int]) -> None:
    obs = IdealSensor(rig=Rig(height_m=height)).observe(Scene((FLOOR,)), (0.0, 0.0, 0.0), rng=RNG)
    assert obs.labels.dtype == np.int8 and obs.labels.shape == (5, 8)
    assert obs.labels[:, 0].tolist() == rows
    assert (obs.labels == obs.labels[:, :1]).all()


def test_floor_cell_depth_matches_the_floor_formula() -> None:
    # Bottom row, middle column: its median sample sits at the cell's centre row, whose
    # axial floor depth is z = h / (sin p + y_n cos p) (DESIGN §4).
    rig = Rig()
    depth = IdealSensor(rig=rig, samples=8).cell_depth_m(Scene((FLOOR,)), (0.0, 0.0, 0.0))
    f = rig.focal_px(1)

    # cell rows 384..480, samples at 384 + (k + 0.5) * 12; the median of 8 is the mean of
    # samples 3 and 4 (depths are monotone in the row, symmetric pairs in the columns).
    def z(v: float) -> float:
        yn = (v - 240) / f
        return rig.height_m / (math.sin(rig.pitch_rad) + yn * math.cos(rig.pitch_rad))

    lo, hi = z(384 + 4.5 * 12), z(384 + 3.5 * 12)
    assert lo <= depth[4, 4] <= hi
    assert depth[4, 4] == pytest.approx(z(432), rel=0.01)


def test_wall_close_in_front_reads_close_everywhere() -> None:
    w = Box(x=0.15 + 0.3 + 0.05, y=0.0, lx=0.1, ly=4.0, z0=0.0, z1=2.0)  # 0.3 m from the lens
    obs = IdealSensor().observe(Scene((FLOOR, w)), (0.0, 0.0, 0.0), rng=RNG)
    assert (obs.labels == 2).all()


def test_ideal_sees_a_dropoff() -> None:
    obs = IdealSensor().observe(dropoff_scene(0.5), (0.0, 0.0, 0.0), rng=RNG)
    assert (obs.labels[3:] == 0).all()
    assert PaperController().step(obs.labels).reason == "dropoff-turn"


def test_camera_rays_point_down_and_left_is_left() -> None:
    rig = Rig()
    origin, d, axis = camera_rays(rig, (1.0, 2.0, 0.0), samples=2)
    assert origin.tolist() == pytest.approx([1.0 + rig.forward_m, 2.0, rig.height_m])
    assert axis.tolist() == pytest.approx([math.cos(rig.pitch_rad), 0.0, -math.sin(rig.pitch_rad)])
    assert (d[..., 1][:, 0] > 0).all() and (d[..., 1][:, -1] < 0).all()  # col 0 looks left
    assert d[0, 0, :, 2].mean() > d[-1, 0, :, 2].mean()  # row 0 is the top


def test_make_sensor_did_you_mean() -> None:
    with pytest.raises(ConfigError, match="did you mean 'sonar'"):
        make_sensor("sonr")


# ------------------------------------------------------------------ sonar grid
def test_column_azimuths_symmetric_left_positive() -> None:
    az = column_azimuths_rad(Rig())
    assert az[0] > 0 > az[-1]
    np.testing.assert_allclose(az, -az[::-1])
    assert math.degrees(az[0]) == pytest.approx(17.7, abs=0.5)  # 40 deg field of view


def reading(ranges: dict[int, float], ring: SonarRing | None = None) -> SonarReading:
    ring = ring or SonarRing()
    r = np.full(ring.n, ring.max_range_m)
    echo = np.zeros(ring.n, dtype=bool)
    for k, v in ranges.items():
        r[k], echo[k] = v, True
    return SonarReading(ranges_m=r, echo=echo, azimuth_rad=ring.azimuth_rad)


def test_no_echo_gives_the_intact_floor_pattern() -> None:
    ctl = SonarController(controller=PaperController())
    lab = ctl.labels(reading({}))
    assert lab.tolist() == [[0] * 8] * 3 + [[1] * 8] * 2
    cmd = ctl.step(reading({}))
    assert cmd.reason == "clear" and cmd.v == pytest.approx(0.3048)


def test_close_echo_on_the_left_turns_right() -> None:
    ctl = SonarController(controller=PaperController())
    # Transducer 1 faces 22.5 degrees left; its cone covers the two leftmost columns.
    lab = ctl.labels(reading({1: 0.3}))
    assert (lab[:, :2] == 2).all() and (lab[:3, 2:] == 0).all()
    cmd = ctl.step(reading({1: 0.3}))
    assert cmd.reason == "avoid" and cmd.omega < 0
    cmd = SonarController(controller=PaperController()).step(reading({15: 0.3}))
    assert cmd.omega > 0


def test_bins_use_the_crossovers() -> None:
    ctl = SonarController(controller=PaperController())
    for rng_m, level in ((0.5, 2), (0.6, 1), (1.3, 1), (1.4, 0)):
        lab = ctl.labels(reading({0: rng_m}))
        assert lab[0, 3] == level and lab[4, 3] == max(level, 1)


def test_sonar_grid_never_signals_a_dropoff() -> None:
    obs = SonarSensor().observe(dropoff_scene(0.5), (0.0, 0.0, 0.0), rng=RNG)
    assert obs.labels.tolist() == [[0] * 8] * 3 + [[1] * 8] * 2
    assert PaperController().step(obs.labels).reason == "clear"


def test_sonar_controller_validation() -> None:
    with pytest.raises(ConfigError, match="floor_rows"):
        SonarController(controller=PaperController(), floor_rows=9)
    with pytest.raises(ConfigError, match="between transducer"):
        SonarController(controller=PaperController(), ring=SonarRing(n=4, beam_deg=10.0))
    with pytest.raises(InputError, match="ranges_m"):
        SonarController(controller=PaperController()).labels(reading({}, SonarRing(n=8)))
