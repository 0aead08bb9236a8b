"""The live loop: source -> Pipeline (perception, control, safety) -> command sinks.

:func:`run_live` paces a :class:`~focusnav.io.stack.FrameSource` at a fixed rate, runs
every stack through :class:`focusnav.runtime.Pipeline`, sends the safe command to the sinks
(JSON lines, UDP, a bag), and measures frame-to-command latency and dropped frames. The clock
and the sleep are injectable, so tests drive it with a video file and a fake clock.
"""

from __future__ import annotations

import json
import math
import signal
import socket
import sys
import threading
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Protocol

import numpy as np

from focusnav._util import ConfigError, InputError, check_grid
from focusnav.io.stack import FrameSource, Stack

__all__ = [
    "BagSink",
    "CommandSink",
    "JsonLinesSink",
    "LiveReport",
    "UdpSink",
    "Viewer",
    "check_measure",
    "check_slop",
    "make_pipeline",
    "run_live",
    "step_record",
]


def check_measure(measure: str | None, *, what: str = "--measure") -> str | None:
    """Validate a focus-measure name (``None``: the default); the error names the choices."""
    from focusnav._util import did_you_mean
    from focusnav.perception import MEASURES

    if measure is not None and measure not in MEASURES:
        raise ConfigError(
            f"{what}: unknown focus measure {measure!r}{did_you_mean(str(measure), MEASURES)}; "
            f"expected one of {', '.join(MEASURES)}"
        )
    return measure


def check_slop(slop: float, *, what: str = "--slop") -> float:
    """Validate a pairing slop that is also the safety monitor's ``sync_slop_s``: > 0 s."""
    if isinstance(slop, bool) or not (
        isinstance(slop, int | float) and math.isfinite(slop) and slop > 0
    ):
        raise InputError(f"{what}: expected a positive finite number of seconds, got {slop!r}")
    return float(slop)


def make_pipeline(
    *,
    n_cameras: int,
    calibration: Any = None,
    safety: Any = None,
    measure: str | None = None,
    grid: tuple[int, int] | None = None,
    sync_slop_s: float | None = None,
    rig: Any = None,
) -> Any:
    """A :class:`focusnav.runtime.Pipeline` for ``n_cameras`` images per stack.

    Parameters
    ----------
    n_cameras : int
        Images per stack the source delivers (the paper's rig has 3).
    calibration : Calibration or str or Path, optional
        From ``focusnav calibrate``: gives the normalisation, the grid, the measure and the
        floor labels the safety monitor expects.
    safety : SafetyConfig or str or Path, optional
        Safety thresholds (a ``SafetyConfig`` or its TOML file).
    measure : str, optional
        Focus measure (default the calibration's, else ``"sad"``).
    grid : (rows, cols), optional
        Depth-map grid (default the calibration's, else the rig's).
    sync_slop_s : float, s, optional
        Overrides ``SafetyConfig.sync_slop_s`` (a focus sweep's frames are a few frame
        periods apart by design).
    rig : Rig, optional
        The camera rig (default the paper's: three cameras focused at 0.4, 1 and 2 m). For
        another camera count give a rig with that many focus distances, e.g.
        ``Rig(focus_m=(0.4, 2.0))`` for two cameras.
    """
    from dataclasses import replace

    from focusnav.io.calibration import Calibration, load_calibration
    from focusnav.rig import Rig
    from focusnav.runtime import Pipeline
    from focusnav.safety import SafetyConfig, SafetyMonitor

    check_measure(measure, what="measure")
    cal = calibration
    if isinstance(cal, str | Path):
        cal = load_calibration(cal)
    if cal is not None and not isinstance(cal, Calibration):
        raise ConfigError(f"calibration: expected a Calibration, got {type(cal).__name__}")
    cfg = safety
    if isinstance(cfg, str | Path):
        cfg = SafetyConfig.from_toml(cfg)
    elif cfg is None:
        cfg = SafetyConfig()
    if sync_slop_s is not None:
        cfg = replace(cfg, sync_slop_s=check_slop(sync_slop_s, what="sync_slop_s"))
    if isinstance(n_cameras, bool) or not isinstance(n_cameras, int) or n_cameras < 2:
        raise ConfigError(f"n_cameras: expected an integer >= 2, got {n_cameras!r}")
    if rig is None:
        rig = Rig()
    elif not isinstance(rig, Rig):
        raise ConfigError(f"rig: expected a focusnav.Rig, got {rig!r}")
    if cal is not None:
        if cal.n_cameras != n_cameras:
            raise ConfigError(
                f"calibration: made for {cal.n_cameras} cameras, the source delivers {n_cameras}"
            )
        rig = cal.rig(rig)
    if rig.n_cameras != n_cameras:
        raise ConfigError(
            f"the source delivers {n_cameras} images per stack, but the rig has "
            f"{rig.n_cameras} cameras (focus_m={rig.focus_m}); give one image source per "
            "camera, nearest focus first (--image-topics, --cameras), or a rig with "
            f"{n_cameras} focus distances (rig=Rig(focus_m=...))"
        )
    if grid is not None:
        grid2 = check_grid(grid, "grid")
    else:
        grid2 = cal.grid if cal is not None else rig.grid
    if cal is not None and grid2 != cal.grid:
        raise ConfigError(f"grid: {grid2} differs from the calibration's {cal.grid}")
    rig = rig.with_updates(grid=grid2)
    floor = cal.floor_labels if cal is not None else None
    monitor = SafetyMonitor(cfg, rig=rig, grid=grid2, expected_floor=floor)
    return Pipeline(
        rig=rig,
        monitor=monitor,
        measure=measure or (cal.measure if cal is not None else "sad"),
        grid=grid2,
        normalisation=cal.normalisation if cal is not None else None,
    )


