"""The frame-source contract: :class:`Stack`, :class:`FrameSource`, and timestamp pairing.

Every source (image files, videos, live cameras, RGB-multiplexed frames, a focus-sweeping
camera, ROS 2 bags, the simulator) yields :class:`Stack` objects: ``n`` greyscale images of
the same scene, nearest focus first, each with the time it was taken. Perception never needs
to know where a stack came from.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, Literal, Self

import numpy as np

from focusnav._util import InputError

__all__ = [
    "FrameSource",
    "Layout",
    "Stack",
    "StampPairer",
    "bgr_to_grey",
    "bgr_to_planes",
]

#: How a source's frames map to cameras: ``"mono"`` = one camera per frame (colour frames are
#: converted to grey); ``"rgb"`` = three cameras multiplexed in one frame's channels, R nearest.
Layout = Literal["mono", "rgb"]
LAYOUTS: tuple[str, ...] = ("mono", "rgb")


@dataclass(frozen=True, eq=False)
class Stack:
    """One synchronised focal stack.

    Parameters
    ----------
    images : (n, H, W) ndarray, uint8 or uint16
        Greyscale images, nearest focus first.
    stamps : (n,) ndarray of float64, seconds
        When each image was taken, on the source's clock (media time for files and videos,
        header stamps for bags, the injected clock for live cameras).
    index : int
        Position of the stack in its source, from 0.
    stamps_ns : (n,) ndarray of int64, nanoseconds, optional
        Exact integer stamps where the source has them (ROS bags); ``stamps`` is then
        ``stamps_ns * 1e-9``.
    motion_px : (n - 1,) ndarray of float64, pixels, optional
        Scene motion measured between consecutive images of the stack (focus-sweep sources
        only; a synchronised rig has none by construction).
    """

    images: np.ndarray
    stamps: np.ndarray
    index: int
    stamps_ns: np.ndarray | None = None
    motion_px: np.ndarray | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        images = self.images
        if not isinstance(images, np.ndarray) or images.ndim != 3:
            got = getattr(images, "shape", type(images).__name__)
            raise InputError(f"Stack images: expected an (n, H, W) array, got {got}")
        n = images.shape[0]
        stamps = np.asarray(self.stamps, dtype=np.float64)
        if stamps.shape != (n,):
            raise InputError(f"Stack stamps: expected shape ({n},), got {stamps.shape}")
        object.__setattr__(self, "stamps", stamps)
        if self.stamps_ns is not None:
            ns = np.asarray(self.stamps_ns, dtype=np.int64)
            if ns.shape != (n,):
                raise InputError(f"Stack stamps_ns: expected shape ({n},), got {ns.shape}")
            object.__setattr__(self, "stamps_ns", ns)
        if self.motion_px is not None:
            motion = np.asarray(self.motion_px, dtype=np.float64)
            if motion.shape != (n - 1,):
                raise InputError(f"Stack motion_px: expected shape ({n - 1},), got {motion.shape}")
            object.__setattr__(self, "motion_px", motion)

    @property
    def n(self) -> int:
        """Number of images (cameras or focus positions) in the stack."""
        return int(self.images.shape[0])

    @property
    def t(self) -> float:
        """Time of the stack, seconds: the newest image's stamp (all data available)."""
        return float(self.stamps.max())


class FrameSource(ABC):
    """A source of :class:`Stack` objects; iterate it, then :meth:`close` it.

    Sources are context managers (``with ImageFileSource(...) as src: for stack in src``).
    Attributes every source keeps:

    ``n`` : int
        Images per stack.
    ``dropped`` : int
        Frames read but not delivered (unpaired, incomplete stack at the end).
    ``events`` : list of str
        Human-readable notes about what was dropped and why (bounded).
    ``stamps_on_clock`` : bool
        True when the stamps come from the caller's clock (live cameras), so that the live
        loop can hand them to the safety monitor; False for media time (files, videos, bags).
    """

    n: int
    dropped: int = 0
    stamps_on_clock: bool = False

    def __init__(self) -> None:
        self.dropped = 0
        self.events: list[str] = []

    @abstractmethod
    def __iter__(self) -> Iterator[Stack]:
        """Yield stacks, nearest focus first, in time order."""

    def close(self) -> None:  # noqa: B027  (sources without resources need nothing here)
        """Release files, captures and devices. Safe to call twice."""

    def note(self, message: str) -> None:
        """Record an event (kept to the last 1000)."""
        self.events.append(message)
        if len(self.events) > 1000:
            del self.events[:-1000]

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def check_layout(layout: str) -> Layout:
    """Validate a ``layout`` argument."""
    if layout not in LAYOUTS:
        raise InputError(f"layout: expected one of {LAYOUTS}, got {layout!r}")
    return layout  # type: ignore[return-value]


