"""Layered thin-lens defocus (DESIGN §5).

The image is split into depth layers in dioptres, placed where the depths present are,
adjacent layers at most ``step_px`` of blur apart; each pixel's coverage is shared between
the two layers that bracket its dioptre (linear weights, so the blur varies continuously).
Each layer's premultiplied radiance and coverage are blurred with an anti-aliased disc
(pillbox, :func:`disc_kernel`) of the layer's blur diameter, composited back to front with
"over", and the sum is divided by the accumulated coverage. Before blurring, a layer is
extended behind the nearer layers that hide it (disocclusion fill: a blurred near obstacle
reveals the background around its outline). Finally a small Gaussian stands in for the
lens, pixel and analog bandwidth.

Two implementations of the same method:

* :func:`defocus_reference_layered` -- the straightforward one: every layer filtered over
  the whole frame with ``cv2.filter2D``. The benchmark's reference.
* :func:`defocus` -- the fast one: the same arithmetic on each layer's window only (the
  rows and columns its coverage can reach, grown by each filter's reach), so a floor's
  layers, each a band of rows, cost their band and not the frame; and a layer blurred
  by :data:`PYRAMID_MIN_BLUR_PX` or more (a surface a few tenths of a metre from a lens)
  filtered at a reduced resolution (:func:`_filter_reduced`).
"""

from __future__ import annotations

import importlib
import math
import threading
from dataclasses import dataclass
from functools import lru_cache
from types import ModuleType
from typing import Any, TypeVar

import cv2
import numpy as np
from numpy.typing import NDArray
from threadpoolctl import ThreadpoolController

_ck: ModuleType | None
try:  # the per-pixel loops of the banded compositor (same results as the NumPy ones)
    _ck = importlib.import_module("focusnav.sim.render._ckernel")
except ImportError:
    _ck = None

__all__ = [
    "DefocusOptics",
    "defocus",
    "defocus_reference_layered",
    "dilate_ellipse",
    "disc_kernel",
    "hidden_candidates",
    "plan_layers",
]

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]

_SUPERSAMPLE = 16  # sub-samples per pixel side when integrating the disc's coverage


@dataclass(frozen=True)
class DefocusOptics:
    """Blur of one camera as a function of dioptre: ``c(D) = slope_px * |focus_D - D|``.

    Parameters
    ----------
    slope_px : float, px per dioptre
        ``f**2 s / (N (s - f) pixel_pitch)`` for a thin lens focused at ``s``.
    focus_dioptre : float, 1/m
        ``1 / s``.
    """

    slope_px: float
    focus_dioptre: float

    def blur_px(self, dioptre: F64 | float) -> F64:
        """Blur-circle diameter (px) at ``dioptre`` (1/m; 0 is infinity)."""
        return np.asarray(
            self.slope_px * np.abs(self.focus_dioptre - np.asarray(dioptre)), dtype=np.float64
        )

    @classmethod
    def thin_lens(
        cls, *, focal_length_m: float, f_number: float, focus_m: float, pixel_pitch_m: float
    ) -> DefocusOptics:
        f, s = focal_length_m, focus_m
        return cls(slope_px=f * f * s / (f_number * (s - f) * pixel_pitch_m), focus_dioptre=1.0 / s)


_LANCZOS_A = 3  # lobes of the Lanczos interpolant that anti-aliases the disc


def _lanczos(x: F64) -> F64:
    out = np.sinc(x) * np.sinc(x / _LANCZOS_A)
    return np.asarray(np.where(np.abs(x) < _LANCZOS_A, out, 0.0), dtype=np.float64)


def _lanczos_rows(size: int, half: int) -> F64:
    """``_lanczos(p - half - sub[q])`` for the pixels p and sub-samples q of a disc kernel.

    The offset is exactly ``(m + (ss - 1) / 2) / ss`` with ``m = p ss - q`` (every term is a
    multiple of 1 / (2 ss) far below 2**52), so it takes one value per m: the interpolant
    is evaluated once per m, ~``size / 2`` times fewer than once per (p, q), and gathered
    (the same doubles as evaluating it on the full grid).
    """
    ss = _SUPERSAMPLE
    m = np.arange(size)[:, None] * ss - np.arange(size * ss)[None, :]
    lo = -(size * ss - 1)
    x = (np.arange(lo, (size - 1) * ss + 1) + (ss - 1) / 2) / ss
    return _lanczos(x)[m - lo]


_BLAS: ThreadpoolController | None = None
_BLAS_LOCK = threading.Lock()


def _one_blas_thread() -> Any:
    """A context in which BLAS runs on one thread (see :func:`_disc_kernel_cached`)."""
    global _BLAS
    with _BLAS_LOCK:
        if _BLAS is None:
            _BLAS = ThreadpoolController()
    return _BLAS.limit(limits=1, user_api="blas")


@lru_cache(maxsize=1024)
def _disc_kernel_cached(key: int) -> F32:
    # The two matrix products run on one BLAS thread: a moving person's layers need new
    # discs every frame (~80 per frame for a person 0.5-0.9 m away), and BLAS's own
    # threads, competing with the renderer's, made each disc ~4.5x slower on two cores.
    # OpenBLAS splits the product across threads without reordering its sums, so the
    # kernels are the same bit for bit (checked over 400 diameters).
    with _one_blas_thread():
        return _disc_kernel(key)


def _disc_kernel(key: int) -> F32:
    diameter = key / 1000.0
    r = diameter / 2.0
    half = math.ceil(r) + _LANCZOS_A
    size = 2 * half + 1
    ss = _SUPERSAMPLE
    sub = (np.arange(size * ss) + 0.5) / ss - 0.5 - half
    inside = ((sub[:, None] ** 2 + sub[None, :] ** 2) <= r * r).astype(np.float64)
    if inside.sum() == 0:  # smaller than the sub-sample spacing: a point
        k = np.zeros((size, size))
        k[half, half] = 1.0
    else:
        # the continuous disc convolved with the (separable) Lanczos interpolant of the
        # pixel samples, evaluated at the pixel centres
        k = (lz := _lanczos_rows(size, half)) @ inside @ lz.T
    # trim rows/columns that carry nothing (small discs need fewer lobes)
    keep = np.flatnonzero(np.abs(k).max(axis=0) > 1e-7 * np.abs(k).max())
    t = min(int(keep[0]), size - 1 - int(keep[-1]))
    if t > 0:
        k = k[t:-t, t:-t]
    k = k / k.sum()
    out = k.astype(np.float32)
    out.flags.writeable = False
    return out


