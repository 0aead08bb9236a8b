"""A single camera sweeping its focus through ``n`` positions, frame by frame.

Liquid-lens and voice-coil cameras can refocus between frames, which makes a one-camera
rig: frames ``k*n .. k*n + n - 1`` form stack ``k``. The price is time: the frames of one
stack are ``n - 1`` frame periods apart, and anything that moves in between (the robot,
people) breaks the assumption that all images show the same scene. The motion is measured
per stack (phase correlation between consecutive frames) and reported in pixels.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator, Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from focusnav._util import InputError
from focusnav.io.stack import FrameSource, Stack

__all__ = ["Focusable", "SweepSource", "frame_shift_px"]


@runtime_checkable
class Focusable(Protocol):
    """A single-camera source whose focus can be set between frames."""

    def set_focus(self, value: float) -> bool:
        """Set the driver focus value; return whether the driver took it."""
        ...


def _prepare(image: np.ndarray, factor: int) -> np.ndarray:
    import cv2

    a = np.asarray(image, dtype=np.float64)
    if factor > 1:
        h, w = a.shape
        a = np.asarray(
            cv2.resize(a, (w // factor, h // factor), interpolation=cv2.INTER_AREA),
            dtype=np.float64,
        )
    a = a - float(a.mean())
    std = float(a.std())
    a = a / std if std > 0 else a
    window = np.outer(np.hanning(a.shape[0]), np.hanning(a.shape[1]))
    return np.asarray(a * window)


#: Standard deviation, cycles per pixel, of the Gaussian low-pass on the whitened
#: cross-power spectrum. A disc blur's transfer function turns negative past its first
#: zero (1.22 / c cycles per pixel for a c px disc), which flips the phase of whole rings of
#: frequencies between two focus positions; whitened, those rings and the noise weigh as
#: much as the low frequencies and can move the peak far from the true shift (132 px on a
#: still three-camera stack). 0.02 keeps the weight low past the first zero for blur
#: differences up to a ~25 px disc (the paper's near camera blurs a far scene by ~19 px);
#: a narrower low-pass would widen the peak and bias real shifts towards zero.
LOWPASS_CYCLES_PER_PX = 0.02


@functools.lru_cache(maxsize=8)
def _lowpass(h: int, w: int) -> np.ndarray:
    """The Gaussian weight of an (h, w) image's half spectrum (read-only, cached)."""
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.rfftfreq(w)[None, :]
    weight = np.exp(-(fx**2 + fy**2) / (2.0 * LOWPASS_CYCLES_PER_PX**2))
    weight.flags.writeable = False
    return weight


def _subpixel(left: float, centre: float, right: float) -> float:
    # The low-passed peak is a Gaussian: a parabola through the logarithms of the peak
    # and its neighbours is exact for it.
    lo, c, hi = (math.log(max(v, 1e-300)) for v in (left, centre, right))
    d = lo - 2.0 * c + hi
    return 0.5 * (lo - hi) / d if d < 0 else 0.0


def frame_shift_px(a: np.ndarray, b: np.ndarray, *, max_side: int = 640) -> tuple[float, float]:
    """Translation of ``b`` relative to ``a`` by phase correlation, pixels.

    Both images are made zero-mean and unit-variance first (so a gain or exposure change
    between focus positions does not read as motion) and Hann-windowed against edge
    effects. The normalised cross-power spectrum is weighted by a Gaussian low-pass
    (:data:`LOWPASS_CYCLES_PER_PX`): the defocus differences between focus positions reverse
    the phase at high frequencies, never at low ones. The peak of its inverse gives the
    integer shift, a Gaussian fit through the peak's neighbours the fraction. Large images
    are reduced by an integer factor so that the longer side is at most ``max_side``
    pixels; the shift is scaled back to full-resolution pixels. Accurate to ~0.05 px on
    textured frames, also between a sharp frame and one blurred by a disc of up to ~25 px
    (beyond that the reported shift can be wrong by several pixels).

    Parameters
    ----------
    a, b : (H, W) ndarray
        Two frames of the same size.
    max_side : int
        Longest side, pixels, at which the correlation is computed.

    Returns
    -------
    (dx, dy) : tuple of float, pixels
        Shift of ``b`` relative to ``a`` (x right, y down).
    """
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape or a.ndim != 2:
        raise InputError(
            f"frame_shift_px: expected two equal (H, W) frames, got {a.shape}, {b.shape}"
        )
    if min(a.shape) < 4:
        raise InputError(f"frame_shift_px: frames of at least 4x4 pixels expected, got {a.shape}")
    if isinstance(max_side, bool) or not isinstance(max_side, (int, np.integer)) or max_side < 4:
        raise InputError(
            f"frame_shift_px: max_side: expected a whole number >= 4, got {max_side!r}"
        )
    factor = max(1, math.ceil(max(a.shape) / max_side))
    pa, pb = _prepare(a, factor), _prepare(b, factor)
    h, w = pa.shape
    cross = np.fft.rfft2(pb) * np.conj(np.fft.rfft2(pa))
    cross /= np.maximum(np.abs(cross), 1e-12)
    cross *= _lowpass(h, w)
    r = np.fft.irfft2(cross, s=(h, w))
    py, px = np.unravel_index(int(np.argmax(r)), r.shape)
    c = float(r[py, px])
    dx = px + _subpixel(float(r[py, (px - 1) % w]), c, float(r[py, (px + 1) % w]))
    dy = py + _subpixel(float(r[(py - 1) % h, px]), c, float(r[(py + 1) % h, px]))
    dx = dx - w if dx > w / 2 else dx
    dy = dy - h if dy > h / 2 else dy
    return float(dx) * factor, float(dy) * factor


