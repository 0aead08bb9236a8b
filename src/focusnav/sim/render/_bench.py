"""The renderer's benchmark (``benchmarks/bench_render.py`` and ``focusnav bench``).

Medians over repeated three-camera 640x480 renders of a typical indoor scene (carpeted
floor, a box, chair legs, a person) on one core, against the straightforward layered
OpenCV version (``defocus="reference_layered"``, every layer filtered over the whole frame)
timed in the same process; and the fast renderer's error against the aperture-sampled
reference renderer at an occlusion outline in every camera.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

import cv2
import numpy as np

from focusnav.rig import Rig
from focusnav.sim.primitives import Box, Cylinder, Material, Scene
from focusnav.sim.render._reference import reference_render
from focusnav.sim.render._renderer import Renderer

__all__ = ["bench_scene", "render_bench"]


def bench_scene() -> Scene:
    """The benchmark's scene: floor, a near box, 24 chair legs, a person."""
    prims: list[Box | Cylinder] = [
        Box(x=0, y=0, lx=40, ly=40, z0=-0.1, z1=0.0, kind="floor", material=Material("carpet")),
        Box(x=0.75, y=0.25, lx=0.1, ly=0.3, z0=0.0, z1=0.5, material=Material("wall_rich")),
        Cylinder(x=1.1, y=-0.35, radius=0.17, z0=0.0, z1=1.7, kind="person"),
    ]
    rng = np.random.default_rng(12)
    for _ in range(24):
        x, y = rng.uniform(1.0, 5.0), rng.uniform(-2.5, 2.5)
        prims.append(
            Cylinder(
                x=float(x),
                y=float(y),
                radius=0.015,
                z0=0.0,
                z1=0.45,
                material=Material("paint", albedo=0.3),
            )
        )
    return Scene(tuple(prims))


def _median_ms(fn: Any, repeats: int) -> float:
    fn()  # warm-up (texture atlas, kernel caches)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return float(statistics.median(times))


def _sad(a: np.ndarray) -> float:
    a = a.astype(np.float64)
    return float(np.abs(np.diff(a, axis=1)).sum() + np.abs(np.diff(a, axis=0)).sum())


def render_bench(quick: bool = False) -> dict[str, Any]:
    """Timings (ms, medians) and the fast renderer's error against the reference renderer.

    Returns
    -------
    dict
        ``render_ms`` (fast, three cameras 640x480), ``reference_layered_render_ms`` (the
        straightforward layered version, same process), ``render_speedup``,
        ``render_backend``, ``render_error_rms`` (largest over the cameras, on [0, 1]
        radiance, 32x48 crops across the near box's outline), ``render_error_sharpness``
        (largest relative SAD difference of those crops), ``render_reference_samples``.
    """
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)  # the goal is for one core
    try:
        rig = Rig()
        scene = bench_scene()
        fast = Renderer(rig)
        slow = Renderer(rig, defocus="reference_layered")
        reps = 3 if quick else 11
        fast_ms = _median_ms(
            lambda: fast.render(scene, (0, 0, 0), rng=np.random.default_rng(0)), reps
        )
        slow_ms = _median_ms(
            lambda: slow.render(scene, (0, 0, 0), rng=np.random.default_rng(0)), max(reps // 2, 2)
        )
        res = fast.render(scene, (0, 0, 0), rng=np.random.default_rng(0))
        samples = 128 if quick else 256
        rms, sharp = [], []
        row = 170
        for cam in range(rig.n_cameras):
            edge = int(np.flatnonzero(res.depth[cam, row, :320] < 0.9).max())  # the box
            rows, cols = (row - 16, row + 16), (edge - 24, edge + 24)
            ref = reference_render(
                rig, scene, (0, 0, 0), camera=cam, rows=rows, cols=cols, samples=samples
            )
            crop = res.blurred[cam, rows[0] : rows[1], cols[0] : cols[1]]
            rms.append(float(np.sqrt(np.mean((crop - ref) ** 2))))
            sharp.append(abs(_sad(crop) / _sad(ref) - 1.0))
    finally:
        cv2.setNumThreads(threads)
    return {
        "render_ms": round(fast_ms, 2),
        "reference_layered_render_ms": round(slow_ms, 2),
        "render_speedup": round(slow_ms / fast_ms, 2),
        "render_backend": fast.backend,
        "render_error_rms": round(max(rms), 5),
        "render_error_sharpness": round(max(sharp), 4),
        "render_reference_samples": samples,
    }