def disc_kernel(diameter_px: float) -> F32:
    """Anti-aliased pillbox of a blur circle ``diameter_px`` across.

    The weights are the continuous disc (uniform, unit integral) convolved with the
    Lanczos-3 interpolant of the pixel samples, evaluated at the pixel centres: applying
    the kernel to an image is exactly blurring its interpolated continuous version by the
    disc. So its frequency response is the disc's ``2 J1(pi c rho) / (pi c rho)`` within the
    pass band (a coverage-weighted disc would add a pixel-box blur for large discs and
    none for sub-pixel ones); a zero diameter gives a single 1. The weights have small
    negative side lobes (a few % of the peak), like the disc's own spectrum.

    Parameters
    ----------
    diameter_px : float, px
        Blur-circle diameter (>= 0); quantised to 0.001 px.

    Returns
    -------
    kernel : (k, k) ndarray of float32
        Odd-sized, centred, sums to 1. Read-only.
    """
    if not (math.isfinite(diameter_px) and diameter_px >= 0):
        raise ValueError(f"diameter_px: expected a finite number >= 0, got {diameter_px!r}")
    return _disc_kernel_cached(round(diameter_px * 1000))


def plan_layers(
    dioptre: F64,
    optics: DefocusOptics,
    *,
    step_px: float = 1.0,
) -> F64:
    """Layer dioptres covering the depths present, adjacent layers <= ``step_px`` of blur apart.

    The occupied dioptre range is found on a histogram of bin ``step / 8``; each run of
    occupied bins gets evenly spaced layers from its first to its last value, so empty
    depth ranges cost nothing. The camera's focus dioptre is added as a layer where it
    falls inside a run, so an in-focus plane is never blurred by interpolation.

    Parameters
    ----------
    dioptre : (H, W) ndarray, 1/m
        Inverse axial depth of each pixel (0 for sky).
    optics : DefocusOptics
    step_px : float, px

    Returns
    -------
    layers : (L,) ndarray of float64
        Increasing dioptres (far first).
    """
    if not (math.isfinite(step_px) and step_px > 0):
        raise ValueError(f"step_px: expected a positive number, got {step_px!r}")
    step = step_px / optics.slope_px
    d = dioptre.ravel()
    lo, hi = float(d.min()), float(d.max())
    if hi - lo <= 1e-12:
        return np.array([lo])
    bin_w = step / 8.0
    nb = math.ceil((hi - lo) / bin_w) + 1
    bin_min = np.full(nb, np.inf)
    bin_max = np.full(nb, -np.inf)
    if _ck is not None:
        occ8 = np.empty(nb, dtype=np.uint8)
        _ck.dioptre_bins(
            np.ascontiguousarray(d, dtype=np.float64), lo, bin_w, occ8, bin_min, bin_max
        )
        occ = occ8 > 0
    else:
        idx = np.minimum(((d - lo) / bin_w).astype(np.int64), nb - 1)
        occ = np.bincount(idx, minlength=nb) > 0
    # runs of occupied bins; the run's extreme values bound its layers
    edges = np.flatnonzero(np.diff(np.concatenate([[0], occ.astype(np.int8), [0]])))
    starts, ends = edges[0::2], edges[1::2]
    if _ck is None:
        # the bin index grows with the value: a run's extremes lie in its end bins, so
        # only the values in those bins are looked at
        edge_bin = np.zeros(nb, dtype=np.bool_)
        edge_bin[starts] = True
        edge_bin[ends - 1] = True
        sel = edge_bin[idx]
        np.minimum.at(bin_min, idx[sel], d[sel])
        np.maximum.at(bin_max, idx[sel], d[sel])
    layers: list[float] = []
    for a, b in zip(starts, ends, strict=True):
        va, vb = float(bin_min[a]), float(bin_max[b - 1])
        n = max(math.ceil((vb - va) / step - 1e-9) + 1, 1 if vb == va else 2)
        run = list(np.linspace(va, vb, n)) if n > 1 else [va]
        fd = optics.focus_dioptre
        if va < fd < vb:
            # re-space the run so that the focus dioptre is a layer
            n1 = max(math.ceil((fd - va) / step - 1e-9), 1)
            n2 = max(math.ceil((vb - fd) / step - 1e-9), 1)
            run = list(np.linspace(va, fd, n1 + 1)) + list(np.linspace(fd, vb, n2 + 1))[1:]
        layers.extend(run)
    return np.asarray(layers, dtype=np.float64)


def _weights(dioptre: F64, layers: F64) -> tuple[NDArray[np.int64], F64]:
    """For each pixel, the lower bracketing layer ``j`` and the weight of layer ``j + 1``."""
    n = layers.size
    if n == 1:
        return np.zeros(dioptre.shape, dtype=np.int64), np.zeros(dioptre.shape)
    j = np.clip(np.searchsorted(layers, dioptre, side="right") - 1, 0, n - 2)
    lo, hi = layers[j], layers[j + 1]
    gap = hi - lo
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(gap > 0, (dioptre - lo) / gap, 0.0)
    # pixels in the (empty) gap between two runs belong wholly to the nearer end
    w = np.clip(w, 0.0, 1.0)
    return j, w


class _Alphas:
    """Coverage of each layer, computed on demand inside the rows and columns it can occupy."""

    def __init__(self, dioptre: F64, layers: F64) -> None:
        self.j, self.w = _weights(dioptre, layers)
        self.w32 = self.w.astype(np.float32)
        self.n = layers.size
        self.rmin, self.rmax = self.j.min(axis=1), self.j.max(axis=1)
        self.cmin, self.cmax = self.j.min(axis=0), self.j.max(axis=0)

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, k: int) -> F32:
        out = np.zeros(self.j.shape, dtype=np.float32)
        # a pixel with lower layer j feeds layers j and j + 1
        rows = np.flatnonzero((self.rmin <= k) & (self.rmax >= k - 1))
        cols = np.flatnonzero((self.cmin <= k) & (self.cmax >= k - 1))
        if rows.size == 0 or cols.size == 0:
            return out
        sl = (slice(int(rows[0]), int(rows[-1]) + 1), slice(int(cols[0]), int(cols[-1]) + 1))
        j, w = self.j[sl], self.w32[sl]
        out[sl] = np.where(j == k, 1.0 - w, 0.0) + np.where(j == k - 1, w, 0.0)
        return out


