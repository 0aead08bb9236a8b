"""``focusnav bench``: timings of the hot paths against references run in the same process.

Each entry of :data:`BENCHMARKS` is a callable ``(quick: bool) -> dict``; ``run`` merges
their dicts into one JSON object (keys must not collide). To add a benchmark (e.g. the
renderer's), append a function to the list.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from typing import Any

__all__ = ["BENCHMARKS", "perception_bench", "register", "render_bench", "run"]


def perception_bench(quick: bool) -> dict[str, Any]:
    """``depth_map`` on 640x480x3 uint8 vs memcpy, NumPy and OpenCV (see perception._bench)."""
    from focusnav.perception._bench import perception_bench as bench

    return bench(quick=quick)


def render_bench(quick: bool) -> dict[str, Any]:
    """Three-camera 640x480 render vs the straightforward layered version (sim.render._bench)."""
    from focusnav.sim.render._bench import render_bench as bench

    return bench(quick=quick)


#: The benchmarks ``focusnav bench`` runs, in order.
BENCHMARKS: list[Callable[[bool], dict[str, Any]]] = [perception_bench, render_bench]


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "bench",
        help="time depth_map (and other hot paths) against same-process references",
        description=(
            "Median timings over many runs, with ratios against references measured in "
            "the same process: a memcpy of the same bytes, a plain NumPy implementation "
            "and an OpenCV composition. Run on an otherwise idle machine."
        ),
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="fewer repetitions: noisier medians (about 15 s on a 2-core machine)",
    )
    p.add_argument("--json", action="store_true", help="print the results as JSON on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    results: dict[str, Any] = {}
    for bench in BENCHMARKS:
        name = getattr(bench, "__name__", "benchmark")
        print(f"focusnav bench: running {name} ...", file=sys.stderr)
        out = bench(bool(args.quick))
        clash = set(out) & set(results)
        if clash:
            raise RuntimeError(f"benchmark {name} repeats keys {sorted(clash)}")
        results.update(out)
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        width = max(len(k) for k in results)
        for k, v in results.items():
            print(f"{k:<{width}}  {v}")
    return 0
