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
* :func:`defocus` -- the fast one: the same arithmetic on each layer's bounding box only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "DefocusOptics",
    "defocus",
    "defocus_reference_layered",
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


@lru_cache(maxsize=1024)
def _disc_kernel_cached(key: int) -> F32:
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
        lz = _lanczos(np.arange(size)[:, None] - half - sub[None, :])
        k = lz @ inside @ lz.T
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
    idx = np.minimum(((d - lo) / bin_w).astype(np.int64), nb - 1)
    occ = np.bincount(idx, minlength=nb) > 0
    # runs of occupied bins; the run's extreme values bound its layers
    edges = np.flatnonzero(np.diff(np.concatenate([[0], occ.astype(np.int8), [0]])))
    starts, ends = edges[0::2], edges[1::2]
    order = np.argsort(idx, kind="stable")
    sorted_idx = idx[order]
    layers: list[float] = []
    for a, b in zip(starts, ends, strict=True):
        i0 = np.searchsorted(sorted_idx, a, side="left")
        i1 = np.searchsorted(sorted_idx, b - 1, side="right")
        vals = d[order[i0:i1]]
        va, vb = float(vals.min()), float(vals.max())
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
    roi: bool,
) -> F32:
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
        if fills is not None:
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
        if roi:
            box4 = _bbox(support)
            assert box4 is not None  # support is non-empty
            pad = kern.shape[0] // 2
            r0, r1 = max(box4[0] - pad, 0), min(box4[1] + pad, h)
            c0, c1 = max(box4[2] - pad, 0), min(box4[3] + pad, w)
            # filter a window one kernel radius larger still, so the border rule never
            # reaches the written region
            R0, R1 = max(r0 - pad, 0), min(r1 + pad, h)
            C0, C1 = max(c0 - pad, 0), min(c1 + pad, w)
            inner = (slice(r0 - R0, r1 - R0), slice(c0 - C0, c1 - C0))
            cb = _filter(np.ascontiguousarray(c[R0:R1, C0:C1]), kern)[inner]
            ab = _filter(np.ascontiguousarray(a[R0:R1, C0:C1]), kern)[inner]
            sl = (slice(r0, r1), slice(c0, c1))
            acc_c[sl] = cb + (1.0 - ab) * acc_c[sl]
            acc_a[sl] = ab + (1.0 - ab) * acc_a[sl]
        else:
            cb = _filter(c, kern)
            ab = _filter(a, kern)
            acc_c = cb + (1.0 - ab) * acc_c
            acc_a = ab + (1.0 - ab) * acc_a
    out = np.asarray(acc_c / np.maximum(acc_a, np.float32(1e-6)), dtype=np.float32)
    if base_sigma_px > 0:
        out = np.asarray(
            cv2.GaussianBlur(out, (0, 0), base_sigma_px, borderType=cv2.BORDER_REFLECT_101),
            dtype=np.float32,
        )
    return out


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
        roi=False,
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
) -> F32:
    """Layered defocus, each layer filtered on its bounding box only (same result).

    Parameters and returns as :func:`defocus_reference_layered`.
    """
    return _composite(
        radiance,
        dioptre,
        optics,
        step_px=step_px,
        base_sigma_px=base_sigma_px,
        fill=fill,
        hidden=hidden,
        roi=True,
    )
