"""A surface a few cm from a lens: the defocus caps the blur (cost), depth stays true."""

from __future__ import annotations

import math

import numpy as np
import pytest

from focusnav import Rig
from focusnav.sim.primitives import Cylinder, Scene
from focusnav.sim.render import Renderer, _defocus, _renderer
from focusnav.sim.render._camera import cameras

RIG = Rig().with_updates(width_px=96, height_px=72)


def _person_ahead(gap_m: float) -> Scene:
    """A person (r = 0.2 m) whose surface is ``gap_m`` in front of the middle camera."""
    c = cameras(RIG, (0.0, 0.0, 0.0))[1].centre
    return Scene((Cylinder(c[0] + 0.2 + gap_m, c[1], 0.2, 0.0, 1.7, kind="person"),))


def _spy(monkeypatch: pytest.MonkeyPatch) -> list[float]:
    """Record every disc kernel's diameter; fail at once on one past the cap."""
    seen: list[float] = []
    real = _defocus.disc_kernel

    def spy(diameter_px: float) -> np.ndarray:
        seen.append(diameter_px)
        if diameter_px > _renderer.MAX_BLUR_PX + 1e-6:
            raise AssertionError(f"disc kernel of {diameter_px:.1f} px > MAX_BLUR_PX")
        return real(diameter_px)

    monkeypatch.setattr(_defocus, "disc_kernel", spy)
    return seen


@pytest.mark.parametrize("gap_m", [0.01, 0.001])
def test_a_person_touching_the_lens_renders_within_a_bounded_blur(
    monkeypatch: pytest.MonkeyPatch, gap_m: float
) -> None:
    """Before the cap, 1 cm gave ~1000 layers with kernels up to ~700 px (minutes/frame)."""
    seen = _spy(monkeypatch)
    res = Renderer(RIG).render(_person_ahead(gap_m), (0.0, 0.0, 0.0), rng=np.random.default_rng(0))
    assert seen and max(seen) <= _renderer.MAX_BLUR_PX + 1e-6
    # layers step_px apart up to the cap: the work is bounded whatever the distance
    assert len(seen) <= 3 * (2 * _renderer.MAX_BLUR_PX / 0.5 + 10)
    # the depth output is the true one, not the clamped one
    assert float(res.depth[1].min()) == pytest.approx(gap_m, rel=0.05)
    assert np.all(np.isfinite(res.blurred))


def test_the_cap_leaves_ordinary_distances_unchanged(monkeypatch: pytest.MonkeyPatch) -> None:
    """At 0.4 m (blur ~20 px) the image is the same as with no cap at all."""
    scene, pose = _person_ahead(0.4), (0.0, 0.0, 0.0)
    r = Renderer(RIG)
    capped = r.render(scene, pose, rng=np.random.default_rng(0)).blurred
    monkeypatch.setattr(_renderer, "MAX_BLUR_PX", math.inf)
    free = r.render(scene, pose, rng=np.random.default_rng(0)).blurred
    np.testing.assert_array_equal(capped, free)