def step_record(
    result: Any, stack: Stack | None, *, latency_s: float | None = None
) -> dict[str, Any]:
    """One cycle as a JSON-able dict (what the JSON-lines sink prints).

    Keys: ``index``, ``t`` (s), ``v`` (m/s), ``omega`` (rad/s), ``reason``, ``state``,
    ``events``, ``labels`` (rows x cols, or null), ``latency_ms``, ``motion_px`` (sweeps).
    """
    rec: dict[str, Any] = {
        "index": None if stack is None else stack.index,
        "t": round(float(result.t), 6),
        "v": result.command.v,
        "omega": result.command.omega,
        "reason": result.command.reason,
        "state": result.state,
        "events": list(result.events),
        "labels": None if result.depth is None else np.asarray(result.depth.labels).tolist(),
    }
    if latency_s is not None:
        rec["latency_ms"] = round(latency_s * 1e3, 3)
    if stack is not None and stack.motion_px is not None:
        rec["motion_px"] = [round(float(m), 3) for m in stack.motion_px]
    return rec


class CommandSink(Protocol):
    """Where commands go: ``send(record)`` per cycle, ``close()`` at the end."""

    def send(self, record: dict[str, Any], result: Any, stack: Stack | None) -> None: ...

    def close(self) -> None: ...


class JsonLinesSink:
    """One JSON object per line on a text stream (default stdout), flushed each cycle."""

    def __init__(self, stream: IO[str] | None = None) -> None:
        self.stream = stream if stream is not None else sys.stdout

    def send(self, record: dict[str, Any], result: Any, stack: Stack | None) -> None:
        self.stream.write(json.dumps(record, allow_nan=False) + "\n")
        self.stream.flush()

    def close(self) -> None:
        self.stream.flush()


