"""``focusnav replay``: run a recorded ROS 2 bag through perception, control and safety."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from focusnav._util import InputError

HELP = "replay a ROS 2 bag's camera topics into a bag of depth maps and commands"

DESCRIPTION = """\
Pair the messages of the image topics (nearest focus first) by header stamp, run every
stack through perception, control and the safety monitor, and write a rosbag2 bag (MCAP
storage; opens in Foxglove and `ros2 bag`) OUT with:

  /focusnav/depth_map   sensor_msgs/msg/Image, mono8, one pixel per grid cell:
                        the label (n-1 close ... 0 far), UNKNOWN = 255, INVALID = 254
  /cmd_vel              geometry_msgs/msg/Twist (linear.x m/s, angular.z rad/s CCW+)
  /cmd_vel_stamped      geometry_msgs/msg/TwistStamped
  /focusnav/status      std_msgs/msg/String, JSON {state, reason, events}

all stamped with the stack's newest header stamp and logged at its newest log time, plus
OUT/focusnav_summary.csv and OUT/focusnav_summary.json (one row per control cycle,
including the cycles in which no stack arrived: their index is empty).

BAG is a rosbag2 directory (MCAP or sqlite3 storage) or a bare .mcap / .db3 file. Image
topics: sensor_msgs/msg/Image (mono8, mono16, rgb8, bgr8) or CompressedImage (JPEG, PNG).

Exit code: 0 replayed, 1 the safety layer latched a fault during the replay, 2 bad input."""

EPILOG = """\
examples:
  focusnav replay run.mcap --image-topics /cam/near,/cam/medium,/cam/far --out run_focusnav
  focusnav replay run.mcap --image-topics /a,/b,/c --out out --calibration rig.toml --json"""


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "replay",
        help=HELP,
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("bag", metavar="BAG", help="rosbag2 directory or .mcap/.db3 file")
    p.add_argument(
        "--image-topics",
        required=True,
        metavar="NEAR,MEDIUM,FAR",
        help="comma-separated image topics, nearest focus first",
    )
    p.add_argument("--out", required=True, metavar="OUT", help="output bag directory (new)")
    p.add_argument("--calibration", metavar="rig.toml", help="calibration from focusnav calibrate")
    p.add_argument("--safety", metavar="safety.toml", help="safety thresholds (SafetyConfig TOML)")
    p.add_argument(
        "--slop",
        type=float,
        default=None,
        metavar="S",
        help="largest spread of header stamps in one stack, s (0.01); also the safety "
        "monitor's sync_slop_s when given (as in live)",
    )
    p.add_argument(
        "--stamp",
        choices=("header", "log"),
        default="header",
        help="pair by header stamps (default) or bag log times",
    )
    p.add_argument("--measure", default=None, help="focus measure (default: calibration's or sad)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from focusnav.io.bags import BagSource
    from focusnav.io.calibration import load_calibration
    from focusnav.io.loop import check_measure, check_slop, make_pipeline
    from focusnav.io.replay import replay_bag
    from focusnav.safety import SafetyConfig

    # every option first, before the bag is read or the output created
    topics = [t.strip() for t in args.image_topics.split(",") if t.strip()]
    if len(topics) < 2:
        raise InputError(f"--image-topics: expected >= 2 comma-separated topics, got {topics}")
    slop = 0.01 if args.slop is None else check_slop(args.slop)
    check_measure(args.measure)
    out = Path(args.out)
    if out.exists() or out.is_symlink():
        raise InputError(f"--out: bag output {str(out)!r} exists already; not overwriting")
    if not out.parent.is_dir():
        raise InputError(f"--out: the folder {str(out.parent)!r} of {str(out)!r} does not exist")
    calibration = None if args.calibration is None else load_calibration(args.calibration)
    safety = None if args.safety is None else SafetyConfig.from_toml(args.safety)
    # open once to validate the topics (clear error listing what the bag has) before building
    with BagSource(args.bag, topics=topics, slop=slop, stamp=args.stamp) as probe:
        n = probe.n
    pipeline = make_pipeline(
        n_cameras=n,
        calibration=calibration,
        safety=safety,
        measure=args.measure,
        sync_slop_s=args.slop,  # as live: a --slop given is also the monitor's sync slop
    )
    summary = replay_bag(
        args.bag,
        topics=topics,
        out=args.out,
        pipeline=pipeline,
        slop=slop,
        stamp=args.stamp,
        expect_size=None if calibration is None else calibration.size,
    )
    if args.json:
        print(json.dumps(summary.to_dict(rows=False), indent=1))
    else:
        states = ", ".join(f"{k} {v}" for k, v in sorted(summary.states.items()))
        extra = ""
        if summary.missed_cycles:
            extra += f", {summary.missed_cycles} cycles with no stack"
        if summary.bad_frames:
            extra += f", {len(summary.bad_frames)} bad frames"
        print(
            f"replayed {summary.stacks} stacks ({summary.dropped} unpaired messages dropped"
            f"{extra}) into {summary.out}: {states}"
        )
        print(f"summary: {summary.csv_path}, {summary.json_path}")
    for problem in summary.bad_frames[:3]:
        print(f"focusnav replay: bad frame: {problem}", file=sys.stderr)
    if len(summary.bad_frames) > 3:
        print(
            f"focusnav replay: ... and {len(summary.bad_frames) - 3} more bad frames "
            f"(listed in {summary.json_path})",
            file=sys.stderr,
        )
    if summary.faults:
        for fault in summary.faults:
            print(f"focusnav replay: fault: {fault}", file=sys.stderr)
        return 1
    return 0
