"""``focusnav live``: the live loop on real cameras, with the safety layer in the path."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from focusnav._util import InputError

HELP = "run perception, control and safety live on cameras; send the commands"

DESCRIPTION = """\
Open the cameras, switch autofocus off and set the manual focus where the driver allows
(and say whether it took), pair the frames by grab time within --slop, and run every stack
through perception, control and the safety monitor at --rate Hz. The safe command goes out
as one JSON object per line on stdout (default), as UDP datagrams (--udp), and/or into a
rosbag2 MCAP bag (--bag: images, depth map, /cmd_vel). On exit a zero command (reason
"shutdown") is sent, and the frame-to-command latency (p50/p99), dropped frames,
overruns and any faults that latched are printed on stderr.

Rigs: three cameras (--cameras 0,1,2, nearest focus first); one RGB-multiplexed camera
(--rgb DEV: near in R, medium in G, far in B, the paper's framegrabber); one camera sweeping
its focus frame by frame (--sweep DEV --focus 200,100,40: driver focus values, nearest
first; the scene motion within each stack is reported as motion_px).

DEV is a device index (0), a device path (/dev/video2), or anything OpenCV opens (a video
file, an RTSP URL) - a recorded video runs through the same loop.

A video file or image sequence that reaches its end ends the run normally (exit 0, "the
file source ... has no more frames"); a device that stops delivering is a failure.

Exit code: 0 ok, 1 a fault latched or a camera stopped delivering, 2 bad input or no camera."""

EPILOG = """\
examples:
  focusnav live --cameras 0,1,2 --focus 250,120,60 --rate 4
  focusnav live --rgb 0 --udp 192.168.1.20:9870 --calibration rig.toml
  focusnav live --sweep /dev/video0 --focus 200,100,40 --settle 1 --bag run1"""


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "live",
        help=HELP,
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    rig = p.add_mutually_exclusive_group(required=True)
    rig.add_argument(
        "--cameras", metavar="DEV,DEV,DEV", help="one device per camera, nearest first"
    )
    rig.add_argument("--rgb", metavar="DEV", help="one RGB-multiplexed camera (R nearest)")
    rig.add_argument("--sweep", metavar="DEV", help="one camera sweeping its focus (needs --focus)")
    p.add_argument(
        "--focus", metavar="F,F,F", help="driver focus values (CAP_PROP_FOCUS), nearest first"
    )
    p.add_argument(
        "--settle",
        type=int,
        default=0,
        metavar="N",
        help="sweep: frames skipped after each focus change",
    )
    p.add_argument("--rate", type=float, default=4.0, metavar="HZ", help="control rate (4)")
    p.add_argument(
        "--slop",
        type=float,
        default=None,
        metavar="S",
        help="largest spread of grab times in one stack, s (0.02; sweep 0.12); also the "
        "safety monitor's sync_slop_s when given",
    )
    p.add_argument("--size", metavar="WxH", help="requested frame size, e.g. 640x480")
    p.add_argument("--calibration", metavar="rig.toml", help="calibration from focusnav calibrate")
    p.add_argument("--safety", metavar="safety.toml", help="safety thresholds (SafetyConfig TOML)")
    p.add_argument("--measure", default=None, help="focus measure (default: calibration's or sad)")
    p.add_argument("--udp", metavar="HOST:PORT", help="send each command as a JSON datagram")
    p.add_argument("--bag", metavar="OUT", help="record images, depth maps and commands (MCAP)")
    p.add_argument(
        "--stdout", action="store_true", help="JSON lines on stdout even with --udp/--bag"
    )
    p.add_argument("--show", action="store_true", help="OpenCV window (needs a GUI build)")
    p.add_argument("--max-steps", type=int, metavar="N", help="stop after N cycles")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    p.add_argument("--json", action="store_true", help="final summary as JSON (last stdout line)")
    p.set_defaults(func=run)


def _device(text: str) -> int | str:
    text = text.strip()
    if not text:
        raise InputError("device: empty device name")
    return int(text) if text.isdigit() else text


def _floats(text: str, what: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise InputError(f"{what}: expected comma-separated numbers, got {text!r}") from None


def _size(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    w, sep, h = text.lower().partition("x")
    if not sep or not w.isdigit() or not h.isdigit() or int(w) < 1 or int(h) < 1:
        raise InputError(f"--size: expected WxH in pixels (e.g. 640x480), got {text!r}")
    return int(w), int(h)


def _open_source(args: argparse.Namespace) -> Any:
    from focusnav.io.camera import CameraSource
    from focusnav.io.sweep import SweepSource

    size = _size(args.size)
    focus = _floats(args.focus, "--focus") if args.focus else None
    if args.sweep is not None:
        if not focus or len(focus) < 2:
            raise InputError("--sweep needs --focus with >= 2 driver focus values, nearest first")
        slop = 0.12 if args.slop is None else args.slop
        cam = CameraSource([_device(args.sweep)], slop=slop, size=size)
        return SweepSource(cam, focus=focus, settle=args.settle), cam, slop
    slop = 0.02 if args.slop is None else args.slop
    if args.rgb is not None:
        if focus is not None and len(focus) != 1:
            raise InputError("--focus: an RGB-multiplexed camera takes one focus value")
        src = CameraSource([_device(args.rgb)], layout="rgb", focus=focus, slop=slop, size=size)
        return src, src, slop
    devices = [_device(d) for d in args.cameras.split(",")]
    if len(devices) < 2:
        raise InputError(f"--cameras: expected >= 2 devices, nearest first, got {devices}")
    src = CameraSource(devices, focus=focus, slop=slop, size=size)
    return src, src, slop


def run(args: argparse.Namespace) -> int:
    from focusnav.io.calibration import load_calibration
    from focusnav.io.camera import _is_file
    from focusnav.io.loop import (
        BagSink,
        JsonLinesSink,
        UdpSink,
        Viewer,
        check_measure,
        check_slop,
        make_pipeline,
        parse_host_port,
        run_live,
    )
    from focusnav.safety import SafetyConfig

    # every option first, before a device is opened
    if not (math.isfinite(args.rate) and args.rate > 0):
        raise InputError(f"--rate: expected a positive number of Hz, got {args.rate}")
    if args.max_steps is not None and args.max_steps < 1:
        raise InputError(f"--max-steps: expected >= 1 cycles, got {args.max_steps}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise InputError(f"--duration: expected a positive number of seconds, got {args.duration}")
    if args.settle < 0:
        raise InputError(f"--settle: expected >= 0 frames, got {args.settle}")
    if args.slop is not None:
        check_slop(args.slop)
    check_measure(args.measure)
    _size(args.size)
    if args.focus:
        _floats(args.focus, "--focus")
    calibration = None if args.calibration is None else load_calibration(args.calibration)
    safety = None if args.safety is None else SafetyConfig.from_toml(args.safety)
    if args.bag and (Path(args.bag).exists() or not Path(args.bag).parent.is_dir()):
        what = "exists already" if Path(args.bag).exists() else "is in a folder that does not exist"
        raise InputError(f"--bag: {args.bag!r} {what}; not overwriting")
    viewer = Viewer() if args.show else None  # fail before opening any device
    udp = parse_host_port(args.udp) if args.udp else None
    source, cameras, slop = _open_source(args)
    sinks: list[Any] = []
    with source:
        for rep in cameras.focus_reports:
            recording = _is_file(rep.device)  # no autofocus to switch off: not worth a line
            if recording and rep.focus_requested is None:
                continue
            af = "off" if rep.autofocus_off else "NOT switched off (driver refused)"
            parts = [] if recording else [f"autofocus {af}"]
            if rep.focus_requested is not None:
                took = "took" if rep.focus_took else "did NOT take"
                parts.append(f"focus {rep.focus_requested:g} {took} (reads {rep.focus_read})")
            print(f"focusnav live: camera {rep.device!r}: {'; '.join(parts)}", file=sys.stderr)
        pipeline = make_pipeline(
            n_cameras=source.n,
            calibration=calibration,
            safety=safety,
            measure=args.measure,
            sync_slop_s=slop if (args.sweep is not None or args.slop is not None) else None,
        )
        try:
            if args.stdout or not (args.udp or args.bag):
                sinks.append(JsonLinesSink(sys.stdout))
            if udp is not None:
                sinks.append(UdpSink(*udp))
            if args.bag:
                sinks.append(BagSink(args.bag))
            report = run_live(
                source,
                pipeline,
                rate=args.rate,
                sinks=sinks,
                max_steps=args.max_steps,
                duration_s=args.duration,
                viewer=viewer,
                expect_size=None if calibration is None else calibration.size,
            )
        finally:
            for sink in sinks:
                sink.close()
    if (
        args.sweep is not None
        and not _is_file(args.sweep)  # a recorded sweep has its focus steps in the frames
        and source.focus_took
        and not any(source.focus_took)
    ):
        print(
            f"focusnav live: warning: the focus setting never took on {args.sweep!r}: "
            "the sweep did not vary focus",
            file=sys.stderr,
        )
    print(f"focusnav live: {report.summary_line()}", file=sys.stderr)
    if args.json:
        print(json.dumps({"summary": report.to_dict()}))
    failed = getattr(cameras, "error", None) is not None
    return 1 if (report.faults or failed) else 0
