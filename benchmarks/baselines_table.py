"""Sensor baselines on every shipped scenario: the README's table, from real runs.

Runs ``focusnav.sim.run.simulate`` for each scenario and each sensor (``dff``, ``ideal``,
``sonar``; the same controller in all three) and prints a Markdown table of static
collisions, falls, human contacts per hour and mean speed, plus the full JSON.

    python benchmarks/baselines_table.py --duration 120 --sensors ideal,sonar
    python benchmarks/baselines_table.py --duration 30 --sensors dff --set rig.width_px=320 \\
        --set rig.height_px=240 --json out.json

``dff`` renders three defocused cameras per cycle and is by far the slowest. ``--reuse``
takes cells from runs already made instead of running them again (the simulator is
deterministic: the same scenario, seed, sensor and duration give the same metrics):

    python benchmarks/baselines_table.py --duration 600 --sensors dff \
        --reuse repro --reuse runs/empty-floor.json --json baselines-dff.json

A reused source is a sweep or ``focusnav reproduce`` directory (its episodes of the
default episode function whose parameters are exactly the ``--set`` overrides, none
without ``--set``) or the output of ``focusnav sim --json`` / a ``metrics.json`` (which does
not record ``--set``: used only without it). A cell is taken when the scenario, seed,
sensor, simulated time and camera resolution match, and the frames model
(``focusnav.sim.FRAMES_MODEL``: runs of another simulator are not taken); the rest are
run. For example, the
Memorial Court episode of a reproduction with a crowd of 20::

    python benchmarks/baselines_table.py --duration 600 --sensors dff \
        --scenarios memorial-court --set 'world.crowds[0].count=20' --reuse repro
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

#: scenario, seed, sensor, simulated seconds, camera (width, height) px
Cell = tuple[str, int, str, float, tuple[int, int]]


def _reused(paths: list[str], overrides: dict[str, Any]) -> dict[Cell, tuple[dict[str, Any], str]]:
    """Metrics of finished runs made with exactly ``overrides``, and where each came from."""
    from focusnav._util import InputError

    found: dict[Cell, tuple[dict[str, Any], str]] = {}
    skipped: dict[Any, int] = {}

    from focusnav.sim import FRAMES_MODEL, stored_frames_model

    def add(m: dict[str, Any], origin: str) -> None:
        w, h = (int(v) for v in m.get("render_size_px") or (640, 480))
        key = (str(m["scenario"]), int(m["seed"]), str(m.get("sensor", "dff")),
               float(m["simulated_time_s"]), (w, h))  # fmt: skip
        model = stored_frames_model(m.get("frames_model"))  # recorded since model 2
        if model != FRAMES_MODEL:  # another renderer, robot or people: not today's runs
            skipped[model] = skipped.get(model, 0) + 1
            return
        found.setdefault(key, (m, origin))

    for raw in paths:
        path = Path(raw)
        if path.is_dir():
            from focusnav.sweep import load_results
            from focusnav.sweep._spec import DEFAULT_EPISODE_FN

            df = load_results(path)
            same = df["params_json"].map(lambda t: (json.loads(t) if t else {}) == overrides)
            plain = df[(df["status"] == "ok") & (df["fn"] == DEFAULT_EPISODE_FN) & same]
            for row in plain.itertuples():
                m = json.loads(str(row.metrics_json))
                if math.isclose(float(m["simulated_time_s"]), float(str(row.duration_s))):
                    add(m, f"{path} (episode {row.key})")
        elif path.is_file():
            if overrides:
                raise InputError(
                    f"--reuse {raw}: a metrics JSON does not record --set; with --set, reuse "
                    "only sweep directories"
                )
            try:
                m = json.loads(path.read_text())
            except (OSError, ValueError) as exc:
                raise InputError(f"--reuse {raw}: not a readable metrics JSON ({exc})") from None
            if not isinstance(m, dict) or not {"scenario", "seed", "simulated_time_s"} <= set(m):
                raise InputError(f"--reuse {raw}: expected the metrics of a focusnav sim run")
            add(m, str(path))
        else:
            raise InputError(f"--reuse {raw}: no such file or directory")
        for model, n in sorted(skipped.items(), key=str):
            print(
                f"--reuse {raw}: {n} run(s) of frames model {model} not reused (today's is "
                f"{FRAMES_MODEL}: focusnav.sim.FRAMES_MODEL)",
                file=sys.stderr,
            )
        skipped.clear()
    return found


def main(argv: list[str] | None = None) -> int:
    from focusnav.cli.sim import parse_overrides
    from focusnav.sim.run import simulate
    from focusnav.sim.scenarios import list_scenarios, load_scenario

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=120.0, help="simulated seconds per run")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--sensors", default="dff,ideal,sonar")
    p.add_argument("--scenarios", default=None, help="comma-separated (default: all shipped)")
    p.add_argument("--set", action="append", default=[], dest="overrides", metavar="KEY=VALUE")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the metrics here")
    p.add_argument(
        "--reuse",
        action="append",
        default=[],
        metavar="PATH",
        help="a sweep directory or a focusnav sim metrics JSON to take cells from (repeatable)",
    )
    args = p.parse_args(argv)
    names = args.scenarios.split(",") if args.scenarios else [s["name"] for s in list_scenarios()]
    sensors = args.sensors.split(",")
    overrides = parse_overrides(args.overrides)
    from focusnav._util import FocusnavError

    results: dict[str, dict[str, Any]] = {}
    try:
        reused = _reused(args.reuse, overrides)
    except FocusnavError as exc:
        print(f"baselines_table: error: {exc}", file=sys.stderr)
        return 2
    origins: dict[str, dict[str, str]] = {}
    for name in names:
        results[name] = {}
        for sensor in sensors:
            sc = load_scenario(name, overrides=overrides)
            size = (sc.rig.width_px, sc.rig.height_px)
            cell = (name, args.seed, sensor, float(args.duration), size)
            if cell in reused:
                results[name][sensor], origin = reused[cell]
                origins.setdefault(name, {})[sensor] = origin
                print(f"{name} {sensor}: reused from {origin}", file=sys.stderr)
                continue
            t0 = time.perf_counter()
            m = simulate(
                sc,
                duration_s=args.duration,
                seed=args.seed,
                sensor=sensor,
                snapshots=0,
                movie_frames=0,
            ).metrics
            results[name][sensor] = m
            print(f"{name} {sensor}: {time.perf_counter() - t0:.0f} s wall", file=sys.stderr)
    head = (
        "| scenario | "
        + " | ".join(f"{s}: collisions / falls / contacts per h / speed m/s" for s in sensors)
        + " |"
    )
    print(head)
    print("|---|" + "---|" * len(sensors))
    for name in names:
        cells = []
        for s in sensors:
            m = results[name][s]
            cells.append(
                f"{m['static_collisions']} / {m['falls']} / {m['human_contacts_per_h']:.0f} / "
                f"{m['mean_speed_m_s']:.3f}"
            )
        print(f"| {name} | " + " | ".join(cells) + " |")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(
                {
                    "duration_s": args.duration,
                    "seed": args.seed,
                    "overrides": overrides,
                    "reused_from": origins,
                    "results": results,
                },
                fh,
                indent=2,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
