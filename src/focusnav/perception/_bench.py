"""Benchmark of :func:`focusnav.depth_map` against references run in the same process.

On a 640x480x3 uint8 stack (the paper's frame), ``sad`` measure, 8x5 grid, one core:

- ``memcpy``: copying the same bytes once, the physical floor of any one-pass method;
- ``numpy_reference``: a plain NumPy implementation (int16 differences, ``reduceat``);
- ``opencv_reference``: an OpenCV composition (``cv2.absdiff`` of shifted views, then
  region sums from ``cv2.integral`` tables).

Both references are checked to give exactly our sharpness before they are timed. With a
per-camera :class:`~focusnav.perception.GainNormalisation` (the live loop's and replay's
case), ``depth_map_normalised`` is timed against ``pixel_normalised_reference``: correcting
every pixel first (``GainNormalisation.apply``, float64) and measuring the float stack,
which is what ``depth_map`` did before the correction moved to the region sums; the two
are checked to agree to float rounding.
"""

from __future__ import annotations

import platform
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from focusnav.perception._depth import DepthMap

__all__ = ["numpy_reference", "opencv_reference", "perception_bench"]

GOAL_MS = 0.25
GOAL_OPENCV_RATIO = 5.0


def numpy_reference(
    stack: NDArray[np.uint8], re: NDArray[np.intp], ce: NDArray[np.intp]
) -> NDArray[np.float64]:
    """Region SAD (n, rows, cols) in plain NumPy (the package's own NumPy path)."""
    from focusnav.perception._measures import region_sharpness

    return np.stack([region_sharpness(im, "sad", re, ce) for im in stack])


def opencv_reference(
    stack: NDArray[np.uint8], re: NDArray[np.intp], ce: NDArray[np.intp]
) -> NDArray[np.float64]:
    """Region SAD (n, rows, cols) composed from OpenCV primitives."""
    import cv2

    out = np.empty((len(stack), len(re) - 1, len(ce) - 1))
    # Horizontal differences live in columns 0..W-2, vertical ones in rows 0..H-2; the
    # last region's far edge is therefore one less.
    ce_h = ce.copy()
    ce_h[-1] -= 1
    re_v = re.copy()
    re_v[-1] -= 1
    for k, im in enumerate(stack):
        dh = cv2.absdiff(im[:, 1:], im[:, :-1])
        dh[:, ce[1:-1] - 1] = 0  # pairs straddling a region edge
        dv = cv2.absdiff(im[1:], im[:-1])
        dv[re[1:-1] - 1] = 0
        ih = cv2.integral(dh, sdepth=cv2.CV_32S)
        iv = cv2.integral(dv, sdepth=cv2.CV_32S)
        sh = ih[np.ix_(re, ce_h)].astype(np.float64)
        sv = iv[np.ix_(re_v, ce)].astype(np.float64)
        out[k] = np.diff(np.diff(sh, axis=0), axis=1) + np.diff(np.diff(sv, axis=0), axis=1)
    return out


def _interleaved_medians(
    candidates: dict[str, tuple[Callable[[], Any], int]], rounds: int
) -> dict[str, float]:
    """Median time (ms) of each candidate, timed in alternating blocks over ``rounds``.

    Alternating the candidates spreads any change of machine load (other processes, CPU
    frequency) evenly over all of them, so that their ratios stay meaningful.
    """
    clock = time.perf_counter
    samples: dict[str, list[float]] = {k: [] for k in candidates}
    for fn, _ in candidates.values():  # warm-up: caches, lazy imports, page faults
        for _ in range(3):
            fn()
    for _ in range(rounds):
        for name, (fn, per_round) in candidates.items():
            out = samples[name]
            for _ in range(per_round):
                t0 = clock()
                fn()
                out.append(clock() - t0)
    return {k: float(np.median(v) * 1e3) for k, v in samples.items()}


