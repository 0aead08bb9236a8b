"""A/B: a scenario run in closed loop with each disocclusion-fill occlusion mode.

The renderer's default fill, ``fill_occlusion="summed"``, hides the fill's hidden surface
where the nearer layers' coverages add up to the pixel; ``"over"`` (the default until
2026-12-21, which the README's older tables were made with) lets it show through a near
surface that spans many layers (see the README, "The disocclusion fill"). This runs the
same scenario, seed and duration with each mode (the scenario's renderer otherwise: its
sensor model, all cameras) and prints one JSON object per mode with its metrics, the
frames' hash and the wall time.

Usage::

    python benchmarks/fill_occlusion_ab.py lecture-room [--seed 0] [--duration 600]
        [--modes over,summed] [--out FILE.jsonl]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from focusnav.sim.render._defocus import FILL_OCCLUSIONS
from focusnav.sim.run import simulate
from focusnav.sim.scenarios import load_scenario


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=None, help="seconds (scenario's default)")
    p.add_argument("--modes", default=",".join(FILL_OCCLUSIONS), help="comma-separated")
    p.add_argument("--out", type=Path, default=None, help="also append the lines to FILE")
    args = p.parse_args(argv)
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    bad = [m for m in modes if m not in FILL_OCCLUSIONS]
    if bad or not modes:
        p.error(f"--modes: expected some of {', '.join(FILL_OCCLUSIONS)}, got {args.modes!r}")
    for mode in modes:
        # the scenario's renderer (its sensor model and other render options) with this fill
        sc = load_scenario(args.scenario, overrides={"render.fill_occlusion": mode})
        t0 = time.perf_counter()
        r = simulate(sc, seed=args.seed, duration_s=args.duration, movie_frames=0)
        line = {
            "scenario": sc.name,
            "seed": args.seed,
            "fill_occlusion": mode,
            # the metrics that are numbers (not the event list)
            **{k: v for k, v in r.metrics.items() if isinstance(v, int | float) and k != "seed"},
            "frames_sha256": r.frames_sha256,
            "wall_time_s": round(time.perf_counter() - t0, 1),
        }
        text = json.dumps(line)
        print(text, flush=True)
        if args.out is not None:
            with args.out.open("a", encoding="utf-8") as fh:
                fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
