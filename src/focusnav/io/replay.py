"""Replay a recorded ROS 2 bag through perception, control and safety into a new bag."""

from __future__ import annotations

import csv
import json
import os
import shutil
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from focusnav._util import FocusnavError, InputError
from focusnav.io.bags import BadStack, BagRecorder, BagSource, StampKind
from focusnav.io.calibration import check_footage_size

__all__ = ["ReplaySummary", "replay_bag"]

SUMMARY_CSV = "focusnav_summary.csv"
SUMMARY_JSON = "focusnav_summary.json"


@dataclass
class ReplaySummary:
    """What a replay did; ``rows`` has one dict per control cycle.

    ``stacks`` counts the paired sets (including those with ``bad_frames``: messages that
    did not decode, or topics of different sizes), ``missed_cycles`` the control cycles in
    which no stack arrived (their rows have ``index`` None), ``cycles`` the rows.
    """

    bag: str
    out: str
    topics: list[str]
    stacks: int = 0
    dropped: int = 0
    cycles: int = 0
    missed_cycles: int = 0
    bad_frames: list[str] = field(default_factory=list)
    states: dict[str, int] = field(default_factory=dict)
    faults: list[str] = field(default_factory=list)
    rows: list[dict[str, Any]] = field(default_factory=list)
    csv_path: str = ""
    json_path: str = ""

    def to_dict(self, *, rows: bool = True) -> dict[str, Any]:
        out = {
            "bag": self.bag,
            "out": self.out,
            "topics": self.topics,
            "stacks": self.stacks,
            "dropped": self.dropped,
            "cycles": self.cycles,
            "missed_cycles": self.missed_cycles,
            "bad_frames": self.bad_frames,
            "states": self.states,
            "faults": self.faults,
            "csv": self.csv_path,
            "json": self.json_path,
        }
        if rows:
            out["rows"] = self.rows
        return out


def _labels_text(labels: np.ndarray | None) -> str:
    if labels is None:
        return ""
    return "/".join(
        "".join("?" if v == -1 else "X" if v == -2 else str(v) for v in row) for row in labels
    )


def _cycle_s(pipeline: Any) -> tuple[float, float]:
    """The control period and the frame timeout of ``pipeline``'s safety monitor, s."""
    cfg = getattr(getattr(pipeline, "monitor", None), "config", None)
    if cfg is None:
        from focusnav.safety import SafetyConfig

        cfg = SafetyConfig()
    return float(cfg.cycle_s), float(cfg.frame_timeout_s)


def _missed_cycles(
    last_ns: int, next_ns: int, *, cycle_ns: int, timeout_ns: int, end: bool = False
) -> tuple[list[int], int]:
    """Cycle times (ns) after ``last_ns`` at which no stack arrived before ``next_ns``.

    A cycle at ``last + k * cycle`` is missed when the next stack comes more than half a
    period after it (jitter is not a dropout), or, at the ``end`` of the bag, when the bag's
    clock reached it. Returns the times to step (up to the first beyond the frame timeout:
    by then the watchdog has judged the gap; later ones would only repeat its stop) and how
    many cycles were missed in all. A gap longer than the frame timeout always gets a step
    just past the timeout (``_PAST_TIMEOUT_NS``), whatever the cycle phase: a log is judged
    by "no stack for more than ``frame_timeout_s``", not by where a cycle happened to fall.
    """
    if next_ns <= last_ns:
        return [], 0
    span = next_ns - last_ns
    count = span // cycle_ns if end else max(0, (2 * span - cycle_ns - 1) // (2 * cycle_ns))
    times: list[int] = []
    for k in range(1, int(count) + 1):
        if k * cycle_ns > timeout_ns:
            break
        times.append(last_ns + k * cycle_ns)
    judge = timeout_ns + _PAST_TIMEOUT_NS
    if span > judge:
        times.append(last_ns + judge)
    return times, int(count)


#: How far past the frame timeout a gap's judging step falls: beyond the rounding of
#: epoch-scale stamps in float seconds (~0.2 us), well inside a cycle.
_PAST_TIMEOUT_NS = 1_000_000


