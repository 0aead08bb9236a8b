"""Analytic checks of the layered pillbox defocus (DESIGN §5)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import j1

from focusnav.sim.render import DefocusOptics, defocus, defocus_reference_layered, disc_kernel

# 8 px of blur per dioptre, focused at 1 m: blur c at dioptre 1 + c / 8
OPTICS = DefocusOptics(slope_px=8.0, focus_dioptre=1.0)
METHODS = [defocus, defocus_reference_layered]


def _dioptre_for_blur(c: float) -> float:
    return OPTICS.focus_dioptre + c / OPTICS.slope_px


@given(st.floats(min_value=0.0, max_value=40.0))
@settings(max_examples=60, deadline=None)
def test_kernel_sums_to_one_and_is_centred(diameter: float) -> None:
    k = disc_kernel(diameter).astype(np.float64)
    assert k.shape[0] == k.shape[1] and k.shape[0] % 2 == 1
    assert abs(k.sum() - 1.0) < 1e-5
    np.testing.assert_allclose(k, k[::-1, ::-1], atol=1e-7)
    np.testing.assert_allclose(k, k.T, atol=1e-7)


@given(st.integers(min_value=3, max_value=80))
@settings(max_examples=30, deadline=None)
def test_lanczos_rows_are_the_interpolant_on_the_full_grid(half: int) -> None:
    """The disc kernel's interpolant, evaluated once per offset and gathered, is the same
    doubles as evaluated at every (pixel, sub-sample) pair."""
    from focusnav.sim.render._defocus import _SUPERSAMPLE, _lanczos, _lanczos_rows

    size, ss = 2 * half + 1, _SUPERSAMPLE
    sub = (np.arange(size * ss) + 0.5) / ss - 0.5 - half
    full = _lanczos(np.arange(size)[:, None] - half - sub[None, :])
    rows = _lanczos_rows(size, half)
    assert rows.shape == full.shape and rows.flags.c_contiguous
    assert np.array_equal(rows.view(np.int64), full.view(np.int64))


def test_kernel_rejects_bad_diameters() -> None:
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="diameter_px"):
            disc_kernel(bad)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_flat_field_stays_flat(method, seed: int) -> None:
    """Any depth map, a uniform radiance: the output is the same uniform radiance."""
    rng = np.random.default_rng(seed)
    h, w = 60, 80
    # blocks of random depth from 0.3 m to infinity, including sky (dioptre 0)
    blocks = rng.choice([0.0, 0.3, 0.9, 1.0, 1.7, 3.3], size=(6, 8))
    dio = np.kron(blocks, np.ones((10, 10)))
    out = method(np.full((h, w), 0.37, np.float32), dio, OPTICS)
    np.testing.assert_allclose(out, 0.37, atol=2e-6)


def _step_width(profile: np.ndarray) -> float:
    lo, hi = profile.min(), profile.max()
    p = (profile - lo) / (hi - lo)
    x = np.arange(p.size, dtype=np.float64)
    # first crossings of 10 % and 90 % on the rising edge (linear interpolation)
    x10 = np.interp(0.1, p, x)
    x90 = np.interp(0.9, p, x)
    return float(x90 - x10)


@pytest.mark.parametrize("c", [8.0, 16.0, 24.0])
def test_step_edge_10_90_width_is_0687_c(c: float) -> None:
    h, w = 40, 160
    rad = np.zeros((h, w), np.float32)
    rad[:, w // 2 :] = 1.0
    dio = np.full((h, w), _dioptre_for_blur(c))
    out = defocus(rad, dio, OPTICS, base_sigma_px=0.0)
    prof = out[h // 2, w // 2 - 30 : w // 2 + 30].astype(np.float64)
    # the disc's edge response is monotone except for tiny interpolation ripple
    assert np.all(np.diff(prof) > -0.02)
    assert _step_width(prof) == pytest.approx(0.687 * c, abs=0.02 * c + 0.2)


@pytest.mark.parametrize(
    "c",
    [6.0, 10.0, 16.0, 30.0, 36.0],
    ids=["c6", "c10", "c16", "c30-reversed", "c36-reversed"],
)
def test_sinusoid_attenuation_is_the_disc_transfer_function(c: float) -> None:
    """Gain 2 J1(pi c rho) / (pi c rho); negative (contrast reversed) above rho = 1.22 / c."""
    rho = 0.05  # cycles per pixel: 20 px period
    h, w = 40, 400
    x = np.arange(w)
    rad = np.tile(0.5 + 0.25 * np.cos(2 * np.pi * rho * x), (h, 1)).astype(np.float32)
    out = defocus(rad, np.full((h, w), _dioptre_for_blur(c)), OPTICS, base_sigma_px=0.0)
    inner = slice(100, 300)  # an integer number of periods away from the borders
    row = out[h // 2, inner].astype(np.float64) - 0.5
    ref = np.cos(2 * np.pi * rho * x[inner])
    gain = float((row * ref).sum() / (0.25 * (ref * ref).sum()))
    arg = np.pi * c * rho
    want = 2 * j1(arg) / arg
    assert gain == pytest.approx(want, abs=0.01)
    assert np.sign(gain) == (1 if c * rho < 1.22 else -1)


@pytest.mark.parametrize("method", METHODS)
def test_in_focus_plane_is_returned_exactly(method) -> None:
    """At the focus dioptre the defocus is the identity; with base blur it is exactly the
    base Gaussian of the input."""
    rng = np.random.default_rng(0)
    rad = rng.random((50, 70), dtype=np.float32)
    dio = np.full((50, 70), OPTICS.focus_dioptre)
    np.testing.assert_array_equal(method(rad, dio, OPTICS, base_sigma_px=0.0), rad)
    want = cv2.GaussianBlur(rad, (0, 0), 0.5, borderType=cv2.BORDER_REFLECT_101)
    np.testing.assert_array_equal(method(rad, dio, OPTICS, base_sigma_px=0.5), want)


def test_fast_and_straightforward_layered_agree() -> None:
    rng = np.random.default_rng(1)
    h, w = 90, 120
    rad = rng.random((h, w), dtype=np.float32)
    dio = np.kron(rng.choice([0.0, 0.5, 1.2, 2.5], size=(3, 4)), np.ones((30, 30)))
    a = defocus(rad, dio, OPTICS)
    b = defocus_reference_layered(rad, dio, OPTICS)
    np.testing.assert_allclose(a, b, atol=2e-5)


def test_hidden_surface_fill_changes_only_outlines_of_blurred_foregrounds() -> None:
    """A blurred near square over a sharp background: the exact fill (the background behind
    the square) only changes pixels within the square's blur radius of its outline."""
    h, w = 80, 80
    rng = np.random.default_rng(2)
    back = rng.random((h, w), dtype=np.float32)
    rad = back.copy()
    rad[30:50, 30:50] = 0.5
    dio = np.full((h, w), OPTICS.focus_dioptre)
    dio[30:50, 30:50] = _dioptre_for_blur(10.0)
    dio2 = np.full((h, w), np.nan)
    dio2[30:50, 30:50] = OPTICS.focus_dioptre
    plain = defocus(rad, dio, OPTICS, base_sigma_px=0.0, fill=False)
    filled = defocus(rad, dio, OPTICS, base_sigma_px=0.0, hidden=(back, dio2))
    diff = np.abs(filled - plain) > 1e-6
    assert diff.any()
    far_from_outline = np.ones((h, w), bool)
    far_from_outline[30 - 9 : 50 + 9, 30 - 9 : 50 + 9] = False
    far_from_outline[30 + 9 : 50 - 9, 30 + 9 : 50 - 9] = True
    assert not diff[far_from_outline].any()


