"""The C kernel computes what the NumPy ray caster computes."""

from __future__ import annotations

import numpy as np
import pytest

from focusnav import Rig
from focusnav.sim.primitives import Box, Cylinder, Material, Scene
from focusnav.sim.render import Renderer, _fast

pytestmark = pytest.mark.skipif(not _fast.available(), reason="C kernel not built")


def test_c_and_numpy_backends_agree() -> None:
    rig = Rig(width_px=160, height_px=120)
    scene = Scene(
        (
            Box(x=0, y=0, lx=20, ly=20, z0=-0.1, z1=0.0, kind="floor", material=Material("tiles")),
            Box(
                x=1.2,
                y=0.3,
                lx=0.4,
                ly=0.3,
                z0=0.0,
                z1=0.6,
                yaw=0.5,
                material=Material("wall_rich"),
            ),
            Box(x=2.0, y=-0.5, lx=0.8, ly=0.5, z0=0.4, z1=0.45, material=Material("concrete")),
            Cylinder(x=1.0, y=-0.3, radius=0.15, z0=0.0, z1=1.7, kind="person"),
        )
    )
    pose = (0.1, -0.05, 0.15)
    a = Renderer(rig, backend="numpy").render(scene, pose, rng=np.random.default_rng(0))
    b = Renderer(rig, backend="c").render(scene, pose, rng=np.random.default_rng(0))
    np.testing.assert_array_equal(a.depth, b.depth)
    np.testing.assert_allclose(a.radiance, b.radiance, atol=1e-5)
    np.testing.assert_allclose(a.blurred, b.blurred, atol=1e-4)


@pytest.mark.parametrize("with_hidden", [False, True])
def test_c_and_numpy_layer_loops_agree(monkeypatch: pytest.MonkeyPatch, with_hidden: bool) -> None:
    """The banded compositor's per-pixel loops (layer weights, coverage, nearer-layer
    coverage, "over") give the same image in C and in NumPy."""
    from focusnav.sim.render import DefocusOptics, _defocus, defocus

    optics = DefocusOptics(slope_px=8.0, focus_dioptre=1.0)
    rng = np.random.default_rng(5)
    h, w = 90, 120
    rad = rng.random((h, w), dtype=np.float32)
    # a ramp (a floor: every layer a band) with near blocks in front of it
    dio = np.linspace(0.3, 2.0, h)[:, None] * np.ones((1, w))
    dio[20:50, 30:60] = 2.6
    dio[60:80, 80:110] = 0.0
    hidden = None
    if with_hidden:
        dio2 = np.full((h, w), np.nan)
        dio2[20:50, 30:60] = np.linspace(0.3, 2.0, h)[20:50, None]
        hidden = (rng.random((h, w), dtype=np.float32), dio2)
    a = defocus(rad, dio, optics, hidden=hidden)
    monkeypatch.setattr(_defocus, "_ck", None)
    b = defocus(rad, dio, optics, hidden=hidden)
    np.testing.assert_array_equal(a, b)
