"""GainNormalisation: fit, save/load, and its effect on the depth map."""

from __future__ import annotations

import json
from functools import cache

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from focusnav import ConfigError, GainNormalisation, InputError, depth_map
from focusnav.perception._example import example_stack

GAINS = (1.1, 1.0, 1.1)  # near and far cameras 10 % hotter than the medium one


def near_crossover_depths() -> np.ndarray:
    """Two rows of cells just either side of the two crossovers (0.569 m and 1.332 m).

    The offsets (in dioptres) are chosen so that the winning camera wins by 5-9 %:
    less than a 10 % gain mismatch, as on the weakest floor rows of the paper's rig.
    """
    d = np.empty((2, 8))
    off0 = np.array([-0.009, -0.008, -0.007, -0.006, 0.006, 0.007, 0.008, 0.009])
    off1 = np.array([-0.025, -0.022, -0.02, -0.017, 0.017, 0.02, 0.022, 0.025])
    d[0] = 1 / (1 / 1.332 + off0)
    d[1] = 1 / (1 / 0.569 + off1)
    return d


@cache
def calibration_clip(gains: tuple[float, ...]) -> list[np.ndarray]:
    """Four frames of uniform-depth scenes under different illumination."""
    scenes = [(0.5, 0.5), (0.8, 3.0), (1.1, 1.0), (1.4, 0.7)]
    return [
        example_stack(
            depths_m=np.full((2, 2), depth),
            shape=(240, 320),
            seed=10 + i,
            gains=gains,
            brightness=b,
        )[0]
        for i, (b, depth) in enumerate(scenes)
    ]


def test_ten_percent_gain_mismatch_flips_cells_and_normalisation_restores_them():
    depths = near_crossover_depths()
    clean, truth = example_stack(depths_m=depths, shape=(480, 640), seed=1)
    hot, _ = example_stack(depths_m=depths, shape=(480, 640), seed=1, gains=GAINS)
    matched = depth_map(clean, grid=(2, 8))
    # Precondition: with matched cameras every cell is right, by a margin under 10 %.
    np.testing.assert_array_equal(matched.labels, truth)
    assert (matched.margin > 1.03).all() and (matched.margin < 1.10).all()

    mismatched = depth_map(hot, grid=(2, 8))
    wrong = (mismatched.labels != truth).sum()
    assert wrong >= 6, f"only {wrong} cells changed:\n{mismatched}"
    # The medium camera loses: its cells go to the hotter near or far camera (or unknown).
    medium_cells = truth == 1
    assert (mismatched.labels[medium_cells] != 1).all()

    norm = GainNormalisation.fit(calibration_clip(GAINS))
    fixed = depth_map(hot, grid=(2, 8), normalisation=norm)
    np.testing.assert_array_equal(fixed.labels, truth)


def test_fit_recovers_relative_gains():
    norm = GainNormalisation.fit(calibration_clip(GAINS))
    # Camera k is corrected onto camera 0: gain[k] * GAINS[k] == GAINS[0].
    np.testing.assert_allclose(norm.gain * np.array(GAINS), GAINS[0], rtol=2e-3)
    np.testing.assert_allclose(norm.offset, 0.0, atol=0.5)
    assert norm.gain[0] == 1.0 and norm.offset[0] == 0.0


def test_identity_fit_on_matched_cameras():
    norm = GainNormalisation.fit(calibration_clip((1.0, 1.0, 1.0)))
    np.testing.assert_allclose(norm.gain, 1.0, rtol=2e-3)


def test_save_load_round_trip(tmp_path):
    norm = GainNormalisation(gain=[1.0, 1.05, 0.97], offset=[0.0, -1.5, 2.25])
    path = tmp_path / "gain.json"
    norm.save(path)
    data = json.loads(path.read_text())
    assert data["format"] == "focusnav.gain_normalisation"
    back = GainNormalisation.load(path)
    np.testing.assert_array_equal(back.gain, norm.gain)
    np.testing.assert_array_equal(back.offset, norm.offset)


def test_load_errors(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        GainNormalisation.load(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(InputError, match=r"bad\.json: cannot read"):
        GainNormalisation.load(bad)
    other = tmp_path / "other.json"
    other.write_text('{"format": "something else"}')
    with pytest.raises(ConfigError, match="not a focusnav gain normalisation"):
        GainNormalisation.load(other)
    neg = tmp_path / "neg.json"
    neg.write_text('{"format": "focusnav.gain_normalisation", "gain": [1, -1], "offset": [0, 0]}')
    with pytest.raises(ConfigError, match="positive"):
        GainNormalisation.load(neg)


def test_apply_does_not_touch_input_and_checks_camera_count():
    norm = GainNormalisation(gain=[1.0, 2.0], offset=[0.0, 1.0])
    a = np.full((4, 5), 10, np.uint8)
    a.flags.writeable = False
    out = norm.apply([a, a])
    assert out.dtype == np.float64 and out[1, 0, 0] == 21.0 and a[0, 0] == 10
    with pytest.raises(InputError, match="for 2 cameras, got 3"):
        norm.apply([a, a, a])


def test_fit_rejects_flat_clip_and_bad_stacks():
    flat = np.full((3, 64, 64), 100, np.uint8)
    with pytest.raises(InputError, match="too little brightness variation"):
        GainNormalisation.fit([flat, flat])
    with pytest.raises(InputError, match="frames: expected at least one"):
        GainNormalisation.fit([])
    with pytest.raises(InputError, match=r"frames\[1\]: expected 3 images"):
        GainNormalisation.fit([flat, flat[:2]])
    with pytest.raises(ConfigError, match="reference"):
        GainNormalisation.fit(calibration_clip(GAINS), reference=3)


# ------------------------------------------------------------------- property
@cache
def _base() -> tuple[np.ndarray, list[np.ndarray]]:
    # Below about 240x320 the scaled-down blur no longer separates medium from far.
    d = np.array([[0.4, 1.0], [2.0, 0.4]])
    stack = example_stack(depths_m=d, shape=(240, 320), seed=7, brightness=0.6)[0]
    clip = [
        example_stack(depths_m=np.full((1, 1), 1.0), shape=(64, 64), seed=20 + i, brightness=b)[0]
        for i, b in enumerate((0.3, 0.45, 0.6))  # stays unclipped under a * I + b
    ]
    return stack.astype(np.float64), [c.astype(np.float64) for c in clip]


@settings(max_examples=40, deadline=None)
@given(
    a=st.lists(st.floats(0.5, 1.5), min_size=3, max_size=3),
    b=st.lists(st.floats(0.0, 15.0), min_size=3, max_size=3),
)
def test_per_camera_affine_response_leaves_labels_unchanged_with_normalisation(a, b):
    stack, clip = _base()
    ga, gb = np.array(a)[:, None, None], np.array(b)[:, None, None]
    opts = {"grid": (2, 2), "noise_sigma": 0.0}
    ref = depth_map(stack, normalisation=GainNormalisation.fit(clip, block=16), **opts)
    np.testing.assert_array_equal(ref.labels, [[2, 1], [0, 2]])  # not vacuous
    assume(np.all(np.abs(ref.margin - 1.03) > 1e-6))
    moved = [ga * c + gb for c in clip]
    norm = GainNormalisation.fit(moved, block=16)
    got = depth_map(ga * stack + gb, normalisation=norm, **opts)
    np.testing.assert_array_equal(got.labels, ref.labels)
    np.testing.assert_allclose(got.margin, ref.margin, rtol=1e-6)
