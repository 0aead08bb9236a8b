"""Frame sources over files: image files and globs, and video files (OpenCV)."""

from __future__ import annotations

import glob as _glob
import math
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from focusnav._util import InputError
from focusnav.io.stack import (
    FrameSource,
    Layout,
    Stack,
    bgr_to_grey,
    bgr_to_planes,
    check_layout,
    check_not_grey,
)

__all__ = ["ImageFileSource", "VideoSource", "expand_paths"]

PathLike = str | Path


def expand_paths(pattern: PathLike | Sequence[PathLike], *, what: str = "paths") -> list[Path]:
    """Files named by a glob, a path, or a list of either, sorted within each glob.

    Parameters
    ----------
    pattern : str, Path or sequence of them
        A glob (``"clip/*.png"``), a file, or a list of those (kept in the given order; each
        glob expanded in sorted order).
    what : str
        Name of the argument in error messages.

    Returns
    -------
    list of Path

    Raises
    ------
    InputError
        When a glob matches nothing or a named file does not exist.
    """
    if isinstance(pattern, str | Path):
        items: list[Any] = [pattern]
    elif isinstance(pattern, Sequence) and not isinstance(pattern, bytes):
        items = list(pattern)
    else:
        raise InputError(f"{what}: expected a file, a glob or a list of them, got {pattern!r}")
    if not items:
        raise InputError(f"{what}: expected at least one file or glob, got none")
    out: list[Path] = []
    for item in items:
        text = str(item)
        if _glob.has_magic(text):
            matches = sorted(_glob.glob(text))
            if not matches:
                raise InputError(f"{what}: the glob {text!r} matches no file")
            out.extend(Path(m) for m in matches)
        else:
            path = Path(text)
            if not path.is_file():
                raise InputError(f"{what}: no such file {text!r}")
            out.append(path)
    return out


def _check_period(period: float) -> float:
    if not (isinstance(period, int | float) and math.isfinite(period) and period > 0):
        raise InputError(f"period: expected a positive number of seconds, got {period!r}")
    return float(period)


def _read_frame(path: Path, layout: Layout) -> np.ndarray:
    """One file as (1, H, W) grey or (3, H, W) RGB-multiplexed planes (R nearest)."""
    from focusnav.io.imagefile import read_image
    from focusnav.perception import split_rgb

    if layout == "rgb":
        return np.asarray(split_rgb(read_image(path, mode="rgb"), name=str(path)))
    return np.asarray(read_image(path, mode="gray"))[None]


class ImageFileSource(FrameSource):
    """Stacks from image files.

    Two ways to name the files:

    * one glob or list (``files``): sorted, then grouped ``n`` at a time, each group nearest
      focus first (``near_000.png, medium_000.png, far_000.png, near_001.png ...`` sorts
      badly: name them so that sorting groups them, e.g. ``000_0.png, 000_1.png, 000_2.png``);
    * one glob or list per camera (``per_camera``): each sorted, then zipped; all must have
      the same number of files.

    With ``layout="rgb"`` each file is one RGB-multiplexed stack (R nearest) and ``n`` is 3.

    Parameters
    ----------
    files : str, Path or sequence, optional
        All frames, grouped ``n`` at a time after sorting.
    per_camera : sequence of (str, Path or sequence), optional
        One glob or list per camera, nearest focus first.
    n : int
        Cameras per stack for ``files`` (default 3; 1 for the frames of a focus sweep).
    layout : {"mono", "rgb"}
        ``"rgb"``: every file holds three cameras in its channels.
    period : float, seconds
        Files carry no time: stack ``k`` is stamped ``k * period`` (default the paper's
        0.25 s control period).
    """

    def __init__(
        self,
        files: PathLike | Sequence[PathLike] | None = None,
        *,
        per_camera: Sequence[PathLike | Sequence[PathLike]] | None = None,
        n: int = 3,
        layout: Layout = "mono",
        period: float = 0.25,
    ) -> None:
        super().__init__()
        self.layout = check_layout(layout)
        self.period = _check_period(period)
        if (files is None) == (per_camera is None):
            raise InputError("ImageFileSource: give exactly one of files or per_camera")
        groups: list[list[Path]]
        if per_camera is not None:
            if isinstance(per_camera, str | Path) or not isinstance(per_camera, Sequence):
                raise InputError(
                    f"per_camera: expected one glob or list per camera, got {per_camera!r}"
                )
            if self.layout == "rgb":
                raise InputError("per_camera: an RGB-multiplexed file holds all cameras already")
            lists = [expand_paths(p, what=f"per_camera[{k}]") for k, p in enumerate(per_camera)]
            if len(lists) < 2:
                raise InputError(f"per_camera: expected >= 2 cameras, got {len(lists)}")
            counts = [len(x) for x in lists]
            if len(set(counts)) != 1:
                raise InputError(f"per_camera: the cameras have different file counts {counts}")
            groups = [list(g) for g in zip(*lists, strict=True)]
            self.n = len(lists)
        else:
            assert files is not None
            paths = expand_paths(files, what="files")
            if self.layout == "rgb":
                groups = [[p] for p in paths]
                self.n = 3
            else:
                if not isinstance(n, int) or n < 1:
                    raise InputError(f"n: expected an int >= 1, got {n!r}")
                if len(paths) % n:
                    raise InputError(
                        f"files: {len(paths)} files do not group into stacks of n={n} "
                        f"({len(paths) % n} left over)"
                    )
                groups = [paths[i : i + n] for i in range(0, len(paths), n)]
                self.n = n
        self.groups = groups

    def __len__(self) -> int:
        return len(self.groups)

    def __iter__(self) -> Iterator[Stack]:
        for index, group in enumerate(self.groups):
            planes = [_read_frame(p, self.layout) for p in group]
            shapes = {p.shape[1:] for p in planes}
            if len(shapes) != 1:
                names = ", ".join(
                    f"{p.name} {q.shape[1:]}" for p, q in zip(group, planes, strict=True)
                )
                raise InputError(f"stack {index}: images differ in shape: {names}")
            if len({q.dtype for q in planes}) != 1:  # concatenate would promote them silently
                names = ", ".join(
                    f"{p.name} {q.dtype.name}" for p, q in zip(group, planes, strict=True)
                )
                raise InputError(f"stack {index}: images differ in depth: {names}")
            images = np.concatenate(planes, axis=0)
            t = index * self.period
            yield Stack(images=images, stamps=np.full(self.n, t), index=index)