def _slanted_near_surface() -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """A near surface whose blur runs 10-18 px across its rows (many layers) over a sharp
    background that the fill knows behind it."""
    h, w = 100, 120
    rng = np.random.default_rng(4)
    back = rng.random((h, w), dtype=np.float32)
    front = cv2.GaussianBlur(rng.random((h, w), dtype=np.float32), (0, 0), 1.5)
    rad = back.copy()
    dio = np.full((h, w), OPTICS.focus_dioptre)
    rows = slice(20, 80)
    rad[rows, 20:100] = front[rows, 20:100]
    ramp = _dioptre_for_blur(10.0) + np.linspace(0, 8.0, 60)[:, None] / OPTICS.slope_px
    dio[rows, 20:100] = ramp
    dio2 = np.full((h, w), np.nan)
    dio2[rows, 20:100] = OPTICS.focus_dioptre
    return rad, dio, (back, dio2)


def test_summed_fill_hides_the_background_inside_a_near_surface_of_many_layers() -> None:
    """Inside the near surface (farther from its outline than its blur) the "summed" fill
    gives what no fill gives, while "over" lets the sharp background through; at the
    outline both fills differ from no fill."""
    rad, dio, hidden = _slanted_near_surface()
    plain = defocus(rad, dio, OPTICS, base_sigma_px=0.0, fill=False)
    over = defocus(rad, dio, OPTICS, base_sigma_px=0.0, hidden=hidden, fill_occlusion="over")
    summed = defocus(rad, dio, OPTICS, base_sigma_px=0.0, hidden=hidden, fill_occlusion="summed")
    inside = (slice(35, 65), slice(35, 85))
    assert float(np.abs(summed - plain)[inside].max()) < 1e-5
    assert float(np.abs(over - plain)[inside].max()) > 0.02  # the defect "summed" mends
    outline = (slice(20, 80), slice(20, 26))
    assert float(np.abs(summed - plain)[outline].max()) > 0.02


