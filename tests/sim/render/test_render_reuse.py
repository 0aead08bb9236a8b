"""A renderer standing still in a still scene reuses its field, and the images stay the same."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from focusnav import Rig
from focusnav.sim.primitives import Box, Cylinder, Material, Scene
from focusnav.sim.render import Renderer

FLOOR = Box(x=0, y=0, lx=20, ly=20, z0=-0.1, z1=0.0, kind="floor", material=Material("carpet"))
BOX = Box(x=1.0, y=0.2, lx=0.3, ly=0.3, z0=0.0, z1=0.5, material=Material("wall_rich"))
IN_VIEW = Cylinder(x=0.9, y=-0.2, radius=0.15, z0=0.0, z1=1.7, kind="person")
BEHIND = Cylinder(x=-3.0, y=0.0, radius=0.2, z0=0.0, z1=1.7, kind="person")  # behind the rig


def _frames() -> list[tuple[Scene, tuple[float, float, float]]]:
    """A still robot, a person walking behind it, then one in view moving, then a turn."""
    pose = (0.05, 0.02, 0.1)
    frames = []
    for k in range(3):
        walker = dataclasses.replace(BEHIND, y=0.1 * k)
        frames.append((Scene((FLOOR, BOX, IN_VIEW, walker)), pose))
    frames.append((Scene((FLOOR, BOX, dataclasses.replace(IN_VIEW, y=-0.1), BEHIND)), pose))
    frames.append((frames[-1][0], (0.05, 0.02, 0.12)))
    return frames


@pytest.mark.parametrize("threads", [1, 2])
def test_reusing_a_still_view_gives_the_images_rendering_afresh_gives(threads: int) -> None:
    rig = Rig(width_px=160, height_px=120)
    fresh = Renderer(rig, threads=threads, reuse_static=False)
    reuse = Renderer(rig, threads=threads)
    assert reuse.reuse_static and not fresh.reuse_static
    rng_a, rng_b = np.random.default_rng(9), np.random.default_rng(9)
    got = []
    for scene, pose in _frames():
        a = fresh.render(scene, pose, rng=rng_a)
        b = reuse.render(scene, pose, rng=rng_b)
        for field in ("images", "depth", "radiance", "blurred"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
        got.append(b)
    # the person behind the rig moved: the field was reused, only the noise is new
    assert got[1].blurred is got[0].blurred and got[2].blurred is got[0].blurred
    assert not np.array_equal(got[1].images, got[0].images)
    # a person in view moved, then the robot turned: rendered afresh, and it shows
    assert got[3].blurred is not got[2].blurred and got[4].blurred is not got[3].blurred
    assert not np.array_equal(got[3].blurred, got[2].blurred)
    assert not np.array_equal(got[4].blurred, got[3].blurred)


def test_a_changed_focus_or_floor_height_is_rendered_afresh() -> None:
    r = Renderer(Rig(width_px=160, height_px=120), threads=1)
    scene, pose = _frames()[0]
    rng = np.random.default_rng(0)
    a = r.render(scene, pose, rng=rng)
    b = r.render(scene, pose, rng=rng, focus_m=(0.45, 1.0, 2.0))
    c = r.render(scene, pose, rng=rng, focus_m=(0.45, 1.0, 2.0), base_z=0.01)
    d = r.render(scene, pose, rng=rng, focus_m=(0.45, 1.0, 2.0), base_z=0.01, gains=(2, 1, 1))
    assert b.blurred is not a.blurred and c.blurred is not b.blurred
    assert d.blurred is c.blurred  # a gain is applied on the sensor, after the field
    assert d.images[0].mean() > 1.5 * c.images[0].mean()


def test_the_fields_handed_out_are_read_only() -> None:
    r = Renderer(Rig(width_px=160, height_px=120), threads=1)
    scene, pose = _frames()[0]
    res = r.render(scene, pose, rng=np.random.default_rng(0))
    for field in ("depth", "radiance", "blurred"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(res, field)[0, 0, 0] = 1.0
    res.images[0, 0, 0] = 7  # the images are the caller's own
