"""Small helpers shared across the package: errors, did-you-mean, output folders."""

from __future__ import annotations

import difflib
import numbers
import os
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "ConfigError",
    "FocusnavError",
    "InputError",
    "check_grid",
    "check_out_dir",
    "did_you_mean",
    "is_real",
    "looks_like_colour_frame",
    "split_rgb_hint",
]


class FocusnavError(Exception):
    """Base class of the errors focusnav raises on purpose."""


class InputError(FocusnavError, ValueError):
    """Bad input data (images, files, topics). The message names the input."""


class ConfigError(FocusnavError, ValueError):
    """Bad configuration (rig, robot, world, scenario, safety). The message names the key."""


def is_real(x: object) -> bool:
    """Whether ``x`` is a real number, Python or NumPy: not a bool (``float(True)`` is 1.0),
    a string (``float("0.25")`` reads it), None or an array."""
    return isinstance(x, numbers.Real) and not isinstance(x, bool | np.bool_)


#: What to do with an (H, W, channels) colour frame given where grey images belong.
_SPLIT_HINT = "give one grey image per camera, or split a colour frame with focusnav.split_rgb"


def split_rgb_hint(shape: tuple[int, ...]) -> str:
    """The advice for a colour frame of ``shape`` given as grey images."""
    if shape[-1] == 4:  # split_rgb takes three channels
        return _SPLIT_HINT + " (drop the alpha channel first: frame[..., :3])"
    return _SPLIT_HINT


def looks_like_colour_frame(shape: tuple[int, ...]) -> bool:
    """Whether an (n, H, W) array is surely one (H, W, channels) colour frame: 3 or 4
    "pixels" wide, and 16 or more "images" of 16 or more rows (tiny stacks of tiny images
    stay stacks: a test may well label 4 images of 3 x 3 px). Shared by perception and the
    safety monitor's frame checks."""
    return len(shape) == 3 and shape[-1] in (3, 4) and shape[0] >= 16 and shape[1] >= 16


def check_grid(grid: Any, what: str) -> tuple[int, int]:
    """``(rows, cols)`` of integers >= 1 (NumPy integers too, not bools), or a
    :class:`ConfigError` naming ``what``."""
    try:
        g = tuple(grid)
    except TypeError:
        g = ()
    if len(g) != 2 or not all(
        isinstance(x, int | np.integer) and not isinstance(x, bool) and x >= 1 for x in g
    ):
        raise ConfigError(f"{what}: expected (rows, cols) of integers >= 1, got {grid!r}")
    return int(g[0]), int(g[1])


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """``"; did you mean 'x'?"`` for the closest choice, or ``""`` when none is close.

    A choice is close when :class:`difflib.SequenceMatcher` scores it 0.7 or more, or 0.6
    or more and it starts with the same character (a typo rarely hits the first letter;
    so ``pich`` finds ``pitch_deg`` while ``lidar`` does not find ``ideal``). Case does not
    count: ``HOLD`` finds ``hold``.
    """
    low = word.lower()  # HOLD finds hold
    matcher = difflib.SequenceMatcher(b=low)
    best: tuple[float, str] | None = None
    for choice in choices:
        matcher.set_seq1(choice.lower())
        score = matcher.ratio()
        if score < 0.7 and not (score >= 0.6 and choice[:1].lower() == low[:1]):
            continue
        if best is None or score > best[0]:
            best = (score, choice)
    return f"; did you mean {best[1]!r}?" if best else ""


def check_out_dir(
    out: str | os.PathLike[str],
    *,
    what: str = "--out",
    create: bool = True,
    files: Sequence[str] = (),
) -> Path:
    """Check, before the work, that the folder ``out`` can take the output.

    Parameters
    ----------
    out : str or path
        The folder.
    what : str
        What to call ``out`` in errors (the command-line option).
    create : bool
        Make the folder (with its parents) and check that a file can be written in it; when
        false, only check that it is a folder or could be made, writing nothing.
    files : sequence of str
        Names of files that will be written there: none of them may be a folder.

    Raises
    ------
    InputError
        ``out`` (or a parent) is not a folder, cannot be created or written, or holds a
        folder under one of ``files``; naming ``what``.
    """
    d = Path(out)
    if d.exists() and not d.is_dir():
        raise InputError(f"{what} {str(d)!r}: exists and is not a folder")
    if not create:
        parent = d.absolute()
        while not parent.exists():
            parent = parent.parent
        if not parent.is_dir():
            raise InputError(f"{what} {str(d)!r}: {str(parent)!r} is not a folder")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise InputError(f"{what} {str(d)!r}: cannot create it in {str(parent)!r}")
        return d
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(
            f"{what} {str(d)!r}: cannot create the folder ({exc.strerror or exc})"
        ) from None
    for name in files:
        f = d / name
        if f.exists() and not f.is_file():
            kind = "a folder" if f.is_dir() else "not a regular file"
            raise InputError(f"{what} {str(d)!r}: {name} is {kind}; cannot write it")
    try:
        fd, probe = tempfile.mkstemp(dir=d, prefix=".focusnav-probe-")
    except OSError as exc:
        raise InputError(f"{what} {str(d)!r}: cannot write there ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(probe)
    return d