@pytest.mark.parametrize("scene", ["slanted", "scattered"])
def test_fast_and_straightforward_summed_fills_agree(scene: str) -> None:
    if scene == "slanted":
        rad, dio, hidden = _slanted_near_surface()
    else:  # posts in front of a ramp, the ramp behind them
        rng = np.random.default_rng(3)
        h, w = 120, 200
        rad = rng.random((h, w), dtype=np.float32)
        ramp = np.linspace(0.4, 2.2, h)[:, None] * np.ones((1, w))
        dio = ramp.copy()
        dio2 = np.full((h, w), np.nan)
        for c0 in range(10, 190, 37):
            dio[10:110, c0 : c0 + 5] = 2.6
            dio2[10:110, c0 : c0 + 5] = ramp[10:110, c0 : c0 + 5]
        hidden = (rng.random((h, w), dtype=np.float32), dio2)
    a = defocus(rad, dio, OPTICS, hidden=hidden, fill_occlusion="summed")
    b = defocus_reference_layered(rad, dio, OPTICS, hidden=hidden, fill_occlusion="summed")
    np.testing.assert_allclose(a, b, atol=2e-5)
    with pytest.raises(ValueError, match="fill_occlusion: expected one of over, summed"):
        defocus(rad, dio, OPTICS, hidden=hidden, fill_occlusion="sum")


@given(st.integers(min_value=0, max_value=2**32 - 1), st.integers(min_value=0, max_value=12))
@settings(max_examples=40, deadline=None)
def test_layer_pieces_partition_the_support(seed: int, pad: int) -> None:
    """The windows a layer is split into cover each of its pixels exactly once."""
    from focusnav.sim.render._defocus import _pieces

    rng = np.random.default_rng(seed)
    support = np.zeros((150, 200), dtype=bool)
    for _ in range(int(rng.integers(1, 8))):
        r, c = rng.integers(0, 150), rng.integers(0, 200)
        support[r : r + int(rng.integers(1, 60)), c : c + int(rng.integers(1, 60))] = True
    count = np.zeros(support.shape, dtype=np.int64)
    for r0, r1, c0, c1 in _pieces(support, pad):
        assert 0 <= r0 < r1 <= 150 and 0 <= c0 < c1 <= 200
        count[r0:r1, c0:c1] += 1
    assert np.all(count[support] == 1)


@given(
    st.integers(min_value=0, max_value=2**32 - 1),
    st.integers(min_value=0, max_value=12),
    st.integers(min_value=1, max_value=12),
)
@settings(max_examples=60, deadline=None)
def test_layer_pieces_of_the_c_kernel_are_those_of_numpy(seed: int, pad: int, blobs: int) -> None:
    """The same rectangles in the same order (their blurs are summed in that order)."""
    from focusnav.sim.render import _defocus

    if _defocus._ck is None:
        pytest.skip("C kernel not built")
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(1, 160)), int(rng.integers(1, 220))
    support = np.zeros((h, w), dtype=bool)
    for _ in range(blobs):
        r, c = rng.integers(0, h), rng.integers(0, w)
        support[r : r + int(rng.integers(1, 50)), c : c + int(rng.integers(1, 50))] = True
    if rng.random() < 0.3:
        support &= rng.random((h, w)) < 0.05  # scattered pixels
    assert _defocus._pieces(support, pad) == _defocus._pieces_numpy(support, pad)


def test_fast_matches_straightforward_on_scattered_objects() -> None:
    """Thin posts and blobs far apart at one depth (a layer split into pieces) in front of
    a floor-like ramp."""
    rng = np.random.default_rng(3)
    h, w = 200, 300
    rad = rng.random((h, w), dtype=np.float32)
    dio = np.linspace(0.4, 2.2, h)[:, None] * np.ones((1, w))
    for c0 in range(10, 290, 37):
        dio[20:190, c0 : c0 + 3] = 2.5  # posts
    dio[150:170, 40:90] = 1.4
    dio[30:45, 200:260] = 1.4
    a = defocus(rad, dio, OPTICS)
    b = defocus_reference_layered(rad, dio, OPTICS)
    np.testing.assert_allclose(a, b, atol=2e-5)


def test_fast_defocus_rejects_mismatched_shapes() -> None:
    rad = np.zeros((20, 30), np.float32)
    with pytest.raises(ValueError, match="radiance, dioptre"):
        defocus(rad, np.zeros((20, 31)), OPTICS)
    with pytest.raises(ValueError, match="hidden"):
        defocus(rad, np.zeros((20, 30)), OPTICS, hidden=(rad, np.zeros((2, 3))))


