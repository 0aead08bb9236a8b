"""The bare carpeted floor reads FFF/MM at 0.82 m and FFMMM at 0.70 m (DESIGN §4-5)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import carpet_floor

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