def replay_bag(
    bag: str | Path,
    *,
    topics: Sequence[str],
    out: str | Path,
    pipeline: Any,
    slop: float = 0.01,
    stamp: StampKind = "header",
    progress: bool = True,
    expect_size: tuple[int, int] | None = None,
) -> ReplaySummary:
    """Run every stack of ``topics`` in ``bag`` through ``pipeline``; record into ``out``.

    The bag's own clock drives the pipeline as a live clock would: the control cycles in
    which no stack arrived (a gap of more than half a period, ``SafetyConfig.cycle_s``, after
    a cycle; and the end of the bag when image messages go on but no longer pair) are
    stepped with no images, so the frame-timeout watchdog judges every dropout. A paired
    set that does not decode (a corrupt or empty message, topics of different sizes) is
    handed to the safety layer as that cycle's bad frame, which latches a fault; the replay
    carries on and the summary is written. When no stack of the bag decodes at all, that is
    bad input (InputError).

    Parameters
    ----------
    bag : str or Path
        rosbag2 directory (MCAP or sqlite3) or a bare ``.mcap`` / ``.db3`` file.
    topics : sequence of str
        Image topics, nearest focus first.
    out : str or Path
        Output rosbag2 directory (MCAP storage); must not exist. It receives
        ``/focusnav/depth_map``, ``/cmd_vel``, ``/cmd_vel_stamped`` and ``/focusnav/status``,
        stamped with the stack's newest header stamp and logged at the newest source log
        time, plus ``focusnav_summary.csv`` and ``focusnav_summary.json``. When the replay
        fails with bad input, the output it created is removed.
    pipeline : focusnav.runtime.Pipeline
    slop : float, s
        Pairing slop for the topics' stamps.
    stamp : {"header", "log"}
        Pair by header stamps (default) or bag log times.
    progress : bool
        tqdm progress bar on stderr (only on a terminal).
    expect_size : (width, height), px, optional
        The calibration's footage size (``Calibration.size``): footage of another size is
        refused at its first stack.

    Returns
    -------
    ReplaySummary

    Raises
    ------
    InputError
        ``out`` exists, a topic is missing or not an image, an unsupported encoding, no
        stack paired or none decoded.
    ConfigError
        Footage of another size than ``expect_size`` (a calibration made for other
        footage), or a source whose camera count is not the pipeline's.
    """
    if not isinstance(out, str | os.PathLike):
        raise InputError(f"out: expected a folder path for the output bag, got {out!r}")
    if not callable(getattr(pipeline, "step", None)):
        raise InputError(
            f"pipeline: expected a focusnav.runtime.Pipeline (make_pipeline), got {pipeline!r}"
        )
    if expect_size is not None and (
        not isinstance(expect_size, tuple | list) or len(expect_size) != 2
    ):
        raise InputError(f"expect_size: expected (width, height) in px, got {expect_size!r}")
    out_path = Path(out)
    if out_path.exists() or out_path.is_symlink():
        raise InputError(f"bag output {str(out_path)!r} exists already; not overwriting")
    source = BagSource(bag, topics=topics, slop=slop, stamp=stamp)  # validates the topics
    n_cameras = getattr(getattr(pipeline, "rig", None), "n_cameras", None)
    if n_cameras is not None and len(source.topics) != n_cameras:
        source.close()
        raise InputError(
            f"topics: {len(source.topics)} image topics, but the pipeline's rig has "
            f"{n_cameras} cameras; give one topic per camera, nearest focus first"
        )
    try:
        return _replay(
            source,
            bag,
            topics,
            out_path,
            pipeline,
            slop=slop,
            progress=progress,
            expect_size=expect_size,
        )
    except FocusnavError:
        # bad input found part-way: do not leave a half-written output behind (it did not
        # exist before this run, checked above)
        if out_path.is_dir() and not out_path.is_symlink():
            shutil.rmtree(out_path, ignore_errors=True)
        elif out_path.exists() or out_path.is_symlink():
            out_path.unlink(missing_ok=True)
        raise