def parse_host_port(text: str) -> tuple[str, int]:
    """``"HOST:PORT"`` -> (host, port), with a clear error."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise InputError(f"--udp: expected HOST:PORT (e.g. 127.0.0.1:9870), got {text!r}")
    return host.strip("[]"), int(port)


class UdpSink:
    """Send each cycle's record as one UTF-8 JSON datagram to ``(host, port)``."""

    def __init__(self, host: str, port: int) -> None:
        if not isinstance(host, str) or not host:
            raise InputError(f"UdpSink host: expected a host name or address, got {host!r}")
        if isinstance(port, bool) or not isinstance(port, int) or not 0 < port < 65536:
            raise InputError(f"UdpSink port: expected a port in 1..65535, got {port!r}")
        try:
            infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
        except socket.gaierror as exc:
            raise InputError(f"--udp: cannot resolve {host!r}: {exc}") from None
        family, kind, proto, _, addr = infos[0]
        self.addr = addr
        self.sock = socket.socket(family, kind, proto)

    def send(self, record: dict[str, Any], result: Any, stack: Stack | None) -> None:
        self.sock.sendto(json.dumps(record, allow_nan=False).encode("utf-8"), self.addr)

    def close(self) -> None:
        self.sock.close()


class BagSink:
    """Record every cycle into a :class:`~focusnav.io.bags.BagRecorder` (opened here).

    Each camera image is stamped with its own capture time when the source stamps its
    frames on the loop's clock (live cameras: :func:`run_live` sets ``stamps_on_clock``), so
    a replay of the bag sees the cameras' real spread; otherwise (files) with the cycle's
    time. Float stacks are not recorded as images: the first one warns, and
    ``skipped_float_stacks`` counts them.

    Parameters
    ----------
    path : str or Path
        The bag to write (a rosbag2 folder; it must not exist).
    images : bool
        Record the camera images (False: depth maps, commands and status only).
    t0_ns : int, optional
        Wall time of the first cycle, ns since the epoch (default: now); the loop's
        monotonic clock is mapped onto it.
    """

    #: Whether ``stack.stamps`` are on the loop's clock (set by :func:`run_live`).
    stamps_on_clock: bool = False

    def __init__(self, path: str | Path, *, images: bool = True, t0_ns: int | None = None) -> None:
        from focusnav.io.bags import BagRecorder

        self.bag = BagRecorder(path).open()
        self.images = images
        # Live clocks are monotonic (seconds since boot): bag stamps are wall time, so
        # the offset between the two is fixed once at the start.
        self.t0_ns = time.time_ns() if t0_ns is None else int(t0_ns)
        self._clock0: float | None = None
        self.skipped_float_stacks = 0

    def _ns(self, t: float) -> int:
        if self._clock0 is None:
            self._clock0 = t
        return self.t0_ns + round((t - self._clock0) * 1e9)

    def send(self, record: dict[str, Any], result: Any, stack: Stack | None) -> None:
        ns = self._ns(float(result.t))
        if stack is not None and self.images:
            images = stack.images
            if images.dtype in (np.uint8, np.uint16):
                stamps: int | list[int] = ns
                if self.stamps_on_clock and stack.stamps is not None:
                    # per camera, and never after the cycle that used them
                    stamps = [min(self._ns(float(st)), ns) for st in stack.stamps]
                self.bag.write_images(stamps, images, log_ns=ns)
            else:
                if not self.skipped_float_stacks:
                    warnings.warn(
                        f"BagSink: {images.dtype.name} images are not recorded (a ROS image "
                        f"here is mono8 or mono16); the bag {str(self.bag.path)!r} keeps "
                        "the depth maps, commands and status of every cycle",
                        stacklevel=2,
                    )
                self.skipped_float_stacks += 1
        if result.depth is not None:
            self.bag.write_depth(ns, np.asarray(result.depth.labels))
        self.bag.write_cmd(ns, result.command.v, result.command.omega)
        self.bag.write_status(ns, json.dumps({k: record[k] for k in ("state", "reason", "events")}))

    def close(self) -> None:
        self.bag.close()


