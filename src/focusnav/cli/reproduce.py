"""``focusnav reproduce``: the paper's six experiments at scale, and REPRODUCTION.md."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from typing import Any

from focusnav._util import ConfigError

HELP = "run the paper's experiments for H simulated hours and write REPRODUCTION.md"

DESCRIPTION = """\
Run the six experiments of the paper (lecture room, doorway, hallway + lounge, outdoor
arcade, Memorial Court, ring around the roses) for a total of H simulated hours, split over
seeded episodes, on Dask (the same machinery and result store as `focusnav sweep`, so an
interrupted run resumes), plus the sensitivity sweeps (floor pattern by camera height,
pitch and f-number; dropoff detection by rig; textureless floor; plain wall). Then write
DIR/REPRODUCTION.md: each claim of the paper with ours, a confidence interval and a
verdict; plots; every failure with the command that replays it; and, where we fall short,
the camera frames before the event. The report uses only the stored episodes made with
the requested --episode and --set (and says so in its header); --report-only and
--pictures-only read the stored results and need no --hours.

Exit code: 0 every claim reproduced (or inconclusive), 1 some claim not reproduced,
2 bad input."""


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "reproduce",
        help=HELP,
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--hours", type=float, metavar="H",
        help="total simulated hours (needed to run episodes; not with --report-only or "
        "--pictures-only, which use the stored results)",
    )  # fmt: skip
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N", help="LocalCluster processes")
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="existing Dask cluster")
    where.add_argument("--serial", action="store_true", help="run in this process, no Dask")
    p.add_argument(
        "--episode", type=float, default=600.0, metavar="SECONDS",
        help="simulated seconds per episode (default 600)",
    )  # fmt: skip
    p.add_argument("--no-sensitivity", action="store_true", help="skip the sensitivity sweeps")
    p.add_argument(
        "--dropoff-seeds", type=int, default=2, metavar="N",
        help="seeds per rig in the dropoff sensitivity sweep (default 2; 0 skips it)",
    )  # fmt: skip
    p.add_argument(
        "--dropoff-episode", type=float, default=300.0, metavar="SECONDS",
        help="episode length of the dropoff sensitivity sweep (default 300)",
    )  # fmt: skip
    p.add_argument(
        "--pictures", type=int, default=1, metavar="N",
        help="failures replayed and pictured per claim not reproduced (default 1; 0: none)",
    )  # fmt: skip
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE",
        help="simulator override for every episode (repeatable), e.g. rig.width_px=320",
    )  # fmt: skip
    p.add_argument("--episode-fn", metavar="MODULE:FUNCTION", help=argparse.SUPPRESS)
    only = p.add_mutually_exclusive_group()
    only.add_argument(
        "--report-only", action="store_true", help="rewrite the report from stored results"
    )
    only.add_argument(
        "--pictures-only", action="store_true",
        help="run no episodes: picture the stored failures not pictured yet, rewrite the report",
    )  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the verdicts as JSON on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from focusnav.sweep import DEFAULT_EPISODE_FN, parse_set
    from focusnav.sweep._reproduce import reproduce

    if args.hours is None and not (args.report_only or args.pictures_only):
        raise ConfigError(
            "reproduce: missing --hours H (needed to run episodes; --report-only and "
            "--pictures-only work from the stored results)"
        )
    if args.hours is not None and (args.report_only or args.pictures_only):
        flag = "--report-only" if args.report_only else "--pictures-only"
        print(
            f"focusnav reproduce: note: --hours is not used with {flag}: the report covers "
            "every stored episode of these settings",
            file=sys.stderr,
        )
    for name in ("dropoff_seeds", "pictures"):
        if getattr(args, name) < 0:
            raise ConfigError(
                f"--{name.replace('_', '-')}: expected >= 0, got {getattr(args, name)}"
            )
    overrides = {}
    for key, values in parse_set(args.set).items():
        if len(values) != 1:
            raise ConfigError(f"--set {key}: reproduce takes one value per key, got {values!r}")
        overrides[key] = values[0]
    if "duration_s" in overrides:
        raise ConfigError("--set duration_s: the episode length is --episode SECONDS")
    command = "focusnav " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:] else ""
    if "reproduce" not in command:
        command = ""
    summary = reproduce(
        args.hours,
        out=args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        serial=args.serial,
        episode_s=args.episode,
        sensitivity=not args.no_sensitivity,
        dropoff_seeds=args.dropoff_seeds,
        dropoff_episode_s=args.dropoff_episode,
        pictures=args.pictures,
        fn=args.episode_fn or DEFAULT_EPISODE_FN,
        progress=not args.no_progress,
        command=command,
        report_only=args.report_only,
        pictures_only=args.pictures_only,
        overrides=overrides,
    )
    verdicts = summary["verdicts"]
    if args.json:
        print(json.dumps(summary, indent=2, default=str))
    else:
        for v in verdicts:
            print(f"{v['verdict']:>15}  {v['experiment']}: {v['claim']}", file=sys.stderr)
        print(f"report: {summary['report']}", file=sys.stderr)
    return 1 if any(v["verdict"] == "NOT REPRODUCED" for v in verdicts) else 0
