"""``focusnav calibrate``: learn gain normalisation and the floor pattern from footage."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from focusnav._util import InputError

HELP = "learn per-camera gains and the expected floor labels from a clip of clear floor"

DESCRIPTION = """\
Read a clip of bare, clear floor (the robot standing or driving slowly over it), fit the
per-camera gain normalisation, compute every stack's depth map, and learn the floor's label
pattern: which rows read far / medium / close, with what margins (winner / runner-up
sharpness) and how stable over the clip. Writes rig.toml, which `focusnav depth`, `replay`
and `live` take with --calibration (the safety monitor's floor self-test then expects this
pattern). Refuses, with exit code 1 and the reasons, when the floor does not separate:
a row unknown (too little texture), a margin below --min-margin, cells that change label
over the clip, bottom rows that disagree, no row reading medium (with 2 cameras: floor rows
reading far), or a pattern that does not get nearer towards the bottom of the image. The
gain fit needs a clip with broad areas of different brightness: when the cameras' block
means do not agree closely enough to determine the gains (a uniform floor: what varies is
texture, which defocus changes), it is refused with exit code 2 (show such a scene, or
pass --no-gain).

SOURCE is one of:
  videos, one per camera, nearest first      floor_near.avi floor_mid.avi floor_far.avi
  one RGB-multiplexed video                  floor.avi --rgb
  one focus-sweep video                      sweep.avi --sweep 3
  image files: one glob grouped --n at a time, or one glob per camera (quote globs)
  a ROS 2 bag                                run.mcap --image-topics /near,/medium,/far

