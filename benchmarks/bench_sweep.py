"""Parallel speed-up of ``focusnav sweep``: the same episodes on 1 and on N Dask workers.

Usage (from the repository root)::

    python benchmarks/bench_sweep.py                      # real sim episodes
    python benchmarks/bench_sweep.py --synthetic          # CPU-bound stand-in episodes
    python benchmarks/bench_sweep.py --episodes 8 --duration 10 --workers 2 --json out.json

Each configuration runs in a fresh result directory (nothing skipped), cluster start-up
included; the 1-worker run is the reference in the same process. Reports wall times,
the speed-up and the load average before each run (the machine must be otherwise quiet
for the figure to mean anything). Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from focusnav.sweep import SweepSpec, load_results, run_sweep


def _spec(args: argparse.Namespace) -> SweepSpec:
    if args.synthetic:
        return SweepSpec(
            ["empty-floor"],
            range(args.episodes),
            args.duration,
            {"synthetic.work_s": [args.work_s]},
            fn="focusnav.sweep.episodes:synthetic_episode",
        )
    from focusnav.sweep import parse_set

    return SweepSpec([args.scenario], range(args.episodes), args.duration, parse_set(args.set))


def _run(spec: SweepSpec, workers: int) -> dict[str, float]:
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as d:
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        summary = run_sweep(spec, out=Path(d), workers=workers, progress=False)
        wall = time.perf_counter() - t0
        df = load_results(d)
        if summary.failed:
            errs = df[df["status"] != "ok"]["error"].tolist()
            raise SystemExit(f"bench_sweep: {summary.failed} episode(s) failed: {errs[:3]}")
        per_ep = df["wall_time_s"].astype(float).tolist()
    return {
        "workers": workers,
        "wall_s": wall,
        "episode_wall_median_s": statistics.median(per_ep),
        "episode_wall_sum_s": sum(per_ep),
        "loadavg_1min_before": load,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--episodes", type=int, default=4)
    p.add_argument("--duration", type=float, default=5.0, help="simulated s per episode")
    p.add_argument("--scenario", default="empty-floor")
    p.add_argument("--workers", type=int, default=2, help="the parallel configuration")
    p.add_argument("--synthetic", action="store_true", help="CPU-bound stand-in episodes")
    p.add_argument("--work-s", type=float, default=2.0, help="CPU seconds per synthetic episode")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="sim override")
    p.add_argument("--json", type=Path, help="also write the result here")
    args = p.parse_args(argv)
    spec = _spec(args)
    ref = _run(spec, 1)
    par = _run(spec, args.workers)
    result = {
        "benchmark": "sweep_parallel_speedup",
        "episode_fn": spec.fn,
        "scenario": spec.scenarios[0],
        "episodes": len(spec),
        "duration_s": spec.duration_s,
        "cpu_count": os.cpu_count(),
        "reference": ref,
        "parallel": par,
        "speedup": ref["wall_s"] / par["wall_s"],
        "ideal_speedup": float(min(args.workers, len(spec), os.cpu_count() or 1)),
        "command": "python benchmarks/bench_sweep.py "
        + " ".join(sys.argv[1:] if argv is None else argv),
    }
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
