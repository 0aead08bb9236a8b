"""Benchmark: the defocus of an earlier commit against today's, in one process.

For a change to the layered defocus (``src/focusnav/sim/render/_defocus.py`` and the C
kernel it calls) that must keep every frame the same: load the earlier ``_defocus.py`` as a
module of its own, with its own build of the kernel, beside the installed one, and render
frames with each in turn, alternating (the renderer's defocus is switched between them;
the ray casts and the sensor stay today's). It prints the median time of each, their
ratio, and whether every frame was the same bit for bit. Alternating in one process
cancels most of the drift of a shared machine, which moves whole runs by 10 % or more;
run it more than once for two threads' wall time, which moves most.

Usage::

    git show REV:src/focusnav/sim/render/_defocus.py > /tmp/before_defocus.py
    git show REV:src/focusnav/sim/render/_ckernel.c > /tmp/before.c
    gcc -O3 -std=c99 -fno-math-errno -fno-trapping-math -fPIC -shared \\
        $(python3-config --includes) -I$(python -c "import numpy; print(numpy.get_include())") \\
        /tmp/before.c -o /tmp/before.so
    python benchmarks/bench_defocus_ab.py /tmp/before_defocus.py /tmp/before.so \\
        [--scene bench|SCENARIO] [--rounds N] [--threads N] [--wall]

``--scene bench`` (default) is the scene of ``focusnav bench``; a scenario name renders that
scenario's start view (no people). CPU time of the process by default, ``--wall`` for wall
time (with ``--threads 2``, say).
"""

from __future__ import annotations

import argparse
import importlib.util
import itertools
import json
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import cv2
import numpy as np

from focusnav.rig import Rig
from focusnav.sim.render import _renderer
from focusnav.sim.render._bench import bench_scene

_loaded = itertools.count()


def load_kernel(path: Path) -> ModuleType:
    """A copy of the C kernel from ``path``: ``bench_kernel_ab.load_kernel`` (beside this
    script), each copy under a name of its own."""
    here = Path(__file__).resolve().with_name("bench_kernel_ab.py")
    spec = importlib.util.spec_from_file_location("_bench_defocus_ab_kernel_ab", here)
    if spec is None or spec.loader is None:
        raise ImportError(f"{here}: cannot be loaded")
    helper = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(helper)
    kernel: ModuleType = helper.load_kernel(path)
    return kernel


def load_defocus(source: Path, kernel: ModuleType) -> ModuleType:
    """The defocus module in ``source`` (a ``_defocus.py``), run with ``kernel``."""
    if not source.is_file():
        raise FileNotFoundError(f"{source}: no such defocus module")
    name = f"_bench_defocus_ab_{next(_loaded)}"
    spec = importlib.util.spec_from_file_location(name, str(source))
    if spec is None or spec.loader is None:
        raise ImportError(f"{source}: not a loadable Python module")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # dataclasses look their module up while it runs
    try:
        spec.loader.exec_module(mod)
    finally:
        sys.modules.pop(name, None)
    if not callable(getattr(mod, "defocus", None)):
        raise ImportError(f"{source}: has no defocus() (not a _defocus.py?)")
    mod._ck = kernel
    return mod


def _frame(scene: str, threads: int) -> Callable[[], Any]:
    if scene == "bench":
        r = _renderer.Renderer(Rig(), threads=threads, reuse_static=False)
        s = bench_scene()
        return lambda: r.render(s, (0.0, 0.0, 0.0), rng=np.random.default_rng(0))
    from focusnav.sim.run import _build_renderer
    from focusnav.sim.scenarios import load_scenario

    sc = load_scenario(scene)
    r = _build_renderer(sc)
    r.threads, r.reuse_static = threads, False
    world = sc.world.scene([])
    pose = sc.world.start
    base_z = sc.world.floor_height(pose[0], pose[1])
    return lambda: r.render(world, pose=pose, rng=np.random.default_rng(0), base_z=base_z)


def compare(
    before: ModuleType, scene: str, rounds: int, threads: int, wall: bool
) -> dict[str, Any]:
    """Median ms of frames with ``before``'s defocus and with today's, alternating."""
    clock = time.perf_counter if wall else time.process_time
    today = _renderer._DEFOCUS["fast"]
    fns = (before.defocus, today)
    job = _frame(scene, threads)
    times: tuple[list[float], list[float]] = ([], [])
    ref: np.ndarray | None = None
    same = True
    try:
        for k in range(2 * rounds + 2):  # the first two warm up (atlas, kernel caches)
            side = (k // 2 + k) % 2  # before, after, after, before, ...
            _renderer._DEFOCUS["fast"] = fns[side]
            t0 = clock()
            res = job()
            dt = (clock() - t0) * 1e3
            bits = np.ascontiguousarray(res.blurred).view(np.uint32)
            if ref is None:
                ref = bits.copy()
            same = same and bool(np.array_equal(ref, bits))
            if k >= 2:
                times[side].append(dt)
    finally:  # today's defocus back
        _renderer._DEFOCUS["fast"] = today
    a, b = (statistics.median(t) for t in times)
    return {
        "scene": scene,
        "rounds": rounds,
        "threads": threads,
        "clock": "wall" if wall else "cpu",
        "before_ms": round(a, 2),
        "after_ms": round(b, 2),
        "after_over_before": round(b / a, 3),
        "same_output": same,
        "load_average": round(os.getloadavg()[0], 2),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("defocus", type=Path, help="the earlier _defocus.py")
    p.add_argument("kernel", type=Path, help="its build of the C kernel (.so)")
    p.add_argument("--scene", default="bench", help="bench (default) or a scenario name")
    p.add_argument("--rounds", type=int, default=10, help="frames with each (default 10)")
    p.add_argument("--threads", type=int, default=1, help="render threads (default 1)")
    p.add_argument("--wall", action="store_true", help="time wall clock, not CPU")
    args = p.parse_args(argv)
    if args.rounds < 1:
        p.error(f"--rounds: expected a positive integer, got {args.rounds}")
    if args.threads < 1:
        p.error(f"--threads: expected a positive integer, got {args.threads}")
    try:
        before = load_defocus(args.defocus, load_kernel(args.kernel))
    except (OSError, ImportError) as exc:
        print(f"bench_defocus_ab: {exc}", file=sys.stderr)
        return 2
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)  # the renderer's threads only
    try:
        out = compare(before, args.scene, args.rounds, args.threads, args.wall)
    except Exception as exc:  # a bad scenario name, an older module that no longer fits
        print(f"bench_defocus_ab: {exc}", file=sys.stderr)
        return 2
    finally:
        cv2.setNumThreads(threads)
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
