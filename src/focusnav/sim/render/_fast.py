"""Bridge to the C kernel (``_ckernel.c``): pinhole ray casting and footprint-filtered texturing.

Same results as the NumPy path (``_raycast``) to rounding; the tests check it.
"""

from __future__ import annotations

from types import ModuleType

import numpy as np
from numpy.typing import NDArray

from focusnav.sim.render._camera import Camera, PackedScene
from focusnav.sim.render._raycast import screen_boxes
from focusnav.sim.textures import atlas

__all__ = ["available", "cast_and_shade", "cast_hidden", "cast_rows", "isa"]

_ck: ModuleType | None
try:
    import importlib

    _ck = importlib.import_module("focusnav.sim.render._ckernel")
except ImportError:  # not built: the NumPy path is used (Renderer(backend="c") refuses)
    _ck = None


def available() -> bool:
    """Whether the C kernel is built and importable."""
    return _ck is not None


def isa() -> str | None:
    """The instruction set the C kernel runs with here: ``"avx2"`` or ``"default"``.

    On x86-64 Linux the kernel carries an AVX2 build of its loops beside the baseline one
    and picks one when it is loaded (same bits either way); ``None`` when not built.
    """
    return None if _ck is None else str(_ck.isa())


Cast = tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.int32]]


def _run(
    cam: Camera,
    packed: PackedScene,
    exclude: NDArray[np.int32] | None,
    out: Cast | None = None,
    rows: tuple[int, int] | None = None,
) -> Cast:
    if _ck is None:
        raise RuntimeError("the C kernel focusnav.sim.render._ckernel is not built")
    h, w = cam.height, cam.width
    at = atlas()
    camv = np.ascontiguousarray(
        np.concatenate(
            [cam.centre, cam.forward, cam.right, cam.down, [cam.focal_px, cam.cx, cam.cy]]
        ),
        dtype=np.float64,
    )
    if out is None:
        out = (
            np.empty((h, w), dtype=np.float32),
            np.empty((h, w), dtype=np.float32),
            np.empty((h, w), dtype=np.int32),
        )
    rad, dep, prim = out
    r0, r1 = (0, h) if rows is None else rows
    _ck.cast_shade(
        camv,
        w,
        h,
        np.ascontiguousarray(packed.boxes, dtype=np.float64),
        packed.n_boxes,
        np.ascontiguousarray(packed.cyls, dtype=np.float64),
        packed.n_prims - packed.n_boxes,
        np.ascontiguousarray(screen_boxes(cam, packed), dtype=np.int64),
        np.ascontiguousarray(packed.prim_tex, dtype=np.int32),
        np.ascontiguousarray(packed.prim_mat, dtype=np.float64),
        float(packed.sky),
        at.data,
        np.ascontiguousarray(at.offset, dtype=np.int64),
        np.ascontiguousarray(at.size, dtype=np.int64),
        np.ascontiguousarray(at.n_levels, dtype=np.int64),
        np.ascontiguousarray(at.texel_m, dtype=np.float64),
        int(at.offset.shape[1]),
        None if exclude is None else np.ascontiguousarray(exclude, dtype=np.int32),
        rad,
        dep,
        prim,
        int(r0),
        int(r1),
    )
    return rad, dep, prim


def cast_and_shade(
    cam: Camera, packed: PackedScene
) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.int32]]:
    """Radiance, axial depth (``inf`` for sky) and primitive index ``(H, W)`` of ``cam``."""
    return _run(cam, packed, None)


def cast_rows(cam: Camera, packed: PackedScene, out: Cast, rows: tuple[int, int]) -> None:
    """:func:`cast_and_shade` of the rows ``rows[0] <= r < rows[1]`` only, into ``out``.

    ``out`` is ``(radiance, depth, primitive)``, C-contiguous ``(H, W)`` arrays of float32,
    float32 and int32. Each row is cast on its own, so a frame cast in bands (say, one per
    thread) equals the frame cast whole, bit for bit.
    """
    h, w = cam.height, cam.width
    want = ((np.float32, "radiance"), (np.float32, "depth"), (np.int32, "primitive"))
    for arr, (dtype, name) in zip(out, want, strict=True):
        if arr.shape != (h, w) or arr.dtype != dtype or not arr.flags.c_contiguous:
            raise ValueError(
                f"out: {name}: expected a C-contiguous ({h}, {w}) {np.dtype(dtype)} array, "
                f"got {arr.shape} {arr.dtype}"
            )
    _run(cam, packed, None, out, rows)


def cast_hidden(
    cam: Camera, packed: PackedScene, prim: NDArray[np.int32], mask: NDArray[np.bool_]
) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
    """Radiance and dioptre (``1 / depth``, 0 for the sky) of the surface behind the visible
    one at ``mask``, NaN elsewhere: the values of ``_raycast.cast_hidden`` as
    ``Renderer.cast_hidden`` returns them (float32 radiance, float64 dioptre)."""
    exclude = np.where(mask & (prim >= 0), prim, np.int32(-2)).astype(np.int32, copy=False)
    rad, dep, _ = _run(cam, packed, exclude)
    keep = exclude >= 0
    rad2 = np.full(rad.shape, np.nan, dtype=np.float32)
    np.copyto(rad2, rad, where=keep)
    dio2 = np.full(dep.shape, np.nan, dtype=np.float64)
    with np.errstate(divide="ignore"):
        np.divide(1.0, dep, out=dio2, where=keep, dtype=np.float64)
    dio2[keep & np.isinf(dep)] = 0.0
    return rad2, dio2
