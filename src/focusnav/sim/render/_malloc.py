"""glibc's malloc set to keep freed memory for reuse, for frames of large NumPy temporaries.

A frame of the renderer allocates and frees hundreds of arrays of 1-3 MB (a 664x504
float64 image is 2.7 MB). glibc serves blocks above its mmap threshold with fresh pages
from the kernel and returns them on free, and trims the top of the heap whenever more
than its trim threshold is free there; either way the next frame's arrays fault their
pages in again, zeroed by the kernel. Rendering on the main thread, on this project's
machine, that was ~12,500 page faults and ~30 ms of system time per three-camera frame
(an eighth of the render). With both thresholds fixed above a frame's working set, freed
blocks stay in the heap and are reused: no faults, and the same arithmetic, so the same
images. (Other threads allocate from per-thread arenas, which fault far less; there it
changes little.)

The setting is process-wide and one-way (memory freed by the process is then kept, up to
the trim threshold, until it exits), so :class:`~focusnav.sim.render.Renderer` applies it
once, when the first renderer is built; ``FOCUSNAV_MALLOC_TUNING=0`` leaves the allocator
as it is. Elsewhere than glibc (macOS, Windows, musl) it does nothing.
"""

from __future__ import annotations

import ctypes
import functools
import os
import platform
import sys

__all__ = ["MMAP_THRESHOLD", "TRIM_THRESHOLD", "keep_freed_memory"]

#: Blocks up to this size come from the heap, not from fresh pages (glibc's own dynamic
#: threshold stops at 32 MB).
MMAP_THRESHOLD = 64 << 20
#: The heap's top is returned to the kernel only when more than this is free there.
TRIM_THRESHOLD = 256 << 20

# glibc's mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3


@functools.cache
def keep_freed_memory() -> bool:
    """Set glibc's malloc to keep freed memory for reuse (once per process).

    Returns ``True`` when the thresholds are set (now or by an earlier call), ``False``
    when the allocator is left alone: not glibc, ``FOCUSNAV_MALLOC_TUNING=0``, or
    ``mallopt`` refused.
    """
    return _apply()


def _apply() -> bool:
    if os.environ.get("FOCUSNAV_MALLOC_TUNING", "").strip() == "0":
        return False
    if not sys.platform.startswith("linux") or platform.libc_ver()[0] != "glibc":
        return False
    try:
        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    # the mmap threshold first: setting either one turns glibc's dynamic threshold off
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
        mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)
    )
