"""``focusnav barn``: the BARN benchmark with the goal-seeking controller.

Examples::

    focusnav barn --dataset ../shared/data/barn --worlds 0-9 --sensor ideal --json
    focusnav barn --dataset DIR --sensor dff --resolution 320x240 --out barn-report

With ``--out``, each world's result is saved the moment it finishes
(``DIR/worlds/world_<i>.json``, written atomically) and ``results.json`` is rewritten
with the summary so far; a rerun with the same sensor, seed, time limit and resolution
takes the finished worlds from there and runs only the rest, so an interrupted run
loses at most the world it was in.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

from focusnav._util import ConfigError, InputError, check_out_dir

__all__ = ["register", "run"]


def register(sub: Any) -> None:
    p = sub.add_parser(
        "barn",
        help="run the BARN navigation benchmark (goal-seeking mode)",
        description=(
            "Run the BARN protocol (start (-2.25, 3) facing +y, goal 10 m ahead, success "
            "within 1 m without collision inside the time limit) in each world with the "
            "goal-seeking controller on the chosen sensor, and score it. Exit code: 0 "
            "no collision or fall in any world (timeouts do not count); 1 a collision or a fall "
            "in some world; 2 bad input."
        ),
    )
    p.add_argument(
        "--dataset",
        required=True,
        metavar="DIR",
        help="BARN directory with grid_files/ and path_files/",
    )
    p.add_argument(
        "--worlds",
        default=None,
        metavar="SPEC",
        help="indices like 0-299 or 0,3,7 (default: every world in DIR)",
    )
    p.add_argument(
        "--sensor",
        default="dff",
        metavar="dff|ideal|sonar",
        help="what the controller reads (default dff)",
    )
    p.add_argument("--seed", type=int, default=0, help="base seed (world i uses seed + i)")
    p.add_argument(
        "--time-limit",
        type=float,
        default=None,
        metavar="S",
        help="seconds per world (default: 100 s scaled by 2 m/s / our top speed)",
    )
    p.add_argument(
        "--resolution",
        default=None,
        metavar="WxH",
        help="camera resolution for dff (default: the rig's 640x480)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        dest="overrides",
        metavar="render.KEY=VALUE",
        help=(
            "a renderer option for dff (repeatable), as in a scenario's [render] table, e.g. "
            "render.fill_occlusion=over (the disocclusion fill before 2026-12-21)"
        ),
    )
    p.add_argument("--json", action="store_true", help="print the results as JSON on stdout")
    p.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help=(
            "write results.json, each world's result as it finishes and a top-down plot "
            "of every run here; a rerun resumes"
        ),
    )
    p.set_defaults(func=run)


def _rig(resolution: str | None) -> Any:
    from focusnav.rig import Rig

    if resolution is None:
        return Rig()
    m = re.fullmatch(r"(\d+)x(\d+)", resolution.strip())
    if not m:
        raise InputError(f"--resolution: expected WxH like 320x240, got {resolution!r}")
    try:
        rig = Rig(width_px=int(m.group(1)), height_px=int(m.group(2)))
    except ValueError as exc:
        raise ConfigError(f"--resolution: {exc}") from None
    from focusnav.sim.scenarios import _check_rig_for_loop

    try:
        _check_rig_for_loop(rig, "")
    except ConfigError as exc:
        raise ConfigError(f"--resolution {resolution}: {exc}") from None
    return rig


def _render_options(items: list[str], sensor: str, rig: Any) -> dict[str, Any]:
    """``--set render.KEY=VALUE`` items as Renderer options (checked as a scenario's
    ``[render]`` table is)."""
    from focusnav.cli.sim import parse_overrides
    from focusnav.sim.scenarios import _render_options as check

    for item in items:
        if "=" not in item:
            raise InputError(f"--set {item!r}: expected render.KEY=VALUE, e.g. render.fill=false")
    overrides = parse_overrides(items)
    opts: dict[str, Any] = {}
    for key, value in overrides.items():
        section, dot, name = key.partition(".")
        if section != "render" or not dot or not name or "." in name:
            raise InputError(
                f"--set {key}: barn takes renderer options only, render.NAME=VALUE "
                "(e.g. render.fill_occlusion=over); its worlds, rig and robot are BARN's"
            )
        opts[name] = value
    if opts and sensor != "dff":
        raise InputError(f"--set {', '.join(overrides)}: renderer options need --sensor dff")
    return check(opts, rig, "--set ")


def _plot(result: dict[str, Any], world: Any, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from focusnav.sim import barn

    fig, ax = plt.subplots(figsize=(4, 6))
    obs = world.obstacle_centres()
    for x, y in obs:
        ax.add_patch(plt.Circle((x, y), barn.CYLINDER_RADIUS_M, color="0.3"))
    ref = world.path_world()
    ax.plot(ref[:, 0], ref[:, 1], ":", color="tab:green", label="reference path")
    tr = result.get("trajectory") or []
    if tr:
        ax.plot([p[1] for p in tr], [p[2] for p in tr], "-", color="tab:blue", label="robot")
        ax.add_patch(plt.Circle((tr[-1][1], tr[-1][2]), 0.2413, fill=False, color="tab:red"))
    ax.plot(*barn.START[:2], "g^")
    ax.add_patch(plt.Circle(barn.GOAL, barn.SUCCESS_RADIUS_M, fill=False, color="tab:green"))
    ax.set_aspect("equal")
    ax.set_xlim(-6.0, 1.5)
    ax.set_ylim(1.5, 14.5)
    ax.set_title(
        f"BARN {result['world']}: {result['sensor']} {result['status']} {result['time_s']:.0f} s",
        fontsize=9,
    )
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".tmp-{path.name}")
    with open(tmp, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _world_sha256(w: Any) -> str:
    """The world's content (its grid and reference path): a resume must not take a result of
    another dataset's world of the same number."""
    h = hashlib.sha256()
    for a in (w.grid, w.path):
        arr = np.ascontiguousarray(a, dtype=np.int64)
        h.update(str(arr.shape).encode())
        h.update(arr.data)
    return h.hexdigest()


