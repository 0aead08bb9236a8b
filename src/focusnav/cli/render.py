"""``focusnav render``: the camera images of one moment of a scenario, and their depth map."""

from __future__ import annotations

import argparse
import json
import math
import re
from typing import Any

import numpy as np

from focusnav._util import ConfigError, InputError

#: Largest --t (s): the people walk there step by step before the frame is rendered.
MAX_T_S = 7200.0

_CAMERA_FILE = re.compile(r"^camera_\d+\.png$")

HELP = "render the cameras of one moment of a scenario and print its depth map"

DESCRIPTION = """\
Write camera_0.png ... camera_{n-1}.png (camera_0 focused nearest) as the rig sees the
scenario from the robot's start pose (or --pose), with the people where they are --t
seconds into the episode (the robot standing still meanwhile), and print the depth map
that focusnav.depth_map computes from those images."""


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "render",
        help=HELP,
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "scenario",
        metavar="SCENARIO",
        help="shipped scenario name or a .toml or .yaml scenario file",
    )
    p.add_argument(
        "--t",
        type=float,
        default=0.0,
        metavar="SECONDS",
        help="moment of the episode for the people (default 0; they walk there at the "
        "simulator's rate, with a progress bar)",
    )
    p.add_argument(
        "--pose",
        metavar="X,Y,YAW_DEG",
        help="robot pose in m, m, degrees (default: the start pose), over a floor and clear of "
        "walls and furniture; a negative X needs the = form: --pose=-1,0.5,90",
    )
    p.add_argument("--seed", type=int, default=0, metavar="N", help="episode seed (default 0)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        dest="overrides",
        help="override a scenario parameter (repeatable), as in focusnav sim",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the PNG files")
    p.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from PIL import Image

    from focusnav import depth_map
    from focusnav.cli.sim import parse_overrides
    from focusnav.sim.people import Crowd
    from focusnav.sim.report import prepare_out_dir
    from focusnav.sim.run import _build_renderer
    from focusnav.sim.scenarios import check_start, load_scenario

    if not (math.isfinite(args.t) and args.t >= 0):
        raise ConfigError(f"--t: expected seconds >= 0, got {args.t}")
    if args.seed < 0:
        raise ConfigError(f"--seed: expected an integer >= 0, got {args.seed}")
    sc = load_scenario(args.scenario, overrides=parse_overrides(args.overrides), what="--set")
    world = sc.world
    x, y, yaw = world.start
    if args.pose:
        try:
            px, py, pyaw = (float(v) for v in args.pose.split(","))
        except ValueError:
            raise ConfigError(f"--pose: expected X,Y,YAW_DEG, got {args.pose!r}") from None
        if not all(math.isfinite(v) for v in (px, py, pyaw)) or abs(pyaw) > 360:
            raise ConfigError(
                f"--pose: expected finite X,Y and a yaw within +-360 degrees, got {args.pose!r}"
            )
        x, y, yaw = px, py, math.radians(pyaw)
    base_z = world.floor_height(x, y)
    if not math.isfinite(base_z):
        raise ConfigError(f"--pose: ({x}, {y}) is not over any floor of {sc.name}")
    if args.pose:  # the robot cannot stand inside a wall (the start pose is checked at load)
        check_start(world, sc.robot, pose=(x, y), what="--pose")
    names = [f"camera_{i}.png" for i in range(sc.rig.n_cameras)]
    out = prepare_out_dir(args.out, names)  # before the work: a bad folder fails now
    # same random streams as `focusnav sim` with this seed
    people_ss, render_ss, _ = np.random.SeedSequence(args.seed).spawn(3)
    crowd = Crowd(world, rng=np.random.default_rng(people_ss))
    dt = sc.robot.cycle_s / sc.robot.substeps
    steps = round(args.t / dt) if crowd.people or crowd.rings else 0  # else nobody moves
    if steps and args.t > MAX_T_S:
        raise ConfigError(
            f"--t: {args.t:g} s is beyond the {MAX_T_S:g} s limit for a world with people "
            "(they walk there step by step at the simulator's rate: a longer walk takes "
            "minutes to hours)"
        )
    if steps:
        from tqdm import tqdm

        # the people walk there at the simulator's rate: a long --t takes a while
        with tqdm(
            total=steps,
            unit="step",
            desc=f"people to t = {args.t:g} s",
            leave=False,
            dynamic_ncols=True,
            mininterval=0.5,
        ) as bar:
            for k in range(steps):
                crowd.step((k + 1) * dt, dt, x, y, yaw, sc.robot.radius_m)
                if k % 256 == 255:
                    bar.update(256)
    renderer = _build_renderer(sc)
    rr = renderer.render(
        world.scene(crowd.primitives()),
        pose=(x, y, yaw),
        rng=np.random.default_rng(render_ss),
        base_z=base_z,
    )
    images = np.asarray(rr.images)
    files = []
    try:
        for i, im in enumerate(images):
            f = out / names[i]
            Image.fromarray(np.ascontiguousarray(im)).save(f, format="PNG")
            files.append(str(f))
        for old in out.glob("camera_*.png"):  # a previous render with more cameras
            if _CAMERA_FILE.match(old.name) and old.name not in names and old.is_file():
                old.unlink()
    except OSError as exc:
        raise InputError(
            f"--out {str(out)!r}: could not write the images ({exc.strerror or exc})"
        ) from None
    from focusnav.sim import FRAMES_MODEL

    dm = depth_map(images, grid=sc.rig.grid, measure="sad")
    result = {
        "scenario": sc.name,
        "t": args.t,
        "pose": [x, y, round(math.degrees(yaw), 9)],
        "labels": np.asarray(dm.labels).tolist(),
        "margin": [
            [round(float(v), 4) if math.isfinite(v) else None for v in row]
            for row in np.asarray(dm.margin, dtype=float)
        ],
        "focus_m": list(sc.rig.focus_m),
        "files": files,
        "frames_model": FRAMES_MODEL,
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(
            f"{sc.name} at t = {args.t:g} s from ({x:.2f}, {y:.2f}, {math.degrees(yaw):.0f} deg):"
        )
        for row in result["labels"]:
            print("  " + " ".join({-1: "?", -2: "x"}.get(v, str(v)) for v in row))
        print(f"images: {out}/camera_0.png ... camera_{len(files) - 1}.png")
    return 0
