"""Benchmark: the three-camera 640x480 render (``focusnav.sim.render.Renderer``).

Medians of CPU time on one thread of the fast renderer against the straightforward layered
OpenCV version (``reference_layered``) timed in the same process, the CPU time of one
closed-loop simulator cycle (``step_ms``: render, pipeline step, physics), and the fast
renderer's error against the aperture-sampled reference renderer at occlusion outlines
(RMS on [0, 1] radiance and relative sharpness).

Usage::

    python benchmarks/bench_render.py [--quick] [--out FILE.json]

The same numbers come from ``focusnav bench --json``. Goals: ``render_ms <= 40``,
``step_ms <= 60``. CPU time sees through other processes' load better than wall time (both
are reported, with the load average), but a loaded machine still inflates it (shared
caches); the ratio is the robust figure.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from focusnav.sim.render._bench import render_bench


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer repetitions")
    p.add_argument("--out", type=Path, help="also write the JSON to this file")
    args = p.parse_args(argv)
    text = json.dumps(render_bench(quick=args.quick), indent=2)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
