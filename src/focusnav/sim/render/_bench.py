"""The renderer's benchmark (``benchmarks/bench_render.py`` and ``focusnav bench``).

Medians (CPU time, one thread) over repeated three-camera 640x480 renders of a typical
indoor scene (carpeted floor, a box, chair legs, a person), against the straightforward
layered OpenCV version (``defocus="reference_layered"``, every layer filtered over the whole
frame) timed in the same process; the CPU time of one closed-loop cycle of the simulator
(render, perception, control, physics); and the fast renderer's error against the
aperture-sampled reference renderer at an occlusion outline in every camera.
"""

from __future__ import annotations

import os
import statistics
import time
from typing import Any

import cv2
import numpy as np

from focusnav.rig import Rig
from focusnav.sim.primitives import Box, Cylinder, Material, Scene
from focusnav.sim.render import _fast, _malloc
from focusnav.sim.render._reference import reference_render
from focusnav.sim.render._renderer import Renderer
from focusnav.sim.scenarios import DEFAULT_SCENARIO

__all__ = ["bench_scene", "render_bench"]


#: The simulator's performance goals (issue 3): the three-camera 640x480 render, and one
#: closed-loop cycle (4x faster than real time at 4 Hz), CPU ms on one core.
RENDER_GOAL_MS = 40.0
STEP_GOAL_MS = 60.0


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


def _median_ms(fn: Any, repeats: int) -> tuple[float, float]:
    """Median CPU time and median wall time (ms) of ``fn()``."""
    fn()  # warm-up (texture atlas, kernel caches)
    cpu, wall = [], []
    for _ in range(repeats):
        t0, w0 = time.process_time(), time.perf_counter()
        fn()
        cpu.append((time.process_time() - t0) * 1e3)
        wall.append((time.perf_counter() - w0) * 1e3)
    return float(statistics.median(cpu)), float(statistics.median(wall))


def _step_ms(scenario: str, quick: bool) -> tuple[float, int]:
    """CPU ms per closed-loop cycle of :func:`focusnav.sim.run.simulate`.

    Render, ``Pipeline.step`` (perception, control, safety), people and robot physics and
    the metrics: the CPU time of a long run minus that of a short one, over the extra
    cycles (so the fixed set-up cost cancels). Returns ``(ms, cycles)``.
    """
    from focusnav.sim.run import _build_renderer, simulate
    from focusnav.sim.scenarios import load_scenario

    short_s, long_s = (1.0, 3.0) if quick else (2.0, 8.0)
    runs = []
    sc = load_scenario(scenario)
    for dur in (short_s, long_s):
        # every cycle rendered afresh, also while the robot is still standing at the start
        renderer = _build_renderer(sc)
        renderer.reuse_static = False
        t0 = time.process_time()
        res = simulate(sc, duration_s=dur, seed=0, snapshots=0, movie_frames=0, renderer=renderer)
        runs.append((time.process_time() - t0, int(res.metrics["frames"])))
    (c0, f0), (c1, f1) = runs
    return (c1 - c0) / (f1 - f0) * 1e3, f1 - f0


def _sad(a: np.ndarray) -> float:
    a = a.astype(np.float64)
    return float(np.abs(np.diff(a, axis=1)).sum() + np.abs(np.diff(a, axis=0)).sum())


def render_bench(quick: bool = False) -> dict[str, Any]:
    """Timings (ms, medians) and the fast renderer's error against the reference renderer.

    Times are medians of the process's CPU time on one thread (OpenCV set to one
    thread), which a machine shared with other work inflates less than wall time.

    Returns
    -------
    dict
        ``render_ms`` (fast, three cameras 640x480, CPU ms), ``reference_layered_render_ms``
        (the straightforward layered version, same process, CPU ms), ``render_speedup``,
        ``render_wall_ms`` (the fast render's median wall time), ``render_threads`` and
        ``render_threaded_wall_ms`` (wall time with one thread per camera, up to the
        cores: what ``focusnav sim`` uses), ``step_ms`` (CPU ms per
        closed-loop cycle of ``focusnav sim``: render, pipeline step, physics; see
        :func:`_step_ms`), ``step_scenario``, ``step_cycles``, ``load_average`` (1-minute,
        at the end), ``render_backend``, ``render_kernel_isa`` (``"avx2"``, ``"default"``,
        or ``None`` without the C kernel), ``render_malloc_tuned`` (whether glibc's malloc
        keeps freed memory for reuse: see ``focusnav.sim.render._malloc``),
        ``render_goal_ms`` and ``step_goal_ms`` (the goals, :data:`RENDER_GOAL_MS` and
        :data:`STEP_GOAL_MS`), ``render_goal_met`` (both met),
        ``render_error_rms`` (largest over the cameras, on [0, 1] radiance, 32x48 crops
        across the near box's outline),
        ``render_error_sharpness`` (largest relative SAD difference of those crops),
        ``render_reference_samples``.
    """
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)  # the goal is for one core
    try:
        rig = Rig()
        scene = bench_scene()
        # every repeat renders the same view: reuse_static would time only the noise
        fast = Renderer(rig, threads=1, reuse_static=False)
        slow = Renderer(rig, defocus="reference_layered", threads=1, reuse_static=False)
        threaded = Renderer(rig, reuse_static=False)  # one thread per camera, up to the cores
        reps = 3 if quick else 11
        fast_ms, fast_wall = _median_ms(
            lambda: fast.render(scene, (0, 0, 0), rng=np.random.default_rng(0)), reps
        )
        _, threaded_wall = _median_ms(
            lambda: threaded.render(scene, (0, 0, 0), rng=np.random.default_rng(0)), reps
        )
        slow_ms, _ = _median_ms(
            lambda: slow.render(scene, (0, 0, 0), rng=np.random.default_rng(0)), max(reps // 2, 2)
        )
        step_ms, step_cycles = _step_ms(DEFAULT_SCENARIO, quick)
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
        "render_wall_ms": round(fast_wall, 2),
        "render_threads": threaded.threads,
        "render_threaded_wall_ms": round(threaded_wall, 2),
        "step_ms": round(step_ms, 2),
        "step_scenario": DEFAULT_SCENARIO,
        "step_cycles": step_cycles,
        "load_average": round(os.getloadavg()[0], 2),
        "render_backend": fast.backend,
        "render_kernel_isa": _fast.isa(),
        "render_malloc_tuned": _malloc.keep_freed_memory(),
        "render_goal_ms": RENDER_GOAL_MS,
        "step_goal_ms": STEP_GOAL_MS,
        "render_goal_met": bool(fast_ms <= RENDER_GOAL_MS and step_ms <= STEP_GOAL_MS),
        "render_error_rms": round(max(rms), 5),
        "render_error_sharpness": round(max(sharp), 4),
        "render_reference_samples": samples,
    }