class Viewer:
    """An OpenCV window with the images, the depth map and the command.

    Raises
    ------
    InputError
        When this OpenCV has no GUI (``opencv-python-headless``).
    """

    def __init__(self, *, name: str = "focusnav") -> None:
        import cv2

        info = cv2.getBuildInformation()
        gui = next((ln.split(":", 1)[1].strip() for ln in info.splitlines() if "GUI:" in ln), "")
        if gui.upper() == "NONE":
            raise InputError(
                "--show needs an OpenCV with a GUI, but this one has none (GUI: NONE, "
                "opencv-python-headless); pip install opencv-python, or run without --show"
            )
        try:
            cv2.namedWindow(name, cv2.WINDOW_NORMAL)
        except cv2.error as exc:
            raise InputError(f"--show: OpenCV cannot open a window: {exc}") from None
        self.name = name

    def show(self, stack: Stack | None, result: Any) -> bool:
        """Draw one cycle; returns False when the user pressed q or Esc."""
        import cv2

        if stack is None:
            return True
        tiles = []
        for img in stack.images:
            a = img.astype(np.float64)
            a = 255 * a / max(1.0, float(a.max()))
            tiles.append(cv2.resize(a.astype(np.uint8), (320, 240)))
        panel: np.ndarray = np.zeros((240, 320), np.uint8)
        if result.depth is not None:
            lab = np.asarray(result.depth.labels).astype(np.int16)
            n = max(2, stack.n)
            grey = np.where(lab >= 0, 60 + 195 * lab / (n - 1), 0).astype(np.uint8)
            panel = np.asarray(cv2.resize(grey, (320, 240), interpolation=cv2.INTER_NEAREST))
        view = cv2.cvtColor(np.hstack([*tiles, panel]), cv2.COLOR_GRAY2BGR)
        text = (
            f"v={result.command.v:.3f} m/s  omega={result.command.omega:+.3f} rad/s  {result.state}"
        )
        cv2.putText(view, text, (8, 228), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 255, 255), 1)
        cv2.imshow(self.name, view)
        return (cv2.waitKey(1) & 0xFF) not in (ord("q"), 27)

    def close(self) -> None:
        import cv2

        cv2.destroyWindow(self.name)


@dataclass
class LiveReport:
    """What a live run measured.

    Attributes
    ----------
    steps : int
        Control cycles run (commands sent).
    latencies_s : list of float, s
        Frame-to-command latency per cycle with a frame: from the frame's capture (the last
        grab of the stack for cameras; the moment the source delivered it otherwise) to the
        command having been sent.
    dropped_frames : int
        Frames the source read but could not deliver (unpaired within the slop, incomplete
        sweep, the frames already read from the others when the shortest of unequal videos
        ends).
    overruns : int
        Cycles that took longer than the period (the loop then skips ahead, no catch-up).
    states : dict of str to int
        Cycles per safety state.
    faults : list of str
        Events of cycles that ended in the ``fault`` state.
    ended : str
        Why the loop stopped.
    """

    steps: int = 0
    latencies_s: list[float] = field(default_factory=list)
    dropped_frames: int = 0
    overruns: int = 0
    states: dict[str, int] = field(default_factory=dict)
    faults: list[str] = field(default_factory=list)
    ended: str = ""

    def percentile_ms(self, q: float) -> float | None:
        if not self.latencies_s:
            return None
        return float(np.percentile(np.asarray(self.latencies_s), q) * 1e3)

    def to_dict(self) -> dict[str, Any]:
        p50, p99 = self.percentile_ms(50), self.percentile_ms(99)
        return {
            "steps": self.steps,
            "latency_p50_ms": None if p50 is None else round(p50, 3),
            "latency_p99_ms": None if p99 is None else round(p99, 3),
            "dropped_frames": self.dropped_frames,
            "overruns": self.overruns,
            "states": dict(self.states),
            "faults": list(self.faults),
            "ended": self.ended,
        }

    def summary_line(self) -> str:
        p50, p99 = self.percentile_ms(50), self.percentile_ms(99)
        lat = "n/a" if p50 is None or p99 is None else f"p50 {p50:.1f} ms, p99 {p99:.1f} ms"
        line = (
            f"{self.steps} cycles, frame-to-command latency {lat}, "
            f"{self.dropped_frames} dropped frames, {self.overruns} overruns; {self.ended}"
        )
        if self.faults:  # what latched (the exit code says only that something did)
            line += "; faults: " + "; ".join(self.faults)
        return line


