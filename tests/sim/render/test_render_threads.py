"""Rendering the cameras on threads gives the same frames as one after the other."""

from __future__ import annotations

import os

import numpy as np
import pytest

from focusnav import Rig
from focusnav._util import ConfigError
from focusnav.sim.primitives import Box, Cylinder, Material, Scene
from focusnav.sim.render import Renderer, _fast
from focusnav.sim.render._camera import pack_scene
from focusnav.sim.render._renderer import default_threads

SCENE = Scene(
    (
        Box(x=0, y=0, lx=20, ly=20, z0=-0.1, z1=0.0, kind="floor", material=Material("carpet")),
        Box(x=1.0, y=0.2, lx=0.3, ly=0.3, z0=0.0, z1=0.5, material=Material("wall_rich")),
        Cylinder(x=0.7, y=-0.25, radius=0.15, z0=0.0, z1=1.7, kind="person"),
    )
)


@pytest.mark.parametrize("threads", [2, 3])
@pytest.mark.parametrize("backend", ["auto", "numpy"])
def test_threads_do_not_change_the_frames(backend: str, threads: int) -> None:
    rig = Rig(width_px=160, height_px=120)
    pose = (0.05, 0.02, 0.1)
    one = Renderer(rig, threads=1, backend=backend)
    many = Renderer(rig, threads=threads, backend=backend)
    assert (one.threads, many.threads) == (1, threads)
    a = one.render(SCENE, pose, rng=np.random.default_rng(4), velocity=(0.2, 0.1))
    b = many.render(SCENE, pose, rng=np.random.default_rng(4), velocity=(0.2, 0.1))
    for field in ("images", "depth", "radiance", "blurred"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    # the cameras differ (focus), so a mix-up between threads would show
    assert not np.array_equal(a.blurred[0], a.blurred[2])


@pytest.mark.skipif(not _fast.available(), reason="the C kernel is not built")
def test_a_frame_cast_in_bands_of_rows_is_the_frame_cast_whole() -> None:
    r = Renderer(Rig(width_px=160, height_px=120), threads=1)
    cam = r._cameras((0.05, 0.02, 0.1), 0.0, r.rig.focus_m)[1].with_margin(r.margin_px)
    packed = pack_scene(SCENE)
    whole = _fast.cast_and_shade(cam, packed)
    h, w = cam.height, cam.width
    out = (
        np.full((h, w), -7.0, np.float32),
        np.full((h, w), -7.0, np.float32),
        np.full((h, w), -7, np.int32),
    )
    _fast.cast_rows(cam, packed, out, (0, 50))
    # the rows not asked for are left as they were
    assert (out[0][50:] == -7.0).all() and (out[2][50:] == -7).all()
    _fast.cast_rows(cam, packed, out, (50, 51))
    _fast.cast_rows(cam, packed, out, (51, h))
    for a, b in zip(whole, out, strict=True):
        np.testing.assert_array_equal(a, b)
    assert (whole[2] >= 0).any() and (whole[2] == 2).any()  # floor and person in view


@pytest.mark.skipif(not _fast.available(), reason="the C kernel is not built")
def test_cast_rows_refuses_outputs_of_the_wrong_shape_or_type() -> None:
    r = Renderer(Rig(width_px=160, height_px=120), threads=1)
    cam = r._cameras((0.0, 0.0, 0.0), 0.0, r.rig.focus_m)[0]
    packed = pack_scene(SCENE)
    h, w = cam.height, cam.width
    ok = np.empty((h, w), np.float32)
    for bad, name in [
        ((np.empty((h, w + 1), np.float32), ok, np.empty((h, w), np.int32)), "radiance"),
        ((ok, np.empty((h, w), np.float64), np.empty((h, w), np.int32)), "depth"),
        ((ok, ok.copy(), np.empty((w, h), np.int32).T), "primitive"),
    ]:
        with pytest.raises(ValueError, match=f"out: {name}: expected a C-contiguous"):
            _fast.cast_rows(cam, packed, bad, (0, h))


def test_threads_are_capped_by_the_cameras() -> None:
    assert Renderer(Rig(width_px=160, height_px=120), threads=8).threads == 3


@pytest.mark.parametrize("bad", [0, -1, 1.5, "2", True])
def test_bad_thread_count_is_a_config_error(bad: object) -> None:
    with pytest.raises(ConfigError, match="threads"):
        Renderer(Rig(width_px=160, height_px=120), threads=bad)  # type: ignore[arg-type]


def test_default_threads_follow_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("FOCUSNAV_RENDER_THREADS", raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "1")  # as in a Dask worker
    assert default_threads(3) == 1
    monkeypatch.setenv("FOCUSNAV_RENDER_THREADS", "2")
    assert default_threads(3) == 2
    monkeypatch.setenv("FOCUSNAV_RENDER_THREADS", "16")
    assert default_threads(3) == 3
    monkeypatch.setenv("FOCUSNAV_RENDER_THREADS", "many")
    with pytest.raises(ConfigError, match="FOCUSNAV_RENDER_THREADS"):
        default_threads(3)
    monkeypatch.delenv("FOCUSNAV_RENDER_THREADS")
    # OMP_NUM_THREADS caps the cores' count; it never raises it
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    assert default_threads(3) == 2
    monkeypatch.setenv("FOCUSNAV_RENDER_THREADS", "3")  # set explicitly: past the cores
    assert default_threads(3) == 3
    monkeypatch.delenv("FOCUSNAV_RENDER_THREADS")
    monkeypatch.delenv("OMP_NUM_THREADS")
    assert default_threads(3) == 2
