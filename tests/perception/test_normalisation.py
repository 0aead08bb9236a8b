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


# --------------------------------------------- region-level vs pixel-level normalisation
def pixel_level_reference(
    stack: np.ndarray, norm: GainNormalisation, measure: str, grid: tuple[int, int], **opts
) -> tuple[object, np.ndarray, np.ndarray]:
    """The original implementation: correct every pixel (float64), then measure.

    Clipping is judged on the raw pixels, non-finite values on the corrected ones, and
    the noise floor uses ``noise_sigma * gain``. Returns the map, the floor
    (n, rows, cols) and the corrected region means (n, rows, cols).
    """
    from focusnav.perception import _measures
    from focusnav.perception._depth import _classify, full_scale

    n, h, w = stack.shape
    re, ce = _measures.region_edges(h, grid[0]), _measures.region_edges(w, grid[1])
    area = np.diff(re)[:, None] * np.diff(ce)[None, :]
    fs = full_scale(stack.dtype)
    sat, dark = fs, 2.0 * fs / 255.0
    work = norm.apply(stack)
    sharp = np.stack([_measures.region_sharpness(im, measure, re, ce) for im in work])
    bad = np.zeros(grid, dtype=bool)
    for k in range(n):
        with np.errstate(invalid="ignore"):
            clipped = (stack[k] >= sat) | (stack[k] <= dark)
        bad |= _measures.region_counts(clipped, re, ce) > 0.5 * area
        bad |= _measures.region_counts(~np.isfinite(work[k]), re, ce) > 0
    means = np.stack([_measures.region_means(im, re, ce) for im in work])
    floor = _measures.noise_floor(measure, opts["noise_sigma"] * norm.gain, re, ce, means)
    return _classify(sharp, floor, bad, opts["min_margin"], measure, grid), floor, means


@settings(max_examples=150, deadline=None)
@given(
    measure=st.sampled_from(["sad", "sad_interlaced", "tenengrad", "laplacian", "glvn"]),
    dtype=st.sampled_from([np.uint8, np.uint16, np.float32, np.float64]),
    n=st.integers(2, 4),
    rows=st.integers(1, 3),
    cols=st.integers(1, 4),
    extra=st.tuples(st.integers(0, 20), st.integers(0, 20)),
    gain=st.lists(st.floats(0.5, 2.0), min_size=4, max_size=4),
    offset=st.lists(st.floats(-30.0, 30.0), min_size=4, max_size=4),
    noise_sigma=st.sampled_from([0.0, 1.0, 4.0]),
    min_margin=st.sampled_from([1.0, 1.03]),
    seed=st.integers(0, 2**16),
)
def test_region_level_normalisation_equals_pixel_level(
    measure, dtype, n, rows, cols, extra, gain, offset, noise_sigma, min_margin, seed
):
    rng = np.random.default_rng(seed)
    h, w = 3 * rows + extra[0], 3 * cols + extra[1]
    fs = 65535 if dtype == np.uint16 else 255
    # Full-range texture, or faint texture near the noise floor (so that UNKNOWN is decided).
    amp = int(rng.choice([fs, 12 * fs // 255, 4 * fs // 255]))
    level = int(rng.integers(0, fs - amp + 1))
    stack = (level + rng.integers(0, amp + 1, (n, h, w))).astype(np.float64)
    # Some images blurred (so labels vary), some pixels clipped (so cells go INVALID).
    for k in rng.choice(n, size=rng.integers(0, n + 1), replace=False):
        stack[k] = np.round((stack[k] + np.roll(stack[k], 1, 0) + np.roll(stack[k], 1, 1)) / 3)
    clip = rng.random((n, h, w)) < rng.choice([0.0, rng.uniform(0.0, 0.8)])
    stack[clip] = rng.choice([0, fs], size=int(clip.sum()))
    if dtype in (np.float32, np.float64) and rng.random() < 0.3:
        stack[rng.integers(n), rng.integers(h), rng.integers(w)] = np.nan
    stack = stack.astype(dtype)
    scale = fs / 255.0
    norm = GainNormalisation(gain=gain[:n], offset=np.array(offset[:n]) * scale)
    opts = {"noise_sigma": noise_sigma * scale, "min_margin": min_margin}

    ref, floor, means = pixel_level_reference(stack, norm, measure, (rows, cols), **opts)
    got = depth_map(stack, grid=(rows, cols), measure=measure, normalisation=norm, **opts)

    # Rounding can only decide knife-edge cells: margin at the threshold, sharpness at the
    # noise floor, or (glvn) a corrected mean at 0.
    tol = 1e-9
    s = ref.sharpness
    edge = np.abs(ref.margin - min_margin) <= tol * min_margin
    edge |= (np.abs(s - floor) <= tol * np.maximum(np.abs(floor), 1e-300)).any(axis=0)
    if measure == "glvn":
        edge |= (np.abs(means) <= tol * fs).any(axis=0)
    keep = ~edge
    np.testing.assert_array_equal(got.labels[keep], ref.labels[keep])
    atol = tol * max(float(np.nanmax(np.abs(s), initial=0.0)), 1.0)
    np.testing.assert_allclose(got.sharpness, s, rtol=tol, atol=atol, equal_nan=True)
    finite = keep & np.isfinite(ref.margin) & np.isfinite(got.margin)
    np.testing.assert_allclose(got.margin[finite], ref.margin[finite], rtol=tol)
