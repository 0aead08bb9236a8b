"""Live cameras through OpenCV, paired by timestamp."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from focusnav._util import InputError, is_real
from focusnav.io.stack import (
    FrameSource,
    Layout,
    Stack,
    StampPairer,
    bgr_to_grey,
    bgr_to_planes,
    check_layout,
    check_not_grey,
)

__all__ = ["CameraSource", "FocusReport", "NoCameraError", "quiet_opencv"]

Device = int | str


class NoCameraError(InputError):
    """A camera device could not be opened (absent, busy, or no permission)."""


def quiet_opencv() -> None:
    """Silence OpenCV's own log lines (it warns on stderr for every absent device)."""
    import cv2

    logging = getattr(getattr(cv2, "utils", None), "logging", None)
    if logging is not None:
        logging.setLogLevel(logging.LOG_LEVEL_SILENT)


@dataclass(frozen=True)
class FocusReport:
    """What the driver did with the focus settings of one camera.

    Attributes
    ----------
    device : int or str
    autofocus_off : bool
        ``CAP_PROP_AUTOFOCUS = 0`` was accepted and reads back 0.
    focus_requested : float or None
        Driver focus value asked for (None: not asked).
    focus_read : float or None
        What the driver reports after setting (None: the property cannot be read).
    focus_took : bool or None
        The driver accepted the value and reads it back within 0.5 (None: not asked).
    """

    device: Device
    autofocus_off: bool
    focus_requested: float | None
    focus_read: float | None
    focus_took: bool | None

    def to_dict(self) -> dict[str, Any]:
        return {
            "device": self.device,
            "autofocus_off": self.autofocus_off,
            "focus_requested": self.focus_requested,
            "focus_read": self.focus_read,
            "focus_took": self.focus_took,
        }


def _is_file(device: Device) -> bool:
    """A device that is a recording (video file or image-sequence pattern), not a camera."""
    if not isinstance(device, str) or "://" in device:
        return False
    from pathlib import Path

    return Path(device).is_file() or ("%" in device and Path(device).parent.is_dir())


_VIDEO_SUFFIXES = frozenset(
    (".avi", ".mp4", ".mkv", ".mov", ".webm", ".mpg", ".mpeg", ".m4v", ".wmv", ".flv", ".ts")
)


def _missing_file(device: Device) -> bool:
    """A device named like a video file that does not exist (not a camera, URL or pipeline)."""
    if not isinstance(device, str) or "://" in device or "!" in device:
        return False
    p = Path(device)
    return p.suffix.lower() in _VIDEO_SUFFIXES and not p.exists()


def _set_focus(cap: Any, value: float) -> tuple[float | None, bool]:
    import cv2

    accepted = bool(cap.set(cv2.CAP_PROP_FOCUS, float(value)))
    read = float(cap.get(cv2.CAP_PROP_FOCUS))
    # OpenCV returns 0 or -1 for properties a backend does not have.
    readable = math.isfinite(read) and not (read in (0.0, -1.0) and value not in (0.0, -1.0))
    took = accepted and readable and abs(read - float(value)) <= 0.5
    return (read if readable else None), took