def _layer_alphas(dioptre: F64, layers: F64) -> _Alphas:
    return _Alphas(dioptre, layers)


def _bbox(mask: NDArray[np.bool_]) -> tuple[int, int, int, int] | None:
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    return int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1


#: Layers blurred at least this much (px) are filtered at a reduced resolution (in the
#: fast path): above the floor's largest blur at the paper's rig (~19 px in the 0.4 m
#: camera), so only surfaces within ~0.2-0.3 m of a lens are affected.
PYRAMID_MIN_BLUR_PX = 20.0
_PYRAMID_LOW_BLUR_PX = 10.0  # a reduced layer keeps at least this blur (px) at its scale


def _filter_reduced(img: F32, diameter: float) -> F32:
    """``img`` blurred by the disc ``diameter`` px across, computed at 1/k resolution.

    k = ``diameter // 10``: the window is averaged in k x k blocks (padded by mirroring to
    a multiple of k), blurred by the disc ``diameter / k`` px across, and enlarged back
    by bicubic interpolation. A disc this wide passes little above the reduced grid's
    Nyquist frequency, and the filter costs ~k**4 less. Against the full-resolution disc
    (tests): the step edge's 10-90 % width within ~1 % of 0.687 c, and the sinusoid gain
    ``2 J1(pi c rho) / (pi c rho)`` within 0.002, contrast reversal included, for c = 20-48.
    """
    k = int(diameter // _PYRAMID_LOW_BLUR_PX)
    if k < 2:
        return _filter(img, disc_kernel(diameter))
    h, w = img.shape[:2]
    ph, pw = -h % k, -w % k
    if ph or pw:
        img = np.asarray(cv2.copyMakeBorder(img, 0, ph, 0, pw, cv2.BORDER_REFLECT_101))
    hh, ww = h + ph, w + pw
    small = np.asarray(cv2.resize(img, (ww // k, hh // k), interpolation=cv2.INTER_AREA))
    blurred = _filter(small.astype(np.float32, copy=False), disc_kernel(diameter / k))
    up = np.asarray(cv2.resize(blurred, (ww, hh), interpolation=cv2.INTER_CUBIC))
    return np.ascontiguousarray(up[:h, :w], dtype=np.float32)


@lru_cache(maxsize=256)
def _ellipse(reach: int) -> tuple[NDArray[np.uint8], NDArray[np.int32]]:
    """OpenCV's elliptic structuring element ``2 reach + 1`` wide, and each row's half-width.

    Every row of it is one run of 1s centred on the middle column (checked here), so the
    half-widths describe it whole (-1 for an empty row).
    """
    se = np.asarray(
        cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * reach + 1, 2 * reach + 1)), np.uint8
    )
    hw = np.full(se.shape[0], -1, dtype=np.int32)
    for i, row in enumerate(se):
        nz = np.flatnonzero(row)
        if nz.size:
            if nz.size != nz[-1] - nz[0] + 1 or nz[0] + nz[-1] != 2 * reach:
                raise AssertionError(f"structuring element row {i} is not a centred run")
            hw[i] = (nz.size - 1) // 2
    se.flags.writeable = False
    hw.flags.writeable = False
    return se, hw


def dilate_ellipse(mask: NDArray[np.uint8], reach: int) -> NDArray[np.uint8]:
    """``cv2.dilate(mask, ellipse)`` of a 0/1 ``uint8`` mask, the ellipse ``2 reach + 1`` wide.

    The same 0/1 array as OpenCV's (tests), from the C kernel when it is built: it works on
    each row's runs of 1s, so a wide ellipse costs little more than a narrow one (OpenCV's
    cost grows with the element; a layer near a lens has a reach of ~50 px).
    """
    if reach < 0:
        raise ValueError(f"reach: expected an integer >= 0, got {reach!r}")
    se, hw = _ellipse(int(reach))
    if _ck is None or mask.ndim != 2:
        return np.asarray(cv2.dilate(mask, se), np.uint8)
    src = np.ascontiguousarray(mask, dtype=np.uint8)
    out = np.empty(src.shape, dtype=np.uint8)
    _ck.dilate_rows(src, src.shape[0], src.shape[1], hw, out)
    return out


def _filter(img: F32, kernel: F32) -> F32:
    if kernel.shape[0] == 1:
        return img
    out = cv2.filter2D(img, cv2.CV_32F, kernel, borderType=cv2.BORDER_REFLECT_101)
    return np.asarray(out, dtype=np.float32)


def _composite(
    radiance: F32,
    dioptre: F64,
    optics: DefocusOptics,
    *,
    step_px: float,
    base_sigma_px: float,
    fill: bool,
    hidden: tuple[F32, F64] | None,
    fill_occlusion: str = "summed",
) -> F32:
    """The straightforward layered defocus: every per-layer step over the whole frame."""
    _check_occlusion(fill_occlusion)
    valid2 = None
    if fill and hidden is not None:
        rad2, dio2 = hidden
        valid2 = np.isfinite(dio2)
        rad2 = np.where(valid2, rad2, 0.0).astype(np.float32)
        if not valid2.any():
            valid2 = None
    present = dioptre if valid2 is None else np.concatenate([dioptre.ravel(), dio2[valid2]])
    layers = plan_layers(present, optics, step_px=step_px)
    alphas = _layer_alphas(dioptre, layers)
    fills: list[F32] | None = None
    if valid2 is not None:
        fill_alphas = _layer_alphas(np.where(valid2, dio2, -1.0), layers)
        fills = [fill_alphas[k] for k in range(layers.size)]
    blur = optics.blur_px(layers)
    if fills is not None and valid2 is not None:
        # The hidden background shows through a blurred outline where the nearer surface
        # is blurred more than the background; where the background is the more blurred,
        # the rays that pass the outline land beside it, on visible background, and the
        # plain normalised composite is the better model (checked against the reference).
        front_blur = optics.blur_px(dioptre)
        for k, f in enumerate(fills):
            f[~valid2 | (front_blur < blur[k])] = 0.0
    summed = fills is not None and fill_occlusion == "summed"
    h, w = radiance.shape
    acc_c = np.zeros((h, w), dtype=np.float32)
    acc_a = np.zeros((h, w), dtype=np.float32)
    # without hidden surfaces: coverage of each layer by the layers at least two steps
    # nearer (the adjacent layer shares pixels with this one on a continuous surface:
    # nothing is hidden there), filled by extrapolating the layer's own radiance
    suffix: list[F32] = [np.zeros((h, w), dtype=np.float32)] * (layers.size + 2)
    if fill and fills is None:
        run = np.zeros((h, w), dtype=np.float32)
        for k in range(layers.size - 1, -1, -1):
            run = run + alphas[k]
            suffix[k] = run
    for k in range(layers.size):
        a = alphas[k]
        c = a * radiance
        if summed:
            pass  # the hidden surface is composited after the visible layers (below)
        elif fills is not None:
            fk = fills[k]
            if fk.any():
                a = a + fk
                c = c + fk * rad2
        elif fill and k + 2 < layers.size and (a > 0).any():
            reach = math.ceil(float(blur[k:].max()) / 2.0 + float(blur[k]) / 2.0) + 1
            se = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * reach + 1, 2 * reach + 1))
            near_mask = cv2.dilate((a > 0).astype(np.uint8), se).astype(bool)
            hid = np.where(near_mask, suffix[k + 2], 0.0).astype(np.float32)
            if hid.any():
                box = (2 * reach + 1, 2 * reach + 1)
                num = cv2.blur(c, box, borderType=cv2.BORDER_REFLECT_101)
                den = cv2.blur(a, box, borderType=cv2.BORDER_REFLECT_101)
                mean = float(c.sum() / max(float(a.sum()), 1e-12))
                fillc = np.where(den > 1e-6, num / np.maximum(den, 1e-6), mean)
                a = a + hid
                c = c + hid * fillc.astype(np.float32)
        support = a > 0
        if not support.any():
            continue
        kern = disc_kernel(float(blur[k]))
        cb = _filter(c, kern)
        ab = _filter(a, kern)
        acc_c = cb + (1.0 - ab) * acc_c
        acc_a = ab + (1.0 - ab) * acc_a
    if summed:
        assert fills is not None
        # the hidden surface, front to back: each layer of it seen where the visible layers
        # nearer than it, their blurred coverages summed, leave the pixel uncovered
        covered = np.zeros((h, w), dtype=np.float32)
        for k in range(layers.size - 1, -1, -1):
            fk = fills[k]
            if fk.any():
                kern = disc_kernel(float(blur[k]))
                seen = np.clip(np.float32(1.0) - covered, 0.0, 1.0)
                acc_c = acc_c + seen * _filter(fk * rad2, kern)
                acc_a = acc_a + seen * _filter(fk, kern)
            a = alphas[k]
            if (a > 0).any():
                covered = covered + _filter(a, disc_kernel(float(blur[k])))
    out = np.asarray(acc_c / np.maximum(acc_a, np.float32(1e-6)), dtype=np.float32)
    if base_sigma_px > 0:
        out = np.asarray(
            cv2.GaussianBlur(out, (0, 0), base_sigma_px, borderType=cv2.BORDER_REFLECT_101),
            dtype=np.float32,
        )
    return out


