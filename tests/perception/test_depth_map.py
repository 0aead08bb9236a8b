"""depth_map: exact region sums, labels, validation, UNKNOWN and INVALID cells."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import focusnav
from focusnav import INVALID, MEASURES, UNKNOWN, ConfigError, DepthMap, InputError, depth_map
from focusnav.perception import _measures

DTYPES = [np.uint8, np.uint16, np.float32, np.float64]


def ramp(h: int, w: int, ax: float = 3.0, ay: float = 5.0) -> np.ndarray:
    y, x = np.mgrid[0:h, 0:w]
    return (ax * x + ay * y).astype(np.float64)


def sharp_of(img: np.ndarray, measure: str, grid: tuple[int, int]) -> np.ndarray:
    h, w = img.shape
    re = _measures.region_edges(h, grid[0])
    ce = _measures.region_edges(w, grid[1])
    return _measures.region_sharpness(img, measure, re, ce)


def brute(img: np.ndarray, measure: str) -> float:
    """The measure of one whole region, straight from its definition (pure Python loops)."""
    a = img.astype(np.float64)
    h, w = a.shape
    total = 0.0
    if measure in ("sad", "sad_interlaced"):
        lag = 1 if measure == "sad" else 2
        for y in range(h):
            for x in range(w - 1):
                total += abs(a[y, x + 1] - a[y, x])
        for y in range(h - lag):
            for x in range(w):
                total += abs(a[y + lag, x] - a[y, x])
        return total
    if measure == "glvn":
        return float(a.var() / a.mean())
    for y in range(1, h - 1):
        for x in range(1, w - 1):
            if measure == "tenengrad":
                gx = (a[y - 1, x + 1] + 2 * a[y, x + 1] + a[y + 1, x + 1]) - (
                    a[y - 1, x - 1] + 2 * a[y, x - 1] + a[y + 1, x - 1]
                )
                gy = (a[y + 1, x - 1] + 2 * a[y + 1, x] + a[y + 1, x + 1]) - (
                    a[y - 1, x - 1] + 2 * a[y - 1, x] + a[y - 1, x + 1]
                )
                total += gx * gx + gy * gy
            else:
                total += abs(2 * a[y, x] - a[y, x - 1] - a[y, x + 1]) + abs(
                    2 * a[y, x] - a[y - 1, x] - a[y + 1, x]
                )
    return total


# ---------------------------------------------------------------- exact values
@pytest.mark.parametrize("dtype", DTYPES)
def test_sad_of_a_ramp_by_hand(dtype):
    # 6 x 8 ramp 3x + 5y: 6*7 horizontal pairs of 3, 5*8 vertical pairs of 5.
    img = ramp(6, 8).astype(dtype)
    assert sharp_of(img, "sad", (1, 1))[0, 0] == 6 * 7 * 3 + 5 * 8 * 5
    # 2 x 2 grid of 3 x 4 regions: 3*3 pairs of 3 and 2*4 pairs of 5 each; straddling dropped.
    np.testing.assert_array_equal(sharp_of(img, "sad", (2, 2)), np.full((2, 2), 27 + 40))
    # Interlaced: vertical pairs two rows apart (difference 10), 4*8 of them.
    assert sharp_of(img, "sad_interlaced", (1, 1))[0, 0] == 6 * 7 * 3 + 4 * 8 * 10


@pytest.mark.parametrize("dtype", DTYPES)
def test_sad_of_a_checkerboard_by_hand(dtype):
    y, x = np.mgrid[0:5, 0:7]
    img = (10 * ((x + y) % 2)).astype(dtype)
    assert sharp_of(img, "sad", (1, 1))[0, 0] == (5 * 6 + 4 * 7) * 10


def test_uint8_cannot_wrap_around():
    img = np.array([[0, 255, 0]] * 3, dtype=np.uint8)
    # Naive uint8 subtraction gives 1 for 0 - 255; the true |difference| is 255.
    assert sharp_of(img, "sad", (1, 1))[0, 0] == 3 * 2 * 255
    u16 = np.array([[0, 65535, 0]] * 3, dtype=np.uint16)
    assert sharp_of(u16, "sad", (1, 1))[0, 0] == 3 * 2 * 65535


def test_tenengrad_and_laplacian_by_hand():
    img = ramp(5, 6)  # Sobel gx = 8*3 = 24, gy = 8*5 = 40 at each of 3*4 interior pixels
    assert sharp_of(img, "tenengrad", (1, 1))[0, 0] == 3 * 4 * (24**2 + 40**2)
    assert sharp_of(img, "laplacian", (1, 1))[0, 0] == 0.0  # a ramp has no curvature
    y, x = np.mgrid[0:5, 0:6]
    quad = (x * x + 2 * y * y).astype(np.float64)  # second differences 2 and 4
    assert sharp_of(quad, "laplacian", (1, 1))[0, 0] == 3 * 4 * (2 + 4)


def test_glvn_by_hand():
    img = np.array([[1, 2, 3], [4, 5, 6], [7, 8, 9]], dtype=np.float64)
    assert sharp_of(img, "glvn", (1, 1))[0, 0] == pytest.approx((60 / 9) / 5)


@pytest.mark.parametrize("measure", MEASURES)
def test_each_region_equals_the_measure_of_its_crop(measure):
    # Unequal division: 17 x 23 in a 3 x 4 grid; region edges at r*H//rows, c*W//cols.
    rng = np.random.default_rng(1)
    img = rng.integers(1, 256, (17, 23)).astype(np.uint8)
    got = sharp_of(img, measure, (3, 4))
    re, ce = [0, 5, 11, 17], [0, 5, 11, 17, 23]
    for r in range(3):
        for c in range(4):
            crop = img[re[r] : re[r + 1], ce[c] : ce[c + 1]]
            assert got[r, c] == pytest.approx(brute(crop, measure), rel=1e-12)


@settings(max_examples=80, deadline=None)
@given(
    measure=st.sampled_from(MEASURES),
    dtype=st.sampled_from(DTYPES),
    rows=st.integers(1, 3),
    cols=st.integers(1, 3),
    extra=st.tuples(st.integers(0, 8), st.integers(0, 8)),
    extremes=st.booleans(),
    seed=st.integers(0, 2**16),
)
def test_region_sums_equal_the_definition_for_every_dtype(
    measure, dtype, rows, cols, extra, extremes, seed
):
    # Full-scale values (0 and the maximum side by side) catch any narrow intermediate type.
    rng = np.random.default_rng(seed)
    h, w = 3 * rows + extra[0], 3 * cols + extra[1]
    hi = 65535 if dtype == np.uint16 else 255
    img = rng.integers(0, hi + 1, (h, w)).astype(np.float64)
    if extremes:
        img = np.where(rng.random((h, w)) < 0.5, 0.0, float(hi))
    if dtype in (np.float32, np.float64):
        img += np.round(rng.random((h, w)), 2)
    img = img.astype(dtype)
    got = sharp_of(img, measure, (rows, cols))
    re, ce = _measures.region_edges(h, rows), _measures.region_edges(w, cols)
    for r in range(rows):
        for c in range(cols):
            crop = img[re[r] : re[r + 1], ce[c] : ce[c + 1]]
            if measure == "glvn" and crop.astype(np.float64).mean() <= 0:
                assert math.isnan(got[r, c])  # documented: nan where the mean is not positive
                continue
            want = brute(crop, measure)
            if dtype in (np.uint8, np.uint16) and measure != "glvn":
                assert got[r, c] == want  # integer terms: exact
            else:
                assert got[r, c] == pytest.approx(want, rel=1e-12, abs=1e-9)


def test_every_pixel_in_exactly_one_region():
    rng = np.random.default_rng(2)
    for h, w, rows, cols in [(17, 23, 3, 4), (480, 640, 5, 8), (31, 29, 7, 9)]:
        img = rng.random((h, w))
        re = _measures.region_edges(h, rows)
        ce = _measures.region_edges(w, cols)
        assert re[0] == 0 and re[-1] == h and ce[0] == 0 and ce[-1] == w
        assert np.all(np.diff(re) >= h // rows) and np.all(np.diff(ce) >= w // cols)
        area = np.diff(re)[:, None] * np.diff(ce)[None, :]
        sums = _measures.region_means(img, re, ce) * area
        assert sums.sum() == pytest.approx(img.sum(), rel=1e-12)
        assert area.sum() == h * w


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("measure", MEASURES)
def test_dtypes_agree(dtype, measure):
    rng = np.random.default_rng(3)
    base = rng.integers(10, 250, (3, 30, 40))
    ref = depth_map(base.astype(np.float64), grid=(2, 3), measure=measure)
    x = base.astype(dtype)
    x.flags.writeable = False  # any write into the input would raise
    got = depth_map(x, grid=(2, 3), measure=measure)
    np.testing.assert_allclose(got.sharpness, ref.sharpness, rtol=1e-6)
    np.testing.assert_array_equal(x, base.astype(dtype))


# ----------------------------------------------------------------------- labels
def blurred_pair(seed: int = 0, shape=(40, 48)) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    sharp = rng.integers(30, 220, shape).astype(np.float64)
    soft = (sharp + np.roll(sharp, 1, 0) + np.roll(sharp, 1, 1) + np.roll(sharp, 1, (0, 1))) / 4
    return sharp, soft


@pytest.mark.parametrize("measure", MEASURES)
def test_label_is_the_sharpest_image_nearest_first(measure):
    sharp, soft = blurred_pair()
    # Left half sharp in image 0 (nearest), right half sharp in image 2 (farthest).
    a = np.where(np.arange(48) < 24, sharp, soft)
    b = soft.copy()
    c = np.where(np.arange(48) < 24, soft, sharp)
    d = depth_map([a, b, c], grid=(2, 2), measure=measure)
    np.testing.assert_array_equal(d.labels, [[2, 0], [2, 0]])
    assert d.labels.dtype == np.int8
    assert d.sharpness.shape == (3, 2, 2)
    assert (d.margin > 1.2).all()


def test_stack_array_and_list_agree_and_inputs_untouched():
    sharp, soft = blurred_pair()
    stack = np.stack([soft, sharp]).astype(np.uint8)
    stack.flags.writeable = False
    before = stack.copy()
    a = depth_map(stack, grid=(2, 2))
    b = depth_map(list(stack), grid=(2, 2))
    np.testing.assert_array_equal(a.labels, b.labels)
    np.testing.assert_array_equal(a.sharpness, b.sharpness)
    np.testing.assert_array_equal(stack, before)
    np.testing.assert_array_equal(a.labels, np.zeros((2, 2)))


def test_non_contiguous_and_memmap_inputs(tmp_path):
    sharp, soft = blurred_pair(shape=(80, 96))
    big = np.stack([sharp, soft]).astype(np.uint8)
    ref = depth_map(big[:, ::2, ::2], grid=(2, 2))
    strided = [np.asfortranarray(im[::2, ::2]) for im in big]
    np.testing.assert_array_equal(depth_map(strided, grid=(2, 2)).sharpness, ref.sharpness)
    mm = np.lib.format.open_memmap(tmp_path / "s.npy", mode="w+", dtype=np.uint8, shape=big.shape)
    mm[:] = big
    mm.flush()
    ro = np.load(tmp_path / "s.npy", mmap_mode="r")
    np.testing.assert_array_equal(depth_map(ro[:, ::2, ::2], grid=(2, 2)).sharpness, ref.sharpness)
    np.testing.assert_array_equal(ro, big)


def test_textureless_cell_is_unknown_and_tie_is_unknown():
    sharp, soft = blurred_pair()
    a, b = sharp.copy(), soft.copy()
    a[:20, :24] = b[:20, :24] = 100.0  # flat: below any noise floor
    a[20:, 24:] = b[20:, 24:]  # identical: margin exactly 1
    d = depth_map([a, b], grid=(2, 2))
    assert d.labels[0, 0] == UNKNOWN
    assert d.labels[1, 1] == UNKNOWN
    assert d.margin[1, 1] == 1.0
    assert d.labels[0, 1] == 1 and d.labels[1, 0] == 1


def test_noise_floor_matches_simulated_noise():
    rng = np.random.default_rng(4)
    noise = 100.0 + rng.normal(0.0, 2.0, (3, 300, 400))
    d = depth_map(noise, grid=(1, 1), noise_sigma=2.0)
    re, ce = _measures.region_edges(300, 1), _measures.region_edges(400, 1)
    floor = _measures.noise_floor("sad", np.full(3, 2.0), re, ce)
    np.testing.assert_allclose(d.sharpness, floor, rtol=0.01)
    for m in ("tenengrad", "laplacian", "glvn"):
        s = depth_map(noise, grid=(1, 1), measure=m).sharpness
        means = np.full((3, 1, 1), 100.0)
        f = _measures.noise_floor(m, np.full(3, 2.0), re, ce, means)
        np.testing.assert_allclose(s, f, rtol=0.02)


def test_min_margin_option():
    sharp, soft = blurred_pair()
    b = 0.97 * sharp + 0.03 * soft  # about 2 % less sharp than a
    d_default = depth_map([sharp, b], grid=(1, 1))
    assert 1.0 < d_default.margin[0, 0] < 1.03
    assert d_default.labels[0, 0] == UNKNOWN
    assert depth_map([sharp, b], grid=(1, 1), min_margin=1.0).labels[0, 0] == 1


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_pixel_invalidates_only_its_cell(bad):
    sharp, soft = blurred_pair()
    a = sharp.copy()
    a[19, 23] = bad  # last pixel of region (0, 0): touches (0, 1), (1, 0), (1, 1) pairs
    d = depth_map([a, soft], grid=(2, 2))
    assert d.labels[0, 0] == INVALID and math.isnan(d.margin[0, 0])
    assert (d.labels.ravel()[1:] == 1).all()
    assert np.isfinite(d.sharpness[:, 0, 1:]).all() and np.isfinite(d.sharpness[:, 1]).all()


@pytest.mark.parametrize("measure", MEASURES)
def test_nan_anywhere_never_gives_a_valid_label(measure):
    sharp, soft = blurred_pair()
    rng = np.random.default_rng(5)
    for _ in range(20):
        y, x = rng.integers(0, 40), rng.integers(0, 48)
        b = soft.copy()
        b[y, x] = np.nan
        d = depth_map([sharp, b], grid=(2, 2), measure=measure)
        assert d.labels[y // 20, x // 24] == INVALID


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_saturated_and_dark_cells_are_invalid(dtype):
    sharp, soft = blurred_pair()
    fs = np.iinfo(dtype).max
    a = (sharp * (fs / 255.0)).astype(dtype)
    b = (soft * (fs / 255.0)).astype(dtype)
    a[:15, :24] = fs  # 75 % of region (0, 0) saturated in one camera
    b[20:35, 24:] = 0  # 75 % of region (1, 1) black in another
    d = depth_map([a, b], grid=(2, 2))
    assert d.labels[0, 0] == INVALID and d.labels[1, 1] == INVALID
    assert d.labels[0, 1] == 1 and d.labels[1, 0] == 1
    assert depth_map([a, b], grid=(2, 2), max_clipped_fraction=1.0).labels[1, 1] != INVALID


# ------------------------------------------------------------------- DepthMap
def test_text_map_and_dict():
    sharp, soft = blurred_pair(shape=(30, 48))
    a = soft.copy()
    a[:, :16] = sharp[:, :16]
    c = soft.copy()
    c[:, 32:] = sharp[:, 32:]
    b = soft.copy()
    b[:15, 16:32] = sharp[:15, 16:32]
    a[15:, 16:32] = np.nan
    d = depth_map([a, b, c], grid=(2, 3))
    assert str(d) == "C M F\nC X F"
    data = json.loads(json.dumps(d.to_dict(), allow_nan=False))
    assert data["labels"] == [[2, 1, 0], [2, -2, 0]]
    assert data["margin"][1][1] is None
    assert data["grid"] == [2, 3] and data["measure"] == "sad"
    assert np.asarray(data["sharpness"]).shape == (3, 2, 3)
    assert str(depth_map([sharp, soft], grid=(1, 2))) == "N N"
    assert isinstance(d, DepthMap)
    with pytest.raises(ValueError):
        d.labels[0, 0] = 1  # read-only


def test_public_names():
    assert focusnav.UNKNOWN == -1 and focusnav.INVALID == -2
    assert focusnav.MEASURES == ("sad", "sad_interlaced", "tenengrad", "laplacian", "glvn")
    for name in ("depth_map", "DepthMap", "GainNormalisation", "UNKNOWN", "INVALID", "MEASURES"):
        assert name in focusnav.__all__


# ------------------------------------------------------------------- validation
GOOD = np.zeros((2, 30, 40), np.uint8)


@pytest.mark.parametrize(
    ("images", "match"),
    [
        (np.zeros((2, 30, 40), bool), "images: unsupported dtype bool"),
        ([np.zeros((30, 40), complex)] * 2, r"images\[0\]: unsupported dtype complex128"),
        ([np.zeros((30, 40), object)] * 2, r"images\[0\]: unsupported dtype object"),
        ([np.zeros((30, 40), np.int32)] * 2, r"images\[0\]: unsupported dtype int32"),
        (np.zeros((30, 40), np.uint8), r"images: expected .* \(n, H, W\) array, got .*\(30, 40\)"),
        ([np.zeros((30, 40, 3), np.uint8)] * 2, r"images\[0\]: expected a 2-D image"),
        ([np.zeros((30, 40), np.uint8)], "expected at least 2 images"),
        ([], "expected at least 2 images"),
        (np.zeros((2, 0, 40), np.uint8), r"images\[0\]: empty image"),
        (
            [
                np.zeros((30, 40), np.uint8),
                np.zeros((30, 40), np.uint8),
                np.zeros((30, 39), np.uint8),
            ],
            r"images\[2\]: expected shape \(30, 40\) like images\[0\], got \(30, 39\)",
        ),
        (
            [np.zeros((30, 40), np.uint8), np.zeros((30, 40), np.uint16)],
            r"images\[1\]: expected dtype uint8 like images\[0\], got uint16",
        ),
        (np.zeros((2, 14, 40), np.uint8), r"too small for grid \(5, 8\)"),
        ("a.png", "expected a sequence"),
        (np.zeros((2, 30, 40), ">u2"), r"uint16 in non-native byte order .*astype\('<u2'\)"),
        (np.zeros((480, 640, 3), np.uint8), r"\(480, 640, 3\) is one colour frame.*split_rgb"),
        (
            [np.zeros((30, 40, 3), np.uint8)] * 3,
            r"images\[0\]: expected a 2-D image, got shape \(30, 40, 3\) \(an \(H, W, "
            r"channels\) colour frame.*focusnav\.split_rgb\)",
        ),
    ],
)
def test_bad_images(images, match):
    with pytest.raises(InputError, match=match):
        depth_map(images)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"measure": "sadd"}, "did you mean 'sad'"),
        ({"grid": (5,)}, "grid: expected"),
        ({"grid": (0, 8)}, "positive integers"),
        ({"grid": (True, 8)}, "positive integers"),
        ({"min_margni": 1.1}, "did you mean 'min_margin'"),
        ({"min_margin": 0.9}, "min_margin: expected >= 1"),
        ({"noise_sigma": -1}, "noise_sigma"),
        ({"noise_sigma": float("nan")}, "finite"),
        ({"max_clipped_fraction": 2}, "max_clipped_fraction"),
        ({"saturation_level": -5}, r"saturation_level: expected > 0 DN, got -5"),
        ({"dark_level": -1}, r"dark_level: expected >= 0 DN"),
        ({"dark_level": 300}, r"dark_level: expected below saturation_level \(255 DN for uint8\)"),
        ({"saturation_level": 1}, r"got 2 DN \(the default\)"),
        ({"normalisation": "gain.json"}, r"normalisation: expected a GainNormalisation .*got str"),
    ],
)
def test_bad_options(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        depth_map(GOOD, **kwargs)


# ------------------------------------------------------------------- properties
@settings(max_examples=30, deadline=None)
@given(
    scale=st.floats(0.25, 4.0),
    seed=st.integers(0, 2**16),
    measure=st.sampled_from(["sad", "sad_interlaced", "laplacian", "tenengrad"]),
)
def test_common_gain_leaves_labels_unchanged(scale, seed, measure):
    rng = np.random.default_rng(seed)
    stack = rng.uniform(20, 60, (3, 24, 32))
    stack[1] = (stack[1] + np.roll(stack[1], 1, 0)) / 2
    d0 = depth_map(stack, grid=(2, 2), measure=measure, noise_sigma=0, min_margin=1.0)
    d1 = depth_map(stack * scale, grid=(2, 2), measure=measure, noise_sigma=0, min_margin=1.0)
    np.testing.assert_array_equal(d0.labels, d1.labels)
    np.testing.assert_allclose(d0.margin, d1.margin, rtol=1e-9)


# ------------------------------------------------------------- C kernel vs NumPy
@settings(max_examples=60, deadline=None)
@given(
    h=st.integers(3, 40),
    w=st.integers(3, 50),
    rows=st.integers(1, 4),
    cols=st.integers(1, 5),
    dtype=st.sampled_from([np.uint8, np.uint16]),
    measure=st.sampled_from(["sad", "sad_interlaced"]),
    seed=st.integers(0, 2**16),
    dark=st.integers(-1, 300),
    span=st.integers(0, 300),
)
def test_c_kernel_equals_numpy(h, w, rows, cols, dtype, measure, seed, dark, span):
    from hypothesis import assume

    from focusnav.perception._depth import _c_kernel

    assume(h >= 3 * rows and w >= 3 * cols)
    rng = np.random.default_rng(seed)
    hi = np.iinfo(dtype).max
    stack = rng.integers(0, hi + 1, (2, h, w), dtype=dtype)
    stack[1] = rng.integers(0, 4, (h, w)).astype(dtype) * (hi // 3)  # many clipped values
    re = _measures.region_edges(h, rows)
    ce = _measures.region_edges(w, cols)
    sat = dark + 1 + span
    lag = 1 if measure == "sad" else 2
    sharp, clipped, bad = _c_kernel().region_sad(list(stack), re, ce, lag, dark, sat, 0.5)
    ref = np.stack([_measures.region_sharpness(im, measure, re, ce) for im in stack])
    np.testing.assert_array_equal(sharp, ref)
    cref = np.stack([_measures.region_counts((im >= sat) | (im <= dark), re, ce) for im in stack])
    np.testing.assert_array_equal(clipped, cref)
    area = np.diff(re)[:, None] * np.diff(ce)[None, :]
    np.testing.assert_array_equal(bad, (cref > 0.5 * area).any(axis=0))


def test_fast_path_and_float_path_agree():
    from focusnav.perception._example import example_stack

    stack, _truth = example_stack(shape=(120, 160), seed=3)
    fast = depth_map(stack)
    slow = depth_map(stack.astype(np.float64))
    np.testing.assert_array_equal(fast.sharpness, slow.sharpness)
    np.testing.assert_array_equal(fast.labels, slow.labels)
    np.testing.assert_array_equal(fast.margin, slow.margin)