def perception_bench(*, quick: bool = False) -> dict[str, Any]:
    """Time ``depth_map`` and the references; return medians (ms) and ratios.

    Parameters
    ----------
    quick : bool
        Fewer repetitions (noisier medians).

    Returns
    -------
    dict
        ``depth_map_ms``, ``memcpy_ms``, ``numpy_reference_ms``, ``opencv_reference_ms``,
        ``opencv_over_depth_map``, ``numpy_over_depth_map``, ``depth_map_over_memcpy``,
        ``depth_map_normalised_ms``, ``pixel_normalised_reference_ms``,
        ``pixel_normalised_over_depth_map_normalised``, ``depth_map_tenengrad_ms``,
        ``depth_map_laplacian_ms``, ``depth_map_glvn_ms`` (the other measures, uint8),
        ``depth_map_float64_ms`` (sad on the stack as float64), ``goal_ms``, ``goal_met``,
        and a description of the run.
    """
    import cv2

    from focusnav.perception._depth import _geometry, depth_map
    from focusnav.perception._example import example_stack
    from focusnav.perception._normalise import GainNormalisation

    repeats = 500 if quick else 4000
    ref_repeats = 50 if quick else 400
    stack, _ = example_stack(shape=(480, 640), seed=0)
    re, ce, _area = _geometry(480, 640, 5, 8)
    ours = depth_map(stack, grid=(5, 8), measure="sad")
    for name, ref in (("numpy", numpy_reference), ("opencv", opencv_reference)):
        if not np.array_equal(ref(stack, re, ce), ours.sharpness):  # pragma: no cover
            raise RuntimeError(f"{name} reference disagrees with depth_map; benchmark void")
    norm = GainNormalisation(gain=np.array([1.0, 1.05, 0.97]), offset=np.array([0.0, -1.5, 2.25]))

    def pixel_normalised() -> DepthMap:
        return depth_map(norm.apply(stack), grid=(5, 8))

    normed = depth_map(stack, grid=(5, 8), normalisation=norm)
    if not np.allclose(normed.sharpness, pixel_normalised().sharpness, rtol=1e-12, atol=0):
        raise RuntimeError(  # pragma: no cover
            "normalised depth_map disagrees with the pixel-level normalisation; benchmark void"
        )

    rounds = 5 if quick else 20
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)  # one core for everybody
    try:
        buf = np.empty_like(stack)
        stack_f64 = stack.astype(np.float64)
        slow = max(ref_repeats // (4 * rounds), 1)  # the NumPy/OpenCV paths, ms each
        t = _interleaved_medians(
            {
                "ours": (lambda: depth_map(stack, grid=(5, 8)), repeats // rounds),
                "ours_norm": (
                    lambda: depth_map(stack, grid=(5, 8), normalisation=norm),
                    repeats // rounds,
                ),
                "pixel_norm": (pixel_normalised, slow),
                "tenengrad": (lambda: depth_map(stack, measure="tenengrad"), slow),
                "laplacian": (lambda: depth_map(stack, measure="laplacian"), slow),
                "glvn": (lambda: depth_map(stack, measure="glvn"), slow),
                "float64": (lambda: depth_map(stack_f64), slow),
                "copy": (lambda: np.copyto(buf, stack), repeats // rounds),
                "numpy": (lambda: numpy_reference(stack, re, ce), max(ref_repeats // rounds, 1)),
                "opencv": (lambda: opencv_reference(stack, re, ce), max(ref_repeats // rounds, 1)),
            },
            rounds,
        )
    finally:
        cv2.setNumThreads(threads)
    t_ours, t_copy, t_np, t_cv = t["ours"], t["copy"], t["numpy"], t["opencv"]
    t_norm, t_pix = t["ours_norm"], t["pixel_norm"]
    return {
        "benchmark": "depth_map 640x480x3 uint8, measure sad, grid 5x8, one core",
        "repeats": repeats,
        "reference_repeats": ref_repeats,
        "rounds": rounds,
        "depth_map_ms": round(t_ours, 5),
        "memcpy_ms": round(t_copy, 5),
        "numpy_reference_ms": round(t_np, 5),
        "opencv_reference_ms": round(t_cv, 5),
        "opencv_over_depth_map": round(t_cv / t_ours, 2),
        "numpy_over_depth_map": round(t_np / t_ours, 2),
        "depth_map_over_memcpy": round(t_ours / t_copy, 2),
        "depth_map_normalised_ms": round(t_norm, 5),
        "pixel_normalised_reference_ms": round(t_pix, 5),
        "pixel_normalised_over_depth_map_normalised": round(t_pix / t_norm, 1),
        "depth_map_tenengrad_ms": round(t["tenengrad"], 5),
        "depth_map_laplacian_ms": round(t["laplacian"], 5),
        "depth_map_glvn_ms": round(t["glvn"], 5),
        "depth_map_float64_ms": round(t["float64"], 5),
        "goal_ms": GOAL_MS,
        "goal_opencv_ratio": GOAL_OPENCV_RATIO,
        "goal_met": bool(t_ours <= GOAL_MS and t_cv / t_ours >= GOAL_OPENCV_RATIO),
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "numpy": np.__version__,
        "opencv": cv2.__version__,
    }