#: How the hidden surface of the disocclusion fill is occluded by the layers in front of
#: it: ``"over"`` composites it as a layer among the others (each layer over the ones
#: behind); ``"summed"`` lets it show only where the nearer layers' blurred coverages, added
#: up, leave the pixel uncovered (the layers of one surface add up to the surface, which
#: "over" undercounts: see :func:`defocus_reference_layered`).
FILL_OCCLUSIONS = ("over", "summed")


def _check_occlusion(fill_occlusion: str) -> None:
    if fill_occlusion not in FILL_OCCLUSIONS:
        raise ValueError(
            f"fill_occlusion: expected one of {', '.join(FILL_OCCLUSIONS)}, got {fill_occlusion!r}"
        )


def _filter_layer(img: F32, diameter: float) -> F32:
    """A layer's window blurred by its disc, as the compositors filter it."""
    if diameter >= PYRAMID_MIN_BLUR_PX:
        return _filter_reduced(img, diameter)
    return _filter(img, disc_kernel(diameter))


Box = tuple[int, int, int, int]  # (r0, r1, c0, c1), half-open
_T = TypeVar("_T", bound=np.generic)


def _grow(box: Box, pad: int, h: int, w: int) -> Box:
    return max(box[0] - pad, 0), min(box[1] + pad, h), max(box[2] - pad, 0), min(box[3] + pad, w)


def _union(a: Box | None, b: Box | None) -> Box | None:
    if a is None:
        return b
    if b is None:
        return a
    return min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3])


def _embed(arr: NDArray[_T], src: Box, dst: Box) -> NDArray[_T]:
    """``arr`` (covering ``src``) on the window ``dst``, zero outside ``src``."""
    if src == dst:
        return arr
    out = np.zeros((dst[1] - dst[0], dst[3] - dst[2]), dtype=arr.dtype)
    r0, r1 = max(src[0], dst[0]), min(src[1], dst[1])
    c0, c1 = max(src[2], dst[2]), min(src[3], dst[3])
    if r0 < r1 and c0 < c1:
        out[r0 - dst[0] : r1 - dst[0], c0 - dst[2] : c1 - dst[2]] = arr[
            r0 - src[0] : r1 - src[0], c0 - src[2] : c1 - src[2]
        ]
    return out


def _sl(box: Box) -> tuple[slice, slice]:
    return slice(box[0], box[1]), slice(box[2], box[3])