class VideoSource(FrameSource):
    """Stacks from video files (OpenCV ``VideoCapture``).

    One video per camera (read in lockstep, frame ``k`` of each makes stack ``k``), or one
    video whose frames are RGB-multiplexed (``layout="rgb"``, R nearest).

    Parameters
    ----------
    paths : str, Path or sequence of them
        The videos, nearest focus first (one, with ``layout="rgb"`` or for a sweep).
    layout : {"mono", "rgb"}
        ``"rgb"``: one video, three cameras in its channels.
    fps : float, optional
        Frame rate, frames/s, where the container does not say (or says wrong). Frame ``k``
        is stamped ``k / fps``.

    Notes
    -----
    Videos of different lengths stop at the shortest; the frames already read from the
    others when it ends are counted in ``dropped``, the rest are never read. Lossy
    codecs (MJPG, mp4v) smooth fine texture, which is the focus signal: record losslessly
    (FFV1, PNG-in-AVI) where you can.
    """

    def __init__(
        self,
        paths: PathLike | Sequence[PathLike],
        *,
        layout: Layout = "mono",
        fps: float | None = None,
    ) -> None:
        super().__init__()
        import cv2

        self.layout = check_layout(layout)
        if not isinstance(paths, str | Path) and not (
            isinstance(paths, Sequence) and all(isinstance(p, str | Path) for p in paths)
        ):
            raise InputError(f"paths: expected a video file or a list of them, got {paths!r}")
        if fps is not None and (
            isinstance(fps, bool)
            or not isinstance(fps, int | float)
            or not math.isfinite(fps)
            or fps <= 0
        ):
            raise InputError(f"fps: expected a positive frame rate, got {fps!r}")
        self.paths = [Path(p) for p in ([paths] if isinstance(paths, str | Path) else paths)]
        if not self.paths:
            raise InputError("paths: expected at least one video, got none")
        if self.layout == "rgb" and len(self.paths) != 1:
            raise InputError(
                f"paths: an RGB-multiplexed source is one video, got {len(self.paths)}"
            )
        for p in self.paths:
            if not p.is_file():
                raise InputError(f"paths: no such video file {str(p)!r}")
        self._caps: list[cv2.VideoCapture] = []
        self.fps: list[float] = []
        for p in self.paths:
            cap = cv2.VideoCapture(str(p))
            if not cap.isOpened():
                self.close()
                raise InputError(f"paths: OpenCV cannot open {str(p)!r} as a video")
            self._caps.append(cap)
            rate = float(fps) if fps is not None else float(cap.get(cv2.CAP_PROP_FPS))
            if not (math.isfinite(rate) and rate > 0):
                self.close()
                raise InputError(f"{str(p)!r}: the container gives no frame rate; pass fps=")
            self.fps.append(rate)
        self.n = 3 if self.layout == "rgb" else len(self.paths)

    def __iter__(self) -> Iterator[Stack]:
        index = 0
        grey_checked = self.layout != "rgb"
        while self._caps:
            frames: list[np.ndarray | None] = []
            for cap in self._caps:
                ok, frame = cap.read()
                frames.append(np.asarray(frame) if ok and frame is not None else None)
            got = [f is not None for f in frames]
            present = [f for f in frames if f is not None]
            if len(present) != len(frames):
                extra = sum(got)
                if extra:
                    self.dropped += extra
                    short = [str(p) for p, g in zip(self.paths, got, strict=True) if not g]
                    self.note(f"videos end at different lengths: {short} ended at frame {index}")
                return
            if self.layout == "rgb":
                images = bgr_to_planes(present[0], what=f"{self.paths[0]} frame {index}")
                if not grey_checked:
                    grey_checked = check_not_grey(images, what=str(self.paths[0]))
                stamps = np.full(3, index / self.fps[0])
            else:
                planes = [
                    bgr_to_grey(f, what=f"{p} frame {index}")
                    for f, p in zip(present, self.paths, strict=True)
                ]
                shapes = {p.shape for p in planes}
                if len(shapes) != 1:
                    raise InputError(f"videos differ in frame size at frame {index}: {shapes}")
                images = np.stack(planes)
                stamps = np.array([index / r for r in self.fps])
            yield Stack(images=images, stamps=stamps, index=index)
            index += 1

    def close(self) -> None:
        for cap in self._caps:
            cap.release()
        self._caps = []