def _finished(path: Path, settings: dict[str, Any], world_sha256: str) -> dict[str, Any] | None:
    """A world's stored result, if it was run with the same settings on the same world
    (else ``None``)."""
    try:
        stored = json.loads(path.read_text())
    except (OSError, ValueError):
        return None  # missing or unreadable: run the world again
    if not isinstance(stored, dict) or stored.get("settings") != settings:
        return None
    if stored.get("world_sha256") != world_sha256:
        return None
    row = stored.get("result")
    return row if isinstance(row, dict) else None


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from focusnav.sim import barn
    from focusnav.sim.robot import Nomad150
    from focusnav.sim.sensors import SENSORS, make_sensor

    if args.sensor not in SENSORS:
        make_sensor(args.sensor)  # raises with a did-you-mean
    barn.check_seed(args.seed, "--seed")
    root = Path(args.dataset)
    indices = barn.available_worlds(root) if args.worlds is None else barn.parse_worlds(args.worlds)
    if not indices:
        raise InputError(f"--dataset: no worlds found in {str(root)!r}")
    worlds = [barn.load_world(root, i) for i in indices]  # fail early on a missing file
    if args.time_limit is not None and not (math.isfinite(args.time_limit) and args.time_limit > 0):
        raise InputError(
            f"--time-limit: expected a positive number of seconds, got {args.time_limit}"
        )
    rig = _rig(args.resolution)
    render = _render_options(args.overrides, args.sensor, rig)
    robot = Nomad150()
    limit = barn.time_limit_s(robot.max_speed_m_s) if args.time_limit is None else args.time_limit
    out_dir = Path(args.out) if args.out else None
    settings: dict[str, Any] = {
        "sensor": args.sensor,
        "seed": args.seed,
        "time_limit_s": limit,
        "resolution": [rig.width_px, rig.height_px],
    }
    # a resume takes a world's result only from the same simulator (robot, renderer:
    # results stored before the model was recorded are run again) and renderer options
    from focusnav.sim import FRAMES_MODEL

    settings["frames_model"] = FRAMES_MODEL
    sensor_options: dict[str, Any] = {}
    if args.sensor == "dff":
        from focusnav.sim.render import Renderer
        from focusnav.sim.scenarios import RENDER_OPTIONS

        renderer = Renderer(rig, **render)
        sensor_options["renderer"] = renderer
        settings["render"] = {k: getattr(renderer, k) for k in RENDER_OPTIONS}
    done_rows: dict[int, dict[str, Any]] = {}
    if out_dir is not None:
        check_out_dir(out_dir, what="--out")
        check_out_dir(out_dir / "worlds", what="--out")
        for w in worlds:
            row = _finished(
                out_dir / "worlds" / f"world_{w.index}.json", settings, _world_sha256(w)
            )
            if row is not None:
                done_rows[w.index] = row
        if done_rows:
            print(
                f"barn: {len(done_rows)} of {len(worlds)} worlds already finished in "
                f"{out_dir} (same settings): not run again",
                file=sys.stderr,
            )

    def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
        result = barn.summary(rows)
        result.update({**settings, "worlds": rows})
        return result

    rows = []
    cycles = math.ceil(limit / robot.cycle_s - 1e-9)
    with tqdm(
        total=len(worlds) * cycles,
        unit="cycle",
        file=sys.stderr,
        leave=False,
        disable=None,
        desc=f"barn {args.sensor}",
    ) as bar:
        for w in worlds:
            done = bar.n
            if w.index in done_rows:
                rows.append(done_rows[w.index])
                bar.update(cycles)
                continue
            r = barn.run_world(
                w,
                sensor=args.sensor,
                seed=args.seed + w.index,
                rig=rig,
                robot=robot,
                time_limit=limit,
                sensor_options=sensor_options,
                record=out_dir is not None,
                on_step=lambda: bar.update(1),
            )
            bar.update(done + cycles - bar.n)  # a run that ended early skips its remainder
            bar.set_postfix_str(f"world {w.index}: {r['status']}")
            if out_dir is not None:
                _plot(r, w, out_dir / f"world_{w.index}.png")
                r.pop("trajectory", None)
                _write_atomic(
                    out_dir / "worlds" / f"world_{w.index}.json",
                    json.dumps(
                        {"settings": settings, "world_sha256": _world_sha256(w), "result": r},
                        indent=2,
                    )
                    + "\n",
                )
            rows.append(r)
            if out_dir is not None:  # the summary so far, in case the run is cut short
                _write_atomic(out_dir / "results.json", json.dumps(summarise(rows), indent=2))
    result = summarise(rows)
    if out_dir is not None:
        _write_atomic(out_dir / "results.json", json.dumps(result, indent=2) + "\n")
    # as for sim: harm (a collision or a fall in any world) is exit 1; a timeout is not
    harm = 1 if (result["collision_rate"] > 0 or result["fall_rate"] > 0) else 0
    if args.json:
        print(json.dumps(result))
        return harm
    print(
        f"{'world':>5} {'status':>9} {'time_s':>8} {'score':>6} {'score_norm':>10} {'escapes':>7}"
    )
    for r in rows:
        print(
            f"{r['world']:>5} {r['status']:>9} {r['time_s']:>8.1f} {r['score']:>6.3f} "
            f"{r['score_normalised']:>10.3f} {r['escapes']:>7}"
        )
    print(
        f"sensor {args.sensor}: {len(rows)} worlds, success {result['success_rate']:.0%}, "
        f"collision {result['collision_rate']:.0%}, timeout {result['timeout_rate']:.0%}, "
        f"fall {result['fall_rate']:.0%}; mean score {result['mean_score']:.3f} "
        f"(time-normalised {result['mean_score_normalised']:.3f}); limit {limit:.0f} s"
    )
    if out_dir is not None:
        print(f"report: {out_dir / 'results.json'}")
    return harm