class _Bands:
    """Each layer's coverage on the window of rows and columns it can occupy.

    The same float32 values as :class:`_Alphas`, and the running sums of the coverage of
    the nearer layers (``behind``) in closed form: a pixel whose lower layer ``j`` is at
    least ``m`` is covered ``w + (1 - w)`` by the layers from ``m`` on, one with ``j = m - 1``
    by ``w``, the others not at all. The per-pixel loops run in the C kernel when it is
    built (same float arithmetic, same values), else in NumPy.
    """

    def __init__(self, dioptre: F64, layers: F64, radiance: F32) -> None:
        self.radiance = np.ascontiguousarray(radiance, dtype=np.float32)
        self.n = int(np.size(layers))
        self._boxes: list[Box | None] | None = None
        h, w = dioptre.shape
        self.j: NDArray[np.int32]
        if _ck is not None:
            self.j = np.empty((h, w), dtype=np.int32)
            self.w32 = np.empty((h, w), dtype=np.float32)
            self.rmin, self.rmax = np.empty(h, np.int32), np.empty(h, np.int32)
            self.cmin, self.cmax = np.empty(w, np.int32), np.empty(w, np.int32)
            _ck.layer_weights(
                np.ascontiguousarray(dioptre, dtype=np.float64),
                np.ascontiguousarray(layers, dtype=np.float64),
                h,
                w,
                self.j,
                self.w32,
                self.rmin,
                self.rmax,
                self.cmin,
                self.cmax,
            )
        else:
            j64, wt = _weights(dioptre, layers)
            j = j64.astype(np.int32)
            self.j, self.w32 = j, wt.astype(np.float32)
            self.rmin, self.rmax = j.min(axis=1), j.max(axis=1)
            self.cmin, self.cmax = j.min(axis=0), j.max(axis=0)

    def box(self, k: int) -> Box | None:
        """The window of layer ``k``: the rows and the columns whose lower layers reach
        ``k - 1`` or ``k``. All the layers' windows are found at the first call."""
        if self._boxes is None:
            self._boxes = self._all_boxes()
        return self._boxes[k] if 0 <= k < len(self._boxes) else None

    def _all_boxes(self) -> list[Box | None]:
        ks = np.arange(self.n)[:, None]
        rows = (self.rmin[None, :] <= ks) & (self.rmax[None, :] >= ks - 1)
        cols = (self.cmin[None, :] <= ks) & (self.cmax[None, :] >= ks - 1)
        h, w = rows.shape[1], cols.shape[1]
        r0, r1 = rows.argmax(axis=1), h - rows[:, ::-1].argmax(axis=1)
        c0, c1 = cols.argmax(axis=1), w - cols[:, ::-1].argmax(axis=1)
        ok = np.asarray(rows.any(axis=1) & cols.any(axis=1))
        return [
            (int(a), int(b), int(c), int(d)) if o else None
            for a, b, c, d, o in zip(
                r0.tolist(), r1.tolist(), c0.tolist(), c1.tolist(), ok.tolist(), strict=True
            )
        ]

    def alpha(self, k: int, win: Box) -> tuple[F32, F32]:
        """Layer ``k``'s coverage and premultiplied radiance on ``win``."""
        if _ck is not None:
            shape = (win[1] - win[0], win[3] - win[2])
            a, c = np.empty(shape, np.float32), np.empty(shape, np.float32)
            _ck.coverage(self.j, self.w32, self.radiance, self.j.shape[1], *win, k, a, c)
            return a, c
        j, w = self.j[_sl(win)], self.w32[_sl(win)]
        a = np.asarray(
            np.where(j == k, 1.0 - w, 0.0) + np.where(j == k - 1, w, 0.0), dtype=np.float32
        )
        return a, a * self.radiance[_sl(win)]

    def behind(self, m: int, win: Box, mask: NDArray[np.uint8]) -> F32:
        """Coverage of the layers from ``m`` on, where ``mask`` (``win``-sized) is set."""
        if _ck is not None:
            out = np.empty(mask.shape, np.float32)
            _ck.behind(self.j, self.w32, np.ascontiguousarray(mask), self.j.shape[1], *win, m, out)
            return out
        j, w = self.j[_sl(win)], self.w32[_sl(win)]
        one = w + (np.float32(1.0) - w)
        inner = np.where(j >= m, one, np.where(j == m - 1, w, np.float32(0.0)))
        return np.asarray(np.where(mask > 0, inner, np.float32(0.0)), dtype=np.float32)


def _pair(c: F32, a: F32, src: Box, dst: Box, part: Box | None = None) -> F32:
    """Colour and coverage (covering ``src``) as the two channels of a ``dst`` window, zero
    outside ``src``; with ``part`` (a box inside ``src``), zero outside ``part``."""
    part = src if part is None else part
    r0, r1 = max(part[0], dst[0]), min(part[1], dst[1])
    c0, c1 = max(part[2], dst[2]), min(part[3], dst[3])
    if _ck is not None and all(x.dtype == np.float32 and x.flags.c_contiguous for x in (c, a)):
        out = np.empty((dst[1] - dst[0], dst[3] - dst[2], 2), dtype=np.float32)
        _ck.pair(c, a, c.shape[1], src[0], src[2], r0, r1, c0, c1, out, out.shape[1], *dst)
        return out
    out = np.zeros((dst[1] - dst[0], dst[3] - dst[2], 2), dtype=np.float32)
    if r0 < r1 and c0 < c1:
        o = (slice(r0 - dst[0], r1 - dst[0]), slice(c0 - dst[2], c1 - dst[2]))
        i = (slice(r0 - src[0], r1 - src[0]), slice(c0 - src[2], c1 - src[2]))
        out[(*o, 0)] = c[i]
        out[(*o, 1)] = a[i]
    return out


_BLOCK = 16  # px: the grid on which a layer's support is split into pieces
_PIECE_COST_PX = 4000  # fixed cost of filtering one more window, in pixels of filtering


def _pieces(support: NDArray[np.bool_], pad: int) -> list[Box]:
    """Rectangles (window coordinates) that partition ``support``'s pixels, cheaper to
    filter one by one (each grown by ``pad + 1``) than their common bounding box.

    The support is marked on a grid of ``_BLOCK`` px; each grid row's runs of marked cells
    are rectangles, merged down the rows while a run keeps its columns; each is shrunk to
    the support inside it. Returns ``[]`` for an empty support, the bounding box alone when
    splitting does not pay. In the C kernel when it is built (the same rectangles in the
    same order: the pieces' blurs are summed in that order).
    """
    if _ck is not None and support.ndim == 2:
        s8 = np.ascontiguousarray(support, dtype=np.bool_).view(np.uint8)
        out: list[Box] = _ck.pieces(s8, s8.shape[0], s8.shape[1], pad, _BLOCK, _PIECE_COST_PX)
        return out
    return _pieces_numpy(support, pad)