def _stamps_on_clock(source: FrameSource) -> bool:
    return bool(getattr(source, "stamps_on_clock", False))


def run_live(
    source: FrameSource,
    pipeline: Any,
    *,
    rate: float,
    sinks: Sequence[CommandSink] = (),
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
    max_steps: int | None = None,
    duration_s: float | None = None,
    viewer: Viewer | None = None,
    expect_size: tuple[int, int] | None = None,
) -> LiveReport:
    """Run the live loop until the source ends, ``max_steps`` or ``duration_s``.

    Each cycle takes the source's next stack, runs ``pipeline.step``, and sends the safe
    command to every sink; then it sleeps until the next period. When the source blocked for
    longer than the safety monitor's frame timeout (and 1.5 periods) before delivering a
    stack, a cycle with no images runs first, so the watchdog judges the stall. When the source
    ends or fails, one more cycle runs with no images (the safety layer answers with a
    stop), and a final zero command (reason ``"shutdown"``) goes to the sinks. A file
    source (a video or image sequence) that reaches its end says so in ``ended``.

    Parameters
    ----------
    source : FrameSource
    pipeline : focusnav.runtime.Pipeline
    rate : float, Hz
        Control rate (the paper: 4 Hz).
    sinks : sequence of CommandSink
    clock : callable () -> float, s
        Monotonic clock; must be the one the source stamps with when its stamps are on the
        clock (live cameras).
    sleep : callable (seconds) -> None
    max_steps : int, optional
        Stop after this many cycles (>= 1).
    duration_s : float, s, optional
        Stop after this long (> 0).
    viewer : Viewer, optional
    expect_size : (width, height), px, optional
        The calibration's footage size (``Calibration.size``): a first stack of another
        size raises ConfigError.

    Returns
    -------
    LiveReport
    """
    if not (isinstance(rate, int | float) and math.isfinite(rate) and rate > 0):
        raise InputError(f"rate: expected a positive number of Hz, got {rate!r}")
    if max_steps is not None and (
        isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1
    ):
        raise InputError(f"max_steps: expected an int >= 1 cycles, got {max_steps!r}")
    if duration_s is not None and not (
        isinstance(duration_s, int | float)
        and not isinstance(duration_s, bool)
        and math.isfinite(duration_s)
        and duration_s > 0
    ):
        raise InputError(
            f"duration_s: expected a positive finite number of seconds, got {duration_s!r}"
        )
    if not isinstance(source, FrameSource):
        raise InputError(f"source: expected a focusnav.io FrameSource, got {source!r}")
    if not callable(getattr(pipeline, "step", None)):
        raise InputError(
            f"pipeline: expected a focusnav.runtime.Pipeline (make_pipeline), got {pipeline!r}"
        )
    n_rig = getattr(getattr(pipeline, "rig", None), "n_cameras", None)
    n_source = getattr(source, "n", None)
    if isinstance(n_rig, int) and isinstance(n_source, int) and n_rig != n_source:
        raise InputError(
            f"source: delivers {n_source} images per stack, but the pipeline's rig has {n_rig} "
            "cameras (make_pipeline(n_cameras=...))"
        )
    period = 1.0 / float(rate)
    cfg = getattr(getattr(pipeline, "monitor", None), "config", None)
    timeout = float(getattr(cfg, "frame_timeout_s", math.inf))
    report = LiveReport()
    on_clock = _stamps_on_clock(source)
    for sink in sinks:
        if isinstance(sink, BagSink):
            sink.stamps_on_clock = on_clock
    start = clock()
    deadline = start + period
    frames = iter(source)
    last_t = -math.inf

    def emit(result: Any, stack: Stack | None, t_frame: float | None) -> None:
        record = step_record(result, stack)
        for sink in sinks:
            sink.send(record, result, stack)
        report.steps += 1
        report.states[result.state] = report.states.get(result.state, 0) + 1
        if result.state == "fault":
            report.faults.extend(e for e in result.events if e not in report.faults)
        if t_frame is not None:
            report.latencies_s.append(max(0.0, clock() - t_frame))

    previous: Any = None
    terminated: list[bool] = []
    try:
        previous = _catch_sigterm(terminated)
        while True:
            if terminated:  # at a cycle's boundary: no sink is cut off mid-write
                report.ended = "terminated (SIGTERM)"
                break
            if max_steps is not None and report.steps >= max_steps:
                report.ended = f"{max_steps} cycles done"
                break
            if duration_s is not None and clock() - start >= duration_s:
                report.ended = f"{duration_s:g} s elapsed"
                break
            asked = clock()
            stack = next(frames, None)
            now = max(clock(), last_t)
            last_t = now
            if stack is None:
                err = getattr(source, "error", None)
                report.ended = (
                    err or getattr(source, "ended", None) or "the source has no more frames"
                )
                emit(pipeline.step(now, None), None, None)
                break
            if expect_size is not None:
                from focusnav.io.calibration import check_footage_size

                check_footage_size(expect_size, stack.images, what=f"stack {stack.index}")
                expect_size = None  # a later change of size is the monitor's
            if report.steps and now - asked > max(timeout, 1.5 * period):
                # the source blocked past a cycle and the frame timeout: cycles went by with
                # no stack, and the same safety code as in replay and sim judges the gap
                emit(pipeline.step(now, None), None, None)
            if on_clock:
                t_frame = float(stack.stamps.max())
                result = pipeline.step(now, stack.images, stamps=stack.stamps)
            else:
                t_frame = now
                result = pipeline.step(now, stack.images)
            emit(result, stack, t_frame)
            if viewer is not None and not viewer.show(stack, result):
                report.ended = "closed by the user"
                break
            wait = deadline - clock()
            if wait > 0:
                sleep(wait)
                deadline += period
            else:
                report.overruns += 1
                deadline = clock() + period
    except KeyboardInterrupt:
        report.ended = "interrupted"
    finally:
        _restore_sigterm(previous)
        report.dropped_frames = int(source.dropped)
        _final_stop(pipeline, sinks, max(clock(), last_t))
        if viewer is not None:
            viewer.close()
    return report


def _catch_sigterm(flag: list[bool]) -> Any:
    """Make SIGTERM (``systemctl stop``, ``kill``, a container stopping) end the loop at the
    next cycle as Ctrl-C does (final stop, sinks closed, a bag finished and readable) instead
    of killing the process mid-write: the handler appends to ``flag``. Returns the previous
    handler, to restore. Python sets handlers only on the main thread: elsewhere SIGTERM keeps
    its way."""
    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, lambda signum, frame: flag.append(True))


def _restore_sigterm(previous: Any) -> None:
    if previous is not None:
        signal.signal(signal.SIGTERM, previous)


def _final_stop(pipeline: Any, sinks: Sequence[CommandSink], t: float) -> None:
    from focusnav.control import Command

    @dataclass(frozen=True)
    class _Stop:
        t: float
        command: Any
        state: str
        events: tuple[str, ...] = ()
        depth: Any = None

    stop = _Stop(t=t, command=Command(0.0, 0.0, "shutdown"), state=str(pipeline.state))
    record = step_record(stop, None)
    for sink in sinks:
        sink.send(record, stop, None)
