"""Focus measures summed per grid region (plain NumPy implementation).

Every measure is a sum (or, for ``glvn``, a statistic of sums) over the terms that lie
*entirely inside* one region: a term contributes to region ``(r, c)`` only if every pixel it
reads lies in that region. Terms straddling a region edge are dropped, so no pixel value is
shared between regions and a bad pixel can only affect its own region.

Region ``(r, c)`` covers rows ``r*H//rows <= y < (r+1)*H//rows`` and columns
``c*W//cols <= x < (c+1)*W//cols``, so every pixel belongs to exactly one region.

Terms, for a region of ``h x w`` pixels (``I`` in DN, computed in float64 or a wider integer
type, so that uint8 never wraps):

``sad``
    ``|I(x+1, y) - I(x, y)|`` for the ``h (w - 1)`` horizontal pairs and
    ``|I(x, y+1) - I(x, y)|`` for the ``(h - 1) w`` vertical pairs (the paper's measure).
``sad_interlaced``
    As ``sad`` but the vertical pairs are ``(y, y+2)`` (``(h - 2) w`` of them): only rows of
    the same video field are compared, so motion between the two fields of an interlaced
    frame adds no spurious sharpness.
``tenengrad``
    ``Gx**2 + Gy**2`` with the 3x3 Sobel kernels, for the ``(h - 2)(w - 2)`` pixels whose 3x3
    neighbourhood lies in the region.
``laplacian``
    Modified Laplacian ``|2I - I(x-1) - I(x+1)| + |2I - I(y-1) - I(y+1)|`` (Nayar's sum-
    modified-Laplacian with step 1 and no threshold), same ``(h - 2)(w - 2)`` pixels.
``glvn``
    Normalised grey-level variance ``var(I) / mean(I)`` over all ``h w`` pixels of the
    region (population variance; ``nan`` where the mean is not positive).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "GAIN_POWER",
    "MEASURES",
    "glvn_of_moments",
    "noise_floor",
    "region_counts",
    "region_edges",
    "region_means",
    "region_moments",
    "region_sharpness",
]

#: Names of the focus measures, in the order the documentation lists them.
MEASURES: tuple[str, ...] = ("sad", "sad_interlaced", "tenengrad", "laplacian", "glvn")

#: How the difference-based measures scale under an affine response ``g * I + o``: by
#: ``g ** GAIN_POWER[measure]`` (their terms are linear in pixel differences, so ``o``
#: cancels; Sobel energy is squared). ``glvn`` is not in it: it needs the offset too
#: (see :func:`region_moments`).
GAIN_POWER: dict[str, int] = {"sad": 1, "sad_interlaced": 1, "tenengrad": 2, "laplacian": 1}

Array = NDArray[np.float64]


def region_edges(size: int, parts: int) -> NDArray[np.intp]:
    """Region boundaries ``[0, size//parts, 2*size//parts, ..., size]`` (length ``parts + 1``)."""
    return (np.arange(parts + 1, dtype=np.intp) * size) // parts


def _work(image: NDArray[Any]) -> NDArray[Any]:
    """``image`` in a type wide enough that differences cannot wrap (read, never written)."""
    if image.dtype == np.uint8:
        return image.astype(np.int16)
    if image.dtype == np.uint16:
        return image.astype(np.int32)
    return np.asarray(image, dtype=np.float64)


def _strips(
    image: NDArray[Any], row_edges: NDArray[np.intp]
) -> list[tuple[NDArray[Any], NDArray[np.intp]]]:
    """One view per row of regions, with its own row edges ``[0, height]``.

    Every term lies inside one region, so each row of regions can be measured on its own;
    a strip's temporaries stay in cache, which makes the NumPy/OpenCV measures 1.3-3x
    faster on a 640x480 frame than whole-image passes (they are memory-bound).
    """
    return [
        (image[y0:y1], np.array([0, y1 - y0], dtype=np.intp))
        for y0, y1 in zip(row_edges[:-1].tolist(), row_edges[1:].tolist(), strict=True)
    ]


def _acc(values: NDArray[Any]) -> type:
    """Accumulator for region sums: int64 for integer terms (exact), else float64."""
    return np.int64 if values.dtype.kind in "iu" else np.float64


def _sum_regions(
    values: NDArray[Any], row_starts: NDArray[np.intp], col_starts: NDArray[np.intp]
) -> Array:
    """Sum a term array over the regions whose first row/column are the given starts."""
    s = np.add.reduceat(values, row_starts, axis=0, dtype=np.float64)
    return np.asarray(np.add.reduceat(s, col_starts, axis=1), dtype=np.float64)


def _bounds(lo: NDArray[np.intp], hi: NDArray[np.intp], size: int) -> NDArray[np.intp]:
    """``reduceat`` indices whose even-numbered segments are ``[lo[i], hi[i])``."""
    if np.any(hi <= lo) or np.any(lo[1:] < hi[:-1]) or lo[0] < 0 or hi[-1] > size:
        raise ValueError("region too small for the measure's terms")  # internal contract
    idx = np.empty(2 * lo.size, dtype=np.intp)
    idx[0::2] = lo
    idx[1::2] = hi
    # A segment ending at the array's end needs no closing index (and may not have one).
    return idx[:-1] if idx[-1] == size else idx


def _box_sums(
    values: NDArray[Any],
    row_lo: NDArray[np.intp],
    row_hi: NDArray[np.intp],
    col_lo: NDArray[np.intp],
    col_hi: NDArray[np.intp],
) -> Array:
    """``values[row_lo[r]:row_hi[r], col_lo[c]:col_hi[c]].sum()`` for every (r, c).

    The terms between the boxes are skipped rather than zeroed (no write into ``values``,
    no strided column pass); integer terms are summed exactly in int64.
    """
    acc = _acc(values)
    ri = _bounds(row_lo, row_hi, values.shape[0])
    ci = _bounds(col_lo, col_hi, values.shape[1])
    s = np.add.reduceat(values, ri, axis=0, dtype=acc)[::2]
    return np.asarray(np.add.reduceat(s, ci, axis=1)[:, ::2], dtype=np.float64)


def _sad(a: NDArray[Any], re: NDArray[np.intp], ce: NDArray[np.intp], lag: int) -> Array:
    w = _work(a)
    # Horizontal pair (x, x+1) is stored at column x: inside region c for
    # ce[c] <= x < ce[c+1] - 1. Vertical pair (y, y+lag) is stored at row y: inside region
    # r for re[r] <= y < re[r+1] - lag. In-place arithmetic: on large frames, fresh
    # temporaries cost more than the maths.
    dh = np.subtract(w[:, 1:], w[:, :-1])
    np.abs(dh, out=dh)
    dv = np.subtract(w[lag:], w[:-lag])
    np.abs(dv, out=dv)
    return _box_sums(dh, re[:-1], re[1:], ce[:-1], ce[1:] - 1) + _box_sums(
        dv, re[:-1], re[1:] - lag, ce[:-1], ce[1:]
    )


def _interior(term: NDArray[Any], re: NDArray[np.intp], ce: NDArray[np.intp]) -> Array:
    """Region sums of a full-size 3x3-neighbourhood term over the pixels whose whole
    neighbourhood lies in their region (not a region's first or last row or column)."""
    return _box_sums(term, re[:-1] + 1, re[1:] - 1, ce[:-1] + 1, ce[1:] - 1)


def _contiguous(a: NDArray[Any]) -> NDArray[Any]:
    """``a`` for OpenCV: integer images as they are, floats as float64; C-contiguous."""
    if a.dtype.kind == "u":
        return np.ascontiguousarray(a)
    return np.ascontiguousarray(a, dtype=np.float64)


def _tenengrad(a: NDArray[Any], re: NDArray[np.intp], ce: NDArray[np.intp]) -> Array:
    import cv2

    src = _contiguous(a)
    # 3x3 Sobel: Gx = [1, 2, 1]^T x [-1, 0, 1], Gy its transpose (the sign is squared away).
    # uint8: |G| <= 1020 is exact in int16 and Gx^2 + Gy^2 <= 2.1e6 in int32; uint16:
    # integers in float64 are exact (Gx^2 + Gy^2 < 2^38), floats are taken in float64.
    depth = cv2.CV_16S if src.dtype == np.uint8 else cv2.CV_64F
    gx: NDArray[Any] = cv2.Sobel(src, depth, 1, 0, ksize=3, borderType=cv2.BORDER_REFLECT)
    gy: NDArray[Any] = cv2.Sobel(src, depth, 0, 1, ksize=3, borderType=cv2.BORDER_REFLECT)
    if src.dtype == np.uint8:
        gx = gx.astype(np.int32)
        gy = gy.astype(np.int32)
    np.multiply(gx, gx, out=gx)
    np.multiply(gy, gy, out=gy)
    np.add(gx, gy, out=gx)
    return _interior(gx, re, ce)


_SECOND_DIFF = np.array([[-1.0, 2.0, -1.0]])


def _laplacian(a: NDArray[Any], re: NDArray[np.intp], ce: NDArray[np.intp]) -> Array:
    import cv2

    src = _contiguous(a)
    if src.dtype.kind == "u":
        # Second differences without smoothing (Sobel of order 2, aperture 1: [1, -2, 1]),
        # exact: in int16 for uint8 (|.| <= 1020 for the sum), in float64 for uint16.
        depth = cv2.CV_16S if src.dtype == np.uint8 else cv2.CV_64F
        lx = cv2.Sobel(src, depth, 2, 0, ksize=1, borderType=cv2.BORDER_REFLECT)
        ly = cv2.Sobel(src, depth, 0, 2, ksize=1, borderType=cv2.BORDER_REFLECT)
    else:
        lx = cv2.filter2D(src, cv2.CV_64F, _SECOND_DIFF, borderType=cv2.BORDER_REFLECT)
        ly = cv2.filter2D(src, cv2.CV_64F, _SECOND_DIFF.T, borderType=cv2.BORDER_REFLECT)
    np.abs(lx, out=lx)
    np.abs(ly, out=ly)
    np.add(lx, ly, out=lx)
    return _interior(lx, re, ce)


def _moments(a: NDArray[Any], re: NDArray[np.intp], ce: NDArray[np.intp]) -> tuple[Array, Array]:
    f = np.asarray(a, dtype=np.float64)
    h = np.diff(re).astype(np.float64)
    w = np.diff(ce).astype(np.float64)
    count = h[:, None] * w[None, :]
    # Centre on the mean of the strip first to keep E[I^2] - E[I]^2 well conditioned.
    shift = float(np.mean(f)) if np.isfinite(f).all() else 0.0
    g = f - shift
    mean_g = _sum_regions(g, re[:-1], ce[:-1]) / count
    np.multiply(g, g, out=g)
    var = _sum_regions(g, re[:-1], ce[:-1]) / count - mean_g * mean_g
    return mean_g + shift, np.maximum(var, 0.0)


def glvn_of_moments(mean: Array, var: Array) -> Array:
    """``var / mean`` where ``mean > 0``, else ``nan`` (the ``glvn`` measure)."""
    out = np.full_like(mean, np.nan)
    ok = mean > 0
    out[ok] = var[ok] / mean[ok]
    return out


def _glvn(a: NDArray[Any], re: NDArray[np.intp], ce: NDArray[np.intp]) -> Array:
    return glvn_of_moments(*_moments(a, re, ce))


_IMPL: dict[str, Callable[[NDArray[Any], NDArray[np.intp], NDArray[np.intp]], Array]] = {
    "sad": lambda a, re, ce: _sad(a, re, ce, 1),
    "sad_interlaced": lambda a, re, ce: _sad(a, re, ce, 2),
    "tenengrad": _tenengrad,
    "laplacian": _laplacian,
    "glvn": _glvn,
}


def region_sharpness(
    image: NDArray[Any],
    measure: str,
    row_edges: NDArray[np.intp],
    col_edges: NDArray[np.intp],
) -> Array:
    """Sharpness of every region of one image.

    Parameters
    ----------
    image : (H, W) ndarray
        uint8, uint16 or float (DN). Not modified.
    measure : str
        One of :data:`MEASURES`.
    row_edges, col_edges : (rows + 1,), (cols + 1,) ndarray of int
        Region boundaries from :func:`region_edges`; every region at least 3 x 3 pixels.

    Returns
    -------
    sharpness : (rows, cols) ndarray of float64
        Measure units: DN for ``sad``/``sad_interlaced``/``laplacian``, DN**2 for
        ``tenengrad``, DN for ``glvn``. ``nan`` where the region holds non-finite pixels.
    """
    with np.errstate(invalid="ignore", over="ignore"):
        return np.concatenate(
            [_IMPL[measure](strip, e, col_edges) for strip, e in _strips(image, row_edges)]
        )


def noise_floor(
    measure: str,
    sigma: NDArray[np.float64],
    row_edges: NDArray[np.intp],
    col_edges: NDArray[np.intp],
    region_mean: NDArray[np.float64] | None = None,
) -> Array:
    """Expected sharpness of a region holding only i.i.d. Gaussian noise.

    Parameters
    ----------
    measure : str
        One of :data:`MEASURES`.
    sigma : (n,) ndarray, DN
        Noise standard deviation of each camera (after any normalisation).
    row_edges, col_edges : ndarray of int
        Region boundaries.
    region_mean : (n, rows, cols) ndarray, DN, optional
        Region means; needed by ``glvn`` only.

    Returns
    -------
    floor : (n, rows, cols) ndarray of float64
        ``E|N(0, 2 s^2)| = 2 s / sqrt(pi)`` per ``sad`` pair; ``24 s^2`` per ``tenengrad``
        pixel (each Sobel kernel has squared weights summing to 12); ``2 sqrt(12 / pi) s``
        per ``laplacian`` pixel (each second difference has variance ``6 s^2``); and
        ``s^2 / mean`` for ``glvn``.
    """
    h = np.diff(row_edges).astype(np.float64)[:, None]
    w = np.diff(col_edges).astype(np.float64)[None, :]
    s = np.asarray(sigma, dtype=np.float64)[:, None, None]
    if measure in ("sad", "sad_interlaced"):
        lag = 1 if measure == "sad" else 2
        pairs = h * (w - 1) + (h - lag) * w
        return pairs * (2.0 / math.sqrt(math.pi)) * s
    if measure == "tenengrad":
        return (h - 2) * (w - 2) * 24.0 * s * s
    if measure == "laplacian":
        return (h - 2) * (w - 2) * 2.0 * math.sqrt(12.0 / math.pi) * s
    if region_mean is None:  # pragma: no cover - internal contract
        raise TypeError("noise_floor: glvn needs region_mean")
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.asarray(s * s / region_mean, dtype=np.float64)


def region_means(
    image: NDArray[Any], row_edges: NDArray[np.intp], col_edges: NDArray[np.intp]
) -> Array:
    """Mean of each region (rows, cols), DN; ``nan`` where the region holds non-finite pixels."""
    h = np.diff(row_edges).astype(np.float64)[:, None]
    w = np.diff(col_edges).astype(np.float64)[None, :]
    with np.errstate(invalid="ignore", over="ignore"):
        return _sum_regions(image, row_edges[:-1], col_edges[:-1]) / (h * w)


def region_moments(
    image: NDArray[Any], row_edges: NDArray[np.intp], col_edges: NDArray[np.intp]
) -> tuple[Array, Array]:
    """Mean (DN) and population variance (DN**2) of each region, each (rows, cols).

    Under ``g * I + o`` they become ``g * mean + o`` and ``g**2 * var``, so the ``glvn`` of
    a corrected image follows from the raw image's moments (:func:`glvn_of_moments`).
    ``nan`` where the region holds non-finite pixels.
    """
    with np.errstate(invalid="ignore", over="ignore"):
        parts = [_moments(strip, e, col_edges) for strip, e in _strips(image, row_edges)]
    return np.concatenate([m for m, _ in parts]), np.concatenate([v for _, v in parts])


def region_counts(
    mask: NDArray[np.bool_], row_edges: NDArray[np.intp], col_edges: NDArray[np.intp]
) -> Array:
    """Number of ``True`` pixels of ``mask`` in each region (rows, cols)."""
    return _sum_regions(mask.view(np.uint8), row_edges[:-1], col_edges[:-1])
