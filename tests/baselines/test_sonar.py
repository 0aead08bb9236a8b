"""Sonar ring geometry: ranges, noise, specular loss, blind spots; and the ray caster."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from focusnav import ConfigError, InputError
from focusnav.sim.primitives import Box, Cylinder, Scene
from focusnav.sim.sonar import SonarRing, cast_rays

R = 0.4826 / 2
FLOOR = Box(x=0.0, y=0.0, lx=30.0, ly=30.0, z0=-0.2, z1=0.0, kind="floor")


def wall(distance: float, tilt_deg: float = 0.0) -> Box:
    """A 4 m wide, 2 m tall wall whose near face is ``distance`` ahead (at tilt 0)."""
    return Box(x=distance + 0.05, y=0.0, lx=0.1, ly=4.0, z0=0.0, z1=2.0, yaw=math.radians(tilt_deg))


def read(prims: tuple, ring: SonarRing | None = None, pose=(0.0, 0.0, 0.0), seed: int = 0):
    ring = ring or SonarRing(noise=0.0)
    return ring.read(Scene(prims), pose, rng=np.random.default_rng(seed))


# ---------------------------------------------------------------- ray caster
def test_cast_box_with_yaw_analytic() -> None:
    # A box rotated 45 degrees: its corner points at the ray; the corner is at x = 2 - h*sqrt(2).
    b = Box(x=2.0, y=0.0, lx=0.4, ly=0.4, z0=0.0, z1=1.0, yaw=math.pi / 4)
    hits = cast_rays([b], np.array([[0.0, 0.01, 0.5]]), np.array([[1.0, 0.0, 0.0]]))
    assert hits.t[0] == pytest.approx(2.0 - 0.2 * math.sqrt(2) + 0.01, abs=1e-9)
    # The face hit is the one whose normal points back-left (yaw 135 or 225 degrees).
    n = hits.normal[0]
    assert n[0] == pytest.approx(-math.sqrt(0.5)) and abs(n[1]) == pytest.approx(math.sqrt(0.5))


def test_cast_cylinder_side_and_cap() -> None:
    c = Cylinder(x=3.0, y=0.0, radius=0.5, z0=0.0, z1=1.0)
    o = np.array([[0.0, 0.0, 0.5], [3.0, 0.2, 2.0], [0.0, 0.0, 1.5]])
    d = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
    hits = cast_rays([c], o, d)
    assert hits.t[0] == pytest.approx(2.5)
    assert hits.normal[0].tolist() == pytest.approx([-1.0, 0.0, 0.0])
    assert hits.t[1] == pytest.approx(1.0)
    assert hits.normal[1].tolist() == pytest.approx([0.0, 0.0, 1.0])
    assert math.isinf(hits.t[2]) and hits.index[2] == -1  # passes above


def test_cast_nearest_of_several_and_max_range() -> None:
    prims = [wall(5.0), Cylinder(x=2.0, y=0.0, radius=0.1, z0=0.0, z1=1.0), FLOOR]
    o = np.array([[0.0, 0.0, 0.5], [0.0, 0.0, 0.5]])
    d = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    hits = cast_rays(prims, o, d)
    assert hits.index.tolist() == [1, -1]
    assert hits.t[0] == pytest.approx(1.9)
    far = cast_rays(prims, o, d, max_range_m=1.5)
    assert np.isinf(far.t).all()


def test_cast_rejects_bad_rays() -> None:
    with pytest.raises(InputError, match="origins"):
        cast_rays([FLOOR], np.zeros((3, 2)), np.zeros((3, 2)))
    with pytest.raises(InputError, match="directions"):
        cast_rays([FLOOR], np.zeros((3, 3)), np.zeros((2, 3)))
    with pytest.raises(InputError, match="zero vector"):
        cast_rays([FLOOR], np.zeros((1, 3)), np.zeros((1, 3)))


@settings(max_examples=50, deadline=None)
@given(
    dist=st.floats(0.5, 8.0),
    radius=st.floats(0.05, 1.0),
    bearing=st.floats(-math.pi, math.pi),
)
def test_cast_cylinder_towards_axis_property(dist: float, radius: float, bearing: float) -> None:
    c = Cylinder(
        x=(dist + radius) * math.cos(bearing),
        y=(dist + radius) * math.sin(bearing),
        radius=radius,
        z0=0.0,
        z1=1.0,
    )
    d = np.array([[math.cos(bearing), math.sin(bearing), 0.0]])
    hits = cast_rays([c], np.array([[0.0, 0.0, 0.5]]), d)
    assert hits.t[0] == pytest.approx(dist, abs=1e-7)
    assert float(-(hits.normal[0] @ d[0])) == pytest.approx(1.0, abs=1e-7)


# ---------------------------------------------------------------- the ring
def test_wall_reads_its_distance_exactly_without_noise() -> None:
    r = read((FLOOR, wall(2.0)))
    assert r.echo[0]
    assert r.ranges_m[0] == pytest.approx(2.0 - R, abs=1e-9)
    # Nothing behind: the rear transducers hear nothing and read max range.
    assert not r.echo[8] and r.ranges_m[8] == 10.0


def test_wall_reading_noise_is_about_one_percent() -> None:
    ring = SonarRing(noise=0.01)
    rng = np.random.default_rng(1)
    scene = Scene((FLOOR, wall(3.0)))
    x = np.array([ring.read(scene, (0.0, 0.0, 0.0), rng=rng).ranges_m[0] for _ in range(400)])
    true = 3.0 - R
    assert abs(x.mean() - true) < 4 * 0.01 * true / math.sqrt(400)
    assert x.std() == pytest.approx(0.01 * true, rel=0.2)


def test_ring_rotates_with_the_robot_and_left_is_ccw() -> None:
    # Wall on the robot's left (+y): transducer 4 (90 degrees CCW) faces it.
    left_wall = Box(x=0.0, y=1.55, lx=4.0, ly=0.1, z0=0.0, z1=2.0)
    r = read((FLOOR, left_wall))
    assert r.ranges_m[4] == pytest.approx(1.5 - R, abs=1e-9)
    # Turn the robot to face +y: now transducer 0 faces it.
    r2 = read((FLOOR, left_wall), pose=(0.0, 0.0, math.pi / 2))
    assert r2.ranges_m[0] == pytest.approx(1.5 - R, abs=1e-9)


def test_cylinder_reads_distance_to_its_surface() -> None:
    c = Cylinder(x=2.0, y=0.0, radius=0.3, z0=0.0, z1=1.0)
    r = read((FLOOR, c))
    assert r.ranges_m[0] == pytest.approx(2.0 - 0.3 - R, abs=1e-9)


def test_single_ray_specular_loss_at_the_critical_angle() -> None:
    one = SonarRing(noise=0.0, rays_azimuth=1, rays_elevation=1, critical_deg=22.5)
    assert read((FLOOR, wall(2.0, 22.0)), one).echo[0]
    assert not read((FLOOR, wall(2.0, 23.0)), one).echo[0]
    wider = SonarRing(noise=0.0, rays_azimuth=1, rays_elevation=1, critical_deg=30.0)
    assert read((FLOOR, wall(2.0, 23.0)), wider).echo[0]


def test_cone_loses_a_steeply_tilted_wall() -> None:
    # Tilted 30 degrees, some rays of the 25 degree cone meet it within 22.5 degrees of
    # the normal; tilted 40 degrees, none does: the pulse is reflected away.
    assert read((FLOOR, wall(2.0, 30.0))).echo[0]
    r = read((FLOOR, wall(2.0, 40.0)))
    assert not r.echo[0] and r.ranges_m[0] == 10.0


def test_bare_floor_is_silent() -> None:
    r = read((FLOOR,))
    assert not r.echo.any()
    assert (r.ranges_m == 10.0).all()


def test_table_top_above_the_cone_is_invisible() -> None:
    top = Box(x=1.2, y=0.0, lx=0.8, ly=1.2, z0=0.70, z1=0.74)
    assert not read((FLOOR, top)).echo[0]
    # Lowered into the ring's plane, the same slab's edge answers.
    low = Box(x=1.2, y=0.0, lx=0.8, ly=1.2, z0=0.36, z1=0.44)
    assert read((FLOOR, low)).echo[0]


def test_low_kerb_below_the_cone_is_invisible() -> None:
    kerb = Box(x=0.8, y=0.0, lx=0.2, ly=2.0, z0=0.0, z1=0.05)
    assert not read((FLOOR, kerb)).echo.any()


def test_dropoff_is_invisible() -> None:
    upper = Box(x=-9.0, y=0.0, lx=20.0, ly=20.0, z0=-1.0, z1=0.0, kind="floor")
    lower = Box(x=11.0, y=0.0, lx=20.0, ly=20.0, z0=-1.0, z1=-0.5, kind="floor")
    edge = read((upper, lower))  # the floor ends 0.76 m ahead of the robot's front
    flat = read((FLOOR,))
    np.testing.assert_array_equal(edge.ranges_m, flat.ranges_m)
    np.testing.assert_array_equal(edge.echo, flat.echo)


def test_min_range_saturates() -> None:
    r = read((FLOOR, wall(R + 0.05)))
    assert r.ranges_m[0] == pytest.approx(0.15)


def test_same_seed_same_readings() -> None:
    ring = SonarRing()
    scene = Scene((FLOOR, wall(2.0)))
    a = ring.read(scene, (0.0, 0.0, 0.0), rng=np.random.default_rng(5)).ranges_m
    b = ring.read(scene, (0.0, 0.0, 0.0), rng=np.random.default_rng(5)).ranges_m
    c = ring.read(scene, (0.0, 0.0, 0.0), rng=np.random.default_rng(6)).ranges_m
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_ring_validation() -> None:
    with pytest.raises(ConfigError, match=r"SonarRing\.n"):
        SonarRing(n=0)
    with pytest.raises(ConfigError, match="min_range_m"):
        SonarRing(min_range_m=20.0)
    with pytest.raises(ConfigError, match="beam_deg"):
        SonarRing(beam_deg=-1.0)
    with pytest.raises(InputError, match="rng"):
        SonarRing().read(Scene((FLOOR,)), (0.0, 0.0, 0.0), rng=0)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="pose"):
        SonarRing().read(Scene((FLOOR,)), (0.0, math.nan, 0.0), rng=np.random.default_rng())
