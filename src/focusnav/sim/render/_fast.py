"""Bridge to the C kernel (``_ckernel``): pinhole ray casting and footprint-filtered texturing."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from focusnav.sim.render._camera import Camera, PackedScene

__all__ = ["available", "cast_and_shade"]

try:
    from focusnav.sim.render import _ckernel as _ck  # type: ignore[attr-defined]
except ImportError:  # not built: the NumPy path is used (Renderer(backend="c") refuses)
    _ck = None


def available() -> bool:
    """Whether the C kernel is built and importable."""
    return _ck is not None


def cast_and_shade(
    cam: Camera, packed: PackedScene
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Radiance and axial depth ``(H, W)`` of ``cam`` computed by the C kernel."""
    if _ck is None:
        raise RuntimeError("the C kernel focusnav.sim.render._ckernel is not built")
    raise NotImplementedError
