"""``focusnav sweep``: scenario x seed x parameter sweeps on Dask distributed."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from focusnav._util import ConfigError

HELP = "run many simulated episodes in parallel (Dask), resumable"

DESCRIPTION = """\
Run the cartesian product scenario x seed x parameter values on Dask distributed (a
LocalCluster of --workers processes by default, or an existing cluster with --scheduler).
Each finished episode is written at once to DIR/results.parquet/ (one Parquet part file
per episode), so an interrupted sweep loses nothing and a rerun skips what is done.
A failing episode is recorded with its error and traceback; the others go on. A
misspelt scenario or parameter, or a bad value, stops the sweep before any episode runs.

The sweep can also come from a TOML file with the same content (scenarios, seeds,
duration_s, [set] table, optional episode_fn, out, workers); options given on the
command line override the file's.

Exit code: 0 all episodes ok, 1 some episode failed, 2 bad input, 130 interrupted (Ctrl-C or
SIGTERM: the finished episodes are kept; run the same sweep again to resume)."""

EPILOG = """\
examples:
  focusnav sweep --scenarios doorway,lecture-room --seeds 0-9 --duration 600 --out sw
  focusnav sweep --scenarios empty-floor --seeds 0 --duration 30 \\
      --set rig.height_m=0.70,0.82 --set rig.f_number=1.4,2.8 --out sw --workers 2
  focusnav sweep my-sweep.toml --scheduler tcp://10.0.0.5:8786"""


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "sweep",
        help=HELP,
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("file", nargs="?", metavar="FILE.toml", help="sweep file (optional)")
    p.add_argument("--scenarios", metavar="A,B", help="comma-separated scenario names")
    p.add_argument("--seeds", metavar="SEEDS", help="seeds, e.g. 0-9 or 0,3,5-7")
    p.add_argument(
        "--duration", type=float, metavar="SECONDS", help="simulated seconds per episode"
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=V1[,V2...]",
        help="parameter and its values (repeatable); tuples as [a,b,c]",
    )
    p.add_argument("--out", metavar="DIR", help="output directory (results.parquet inside)")
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers", type=int, metavar="N", help="LocalCluster worker processes (default: cores)"
    )
    where.add_argument(
        "--scheduler", metavar="tcp://HOST:PORT", help="use an existing Dask cluster"
    )
    where.add_argument(
        "--serial", action="store_true", help="run in this process, no Dask (debugging)"
    )
    p.add_argument(
        "--episode-fn",
        metavar="MODULE:FUNCTION",
        help="episode function (default: the simulator, focusnav.sweep.episodes:simulate_episode)",
    )
    p.add_argument("--retry-failed", action="store_true", help="run failed episodes again")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    p.set_defaults(func=run)


def _build_spec(args: argparse.Namespace) -> tuple[Any, dict[str, Any]]:
    from focusnav.sweep import (
        DEFAULT_EPISODE_FN,
        SweepSpec,
        load_sweep_file,
        parse_seeds,
        parse_set,
    )

    extra: dict[str, Any] = {}
    if args.file is not None:
        base, extra = load_sweep_file(args.file)
        scenarios: Any = list(base.scenarios)
        seeds: Any = list(base.seeds)
        duration: Any = base.duration_s
        params: dict[str, Any] = {k: list(v) for k, v in base.params}
        fn = base.fn
        label = base.label
    else:
        missing = [
            o
            for o, v in (
                ("--scenarios", args.scenarios),
                ("--seeds", args.seeds),
                ("--duration", args.duration),
            )
            if v is None
        ]
        if missing:
            raise ConfigError(
                f"sweep: missing {', '.join(missing)} (or give a sweep file FILE.toml)"
            )
        scenarios, seeds, duration, params, fn, label = None, None, None, {}, DEFAULT_EPISODE_FN, ""
    if args.scenarios is not None:
        scenarios = [s.strip() for s in args.scenarios.split(",") if s.strip()]
    if args.seeds is not None:
        seeds = parse_seeds(args.seeds)
    if args.duration is not None:
        duration = args.duration
    given = parse_set(args.set)
    if args.file is not None:
        # what the file still decides, for the simulator check's message (below)
        mine = (["scenarios"] if args.scenarios is None else []) + [
            k for k in params if k not in given
        ]
        if mine:
            extra["_from_file"] = f"sweep file {str(args.file)!r} gave {', '.join(mine)}"
    params.update(given)
    if args.episode_fn is not None:
        fn = args.episode_fn
    spec = SweepSpec(scenarios, seeds, duration, params, fn=fn, label=label)
    return spec, extra


def run(args: argparse.Namespace) -> int:
    from focusnav.sweep import load_results, run_sweep
    from focusnav.sweep._run import check_simulator_inputs

    spec, extra = _build_spec(args)
    if "_from_file" in extra:
        # run_sweep makes this check too (it is cheap); made here first, its error also
        # says which scenarios and parameters came from the file
        try:
            check_simulator_inputs(spec)
        except ConfigError as exc:
            raise ConfigError(f"{exc} ({extra['_from_file']})") from None
    out = args.out if args.out is not None else extra.get("out")
    if out is None:
        raise ConfigError("sweep: missing --out DIR (or 'out' in the sweep file)")
    workers = args.workers
    if workers is None and args.scheduler is None and not args.serial:
        workers = extra.get("workers")
    summary = run_sweep(
        spec,
        out=out,
        workers=workers,
        scheduler=args.scheduler,
        serial=args.serial,
        retry_failed=args.retry_failed,
        progress=not args.no_progress,
    )
    keys = {ep.key for ep in spec.episodes()}
    df = load_results(out, keys=keys)
    mine = df[df["key"].isin(keys)]
    failed = mine[mine["status"] != "ok"]
    failures = [
        {
            "key": r.key,
            "scenario": r.scenario,
            "seed": int(r.seed),
            "params": json.loads(r.params_json),
            "error": r.error,
        }
        for r in failed.itertuples()
    ]
    if args.json:
        print(json.dumps({**summary.as_dict(), "failures_in_store": failures}, indent=2))
    else:
        print(
            f"sweep: {summary.total} episodes ({summary.skipped} already done, {summary.ran} run: "
            f"{summary.ok} ok, {summary.failed} failed) in {summary.wall_time_s:.1f} s "
            f"-> {summary.out / 'results.parquet'}",
            file=sys.stderr,
        )
        for f in failures[:20]:
            print(
                f"  failed: {f['scenario']} seed={f['seed']}"
                + (f" {f['params']}" if f["params"] else "")
                + f": {f['error']}",
                file=sys.stderr,
            )
        if len(failures) > 20:
            print(f"  ... and {len(failures) - 20} more (see results.parquet)", file=sys.stderr)
    return 1 if failures else 0
