"""Per-stack input checks: shape, dtype, finiteness, exposure. Pure functions, no state."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from focusnav._util import looks_like_colour_frame, split_rgb_hint

__all__ = ["ACCEPTED_DTYPES", "StackProblem", "as_stack", "exposure", "full_scale_of"]

ACCEPTED_DTYPES = (
    np.dtype(np.uint8),
    np.dtype(np.uint16),
    np.dtype(np.float32),
    np.dtype(np.float64),
)


class StackProblem(Exception):
    """A stack that cannot be used; ``kind`` is the fault kind it latches."""

    def __init__(self, kind: str, message: str, camera: int | None = None) -> None:
        super().__init__(message)
        self.kind = kind
        self.camera = camera


def _dtype_message(name: str, dtype: np.dtype[Any]) -> str:
    native = dtype.newbyteorder("=")
    if native != dtype and native in ACCEPTED_DTYPES:
        return (
            f"{name}: {native.name} in non-native byte order ({dtype.str}); convert it with "
            f"images.astype(images.dtype.newbyteorder('='))"
        )
    return f"{name}: unsupported dtype {dtype.name}; expected uint8, uint16, float32 or float64"


def as_stack(
    images: NDArray[Any] | Sequence[NDArray[Any]], *, n_cameras: int, grid: tuple[int, int]
) -> NDArray[Any]:
    """Validate a stack of camera frames and return it as one (n, H, W) array (no copy if
    already one; never written).

    Raises
    ------
    StackProblem
        ``kind`` one of ``"bad_input"`` (not an array, wrong ndim, wrong count, empty, smaller
        than the grid), ``"dtype"`` (unsupported or mixed dtypes), ``"shape_mismatch"``
        (cameras of different sizes).
    """
    if isinstance(images, np.ndarray):
        arr = images
        if arr.dtype not in ACCEPTED_DTYPES:
            raise StackProblem("dtype", _dtype_message("images", arr.dtype))
        if arr.ndim != 3:
            raise StackProblem(
                "bad_input",
                f"images: expected an (n, H, W) array, got ndim {arr.ndim} with shape {arr.shape}",
            )
    elif isinstance(images, Sequence) and not isinstance(images, str | bytes):
        frames = list(images)
        shapes, dtypes = [], []
        for i, f in enumerate(frames):
            if not isinstance(f, np.ndarray):
                raise StackProblem(
                    "bad_input",
                    f"images[{i}]: expected a 2-D ndarray, got {type(f).__name__}",
                    camera=i,
                )
            if f.dtype not in ACCEPTED_DTYPES:
                raise StackProblem("dtype", _dtype_message(f"images[{i}]", f.dtype), camera=i)
            if f.ndim != 2:
                raise StackProblem(
                    "bad_input",
                    f"images[{i}]: expected a 2-D frame, got ndim {f.ndim} with shape {f.shape}",
                    camera=i,
                )
            shapes.append(f.shape)
            dtypes.append(f.dtype)
        if len(set(shapes)) > 1:
            raise StackProblem(
                "shape_mismatch",
                f"images: cameras have different sizes {[tuple(s) for s in shapes]}",
            )
        if len(set(dtypes)) > 1:
            raise StackProblem(
                "dtype", f"images: cameras have different dtypes {[d.name for d in dtypes]}"
            )
        if not frames:
            raise StackProblem("bad_input", "images: empty stack (no cameras)")
        arr = np.stack(frames)
    else:
        raise StackProblem(
            "bad_input",
            f"images: expected an (n, H, W) ndarray or a sequence "
            f"of 2-D frames, got {type(images).__name__}",
        )
    n, h, w = arr.shape
    if n != n_cameras:
        hint = ""
        if looks_like_colour_frame(arr.shape):
            hint = (
                f"; an array of shape {arr.shape} is one colour frame (H, W, channels): "
                f"{split_rgb_hint(arr.shape)}"
            )
        raise StackProblem(
            "bad_input",
            f"images: expected {n_cameras} cameras (nearest focus first), got {n}{hint}",
        )
    rows, cols = grid
    if h == 0 or w == 0:
        raise StackProblem("bad_input", f"images: empty frames of shape {(h, w)}")
    if h < 3 * rows or w < 3 * cols:
        raise StackProblem(
            "bad_input",
            f"images: frames {(h, w)} are smaller than the grid "
            f"{grid} needs (at least {(3 * rows, 3 * cols)} pixels: 3 x 3 per cell)",
        )
    return arr


def full_scale_of(dtype: np.dtype[Any], configured: float | None) -> float:
    """Full-scale pixel value: ``configured``, else 65535 for uint16 and 255 otherwise."""
    if configured is not None:
        return float(configured)
    return 65535.0 if dtype == np.uint16 else 255.0


def exposure(
    frame: NDArray[Any], *, dark: float, bright: float
) -> tuple[float, float, float, bool]:
    """``(mean, dark fraction, saturated fraction, all finite)`` of one frame.

    ``dark`` and ``bright`` are pixel values (not fractions). Non-finite pixels are excluded
    from the statistics and reported by the last item.
    """
    if frame.dtype.kind == "f":
        finite = np.isfinite(frame)
        ok = bool(finite.all())
        vals = frame if ok else frame[finite]
        if vals.size == 0:
            return float("nan"), 1.0, 0.0, False
    else:
        ok, vals = True, frame
    size = vals.size
    mean = float(vals.mean(dtype=np.float64))
    dark_frac = float(np.count_nonzero(vals <= dark)) / size
    sat_frac = float(np.count_nonzero(vals >= bright)) / size
    return mean, dark_frac, sat_frac, ok