class CameraSource(FrameSource):
    """Stacks from live OpenCV cameras (or anything ``cv2.VideoCapture`` opens).

    Each device is opened, autofocus is switched off and the manual focus set where the
    driver allows it (see :attr:`focus_reports`: many UVC drivers ignore one or both).
    Frames are grabbed from every camera back to back, stamped with ``clock()`` as each
    grab returns, and grouped by :class:`~focusnav.io.stack.StampPairer` with ``slop``:
    frames without partners are dropped and counted.

    Parameters
    ----------
    devices : sequence of int or str
        Device indices (``0``), device paths or URLs, nearest focus first. One device with
        ``layout="rgb"`` (three cameras multiplexed in its channels) or for a sweep.
    layout : {"mono", "rgb"}
    focus : sequence of float, optional
        Driver focus value per device (``CAP_PROP_FOCUS`` units, driver-specific).
    slop : float, seconds
        Largest spread of grab times within one stack (default 0.02).
    clock : callable () -> float, seconds
        Time source for the stamps (default ``time.monotonic``).
    size : (int, int), optional
        Requested frame width and height, pixels.
    buffer_size : int
        Driver frame buffer (1: always the freshest frame, where supported).
    max_failures : int
        Consecutive failed grabs of one camera before the source gives up (its iteration
        ends and :attr:`error` says why). A file device (a video file or an image-sequence
        pattern such as ``img_%03d.png``) that stops delivering has reached its end: that
        is no error, :attr:`ended` says so.

    Raises
    ------
    NoCameraError
        When a device cannot be opened.
    """

    def __init__(
        self,
        devices: Sequence[Device],
        *,
        layout: Layout = "mono",
        focus: Sequence[float] | None = None,
        slop: float = 0.02,
        clock: Callable[[], float] = time.monotonic,
        size: tuple[int, int] | None = None,
        buffer_size: int = 1,
        max_failures: int = 5,
    ) -> None:
        super().__init__()
        import cv2

        self.layout = check_layout(layout)
        if isinstance(devices, str | bytes | Path) or not isinstance(devices, Sequence):
            raise InputError(
                f"devices: expected a list of camera indices or video files, one per camera, "
                f"got {devices!r}"
            )
        self.devices = [str(d) if isinstance(d, Path) else d for d in devices]
        if not self.devices:
            raise InputError("devices: expected at least one camera, got none")
        if self.layout == "rgb" and len(self.devices) != 1:
            raise InputError(
                f"devices: an RGB-multiplexed camera is one device, got {self.devices}"
            )
        if focus is not None and len(focus) != len(self.devices):
            raise InputError(
                f"focus: expected one value per device ({len(self.devices)}), got {len(focus)}"
            )
        if focus is not None and not all(is_real(f) and math.isfinite(f) for f in focus):
            raise InputError(f"focus: expected finite numbers (driver units), got {list(focus)!r}")
        if size is not None and not (
            isinstance(size, tuple | list)
            and len(size) == 2
            and all(isinstance(x, int) and not isinstance(x, bool) and x > 0 for x in size)
        ):
            raise InputError(f"size: expected (width, height) in px, got {size!r}")
        for name, value in (("buffer_size", buffer_size), ("max_failures", max_failures)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InputError(f"{name}: expected an integer >= 1, got {value!r}")
        self.clock = clock
        self.stamps_on_clock = True
        self.max_failures = int(max_failures)
        self.error: str | None = None
        #: why a file device's iteration ended (its end was reached), else None
        self.ended: str | None = None
        self.n = 3 if self.layout == "rgb" else len(self.devices)
        self._grey_checked = self.layout != "rgb"
        self._pairer = StampPairer(
            len(self.devices), slop=slop, names=[f"camera {d}" for d in self.devices]
        )
        quiet_opencv()
        self._caps: list[Any] = []
        self.focus_reports: list[FocusReport] = []
        for k, device in enumerate(self.devices):
            cap = cv2.VideoCapture(device)
            if not cap.isOpened():
                self.close()
                if _missing_file(device):
                    raise NoCameraError(f"{device!r}: no such video file")
                raise NoCameraError(f"no camera at device {device!r} (OpenCV could not open it)")
            self._caps.append(cap)
            if size is not None:
                cap.set(cv2.CAP_PROP_FRAME_WIDTH, int(size[0]))
                cap.set(cv2.CAP_PROP_FRAME_HEIGHT, int(size[1]))
            cap.set(cv2.CAP_PROP_BUFFERSIZE, int(buffer_size))
            af_set = bool(cap.set(cv2.CAP_PROP_AUTOFOCUS, 0))
            af_off = af_set and float(cap.get(cv2.CAP_PROP_AUTOFOCUS)) == 0.0
            requested = None if focus is None else float(focus[k])
            read: float | None = None
            took: bool | None = None
            if requested is not None:
                read, took = _set_focus(cap, requested)
            self.focus_reports.append(FocusReport(device, af_off, requested, read, took))

    def set_focus(self, value: float) -> bool:
        """Set the focus of a single-device source (used by a focus sweep); True if it took."""
        if len(self._caps) != 1:
            raise InputError("set_focus: only a single-camera source can sweep its focus")
        return _set_focus(self._caps[0], value)[1]

    @property
    def pairing_dropped(self) -> list[int]:
        """Frames dropped per camera for want of partners within ``slop``."""
        return list(self._pairer.dropped)

    def _grab(self, k: int) -> tuple[float, np.ndarray] | None:
        cap = self._caps[k]
        if not cap.grab():
            return None
        stamp = float(self.clock())
        ok, frame = cap.retrieve()
        if not ok or frame is None:
            return None
        return stamp, frame

    def __iter__(self) -> Iterator[Stack]:
        index = 0
        failures = [0] * len(self._caps)
        while self._caps:
            for k in range(len(self._caps)):
                got = self._grab(k)
                if got is None:
                    failures[k] += 1
                    if failures[k] >= self.max_failures and _is_file(self.devices[k]):
                        self.ended = (
                            f"the file source {self.devices[k]!r} has no more frames "
                            "(end of the recording)"
                        )
                        self.note(self.ended)
                        return
                    if failures[k] >= self.max_failures:
                        self.error = (
                            f"camera {self.devices[k]!r} delivered no frame in "
                            f"{failures[k]} consecutive grabs"
                        )
                        self.note(self.error)
                        return
                    continue
                failures[k] = 0
                for pair in self._pairer.push(k, got[0], got[1]):
                    yield self._stack(pair, index)
                    index += 1
            self.dropped = sum(self._pairer.dropped)

    def _stack(self, pair: tuple[tuple[float, Any], ...], index: int) -> Stack:
        self.dropped = sum(self._pairer.dropped)
        if self.layout == "rgb":
            stamp, frame = pair[0]
            rgb = bgr_to_planes(frame, what=f"camera {self.devices[0]!r}")
            if not self._grey_checked:
                self._grey_checked = check_not_grey(rgb, what=f"camera {self.devices[0]!r}")
            return Stack(images=rgb, stamps=np.full(3, stamp), index=index)
        planes = [
            bgr_to_grey(f, what=f"camera {d!r}")
            for (_, f), d in zip(pair, self.devices, strict=True)
        ]
        shapes = {p.shape for p in planes}
        if len(shapes) != 1:
            raise InputError(f"cameras deliver different frame sizes: {sorted(shapes)}")
        return Stack(images=np.stack(planes), stamps=np.array([s for s, _ in pair]), index=index)

    def close(self) -> None:
        for cap in self._caps:
            cap.release()
        self._caps = []
