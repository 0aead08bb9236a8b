"""The controller on real depth maps from ``focusnav.depth_map`` (data read in place)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import focusnav
from focusnav import PaperController
from focusnav.control import V_STEP_M_S, _paper

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "focal"


def test_label_constants_agree_with_perception() -> None:
    assert (_paper.UNKNOWN, _paper.INVALID) == (focusnav.UNKNOWN, focusnav.INVALID)


def test_keyboard_stack_close_at_the_bottom_slows_and_turns() -> None:
    folder = DATA / "keyboard"
    if not folder.is_dir():
        pytest.skip("../shared/data/focal/keyboard not available")
    iio = pytest.importorskip("imageio.v3")
    images = [iio.imread(folder / f"{k}.jpg", mode="L") for k in ("32", "16", "01")]
    dm = focusnav.depth_map(images)
    assert np.all(dm.labels[-1] == 2)  # the perception contract this test relies on
    cmd = PaperController().step(dm)
    # every column holds a close cell (sum >= 2): turn away at <= 12 - 2 * 3.5 in/s
    assert cmd.reason == "avoid"
    assert cmd.v <= 0.3048 - 2 * V_STEP_M_S + 1e-12
    assert cmd.omega != 0.0