def test_wide_blurs_filtered_at_reduced_resolution_match_the_full_disc() -> None:
    """Layers blurred >= PYRAMID_MIN_BLUR_PX (a surface a few tenths of a metre from a
    lens) are filtered at 1/k resolution in the fast path: close to the straightforward
    full-resolution result, also over a sharp background (occlusion outline, fill)."""
    from focusnav.sim.render._defocus import PYRAMID_MIN_BLUR_PX

    rng = np.random.default_rng(7)
    h, w = 160, 200
    rad = cv2.GaussianBlur(rng.random((h, w), dtype=np.float32), (0, 0), 1.0)
    dio = np.full((h, w), OPTICS.focus_dioptre + 0.2)  # a sharp background
    yy, xx = np.mgrid[0:h, 0:w]
    near = (yy - 80) ** 2 + (xx - 100) ** 2 < 50**2
    # a rounded near surface: blur from 22 to 40 px across it
    dio[near] = _dioptre_for_blur(22.0) + (18.0 / OPTICS.slope_px) * (
        1.0 - ((yy[near] - 80) ** 2 + (xx[near] - 100) ** 2) / 50.0**2
    )
    assert OPTICS.blur_px(dio).max() > 2 * PYRAMID_MIN_BLUR_PX * 0.9
    a = defocus(rad, dio, OPTICS)
    b = defocus_reference_layered(rad, dio, OPTICS)
    assert not np.array_equal(a, b)  # the reduced path ran
    assert float(np.abs(a - b).max()) < 0.004  # 0.0016 measured
    assert float(np.sqrt(np.mean((a - b) ** 2))) < 0.0006  # 0.0002 measured
    # a flat field stays flat through it
    flat = defocus(np.full((h, w), 0.37, np.float32), dio, OPTICS)
    np.testing.assert_allclose(flat, 0.37, atol=1e-5)


@st.composite
def _masks(draw: st.DrawFn) -> np.ndarray:
    """0/1 masks of the shapes a layer's support takes: bands, blobs, specks, empty, full."""
    h = draw(st.integers(1, 70))
    w = draw(st.integers(1, 70))
    seed = draw(st.integers(0, 2**32 - 1))
    kind = draw(st.sampled_from(["band", "blobs", "specks", "empty", "full"]))
    rng = np.random.default_rng(seed)
    m = np.zeros((h, w), np.uint8)
    if kind == "band":
        r0, r1 = sorted(rng.integers(0, h + 1, 2))
        m[r0:r1] = 1
        m[r0:r1, : rng.integers(0, w + 1)] = 0  # a ragged end
    elif kind == "blobs":
        coarse = (rng.random((5, 5)) < 0.4).astype(np.uint8)
        m = np.asarray(cv2.resize(coarse, (w, h), interpolation=cv2.INTER_NEAREST), np.uint8)
    elif kind == "specks":
        m = (rng.random((h, w)) < 0.05).astype(np.uint8)
    elif kind == "full":
        m[:] = 1
    return m


@settings(max_examples=300, deadline=None)
@given(mask=_masks(), reach=st.integers(0, 60))
def test_dilate_ellipse_is_opencvs_dilation(mask: np.ndarray, reach: int) -> None:
    from focusnav.sim.render._defocus import _ellipse, dilate_ellipse

    got = dilate_ellipse(mask, reach)
    want = cv2.dilate(mask, _ellipse(reach)[0])
    assert got.dtype == np.uint8 and got.shape == mask.shape
    np.testing.assert_array_equal(got, want)


def test_dilate_ellipse_grows_a_point_into_the_ellipse() -> None:
    from focusnav.sim.render._defocus import _ellipse, dilate_ellipse

    m = np.zeros((41, 41), np.uint8)
    m[20, 20] = 1
    for reach in (1, 7, 20):
        se = _ellipse(reach)[0]
        got = dilate_ellipse(m, reach)
        np.testing.assert_array_equal(got[20 - reach : 21 + reach, 20 - reach : 21 + reach], se)
        assert got.sum() == se.sum()
    with pytest.raises(ValueError, match="reach"):
        dilate_ellipse(m, -1)


def test_disc_kernels_built_on_one_blas_thread_are_those_of_blas_default_threads() -> None:
    from focusnav.sim.render import _defocus

    rng = np.random.default_rng(3)
    for key in rng.integers(500, 60000, 12):
        one = _defocus._disc_kernel_cached.__wrapped__(int(key))  # one BLAS thread
        default = _defocus._disc_kernel(int(key))  # BLAS's own thread count
        assert one.shape == default.shape
        np.testing.assert_array_equal(one, default)