def _pieces_numpy(support: NDArray[np.bool_], pad: int) -> list[Box]:
    """:func:`_pieces` in NumPy (the C kernel's twin)."""
    box = _bbox(support)
    if box is None:
        return []

    def cost(b: Box) -> int:
        return (b[1] - b[0] + 2 * pad + 2) * (b[3] - b[2] + 2 * pad + 2) + _PIECE_COST_PX

    sub = support[_sl(box)]
    hh, ww = sub.shape
    bs = _BLOCK
    if hh * ww < 4 * bs * bs:
        return [box]
    nby, nbx = -(-hh // bs), -(-ww // bs)
    grid = np.zeros((nby * bs, nbx * bs), dtype=np.uint8)
    grid[:hh, :ww] = sub
    occ = grid.reshape(nby, bs, nbx * bs).max(axis=1).reshape(nby, nbx, bs).max(axis=2) > 0
    if occ.all():
        return [box]
    zero = np.zeros((nby, 1), dtype=np.int8)
    edges = np.diff(np.concatenate([zero, occ.astype(np.int8), zero], axis=1), axis=1)
    sr, sc = np.nonzero(edges == 1)
    _, ec = np.nonzero(edges == -1)
    rects: list[list[int]] = []
    open_runs: dict[tuple[int, int], int] = {}
    row = -1
    new_runs: dict[tuple[int, int], int] = {}
    for r, x0, x1 in zip(sr.tolist(), sc.tolist(), ec.tolist(), strict=True):
        if r != row:
            open_runs = new_runs if r == row + 1 else {}
            new_runs = {}
            row = r
        key = (x0, x1)
        i = open_runs.get(key)
        if i is None:
            rects.append([r, r + 1, x0, x1])
            i = len(rects) - 1
        else:
            rects[i][1] = r + 1
        new_runs[key] = i
    pieces: list[Box] = []
    for by0, by1, bx0, bx1 in rects:
        r0, c0 = by0 * bs, bx0 * bs
        tight = _bbox(sub[r0 : min(by1 * bs, hh), c0 : min(bx1 * bs, ww)])
        assert tight is not None  # the cells were marked
        pieces.append(
            (
                box[0] + r0 + tight[0],
                box[0] + r0 + tight[1],
                box[2] + c0 + tight[2],
                box[2] + c0 + tight[3],
            )
        )
    if sum(cost(p) for p in pieces) >= cost(box):
        return [box]
    return pieces


def _over(acc_c: F32, acc_a: F32, box: Box, cab: F32, at: tuple[int, int]) -> None:
    """``acc = layer + (1 - ab) acc`` on ``box``; the blurred layer ``cab`` (colour and
    coverage channels) has the window's first pixel at ``at``."""
    if _ck is not None:
        _ck.over(acc_c, acc_a, acc_c.shape[1], *box, cab, cab.shape[1], *at)
        return
    inner = (
        slice(at[0], at[0] + box[1] - box[0]),
        slice(at[1], at[1] + box[3] - box[2]),
    )
    sl = _sl(box)
    cbi, abi = cab[inner][..., 0], cab[inner][..., 1]
    acc_c[sl] = cbi + (1.0 - abi) * acc_c[sl]
    acc_a[sl] = abi + (1.0 - abi) * acc_a[sl]


def _add_window(dst: F32, box: Box, src: F32, at: tuple[int, int]) -> None:
    """``dst[box] += src`` (both two-channel), ``src``'s pixel ``at`` on ``box``'s first."""
    if _ck is not None:
        src = np.ascontiguousarray(src, dtype=np.float32)
        _ck.add_window(dst, dst.shape[1], *box, src, src.shape[1], *at)
        return
    dst[_sl(box)] += src[at[0] : at[0] + box[1] - box[0], at[1] : at[1] + box[3] - box[2]]


def _over_boxes(acc_c: F32, acc_a: F32, scratch: F32, boxes: list[Box]) -> None:
    """Composite the sum of a layer's pieces (``scratch``, zero outside ``boxes``) over the
    accumulators, and set ``scratch`` back to zero.

    The C kernel composites each pixel of the boxes' union once; the NumPy twin the union's
    bounding box, where the zeros between the boxes leave the accumulators as they are.
    """
    if _ck is not None:
        _ck.over_boxes(acc_c, acc_a, acc_c.shape[1], scratch, np.asarray(boxes, dtype=np.int64))
        return
    union: Box | None = None
    for b in boxes:
        union = _union(union, b)
    if union is None:
        return
    _over(acc_c, acc_a, union, scratch, (union[0], union[2]))
    scratch[_sl(union)] = 0.0


def _composite_banded(
    radiance: F32,
    dioptre: F64,
    optics: DefocusOptics,
    *,
    step_px: float,
    base_sigma_px: float,
    fill: bool,
    hidden: tuple[F32, F64] | None,
    fill_occlusion: str = "summed",
) -> F32:
    """:func:`_composite` with every per-layer step on the layer's own window.

    Outside a layer's window its coverage is zero, so the window (grown by each filter's
    reach, and again so that the border rule never reaches the written region) gives the
    full-frame result; only the box filter of the extrapolating fill, and the sum of the
    pieces of a layer filtered piece by piece, may round differently.
    """
    # the C loops index every array by the frame's shape: check it once, here
    if radiance.ndim != 2 or np.shape(dioptre) != radiance.shape:
        raise ValueError(
            f"radiance, dioptre: expected two (H, W) arrays of one shape, got "
            f"{radiance.shape} and {np.shape(dioptre)}"
        )
    if hidden is not None and not (
        np.shape(hidden[0]) == radiance.shape and np.shape(hidden[1]) == radiance.shape
    ):
        raise ValueError(
            f"hidden: expected (radiance2, dioptre2) of shape {radiance.shape}, got "
            f"{np.shape(hidden[0])} and {np.shape(hidden[1])}"
        )
    _check_occlusion(fill_occlusion)
    radiance = np.ascontiguousarray(radiance, dtype=np.float32)
    dioptre = np.ascontiguousarray(dioptre, dtype=np.float64)
    h, w = radiance.shape
    valid2 = None
    if fill and hidden is not None:
        rad2_full, dio2 = hidden
        valid2 = np.isfinite(dio2)
        if not valid2.any():
            valid2 = None
    present = dioptre if valid2 is None else np.concatenate([dioptre.ravel(), dio2[valid2]])
    layers = plan_layers(present, optics, step_px=step_px)
    bands = _Bands(dioptre, layers, radiance)
    blur = optics.blur_px(layers)
    n = layers.size
    if valid2 is not None:
        # the hidden surface's pixels, their layers, and where it may show (the nearer
        # surface more blurred than the layer: see _composite)
        # (np.nonzero of the 2-D mask took ~5x as long as this, with the same indices)
        vr, vc = np.divmod(np.flatnonzero(valid2), w)
        hb = _Bands(dio2[vr, vc][None, :], layers, np.zeros((1, vr.size), np.float32))
        j2, w2 = hb.j[0], hb.w32[0]
        r2 = np.asarray(rad2_full[vr, vc], dtype=np.float32)
        fb2 = optics.blur_px(dioptre[vr, vc])
        # the hidden pixels grouped by lower layer: layer k takes those with j2 == k
        # (weight 1 - w2) and j2 == k - 1 (weight w2), two runs of this order, instead of
        # a pass over every hidden pixel per layer (a person near a lens hides much of
        # the frame, and has ~90 layers)
        by_layer = np.argsort(j2, kind="stable")
        first = np.searchsorted(j2[by_layer], np.arange(n + 1))
    acc_c = np.zeros((h, w), dtype=np.float32)
    acc_a = np.zeros((h, w), dtype=np.float32)
    scratch: F32 | None = None
    summed = valid2 is not None and fill_occlusion == "summed"
    # summed: each layer's hidden pixels (rows, columns, coverage, premultiplied radiance),
    # composited after the loop
    hidden_at: dict[int, tuple[NDArray[np.int64], NDArray[np.int64], F32, F32]] = {}
    for k in range(n):
        win = bands.box(k)
        a = c = None
        if win is not None:
            a, c = bands.alpha(k, win)
        if valid2 is not None:
            own = by_layer[first[k] : first[k + 1]]
            below = by_layer[first[k - 1] : first[k]] if k > 0 else by_layer[:0]
            idx = np.concatenate([own, below])
            f = np.concatenate([1.0 - w2[own], w2[below]])
            keep = (f != 0.0) & ~(fb2[idx] < blur[k])
            idx, f = idx[keep], f[keep]
            if summed:
                if idx.size:
                    f32 = np.asarray(f, dtype=np.float32)
                    hidden_at[k] = (vr[idx], vc[idx], f32, f32 * r2[idx])
            elif idx.size:
                fr, fc = vr[idx], vc[idx]
                fbox: Box = (int(fr.min()), int(fr.max()) + 1, int(fc.min()), int(fc.max()) + 1)
                big = _union(win, fbox)
                assert big is not None
                if win is None:
                    a = np.zeros((big[1] - big[0], big[3] - big[2]), dtype=np.float32)
                    c = np.zeros_like(a)
                else:
                    assert a is not None and c is not None
                    a, c = _embed(a, win, big), _embed(c, win, big)
                win = big
                # a and c are this layer's own arrays: add the hidden pixels in place (the
                # values of adding a zero-filled image of them, which leaves a, c >= 0
                # unchanged elsewhere; the pixels are distinct)
                at = (fr - big[0], fc - big[2])
                a[at] += f
                c[at] += f * r2[idx]
        elif fill and k + 2 < n and win is not None:
            assert a is not None and c is not None
            pos = a > 0
            if pos.any():
                reach = math.ceil(float(blur[k:].max()) / 2.0 + float(blur[k]) / 2.0) + 1
                g = _grow(win, reach, h, w)
                near_mask = dilate_ellipse(_embed(pos.astype(np.uint8), win, g), reach)
                hid = bands.behind(k + 2, g, near_mask)
                hbox = _bbox(hid > 0)
                if hbox is not None:
                    # the extrapolated radiance is needed only where the fill is
                    fw = (hbox[0] + g[0], hbox[1] + g[0], hbox[2] + g[2], hbox[3] + g[2])
                    fw2 = _grow(fw, 2 * reach, h, w)
                    box = (2 * reach + 1, 2 * reach + 1)
                    nd = cv2.blur(_pair(c, a, win, fw2), box, borderType=cv2.BORDER_REFLECT_101)
                    inner = (
                        slice(fw[0] - fw2[0], fw[1] - fw2[0]),
                        slice(fw[2] - fw2[2], fw[3] - fw2[2]),
                    )
                    num, den = nd[inner][..., 0], nd[inner][..., 1]
                    mean = float(c.sum() / max(float(a.sum()), 1e-12))
                    fillc = np.where(den > 1e-6, num / np.maximum(den, 1e-6), mean)
                    a = _embed(a, win, g) + hid
                    c = _embed(c, win, g)
                    hs = (slice(hbox[0], hbox[1]), slice(hbox[2], hbox[3]))
                    c[hs] = c[hs] + hid[hs] * fillc.astype(np.float32)
                    win = g
        if win is None or a is None or c is None:
            continue
        support = a > 0
        kern = disc_kernel(float(blur[k]))
        pad = kern.shape[0] // 2
        reduced = bool(blur[k] >= PYRAMID_MIN_BLUR_PX)
        if reduced:  # filtered whole at the reduced scale (pieces would not pay)
            sb = _bbox(support)
            pieces = [] if sb is None else [sb]
        else:
            pieces = _pieces(support, pad)
        if not pieces:
            continue
        if len(pieces) == 1:
            pb = pieces[0]
            sbox = (pb[0] + win[0], pb[1] + win[0], pb[2] + win[2], pb[3] + win[2])
            out_box = _grow(sbox, pad, h, w)
            # filter a window one pixel larger still: where it ends inside the frame, the
            # mirror (REFLECT_101) of its edge then only brings in zeros, as the full
            # frame would; where it ends at the frame's edge it mirrors as the full frame
            filt_box = _grow(sbox, pad + 1, h, w)
            # colour and coverage in one two-channel filter (the same per-channel result)
            pair = _pair(c, a, win, filt_box)
            cab = np.ascontiguousarray(_filter_layer(pair, float(blur[k])))
            _over(acc_c, acc_a, out_box, cab, (out_box[0] - filt_box[0], out_box[2] - filt_box[2]))
            continue
        # apart pieces of the layer (a floor band and a post, scattered legs): the layer's
        # blur is the sum of its pieces' blurs, each filtered on its own window
        if scratch is None:
            scratch = np.zeros((h, w, 2), dtype=np.float32)
        boxes: list[Box] = []
        for pb in pieces:
            sbox = (pb[0] + win[0], pb[1] + win[0], pb[2] + win[2], pb[3] + win[2])
            out_box = _grow(sbox, pad, h, w)
            filt_box = _grow(sbox, pad + 1, h, w)
            blurred = _filter(_pair(c, a, win, filt_box, part=sbox), kern)
            _add_window(
                scratch, out_box, blurred, (out_box[0] - filt_box[0], out_box[2] - filt_box[2])
            )
            boxes.append(out_box)
        _over_boxes(acc_c, acc_a, scratch, boxes)
    if hidden_at:
        _add_hidden_summed(acc_c, acc_a, hidden_at, bands, blur)
    out = np.asarray(acc_c / np.maximum(acc_a, np.float32(1e-6)), dtype=np.float32)
    if base_sigma_px > 0:
        out = np.asarray(
            cv2.GaussianBlur(out, (0, 0), base_sigma_px, borderType=cv2.BORDER_REFLECT_101),
            dtype=np.float32,
        )
    return out


def _add_hidden_summed(
    acc_c: F32,
    acc_a: F32,
    hidden_at: dict[int, tuple[NDArray[np.int64], NDArray[np.int64], F32, F32]],
    bands: _Bands,
    blur: F64,
) -> None:
    """The ``"summed"`` fill of :func:`_composite_banded`: the hidden pixels of each layer,
    front to back, blurred by the layer's disc and added where the visible layers nearer
    than it, their blurred coverages summed, leave the pixel uncovered."""
    h, w = acc_c.shape
    covered = np.zeros((h, w), dtype=np.float32)
    lowest = min(hidden_at)
    for k in range(bands.n - 1, lowest - 1, -1):
        pad = disc_kernel(float(blur[k])).shape[0] // 2
        got = hidden_at.get(k)
        if got is not None:
            rows, cols, cover, colour = got
            fbox: Box = (int(rows.min()), int(rows.max()) + 1, int(cols.min()), int(cols.max()) + 1)
            out_box, filt_box = _grow(fbox, pad, h, w), _grow(fbox, pad + 1, h, w)
            pair = np.zeros((filt_box[1] - filt_box[0], filt_box[3] - filt_box[2], 2), np.float32)
            pair[rows - filt_box[0], cols - filt_box[2], 0] = colour
            pair[rows - filt_box[0], cols - filt_box[2], 1] = cover
            cab = _filter_layer(pair, float(blur[k]))
            r0, c0 = out_box[0] - filt_box[0], out_box[2] - filt_box[2]
            inner = cab[r0 : r0 + out_box[1] - out_box[0], c0 : c0 + out_box[3] - out_box[2]]
            sl = _sl(out_box)
            seen = np.clip(np.float32(1.0) - covered[sl], 0.0, 1.0)
            acc_c[sl] += seen * inner[..., 0]
            acc_a[sl] += seen * inner[..., 1]
        win = bands.box(k)
        if k == lowest or win is None:
            continue
        # the visible layer k covers the hidden layers behind it
        a, _ = bands.alpha(k, win)
        sb = _bbox(a > 0)
        if sb is None:
            continue
        sbox = (sb[0] + win[0], sb[1] + win[0], sb[2] + win[2], sb[3] + win[2])
        out_box, filt_box = _grow(sbox, pad, h, w), _grow(sbox, pad + 1, h, w)
        ab = _filter_layer(np.ascontiguousarray(_embed(a, win, filt_box)), float(blur[k]))
        r0, c0 = out_box[0] - filt_box[0], out_box[2] - filt_box[2]
        covered[_sl(out_box)] += ab[
            r0 : r0 + out_box[1] - out_box[0], c0 : c0 + out_box[3] - out_box[2]
        ]


def hidden_candidates(
    dioptre: F64, optics: DefocusOptics, *, step_px: float = 1.0
) -> NDArray[np.bool_]:
    """Pixels whose hidden background can show through a blurred nearer surface.

    A pixel qualifies when a surface at least two layer steps farther lies within the
    largest blur radius of the frame: a blurred outline of this pixel's surface would
    reveal what is behind it. Returns an ``(H, W)`` mask.
    """
    d = dioptre.astype(np.float32)
    r = float(max(optics.blur_px(float(d.min())), optics.blur_px(float(d.max())))) / 2.0
    reach = math.ceil(r) + 1
    farthest = cv2.erode(d, np.ones((2 * reach + 1, 2 * reach + 1), np.uint8))
    gap = 2.0 * step_px / optics.slope_px
    return np.asarray(d - farthest > gap, dtype=np.bool_)


def defocus_reference_layered(
    radiance: F32,
    dioptre: F64,
    optics: DefocusOptics,
    *,
    step_px: float = 1.0,
    base_sigma_px: float = 0.5,
    fill: bool = True,
    hidden: tuple[F32, F64] | None = None,
    fill_occlusion: str = "summed",
) -> F32:
    """Layered defocus, every layer filtered over the whole frame (the straightforward way).

    Parameters
    ----------
    radiance : (H, W) ndarray of float32
        All-in-focus radiance.
    dioptre : (H, W) ndarray of float64, 1/m
        Inverse axial depth (0 for sky).
    optics : DefocusOptics
        The camera's blur as a function of dioptre.
    step_px : float, px
        Largest blur difference between adjacent layers.
    base_sigma_px : float, px
        Standard deviation of the final Gaussian (lens/pixel/analog bandwidth).
    fill : bool
        Disocclusion fill of hidden background before blurring.
    hidden : (radiance2, dioptre2), optional
        The surface hidden behind each pixel, ``(H, W)`` each, ``dioptre2`` NaN where
        there is none to show (see :func:`hidden_candidates`): the exact fill. Without
        it, a layer's radiance is extrapolated (normalised box filter) behind the
        layers at least two steps nearer.
    fill_occlusion : {"over", "summed"}
        How the nearer layers hide the ``hidden`` surface (:data:`FILL_OCCLUSIONS`).
        ``"summed"`` (the default) composites it after the visible layers, front to
        back, where the nearer layers' blurred coverages, added up, leave the pixel
        uncovered (tested against the thin-lens reference). ``"over"`` (the default
        before 2026-12-21, with which the README's older tables were made) composites it
        as one more layer; a
        near surface that spans many layers (slanted, within ~0.3 m of the lens) then
        lets it show through, because layers composited over one another cover less
        than the surface they split (two half-covering layers cover 3/4).

    Returns
    -------
    image : (H, W) ndarray of float32
    """
    return _composite(
        radiance,
        dioptre,
        optics,
        step_px=step_px,
        base_sigma_px=base_sigma_px,
        fill=fill,
        hidden=hidden,
        fill_occlusion=fill_occlusion,
    )


def defocus(
    radiance: F32,
    dioptre: F64,
    optics: DefocusOptics,
    *,
    step_px: float = 1.0,
    base_sigma_px: float = 0.5,
    fill: bool = True,
    hidden: tuple[F32, F64] | None = None,
    fill_occlusion: str = "summed",
) -> F32:
    """Layered defocus, each layer filtered on its bounding box only (same result).

    Parameters and returns as :func:`defocus_reference_layered`.
    """
    return _composite_banded(
        radiance,
        dioptre,
        optics,
        step_px=step_px,
        base_sigma_px=base_sigma_px,
        fill=fill,
        hidden=hidden,
        fill_occlusion=fill_occlusion,
    )