Exit code: 0 written, 1 refused (floor does not separate), 2 bad input."""

EPILOG = """\
examples:
  focusnav calibrate near.avi medium.avi far.avi --out rig.toml
  focusnav calibrate 'floor/*.png' --n 3 --out rig.toml --json
  focusnav calibrate floor.mcap --image-topics /cam0,/cam1,/cam2 --out rig.toml"""

VIDEO_SUFFIXES = {".avi", ".mp4", ".mkv", ".mov", ".webm", ".mpg", ".mpeg", ".m4v", ".wmv"}


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "calibrate",
        help=HELP,
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("sources", nargs="+", metavar="SOURCE", help="videos, image globs, or a bag")
    p.add_argument("--out", required=True, metavar="rig.toml", help="calibration file to write")
    p.add_argument("--image-topics", metavar="NEAR,MEDIUM,FAR", help="bag image topics")
    p.add_argument(
        "--slop", type=float, default=None, metavar="S", help="bag pairing slop, s (0.01)"
    )
    layout = p.add_mutually_exclusive_group()
    layout.add_argument("--rgb", action="store_true", help="one RGB-multiplexed video (R nearest)")
    layout.add_argument("--sweep", type=int, metavar="N", help="one focus-sweep video, N positions")
    p.add_argument("--n", type=int, default=3, help="cameras per stack for one image glob (3)")
    p.add_argument("--grid", default="5x8", metavar="ROWSxCOLS", help="depth-map grid (5x8)")
    p.add_argument("--measure", default="sad", help="focus measure (sad)")
    p.add_argument("--min-margin", type=float, default=1.05, help="least median row margin (1.05)")
    p.add_argument(
        "--min-stability", type=float, default=0.9, help="least label stability over time (0.9)"
    )
    p.add_argument("--no-gain", action="store_true", help="do not fit the gain normalisation")
    p.add_argument("--max-frames", type=int, default=200, metavar="N", help="stacks used (200)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out")
    p.add_argument("--json", action="store_true", help="print the report as JSON on stdout")
    p.set_defaults(func=run)


def _grid(text: str) -> tuple[int, int]:
    r, sep, c = text.lower().partition("x")
    if not sep or not r.isdigit() or not c.isdigit() or int(r) < 1 or int(c) < 1:
        raise InputError(f"--grid: expected ROWSxCOLS (e.g. 5x8), got {text!r}")
    return int(r), int(c)


def open_source(args: argparse.Namespace) -> Any:
    """The frame source named by ``SOURCE...`` and the layout options."""
    from focusnav.io.bags import BagSource
    from focusnav.io.files import ImageFileSource, VideoSource
    from focusnav.io.sweep import SweepSource

    sources = list(args.sources)
    if args.image_topics:
        if len(sources) != 1:
            raise InputError(f"a bag is one SOURCE, got {len(sources)}")
        topics = [t.strip() for t in args.image_topics.split(",") if t.strip()]
        return BagSource(sources[0], topics=topics, slop=0.01 if args.slop is None else args.slop)
    first = Path(sources[0])
    if first.suffix.lower() in VIDEO_SUFFIXES:
        if args.rgb:
            return VideoSource(sources, layout="rgb")
        if args.sweep is not None:
            if len(sources) != 1:
                raise InputError(f"--sweep: a focus sweep is one video, got {len(sources)}")
            return SweepSource(VideoSource(sources), focus=list(range(args.sweep, 0, -1)))
        if len(sources) < 2:
            if not first.is_file():
                raise InputError(f"no such video file {sources[0]!r}")
            raise InputError(
                f"{sources[0]}: one video holds one camera; give one video per camera "
                "(nearest first), or say --rgb or --sweep N"
            )
        return VideoSource(sources)
    if first.is_dir():
        raise InputError(
            f"{sources[0]}: a directory; for a rosbag2 bag give --image-topics, for images a glob"
        )
    if args.sweep is not None:
        return SweepSource(ImageFileSource(sources, n=1), focus=list(range(args.sweep, 0, -1)))
    if args.rgb:
        return ImageFileSource(sources, layout="rgb")
    if len(sources) == 1:
        return ImageFileSource(sources[0], n=args.n)
    return ImageFileSource(per_camera=sources)


def _table(report: dict[str, Any]) -> str:
    lines = ["row  label  margin(median)  margin(p5)  stability  agreement"]
    for r, lab in enumerate(report["floor_labels"]):
        lines.append(
            f"{r:>3}  {lab:>5}  {report['row_margin'][r]!s:>14}  "
            f"{report['row_min_margin'][r]!s:>10}  {report['row_stability'][r]!s:>9}  "
            f"{report['row_agreement'][r]!s:>9}"
        )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from focusnav.io.calibration import CalibrationRefused, calibrate_floor, save_calibration
    from focusnav.io.loop import check_measure, check_slop

    # every option first, before any footage is read
    out = Path(args.out)
    if out.is_dir():
        raise InputError(f"--out {str(out)!r} is a directory; name the calibration file to write")
    if out.exists() and not args.force:
        raise InputError(f"--out {str(out)!r} exists; pass --force to overwrite it")
    if not out.parent.is_dir():
        raise InputError(f"--out {str(out)!r}: the folder {str(out.parent)!r} does not exist")
    if args.slop is not None:
        if not args.image_topics:
            raise InputError("--slop: pairs the topics of a bag; it needs --image-topics")
        check_slop(args.slop)
    check_measure(args.measure)
    if args.max_frames < 1:
        raise InputError(f"--max-frames: expected >= 1, got {args.max_frames}")
    if not args.min_margin >= 1:  # also NaN
        raise InputError(f"--min-margin: expected a ratio >= 1, got {args.min_margin!r}")
    if not 0 <= args.min_stability <= 1:
        raise InputError(f"--min-stability: expected a fraction 0..1, got {args.min_stability!r}")
    grid = _grid(args.grid)
    stacks = []
    with open_source(args) as src:
        for stack in src:
            stacks.append(stack.images)
            if len(stacks) >= args.max_frames:
                break
    source = " ".join(args.sources)
    try:
        cal = calibrate_floor(
            stacks,
            grid=grid,
            measure=args.measure,
            fit_gain=not args.no_gain,
            min_margin=args.min_margin,
            min_stability=args.min_stability,
            source=source,
        )
    except CalibrationRefused as exc:
        report = exc.calibration.report()
        if args.json:
            print(json.dumps({"accepted": False, "reasons": exc.reasons, **report}, indent=1))
        else:
            print(_table(report))
        print(f"focusnav calibrate: refused, {exc}", file=sys.stderr)
        return 1
    try:
        save_calibration(cal, out)
    except OSError as exc:
        raise InputError(f"--out {str(out)!r}: cannot write it: {exc}") from None
    report = cal.report()
    if args.json:
        print(json.dumps({"accepted": True, "out": str(out), **report}, indent=1))
    else:
        print(_table(report))
        gains = ", ".join(f"{g:.4f}" for g in report["gain"]) if report["gain"] else "not fitted"
        print(f"floor labels per row (top to bottom): {report['floor_labels']}; gains: {gains}")
        print(f"wrote {out} from {cal.frames} stacks")
    return 0