#: The pixel types OpenCV's colour conversion takes.
_CV_COLOUR_DTYPES = (np.dtype(np.uint8), np.dtype(np.uint16), np.dtype(np.float32))


def bgr_to_grey(frame: np.ndarray, *, what: str = "frame") -> np.ndarray:
    """A frame as one grey plane: (H, W) stays, (H, W, 3|4) BGR(A) goes through luma.

    Parameters
    ----------
    frame : (H, W) or (H, W, C) ndarray
        As OpenCV returns it (colour in B, G, R order).
    what : str
        Name of the frame in error messages.

    Returns
    -------
    (H, W) ndarray, same dtype.
    """
    import cv2

    if not isinstance(frame, np.ndarray):
        raise InputError(f"{what}: expected an ndarray of pixels, got {type(frame).__name__}")
    if frame.ndim == 3 and frame.shape[2] in (3, 4) and frame.dtype not in _CV_COLOUR_DTYPES:
        raise InputError(
            f"{what}: expected uint8, uint16 or float32 colour pixels, got {frame.dtype.name}"
        )
    if frame.ndim == 2:
        return frame
    if frame.ndim == 3 and frame.shape[2] == 1:
        return frame[:, :, 0]
    if frame.ndim == 3 and frame.shape[2] == 3:
        return np.asarray(cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY))
    if frame.ndim == 3 and frame.shape[2] == 4:
        return np.asarray(cv2.cvtColor(frame, cv2.COLOR_BGRA2GRAY))
    raise InputError(f"{what}: expected (H, W) or (H, W, 3) pixels, got shape {frame.shape}")


def check_not_grey(planes: np.ndarray, *, what: str) -> bool:
    """Refuse an RGB-multiplexed stack whose three cameras are one picture: OpenCV hands a
    greyscale video (or a grey camera) over as three equal channels. True once a frame with
    content was judged (a uniform frame, e.g. black while a camera starts, says nothing).

    Raises
    ------
    InputError
        The channels of a frame with content are identical.
    """
    if int(planes[0].max()) == int(planes[0].min()):
        return False
    if (planes[0] == planes[1]).all() and (planes[1] == planes[2]).all():
        raise InputError(
            f"{what}: layout 'rgb' needs colour frames with one camera per channel, but the "
            "three channels are identical (a greyscale video or camera)"
        )
    return True


def bgr_to_planes(frame: np.ndarray, *, what: str = "frame") -> np.ndarray:
    """Split an RGB-multiplexed frame as OpenCV delivers it (B, G, R order) into cameras.

    The paper's framegrabber put the near camera in R, the medium in G and the far in B.
    OpenCV stores colour as B, G, R, so the near camera is channel 2.

    Parameters
    ----------
    frame : (H, W, 3) ndarray
        BGR frame.
    what : str
        Name of the frame in error messages.

    Returns
    -------
    (3, H, W) ndarray, same dtype: near (R), medium (G), far (B).
    """
    if frame.ndim != 3 or frame.shape[2] not in (3, 4):
        raise InputError(
            f"{what}: an RGB-multiplexed frame needs 3 colour channels, got shape {frame.shape}"
        )
    from focusnav.perception import split_rgb

    rgb = frame[:, :, 2::-1]  # B, G, R(, A) -> R, G, B
    return np.asarray(split_rgb(rgb, name=what))


