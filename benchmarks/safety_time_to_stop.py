"""Time to stop per injected fault kind, measured in the closed-loop simulator.

Each fault kind is injected once into ``focusnav sim``'s loop (the renderer, perception, the
paper's controller and the safety monitor, exactly as ``focusnav sim --fault`` runs them) on
the ``empty-floor`` scenario, and the fault report says whether the monitor detected it, by
which guard, and how long after the fault began the safe command first stopped the robot
(``time_to_stop_s``; the robot itself actuates one control cycle, 0.25 s, later).

Usage::

    python benchmarks/safety_time_to_stop.py [--width 320 --height 240] [--at 5]
        [--duration 12] [--seed 0] [--json OUT.json]

Prints a Markdown table and writes JSON (default ``safety_time_to_stop.json`` in the
current directory).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

FAULTS = {
    "dead": "dead:camera=1",
    "stale": "stale:camera=1",
    "freeze": "freeze:camera=1",
    "black": "black:camera=1",
    "saturate": "saturate:camera=1",
    "obstruct": "obstruct:camera=1",
    "gain": "gain:camera=1",
    "defocus (at start)": "defocus:camera=1:focus_m=2.5",
    "defocus (mid-run)": "defocus:camera=1:focus_m=2.5",
    "desync": "desync:camera=1",
    "nan": "nan:camera=1",
    "drop": "drop:p=1:for=2",
    "delay": "delay:s=0.5",
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--at", type=float, default=5.0, help="fault onset (s)")
    ap.add_argument("--duration", type=float, default=12.0, help="simulated seconds per run")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=Path("safety_time_to_stop.json"))
    ap.add_argument("--only", action="append", default=[], help="run only these rows")
    args = ap.parse_args(argv)

    from focusnav.sim.run import simulate

    sets = {"rig.width_px": args.width, "rig.height_px": args.height}
    rows = []
    for name, spec in FAULTS.items():
        if args.only and name not in args.only:
            continue
        at = 0.0 if "at start" in name else args.at
        full = f"{spec}:at={at:g}"
        t0 = time.perf_counter()
        # a mid-run drift is only caught by the persistent-anomaly check (floor_anomaly_s)
        dur = max(args.duration, at + 18.0) if "mid-run" in name else args.duration
        res = simulate(
            "empty-floor",
            duration_s=dur,
            seed=args.seed,
            overrides=sets,
            faults=[full],
            movie_frames=0,
            snapshots=0,
        )
        m = res.metrics
        (rep,) = m["faults"]
        rows.append(
            {
                "fault": name,
                "spec": full,
                **{k: rep[k] for k in ("detected", "detector", "time_to_stop_s", "latched")},
                "hold_stop_fraction": round(m["hold_stop_fraction"], 4),
                "wall_s": round(time.perf_counter() - t0, 1),
            }
        )
        print(f"{name}: {rows[-1]}", file=sys.stderr)
    print("| fault | spec | detected by | time to stop (s) | latched |")
    print("|---|---|---|---|---|")
    for r in rows:
        tts = "never" if r["time_to_stop_s"] is None else f"{r['time_to_stop_s']:.2f}"
        det = r["detector"] if r["detected"] else "not detected"
        print(f"| {r['fault']} | `{r['spec']}` | {det} | {tts} | {r['latched']} |")
    out = {
        "scenario": "empty-floor",
        "size_px": [args.width, args.height],
        "seed": args.seed,
        "cycle_s": 0.25,
        "rows": rows,
    }
    args.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