class SweepSource(FrameSource):
    """Stacks from one camera stepping through a focus schedule.

    Parameters
    ----------
    source : FrameSource
        Single-image source (``n == 1``): a video of the sweep, image files, or a one-device
        :class:`~focusnav.io.camera.CameraSource`. If it can set its focus
        (:class:`Focusable`), the sweep sets ``focus[k]`` before each frame.
    focus : sequence of float
        Focus positions, nearest focus first: frame ``k`` of each cycle is taken at
        ``focus[k]`` (driver values for a live camera; for a recording, what the positions
        were). At least 2.
    settle : int
        Frames discarded after each focus change while the lens moves (live cameras).
    phase : int
        Frames skipped at the start so that the first frame kept is at ``focus[0]``.

    Notes
    -----
    Every stack carries ``motion_px`` ((n - 1,), pixels): the magnitude of the shift between
    consecutive frames. A static scene reads well under a pixel; anything bigger than the
    blur differences the measure relies on (a few pixels) makes that stack unreliable.
    """

    def __init__(
        self,
        source: FrameSource,
        *,
        focus: Sequence[float],
        settle: int = 0,
        phase: int = 0,
    ) -> None:
        super().__init__()
        if source.n != 1:
            raise InputError(f"source: a focus sweep needs a single-image source, got n={source.n}")
        values = [float(f) for f in focus]
        if len(values) < 2 or not all(math.isfinite(f) for f in values):
            raise InputError(f"focus: expected >= 2 finite focus positions, got {list(focus)!r}")
        for name, value in (("settle", settle), ("phase", phase)):
            if not isinstance(value, int) or value < 0:
                raise InputError(f"{name}: expected an int >= 0, got {value!r}")
        self.source = source
        self.focus = values
        self.settle = settle
        self.phase = phase
        self.n = len(values)
        self.stamps_on_clock = source.stamps_on_clock
        self.focus_took: list[bool] = []

    def __iter__(self) -> Iterator[Stack]:
        frames = iter(self.source)
        drive = isinstance(self.source, Focusable)
        for _ in range(self.phase):
            if next(frames, None) is None:
                return
        index = 0
        while True:
            images: list[np.ndarray] = []
            stamps: list[float] = []
            for k, value in enumerate(self.focus):
                skip = 0
                if drive:
                    took = self.source.set_focus(value)  # type: ignore[attr-defined]
                    self.focus_took.append(bool(took))
                    skip = self.settle
                frame = None
                for _ in range(skip + 1):
                    frame = next(frames, None)
                    if frame is None:
                        break
                if frame is None:
                    if images:
                        self.dropped += len(images)
                        self.note(f"sweep ended inside stack {index}: {len(images)} frames dropped")
                    return
                if images and frame.images.shape[1:] != images[0].shape:
                    raise InputError(
                        f"sweep stack {index}: frame {k} is {frame.images.shape[1:]}, "
                        f"expected {images[0].shape}"
                    )
                if images and frame.images.dtype != images[0].dtype:  # no silent promotion
                    raise InputError(
                        f"sweep stack {index}: frame {k} is {frame.images.dtype.name}, "
                        f"expected {images[0].dtype.name} like frame 0"
                    )
                images.append(frame.images[0])
                stamps.append(float(frame.stamps[0]))
            motion = [
                math.hypot(*frame_shift_px(images[k], images[k + 1])) for k in range(self.n - 1)
            ]
            yield Stack(
                images=np.stack(images),
                stamps=np.array(stamps),
                index=index,
                motion_px=np.array(motion),
            )
            index += 1

    def close(self) -> None:
        self.source.close()
