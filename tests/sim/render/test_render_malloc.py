"""The renderer's allocator setting: a frame's large temporaries reuse freed memory."""

from __future__ import annotations

import os
import platform
import subprocess
import sys

import pytest

from focusnav.sim.render import _malloc

glibc = pytest.mark.skipif(
    not sys.platform.startswith("linux") or platform.libc_ver()[0] != "glibc",
    reason="the setting is glibc's",
)

# 50 rounds of two 664x504 float64 temporaries (2.7 MB, 654 pages each), as in a frame
_PROBE = """
import resource, sys
import numpy as np
from focusnav.sim.render._malloc import keep_freed_memory
applied = keep_freed_memory()
assert keep_freed_memory() == applied  # once per process, the same answer
a = np.ones((504, 664)); b = a * 2.0; del a, b  # the heap grown once
f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(50):
    x = np.ones((504, 664)); y = x * 2.0; del x, y
print(applied, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)
"""


def _probe(tuning: str | None) -> tuple[bool, int]:
    env = dict(os.environ)
    env.pop("FOCUSNAV_MALLOC_TUNING", None)
    if tuning is not None:
        env["FOCUSNAV_MALLOC_TUNING"] = tuning
    out = subprocess.run(
        [sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, check=True
    ).stdout.split()
    return out[0] == "True", int(out[1])


@glibc
def test_tuned_temporaries_do_not_fault_their_pages_in_again() -> None:
    applied, faults = _probe(None)
    assert applied
    assert faults < 0.01 * 50 * 2 * 654  # of the 65,400 pages the loop allocates


@glibc
def test_the_environment_opts_out() -> None:
    applied, _ = _probe("0")
    assert applied is False


def test_the_setting_is_decided_once_per_process(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[int] = []
    monkeypatch.setattr(_malloc, "_apply", lambda: calls.append(1) is None)
    _malloc.keep_freed_memory.cache_clear()
    try:
        first = _malloc.keep_freed_memory()
        assert isinstance(first, bool) and _malloc.keep_freed_memory() is first
        assert calls == [1]  # mallopt asked once, however many renderers follow
    finally:
        _malloc.keep_freed_memory.cache_clear()  # the next call asks the real allocator
