"""Benchmark: two builds of the renderer's C kernel against each other, in one process.

For a change to ``src/focusnav/sim/render/_ckernel.c`` that must keep every frame the same:
build the kernel before and after the change into two files, then load both here (as two
copies of ``focusnav.sim.render._ckernel``, each under a name of its own) and render the
benchmark scene of ``focusnav bench`` with each, alternating, on one thread. It prints the
median time of each and their ratio, whether the two gave the same arrays bit for bit (a
SHA-256 of every output), and which instruction set each ran. Alternating in one process
cancels most of the drift of a shared machine, which moves whole runs by 10 % or more.

Usage::

    python benchmarks/bench_kernel_ab.py BEFORE.so AFTER.so [--what cast|render] [--rounds N]

``--what cast`` (default) times the three cameras' ray casting and texturing
(``Renderer.cast``, the margins included); ``render`` times whole frames (casts, defocus,
sensor). A kernel built outside ``pip`` needs the flags of ``setup.py``, e.g.::

    gcc -O3 -std=c99 -fno-math-errno -fno-trapping-math -fPIC -shared \\
        $(python3-config --includes) -I$(python -c "import numpy; print(numpy.get_include())") \\
        src/focusnav/sim/render/_ckernel.c -o /tmp/after.so

On x86-64 Linux a build carries an AVX2 version of its loops beside the baseline one and
runs the AVX2 one where the CPU has it; add ``-DFOCUSNAV_NO_CLONES`` for a baseline-only
build (``isa()`` of the loaded kernel says which ran; the output's ``before_isa`` and
``after_isa``).
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.machinery
import importlib.util
import itertools
import json
import os
import statistics
import sys
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import cv2
import numpy as np

from focusnav.rig import Rig
from focusnav.sim.render import _defocus, _fast
from focusnav.sim.render._bench import bench_scene
from focusnav.sim.render._renderer import Renderer, pack_scene

_loaded = itertools.count()


def load_kernel(path: Path) -> ModuleType:
    """A copy of the C kernel from the shared library ``path``.

    Each copy is loaded under a name of its own (ending in ``._ckernel``, for the init
    function): CPython keeps a single-phase extension by file and name and, asked for the
    same name again, fills the module already in ``sys.modules`` under it, so two builds
    loaded under the renderer's name would both end up the one loaded last.
    """
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such kernel build")
    name = f"_bench_kernel_ab_{next(_loaded)}._ckernel"
    loader = importlib.machinery.ExtensionFileLoader(name, str(path))
    spec = importlib.util.spec_from_file_location(name, str(path), loader=loader)
    if spec is None:
        raise ImportError(f"{path}: not a loadable extension module")
    mod = importlib.util.module_from_spec(spec)
    loader.exec_module(mod)
    sys.modules.pop(name, None)
    return mod


def compare(before: ModuleType, after: ModuleType, what: str, rounds: int) -> dict[str, Any]:
    """Median ms of each kernel over ``rounds`` alternating runs, and whether they agree."""
    renderer = Renderer(Rig(), threads=1, reuse_static=False)
    scene = bench_scene()
    packed = pack_scene(scene)
    cams = renderer._margin_cameras((0.0, 0.0, 0.0), 0.0, renderer._focus(None))

    def use(mod: ModuleType) -> None:
        _fast._ck = mod
        _defocus._ck = mod

    def job() -> list[np.ndarray]:
        if what == "cast":
            return [a for cam in cams for a in renderer.cast(cam, packed)]
        res = renderer.render(scene, (0.0, 0.0, 0.0), rng=np.random.default_rng(0))
        return [res.images, res.blurred, res.depth, res.radiance]

    digests = []
    times: tuple[list[float], list[float]] = ([], [])
    imported = (_fast._ck, _defocus._ck)
    try:
        for mod in (before, after):
            use(mod)
            job()  # warm-up: texture atlas, kernel caches
            h = hashlib.sha256()
            for a in job():
                h.update(np.ascontiguousarray(a).tobytes())
            digests.append(h.hexdigest())
        for k in range(2 * rounds):
            use((before, after)[k % 2])
            t0 = time.perf_counter()
            job()
            times[k % 2].append((time.perf_counter() - t0) * 1e3)
    finally:  # the renderer's own kernel back
        _fast._ck, _defocus._ck = imported
    a, b = (statistics.median(t) for t in times)
    return {
        "what": what,
        "rounds": rounds,
        "before_ms": round(a, 2),
        "after_ms": round(b, 2),
        "after_over_before": round(b / a, 3),
        "same_output": digests[0] == digests[1],
        "before_isa": str(before.isa()),
        "after_isa": str(after.isa()),
        "load_average": round(os.getloadavg()[0], 2),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("before", type=Path, help="the kernel before the change (.so)")
    p.add_argument("after", type=Path, help="the kernel after the change (.so)")
    p.add_argument("--what", choices=("cast", "render"), default="cast", help="what is timed")
    p.add_argument("--rounds", type=int, default=10, help="runs of each (default 10)")
    args = p.parse_args(argv)
    if args.rounds < 1:
        p.error(f"--rounds: expected a positive integer, got {args.rounds}")
    try:
        before, after = load_kernel(args.before), load_kernel(args.after)
    except (OSError, ImportError) as exc:
        print(f"bench_kernel_ab: {exc}", file=sys.stderr)
        return 2
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        print(json.dumps(compare(before, after, args.what, args.rounds), indent=2))
    finally:
        cv2.setNumThreads(threads)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
