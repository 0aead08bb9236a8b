"""Sensor baselines on every shipped scenario: the README's table, from real runs.

Runs ``focusnav.sim.run.simulate`` for each scenario and each sensor (``dff``, ``ideal``,
``sonar``; the same controller in all three) and prints a Markdown table of static
collisions, falls, human contacts per hour and mean speed, plus the full JSON.

    python benchmarks/baselines_table.py --duration 120 --sensors ideal,sonar
    python benchmarks/baselines_table.py --duration 30 --sensors dff --set rig.width_px=320 \\
        --set rig.height_px=240 --json out.json

``dff`` renders three defocused cameras per cycle and is by far the slowest.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any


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
    args = p.parse_args(argv)
    names = args.scenarios.split(",") if args.scenarios else [s["name"] for s in list_scenarios()]
    sensors = args.sensors.split(",")
    overrides = parse_overrides(args.overrides)
    results: dict[str, dict[str, Any]] = {}
    for name in names:
        results[name] = {}
        for sensor in sensors:
            sc = load_scenario(name, overrides=overrides)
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
                    "results": results,
                },
                fh,
                indent=2,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
