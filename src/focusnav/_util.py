"""Small helpers shared across the package: errors and did-you-mean."""

from __future__ import annotations

import difflib
from collections.abc import Iterable

__all__ = ["ConfigError", "FocusnavError", "InputError", "did_you_mean"]


class FocusnavError(Exception):
    """Base class of the errors focusnav raises on purpose."""


class InputError(FocusnavError, ValueError):
    """Bad input data (images, files, topics). The message names the input."""


class ConfigError(FocusnavError, ValueError):
    """Bad configuration (rig, robot, world, scenario, safety). The message names the key."""


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """``"; did you mean 'x'?"`` for the closest choice, or ``""`` when none is close."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""
