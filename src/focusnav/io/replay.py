"""Replay a recorded ROS 2 bag through perception, control and safety into a new bag."""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from focusnav.io.bags import BagRecorder, BagSource, StampKind

__all__ = ["ReplaySummary", "replay_bag"]

SUMMARY_CSV = "focusnav_summary.csv"
SUMMARY_JSON = "focusnav_summary.json"


@dataclass
class ReplaySummary:
    """What a replay did; ``rows`` has one dict per stack."""

    bag: str
    out: str
    topics: list[str]
    stacks: int = 0
    dropped: int = 0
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


def replay_bag(
    bag: str | Path,
    *,
    topics: Sequence[str],
    out: str | Path,
    pipeline: Any,
    slop: float = 0.01,
    stamp: StampKind = "header",
    progress: bool = True,
) -> ReplaySummary:
    """Run every stack of ``topics`` in ``bag`` through ``pipeline``; record into ``out``.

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
        time, plus ``focusnav_summary.csv`` and ``focusnav_summary.json``.
    pipeline : focusnav.runtime.Pipeline
    slop : float, s
        Pairing slop for the topics' stamps.
    stamp : {"header", "log"}
        Pair by header stamps (default) or bag log times.
    progress : bool
        tqdm progress bar on stderr (only on a terminal).

    Returns
    -------
    ReplaySummary
    """
    from tqdm import tqdm

    out_path = Path(out)
    source = BagSource(bag, topics=topics, slop=slop, stamp=stamp)
    summary = ReplaySummary(bag=str(bag), out=str(out_path), topics=list(source.topics))
    with source, BagRecorder(out_path) as rec:
        bar = tqdm(desc="replay", unit="stack", disable=None if progress else True, leave=False)
        try:
            for stack in source:
                assert stack.stamps_ns is not None
                stamp_ns = int(stack.stamps_ns.max())
                log_ns = int(np.asarray(stack.extra["log_ns"]).max())
                result = pipeline.step(stack.t, stack.images, stamps=stack.stamps)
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
                summary.stacks += 1
                summary.states[result.state] = summary.states.get(result.state, 0) + 1
                if result.state == "fault":
                    summary.faults.extend(e for e in result.events if e not in summary.faults)
                summary.rows.append(
                    {
                        "index": stack.index,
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
                bar.update(1)
        finally:
            bar.close()
        summary.dropped = source.dropped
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
                    row["index"],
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
    return summary
