"""depth_map on real photographs from ../shared/data/focal (skipped when absent)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from focusnav import UNKNOWN, depth_map
from focusnav.io.imagefile import read_image

FOCAL = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "focal"


def _need(*names: str) -> list[Path]:
    paths = [FOCAL / n for n in names]
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        pytest.skip(f"real data not present: {', '.join(missing)}")
    return paths


@pytest.fixture(scope="module")
def keyboard() -> list[np.ndarray]:
    # Smartphone focal stack, 1280x720: 32 focused near, 16 medium, 01 far.
    return [read_image(p) for p in _need("keyboard/32.jpg", "keyboard/16.jpg", "keyboard/01.jpg")]


@pytest.fixture(scope="module")
def breakfast() -> list[np.ndarray]:
    # Sony XC-77 pair, 640x480, focus 529 mm (near) and 869 mm (far).
    return [
        read_image(p) for p in _need("breakfast/breakfast_near.png", "breakfast/breakfast_far.png")
    ]


@pytest.mark.parametrize("measure", ["sad", "sad_interlaced", "tenengrad", "laplacian"])
def test_keyboard_bottom_row_close(keyboard, measure):
    d = depth_map(keyboard, grid=(5, 8), measure=measure)
    assert d.labels.shape == (5, 8)
    np.testing.assert_array_equal(d.labels[4], 2, err_msg=str(d))


def test_keyboard_top_row_far(keyboard):
    d = depth_map(keyboard, grid=(5, 8))
    top = d.labels[0]
    # The desk at the top right is bare: below the 1 DN noise floor it is honestly
    # UNKNOWN; every textured cell of the top row is far, and none is close or medium.
    assert set(top.tolist()) <= {0, UNKNOWN}, str(d)
    assert (top == 0).sum() >= 6, str(d)
    # With the floor switched off the weak evidence there still points far.
    d0 = depth_map(keyboard, grid=(5, 8), noise_sigma=0.0)
    np.testing.assert_array_equal(d0.labels[0], 0, err_msg=str(d0))
    np.testing.assert_array_equal(d0.labels[4], 2, err_msg=str(d0))


def test_keyboard_as_float_and_uint16_gives_the_same_map(keyboard):
    ref = depth_map(keyboard)
    for dtype, scale in ((np.float32, 1.0), (np.uint16, 257.0)):
        other = depth_map([(im * scale).astype(dtype) for im in keyboard], noise_sigma=scale)
        np.testing.assert_array_equal(other.labels, ref.labels)


@pytest.mark.parametrize("measure", ["sad", "sad_interlaced", "tenengrad", "laplacian"])
def test_breakfast_wall_far_bread_and_cup_near(breakfast, measure):
    d = depth_map(breakfast, grid=(5, 8), measure=measure)
    near, far = 1, 0
    # Rows 0-1 (y < 192) are the textured wall behind the table.
    np.testing.assert_array_equal(d.labels[:2], far, err_msg=str(d))
    # Bread: x ~ 25-230 px, y ~ 165-430 px -> columns 1-2 of rows 2 and 3.
    bread = [(2, 1), (2, 2), (3, 1), (3, 2)]
    # Cup: x ~ 230-520 px, y ~ 150-375 px -> columns 3-5 of row 2 (and 4 of row 3).
    cup = [(2, 3), (2, 4), (2, 5), (3, 4)]
    for r, c in bread + cup:
        assert d.labels[r, c] == near, f"cell {(r, c)}:\n{d}"
