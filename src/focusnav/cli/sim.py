"""``focusnav sim``: run a scenario in closed loop and write its report."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import shutil
import signal
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from focusnav._util import ConfigError, FocusnavError

HELP = "run a simulated scenario in closed loop at 4 Hz and write its report (the main job)"

DESCRIPTION = """\
Render the scenario's world through the three defocused cameras, compute the depth map
with focusnav.depth_map, drive the Nomad 150 with the paper's controller behind the safety
monitor, and measure what happens (collisions, contacts, falls, dropoff approaches and
detections, doorway passes, clearance...). Without a SCENARIO it runs empty-floor.

The report folder gets metrics.json, topdown.png (path and events), strip.png (camera
images and depth maps at a few moments) and run.gif.

Exit code: 0 no collision, contact or fall; 1 the robot collided, touched a person or
fell; 2 bad input; 130 interrupted (Ctrl-C: the report covers the part that ran)."""

EPILOG = """\
examples:
  focusnav sim
  focusnav sim doorway --duration 60 --seed 3
  focusnav sim memorial-court --set rig.height=0.70 --set rig.pitch=30 --json
  focusnav sim hallway-lounge --set world.obstacles[9].enabled=true
  focusnav sim my-world.toml --out runs/mine
  focusnav scenarios          # the shipped scenarios"""


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "sim",
        help=HELP,
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "scenario",
        nargs="?",
        default=None,
        metavar="SCENARIO",
        help="shipped scenario name or a .toml or .yaml scenario file (default: empty-floor)",
    )
    p.add_argument(
        "--duration",
        type=float,
        metavar="SECONDS",
        help="simulated seconds (default: the scenario's duration_s)",
    )
    p.add_argument("--seed", type=int, default=0, metavar="N", help="episode seed (default 0)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        dest="overrides",
        help="override a rig/robot/sensor/world/safety/controller/render parameter (repeatable), "
        "e.g. rig.height_m=0.70, robot.max_speed_m_s=0.2, world.illuminance=0.5",
    )
    p.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="SPEC",
        help="inject a fault (repeatable), e.g. black:camera=1:at=5 (see focusnav.sim.faults)",
    )
    p.add_argument(
        "--out", metavar="DIR", help="report folder (default: ./focusnav-out/<scenario>-<seed>/)"
    )
    p.add_argument("--no-movie", action="store_true", help="skip the animated GIF")
    p.add_argument(
        "--sensor",
        default="dff",
        metavar="dff|ideal|sonar",
        help="what the controller reads: depth from focus (default) or a baseline "
        "(ideal coarse depth, the Nomad's sonar ring); see focusnav.sim.sensors",
    )
    p.add_argument(
        "--goal",
        default=None,
        metavar="X,Y",
        help="goal-seeking mode: drive to (X, Y) m, avoiding with the paper's law",
    )
    p.add_argument(
        "--bag",
        metavar="OUT",
        help="also record the run as a rosbag2 MCAP bag OUT (cameras, depth map, "
        "/cmd_vel, /odom, /tf; opens in Foxglove)",
    )
    p.add_argument("--json", action="store_true", help="print the metrics object on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """``["rig.height_m=0.7", ...]`` -> ``{"rig.height_m": 0.7}`` (values parsed as TOML)."""
    from focusnav.sim.scenarios import parse_value

    out: dict[str, Any] = {}
    for item in items:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. rig.height_m=0.70")
        out[key.strip()] = parse_value(value.strip())
    return out


@contextlib.contextmanager
def _signals_held() -> Iterator[list[bool]]:
    """Note Ctrl-C and SIGTERM in the yielded list instead of acting on them while the
    block runs (on the main thread, where Python runs its signal handlers)."""
    came: list[bool] = []
    if threading.current_thread() is not threading.main_thread():
        yield came
        return
    previous = {
        s: signal.signal(s, lambda signum, frame: came.append(True))
        for s in (signal.SIGINT, signal.SIGTERM)
    }
    try:
        yield came
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _remove_empty(made: list[Path]) -> None:
    """Remove the folders this run made (deepest first), as long as they are empty."""
    for d in made:
        try:
            d.rmdir()
        except OSError:
            break


def _seconds(t: float) -> str:
    """Seconds for the summary line: up to two decimals below 10 s (``0.5 s``, ``0.25 s``),
    whole above."""
    return f"{t:.2f}".rstrip("0").rstrip(".") if t < 10 else f"{t:.0f}"


def run(args: argparse.Namespace) -> int:
    from focusnav.sim.report import REPORT_FILES, prepare_out_dir, write_report
    from focusnav.sim.run import simulate
    from focusnav.sim.scenarios import DEFAULT_SCENARIO, check_duration, load_scenario

    if args.duration is not None:
        check_duration(args.duration, "--duration")
    if args.seed < 0:
        raise ConfigError(f"--seed: expected an integer >= 0, got {args.seed}")
    scenario = load_scenario(
        args.scenario or DEFAULT_SCENARIO, overrides=parse_overrides(args.overrides), what="--set"
    )
    out = Path(args.out) if args.out else Path("focusnav-out") / f"{scenario.name}-{args.seed}"
    kw: dict[str, Any] = {}
    if args.fault:
        kw["faults"] = list(args.fault)
    if args.goal is not None:
        try:
            gx, gy = (float(v) for v in args.goal.split(","))
        except ValueError:
            raise ConfigError(f"--goal: expected X,Y in metres, got {args.goal!r}") from None
        if not math.isfinite(scenario.world.floor_height(gx, gy)):
            raise ConfigError(
                f"--goal {args.goal}: ({gx:g}, {gy:g}) is not over any floor of "
                f"{scenario.name} (bounds {list(scenario.world.bounds)})"
            )
        kw["goal"] = (gx, gy)
    # a folder that cannot take the report fails now, not after the run
    made = [d for d in (out, *out.parents) if not d.exists()]  # what this run creates
    prepare_out_dir(out, REPORT_FILES, label="--out" if args.out else "report folder")
    recorder = None
    if args.bag:
        from focusnav.io.bags import SimBagRecorder

        try:
            recorder = kw["recorder"] = SimBagRecorder(args.bag).open()  # fails if OUT exists
        except FocusnavError:
            _remove_empty(made)  # the report folder this run made is left empty: remove it
            raise
    # SIGTERM, as Ctrl-C, keeps the run so far (focusnav.cli.main makes it a KeyboardInterrupt)
    try:
        result = simulate(
            scenario,
            duration_s=args.duration,
            seed=args.seed,
            progress=not args.quiet,
            movie_frames=0 if args.no_movie else 120,
            interruptible=True,
            sensor=args.sensor,
            **kw,
        )
    except FocusnavError:
        # bad input found by the simulator before its first cycle: leave nothing behind that
        # this run made (the empty report folder, an empty bag)
        if recorder is not None:
            recorder.close()
            if recorder.cycles == 0:
                shutil.rmtree(args.bag, ignore_errors=True)
            recorder = None
        _remove_empty(made)
        raise
    finally:
        if recorder is not None:
            recorder.close()
            print(f"bag: {args.bag}/ ({recorder.cycles} cycles)", file=sys.stderr)
    files: dict[str, Path] = {}
    write_error: OSError | None = None
    # a report half written would mix this run's files with another's: signals wait
    with _signals_held() as stopped:
        try:
            files = write_report(result, out, movie=not args.no_movie)
        except OSError as exc:  # the folder changed under the run: keep the metrics anyway
            write_error = exc
    m = result.metrics
    if args.json:
        print(json.dumps(m, indent=2))
    else:
        print(
            f"{m['scenario']} seed {m['seed']}: {_seconds(m['simulated_time_s'])} s simulated "
            f"in {_seconds(m['wall_time_s'])} s, {m['distance_m']:.1f} m at "
            f"{m['mean_speed_m_s']:.3f} m/s; "
            f"{m['static_collisions']} static collisions, {m['human_contacts']} human contacts, "
            f"{m['falls']} falls; dropoffs {m['dropoff_detections']}/{m['dropoff_approaches']} "
            f"detected, {m['false_dropoff_stops']} false stops; "
            f"{m['doorway_passes']} doorway passes"
        )
    if write_error is not None:
        print(
            f"focusnav: error: --out {str(out)!r}: could not write the report "
            f"({write_error.strerror or write_error}"
            f"{': ' + str(write_error.filename) if write_error.filename else ''}); "
            "the metrics above are the run's",
            file=sys.stderr,
        )
        return 2
    print(
        f"report: {files['metrics'].parent}/ ({', '.join(p.name for p in files.values())})",
        file=sys.stderr,
    )
    if stopped and m.get("end_reason") != "interrupted":
        print(
            "focusnav: interrupted while the report was written; the run and its report are "
            "complete",
            file=sys.stderr,
        )
        return 130
    if m.get("end_reason") == "interrupted":
        print(
            f"focusnav: interrupted after {_seconds(m['simulated_time_s'])} s simulated; the "
            "report covers that part",
            file=sys.stderr,
        )
        return 130
    unsafe = m["static_collisions"] + m["human_contacts"] + m["falls"]
    return 1 if unsafe else 0
