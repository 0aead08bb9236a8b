"""The bare carpeted floor reads FFF/MM at 0.82 m and FFMMM at 0.70 m (DESIGN §4-5)."""

from __future__ import annotations

import numpy as np
import pytest
from _render_helpers import carpet_floor

from focusnav import Rig
from focusnav.sim.render import Renderer

FAR, MEDIUM = 0, 1


@pytest.mark.parametrize(
    ("height_m", "far_rows"),
    [(0.82, 3), (0.70, 2)],
    ids=["h0.82-FFFMM", "h0.70-FFMMM"],
)
def test_bare_floor_labels_at_640x480(labels, height_m: float, far_rows: int) -> None:
    rig = Rig(height_m=height_m, pitch_deg=35.0)
    res = Renderer(rig).render(carpet_floor(), (0.0, 0.0, 0.0), rng=np.random.default_rng(3))
    got = labels(res.images)
    want = np.full((5, 8), MEDIUM)
    want[:far_rows] = FAR
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("size", [(640, 480), (160, 90), (200, 200)])
def test_the_rig_calculator_sees_the_floor_the_renderer_draws(size: tuple[int, int]) -> None:
    """Each row's floor depth in the rig calculator is the rendered one, whatever the image's
    aspect ratio (square pixels in both: an image narrower than the sensor's 4:3 is a crop;
    the calculator once used the sensor's height over the rows, 7 % off at 160x90)."""
    rig = Rig(width_px=size[0], height_px=size[1])
    res = Renderer(rig).render(carpet_floor(), (0, 0, 0), rng=np.random.default_rng(0))
    for camera in range(3):
        drawn = res.depth[camera][:, size[0] // 2].astype(np.float64)
        np.testing.assert_allclose(rig.floor_depth_m(camera), drawn, rtol=2e-3)