def _replay(
    source: BagSource,
    bag: str | Path,
    topics: Sequence[str],
    out_path: Path,
    pipeline: Any,
    *,
    slop: float,
    progress: bool,
    expect_size: tuple[int, int] | None,
) -> ReplaySummary:
    from tqdm import tqdm

    summary = ReplaySummary(bag=str(bag), out=str(out_path), topics=list(source.topics))
    cycle, timeout = _cycle_s(pipeline)
    cycle_ns, timeout_ns = round(cycle * 1e9), round(timeout * 1e9)
    last: tuple[int, int] | None = None  # (stamp_ns, log_ns) of the last cycle with a stack
    bad_stacks = 0

    with source, BagRecorder(out_path) as rec:

        def step(
            stamp_ns: int,
            log_ns: int,
            images: Any,
            stamps: np.ndarray | None,
            index: int | None,
        ) -> None:
            t = stamp_ns * 1e-9
            if images is None:
                result = pipeline.step(t, None)
            else:
                result = pipeline.step(t, images, stamps=stamps)
            labels = None if result.depth is None else np.asarray(result.depth.labels)
            if labels is not None:
                rec.write_depth(stamp_ns, labels, log_ns=log_ns)
            rec.write_cmd(stamp_ns, result.command.v, result.command.omega, log_ns=log_ns)
            status = {
                "state": result.state,
                "reason": result.command.reason,
                "events": list(result.events),
            }
            rec.write_status(stamp_ns, json.dumps(status), log_ns=log_ns)
            summary.cycles += 1
            summary.states[result.state] = summary.states.get(result.state, 0) + 1
            if result.state == "fault":
                summary.faults.extend(e for e in result.events if e not in summary.faults)
            summary.rows.append(
                {
                    "index": index,
                    "stamp_ns": stamp_ns,
                    "log_ns": log_ns,
                    "labels": None if labels is None else labels.tolist(),
                    "v": result.command.v,
                    "omega": result.command.omega,
                    "reason": result.command.reason,
                    "state": result.state,
                    "events": list(result.events),
                }
            )

        def fill(until_ns: int, *, end: bool = False) -> None:
            if last is None:
                return
            times, missed = _missed_cycles(
                last[0], until_ns, cycle_ns=cycle_ns, timeout_ns=timeout_ns, end=end
            )
            summary.missed_cycles += missed
            for t_ns in times:
                step(t_ns, last[1] + (t_ns - last[0]), None, None, None)

        bar = tqdm(desc="replay", unit="stack", disable=None if progress else True, leave=False)
        interrupted = False
        try:
            for item in source.items():
                stamp_ns = int(np.asarray(item.stamps_ns).max())
                if isinstance(item, BadStack):
                    log_ns = int(np.asarray(item.log_ns).max())
                    images: Any = item.frames
                    summary.bad_frames.extend(item.problems)
                    bad_stacks += 1
                else:
                    log_ns = int(np.asarray(item.extra["log_ns"]).max())
                    images = item.images
                    if expect_size is not None:
                        check_footage_size(expect_size, images, what=f"{bag} stack {item.index}")
                        expect_size = None  # a later change of size is the monitor's
                fill(stamp_ns)
                step(stamp_ns, log_ns, images, item.stamps, item.index)
                last = (stamp_ns, log_ns)
                summary.stacks += 1
                bar.update(1)
            if source.latest_ns is not None:
                fill(source.latest_ns, end=True)  # streams that stopped pairing before the end
        except KeyboardInterrupt:
            # Ctrl-C: the output bag closes (below), and the cycles replayed so far get their
            # summary; then the interrupt goes on to the caller
            interrupted = True
        finally:
            bar.close()
        summary.dropped = source.dropped
    if interrupted and summary.stacks == 0:
        raise KeyboardInterrupt
    if summary.stacks == 0:
        raise InputError(
            f"{bag}: no stack of {', '.join(topics)} paired within --slop {slop:g} s "
            f"({summary.dropped} messages dropped); try a larger --slop or --stamp log"
        )
    if bad_stacks == summary.stacks:
        # not one frame of the log reads: that is how the bag was written, not a sensor fault
        more = len(summary.bad_frames) - 1
        raise InputError(
            f"{bag}: none of the {summary.stacks} stacks of {', '.join(topics)} decodes: "
            f"{summary.bad_frames[0]}" + (f" (and {more} more bad frames)" if more else "")
        )
    summary.csv_path = str(out_path / SUMMARY_CSV)
    summary.json_path = str(out_path / SUMMARY_JSON)
    with open(summary.csv_path, "w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(
            ["index", "stamp_ns", "log_ns", "v", "omega", "reason", "state", "events", "labels"]
        )
        for row in summary.rows:
            writer.writerow(
                [
                    "" if row["index"] is None else row["index"],
                    row["stamp_ns"],
                    row["log_ns"],
                    repr(row["v"]),
                    repr(row["omega"]),
                    row["reason"],
                    row["state"],
                    "; ".join(row["events"]),
                    _labels_text(None if row["labels"] is None else np.asarray(row["labels"])),
                ]
            )
    Path(summary.json_path).write_text(
        json.dumps(summary.to_dict(), indent=1) + "\n", encoding="utf-8"
    )
    if interrupted:
        raise KeyboardInterrupt
    return summary
