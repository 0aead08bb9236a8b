"""The paper's framegrabber layout: three monochrome cameras in one colour frame."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from focusnav._util import InputError

__all__ = ["split_rgb"]


def split_rgb(frame: NDArray[Any], *, name: str = "frame") -> NDArray[Any]:
    """Split a multiplexed ``(H, W, 3)`` frame into a ``(3, H, W)`` focal stack.

    The paper fed its three synchronised cameras into the R, G and B inputs of one colour
    framegrabber; here **R is the nearest focus**, then G, then B. Mind the channel order
    of your reader: OpenCV returns BGR (reverse the last axis first); Pillow and imageio
    return RGB.

    Parameters
    ----------
    frame : (H, W, 3) ndarray
        Channels in R, G, B order. Not modified.
    name : str
        How error messages refer to the frame.

    Returns
    -------
    (3, H, W) ndarray
        A new C-contiguous array of the same dtype, nearest focus first.

    Examples
    --------
    >>> frame = np.zeros((4, 5, 3), np.uint8); frame[..., 0] = 7
    >>> split_rgb(frame)[0, 0, 0], split_rgb(frame).shape
    (np.uint8(7), (3, 4, 5))
    """
    if not isinstance(frame, np.ndarray):
        raise InputError(f"{name}: expected an (H, W, 3) ndarray, got {type(frame).__name__}")
    if frame.ndim != 3 or frame.shape[2] != 3:
        what = "a greyscale image" if frame.ndim == 2 else f"shape {frame.shape}"
        raise InputError(
            f"{name}: expected a 3-channel (H, W, 3) frame with the cameras in R, G, B "
            f"(nearest focus in R), got {what}"
        )
    return np.ascontiguousarray(np.moveaxis(frame, -1, 0))