class StampPairer:
    """Group items of ``n`` streams whose stamps lie within ``slop`` of each other.

    Items are pushed per stream in time order. As soon as every stream has a head item and
    the heads span at most ``slop`` seconds, they are emitted together. Otherwise the oldest
    head is dropped: every other stream's head (and everything after it) is more than
    ``slop`` newer, so that item can never be paired. This is greedy (the first set that fits
    is taken) and never reorders a stream.

    Parameters
    ----------
    n : int
        Number of streams (>= 1).
    slop : float, seconds
        Largest allowed spread of the stamps of one set (>= 0).
    names : sequence of str, optional
        Stream names for the drop notes.
    max_queue : int
        Items kept per stream before the oldest is dropped (a stalled stream must not grow
        the others' queues without bound).
    """

    def __init__(
        self,
        n: int,
        *,
        slop: float,
        names: Sequence[str] | None = None,
        max_queue: int = 64,
    ) -> None:
        if not isinstance(n, int) or n < 1:
            raise InputError(f"n: expected an int >= 1, got {n!r}")
        if isinstance(slop, bool) or not (
            isinstance(slop, int | float) and math.isfinite(slop) and slop >= 0
        ):
            raise InputError(f"slop: expected a finite number of seconds >= 0, got {slop!r}")
        if isinstance(max_queue, bool) or not isinstance(max_queue, int) or max_queue < 1:
            raise InputError(f"max_queue: expected an integer >= 1, got {max_queue!r}")
        if names is not None and len(names) != n:
            raise InputError(f"names: expected {n} names, got {len(names)}")
        self.n = n
        self.slop = float(slop)
        self.names = list(names) if names is not None else [f"stream {k}" for k in range(n)]
        self.max_queue = int(max_queue)
        self._queues: list[deque[tuple[float, Any]]] = [deque() for _ in range(n)]
        self.dropped = [0] * n
        self.drop_notes: deque[str] = deque(maxlen=1000)

    def push(self, k: int, stamp: float, item: Any) -> list[tuple[tuple[float, Any], ...]]:
        """Add ``item`` stamped ``stamp`` (seconds) to stream ``k``; return completed sets.

        Each completed set is a tuple of ``n`` ``(stamp, item)`` pairs in stream order.
        """
        if not 0 <= k < self.n:
            raise InputError(f"stream index: expected 0..{self.n - 1}, got {k}")
        if not math.isfinite(stamp):
            raise InputError(f"{self.names[k]}: stamp is not finite ({stamp!r})")
        queue = self._queues[k]
        if queue and stamp < queue[-1][0]:
            self._drop(k, stamp, "out of order")
            return []
        queue.append((float(stamp), item))
        if len(queue) > self.max_queue:
            old = queue.popleft()
            self._drop(k, old[0], "queue full (other streams stalled)")
        return self._match()

    def pending(self) -> int:
        """Items waiting for partners."""
        return sum(len(q) for q in self._queues)

    def flush(self) -> int:
        """Drop everything still waiting (end of input); return how many were dropped."""
        count = 0
        for k, queue in enumerate(self._queues):
            while queue:
                stamp, _ = queue.popleft()
                self._drop(k, stamp, "no partner before the end")
                count += 1
        return count

    def _drop(self, k: int, stamp: float, why: str) -> None:
        self.dropped[k] += 1
        self.drop_notes.append(f"dropped {self.names[k]} frame at {stamp:.6f} s: {why}")

    def _match(self) -> list[tuple[tuple[float, Any], ...]]:
        out: list[tuple[tuple[float, Any], ...]] = []
        while all(self._queues):
            heads = [q[0][0] for q in self._queues]
            lo = min(heads)
            if max(heads) - lo <= self.slop:
                out.append(tuple(q.popleft() for q in self._queues))
                continue
            k = heads.index(lo)
            self._queues[k].popleft()
            partners = max(heads)
            self._drop(k, lo, f"no partner within {self.slop:g} s (newest head {partners:.6f} s)")
        return out
