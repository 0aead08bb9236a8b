"""Reading image files (Pillow), with the size checked before any pixel is decoded."""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from focusnav._util import ConfigError, InputError

__all__ = ["DEFAULT_MAX_PIXELS", "read_image"]

#: Largest image (width x height) :func:`read_image` decodes unless told otherwise.
DEFAULT_MAX_PIXELS: int = 50_000_000

_GREY_MODES = {"1", "L", "LA", "I", "I;16", "I;16B", "I;16L", "I;16N", "F"}


def read_image(
    path: str | os.PathLike[str],
    *,
    mode: Literal["gray", "rgb"] = "gray",
    max_pixels: int = DEFAULT_MAX_PIXELS,
) -> NDArray[Any]:
    """Read an image file into an array.

    The header is read first and the image rejected before decoding if it has more than
    ``max_pixels`` pixels, so a hostile or mistaken file cannot exhaust memory.

    Parameters
    ----------
    path : path-like
        Any format Pillow reads (PNG, JPEG, TIFF, BMP, PGM, ...).
    mode : {"gray", "rgb"}, default "gray"
        ``"gray"``: (H, W) uint8, or uint16 for 16-bit greyscale files; colour files are
        converted with the ITU-R 601-2 luma transform. ``"rgb"``: (H, W, 3) uint8 in
        **R, G, B** order (unlike OpenCV's BGR); greyscale files are refused, because a
        grey frame cannot carry three cameras.
    max_pixels : int, default :data:`DEFAULT_MAX_PIXELS`
        Size limit (width x height).

    Returns
    -------
    ndarray
        A new, writeable, C-contiguous array.

    Raises
    ------
    InputError
        Naming the file: missing, a directory, not an image, corrupt or truncated, too
        large, or greyscale where ``mode="rgb"``.
    """
    from PIL import Image, UnidentifiedImageError

    if mode not in ("gray", "rgb"):
        raise ConfigError(f"mode: expected 'gray' or 'rgb', got {mode!r}")
    if isinstance(max_pixels, bool) or not isinstance(max_pixels, int) or max_pixels < 1:
        raise ConfigError(f"max_pixels: expected a positive integer, got {max_pixels!r}")
    p = Path(path)
    try:
        with warnings.catch_warnings():
            # We enforce our own limit below; Pillow's bomb warning must not leak out.
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            im = Image.open(p)
    except FileNotFoundError:
        raise InputError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{p}: is a directory, not an image file") from None
    except PermissionError:
        raise InputError(f"{p}: permission denied") from None
    except UnidentifiedImageError:
        raise InputError(f"{p}: not a readable image file (unknown format)") from None
    except (OSError, ValueError, Image.DecompressionBombError) as exc:
        raise InputError(f"{p}: cannot read image: {exc}") from None
    with im:
        w, h = im.size
        if w * h > max_pixels:
            raise InputError(
                f"{p}: image is {w}x{h} = {w * h} pixels, more than max_pixels={max_pixels}"
            )
        if w == 0 or h == 0:
            raise InputError(f"{p}: empty image ({w}x{h})")
        if mode == "rgb" and im.mode in _GREY_MODES:
            raise InputError(
                f"{p}: is a greyscale image (mode {im.mode}); expected a colour frame "
                "with one camera per R, G, B channel"
            )
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", Image.DecompressionBombWarning)
                im.load()
                out = _convert(im, mode)
        except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as exc:
            raise InputError(f"{p}: corrupt or truncated image: {exc}") from None
    return np.ascontiguousarray(out)


def _convert(im: Any, mode: str) -> NDArray[Any]:
    if mode == "rgb":
        return np.array(im.convert("RGB"), dtype=np.uint8)
    if im.mode in ("I;16", "I;16B", "I;16L", "I;16N"):
        return np.array(im, dtype=np.uint16)
    if im.mode == "I":
        a = np.array(im)
        if a.min() >= 0 and a.max() <= 65535:
            return a.astype(np.uint16)
        raise ValueError(f"32-bit integer pixels outside 0..65535 (range {a.min()}..{a.max()})")
    if im.mode == "F":
        return np.array(im, dtype=np.float32)
    return np.array(im.convert("L"), dtype=np.uint8)
