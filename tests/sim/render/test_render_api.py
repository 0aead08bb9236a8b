"""Renderer contract: shapes, dtypes, determinism, live noise, validation."""

from __future__ import annotations

import numpy as np
import pytest
from _render_helpers import carpet_floor

from focusnav import ConfigError, Rig
from focusnav.sim.primitives import Box, Cylinder, Material, Scene
from focusnav.sim.render import Renderer
from focusnav.sim.sensor import SensorModel

SMALL = Rig(width_px=80, height_px=60)  # same field of view, 8x larger pixels


def _scene() -> Scene:
    return Scene(
        (
            Box(x=0, y=0, lx=20, ly=20, z0=-0.1, z1=0.0, kind="floor"),
            Box(
                x=1.4,
                y=0.2,
                lx=0.4,
                ly=0.3,
                z0=0.0,
                z1=0.5,
                yaw=0.4,
                material=Material("wall_rich"),
            ),
            Cylinder(x=1.0, y=-0.25, radius=0.12, z0=0.0, z1=1.7, kind="person"),
        )
    )


def test_shapes_and_dtypes() -> None:
    res = Renderer(SMALL).render(_scene(), (0, 0, 0), rng=np.random.default_rng(0))
    assert res.images.shape == (3, 60, 80) and res.images.dtype == np.uint8
    assert res.depth.shape == (3, 60, 80) and res.depth.dtype == np.float32
    assert res.radiance.shape == (3, 60, 80) and res.radiance.dtype == np.float32
    assert np.isfinite(res.depth).all()  # the floor fills the view


def test_same_seed_same_images_other_seed_other_noise() -> None:
    r = Renderer(SMALL)
    a = r.render(_scene(), (0.1, 0.2, 0.3), rng=np.random.default_rng(7))
    b = r.render(_scene(), (0.1, 0.2, 0.3), rng=np.random.default_rng(7))
    np.testing.assert_array_equal(a.images, b.images)
    np.testing.assert_array_equal(a.radiance, b.radiance)
    c = r.render(_scene(), (0.1, 0.2, 0.3), rng=np.random.default_rng(8))
    np.testing.assert_array_equal(a.radiance, c.radiance)
    assert (a.images != c.images).mean() > 0.3


def test_static_scene_frames_differ() -> None:
    r = Renderer(SMALL)
    rng = np.random.default_rng(0)
    f1 = r.render(_scene(), (0, 0, 0), rng=rng).images
    f2 = r.render(_scene(), (0, 0, 0), rng=rng).images
    assert not np.array_equal(f1, f2)
    assert abs(float(f1.mean()) - float(f2.mean())) < 0.5


def test_floor_depth_matches_the_formula() -> None:
    """z = h / (sin theta + y_n cos theta) on the optical column (DESIGN §4)."""
    rig = Rig(
        width_px=64,
        height_px=48,
        sensor_width_m=0.0088 / 10,
        sensor_height_m=0.0066 / 10,
        convergence_m=np.inf,
    )
    r = Renderer(rig)
    res = r.render(carpet_floor(), (0, 0, 0), rng=np.random.default_rng(0))
    th = np.radians(rig.pitch_deg)
    for i in range(3):
        rows = np.arange(48)
        yn = (rows - 23.5) / rig.focal_px(i)
        want = rig.height_m / (np.sin(th) + yn * np.cos(th))
        np.testing.assert_allclose(res.depth[i, :, 31], want, rtol=1e-5)


def test_cameras_see_left_obstacle_on_image_left() -> None:
    """REP-103: an obstacle at +y (left of the robot) appears in the image's left half."""
    scene = Scene((Box(x=1.5, y=0.4, lx=0.2, ly=0.2, z0=0.0, z1=2.0, material=Material("paint")),))
    res = Renderer(SMALL).render(scene, (0, 0, 0), rng=np.random.default_rng(0))
    cols = np.flatnonzero(np.isfinite(res.depth[1]).any(axis=0))
    assert cols.size and cols.max() < 40


def test_gain_override_scales_the_signal() -> None:
    sensor = SensorModel(read_noise_dn=0.0, electrons_per_dn=1e9, vignetting=0.0, offset_dn=0.0)
    r = Renderer(SMALL, sensor=sensor)
    scene = carpet_floor("paint")
    a = r.render(scene, (0, 0, 0), rng=np.random.default_rng(0)).images.astype(float)
    b = r.render(
        scene, (0, 0, 0), rng=np.random.default_rng(0), gains=(1.0, 1.1, 0.9)
    ).images.astype(float)
    np.testing.assert_allclose(
        b.mean(axis=(1, 2)) / a.mean(axis=(1, 2)), [1.0, 1.1, 0.9], atol=0.01
    )


def test_focus_override_changes_only_that_camera() -> None:
    r = Renderer(SMALL)
    a = r.render(carpet_floor(), (0, 0, 0), rng=np.random.default_rng(0))
    b = r.render(carpet_floor(), (0, 0, 0), rng=np.random.default_rng(0), focus_m=(0.4, 1.0, 0.6))
    np.testing.assert_array_equal(a.blurred[:2], b.blurred[:2])
    assert not np.allclose(a.blurred[2], b.blurred[2])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"pose": (0, 0)}, "pose"),
        ({"pose": (0, 0, float("nan"))}, "pose"),
        ({"gains": (1.0, 1.0)}, "gains"),
        ({"focus_m": (0.4, 1.0, 0.001)}, "focus_m"),
        ({"velocity": (1.0,)}, "velocity"),
    ],
)
def test_bad_render_arguments_name_themselves(kwargs: dict, match: str) -> None:
    args = {"pose": (0, 0, 0)} | kwargs
    with pytest.raises(ConfigError, match=match):
        Renderer(SMALL).render(_scene(), args.pop("pose"), rng=np.random.default_rng(0), **args)


def test_bad_options_and_unknown_texture() -> None:
    with pytest.raises(ConfigError, match="defocus"):
        Renderer(SMALL, defocus="refrence_layered")
    with pytest.raises(ConfigError, match="did you mean 'carpet'"):
        Renderer(SMALL).render(carpet_floor("carpte"), (0, 0, 0), rng=np.random.default_rng(0))
    with pytest.raises(ConfigError, match="rng"):
        Renderer(SMALL).render(_scene(), (0, 0, 0), rng=0)  # type: ignore[arg-type]


def test_interlace_uses_second_field_when_moving() -> None:
    r = Renderer(SMALL, sensor=SensorModel(interlace=True))
    still = r.render(_scene(), (0, 0, 0), rng=np.random.default_rng(0), velocity=(0.0, 0.0))
    moving = r.render(_scene(), (0, 0, 0), rng=np.random.default_rng(0), velocity=(0.3, 0.5))
    np.testing.assert_array_equal(still.blurred[:, 0::2], moving.blurred[:, 0::2])
    assert not np.allclose(still.blurred[:, 1::2], moving.blurred[:, 1::2])
