"""``focusnav sim``, ``focusnav render`` and ``focusnav scenarios`` end to end (small images)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from focusnav import depth_map
from focusnav.cli import main

SMALL = ["--set", "rig.width_px=160", "--set", "rig.height_px=120"]


def test_scenarios_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenarios", "--json"]) == 0
    items = json.loads(capsys.readouterr().out)
    assert {"name", "description"} <= set(items[0])
    assert "empty-floor" in [i["name"] for i in items]


KEYS = [
    "scenario",
    "seed",
    "simulated_time_s",
    "distance_m",
    "mean_speed_m_s",
    "static_collisions",
    "human_contacts",
    "falls",
    "dropoff_approaches",
    "dropoff_detections",
    "false_dropoff_stops",
    "doorway_passes",
    "time_stuck_s",
    "min_clearance_m",
    "time_in_danger_s",
    "frames",
    "wall_time_s",
    "vision_frame_rate_hz",
]


def test_sim_writes_the_report_and_prints_metrics(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "rep"
    rc = main(
        [
            "sim",
            "doorway",
            "--duration",
            "2",
            "--seed",
            "4",
            *SMALL,
            "--out",
            str(out),
            "--json",
            "--quiet",
        ]
    )
    cap = capsys.readouterr()
    m = json.loads(cap.out)
    assert all(k in m for k in KEYS)
    # the exit status is 1 exactly when the run was unsafe
    assert rc == (1 if m["static_collisions"] + m["human_contacts"] + m["falls"] > 0 else 0)
    assert m["scenario"] == "doorway" and m["seed"] == 4 and m["frames"] == 8
    assert str(out) in cap.err
    saved = json.loads((out / "metrics.json").read_text())
    assert saved["frames_sha256"] == m["frames_sha256"] and "events" in saved
    for name in ("topdown.png", "strip.png", "run.gif"):
        with Image.open(out / name) as im:
            assert im.size[0] > 100 and im.size[1] > 100


CRASH = """\
name = "crash"
description = "a low box in the blind spot just ahead of the robot"
duration_s = 2
[world]
bounds = [-4, -4, 4, 4]
start = [0, 0, 0]
[[world.floors]]
rect = [-4, -4, 4, 4]
[[world.obstacles]]
type = "box"
name = "low box"
x = 0.45
y = 0
size = [0.2, 1.0]
height = 0.1
"""


def test_sim_exits_1_on_a_collision(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A 10 cm box 0.11 m ahead of the body, below the cameras' view: the ideal sensor sees
    clear floor, the robot drives into the box, and ``focusnav sim`` exits 1."""
    world = tmp_path / "crash.toml"
    world.write_text(CRASH)
    out = tmp_path / "rep"
    args = ["sim", str(world), "--sensor", "ideal", *SMALL, "--no-movie", "--json", "--quiet"]
    rc = main([*args, "--out", str(out)])
    m = json.loads(capsys.readouterr().out)
    assert m["static_collisions"] == 1 and m["human_contacts"] == 0 and m["falls"] == 0
    assert rc == 1


def test_sim_bad_input_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "lectur-room"]) == 2
    assert "did you mean 'lecture-room'" in capsys.readouterr().err
    assert main(["sim", "doorway", "--set", "rig.pich=30"]) == 2
    assert "did you mean 'pitch_deg'" in capsys.readouterr().err
    assert main(["sim", "doorway", "--set", "novalue"]) == 2
    assert main(["sim", "doorway", "--duration", "-1"]) == 2


def test_render_of_a_world_without_people_skips_the_walk(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # nobody to move: a moment a billion seconds in is the start's picture, at once
    # (the people of other worlds walk there step by step, with a progress bar)
    for t in ("0", "1e9"):
        assert main(["render", "empty-floor", "--t", t, *SMALL, "--out", str(tmp_path / t)]) == 0
    capsys.readouterr()
    for i in range(3):
        with Image.open(tmp_path / "0" / f"camera_{i}.png") as a:
            with Image.open(tmp_path / "1e9" / f"camera_{i}.png") as b:
                assert np.array_equal(np.asarray(a), np.asarray(b))


def test_render_writes_cameras_and_prints_labels(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = main(["render", "lecture-room", "--t", "1.0", *SMALL, "--out", str(tmp_path), "--json"])
    assert rc == 0
    res = json.loads(capsys.readouterr().out)
    labels = res["labels"]
    assert len(labels) == 5 and all(len(r) == 8 for r in labels)
    assert all(v in (-2, -1, 0, 1, 2) for r in labels for v in r)
    images = []
    for i in range(3):
        with Image.open(tmp_path / f"camera_{i}.png") as im:
            assert im.size == (160, 120) and im.mode == "L"
            images.append(np.asarray(im))
    # the printed map is focusnav.depth_map of the written images (lossless PNGs)
    dm = depth_map(np.stack(images), grid=(5, 8), measure="sad")
    assert labels == dm.labels.tolist()
    assert res["files"] == [str(tmp_path / f"camera_{i}.png") for i in range(3)]


def test_bad_input_found_by_the_simulator_leaves_no_folder_or_bag(tmp_path: Path) -> None:
    out, bag = tmp_path / "r" / "x", tmp_path / "b"
    args = ["sim", "--duration", "1", "--fault", "blak:camera=1"]
    assert main([*args, "--out", str(out), "--bag", str(bag)]) == 2
    assert not (tmp_path / "r").exists() and not bag.exists()
    kept = tmp_path / "kept"
    kept.mkdir()
    (kept / "notes.txt").write_text("mine")
    assert main([*args, "--out", str(kept)]) == 2
    assert (kept / "notes.txt").read_text() == "mine"  # a folder the user had stays


def test_a_signal_while_the_report_is_written_leaves_it_whole(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """SIGTERM (or a second Ctrl-C) during the report's writing had left a report with some
    files of this run and some of the last; it is now held until the report is done."""
    import os
    import signal

    from focusnav.sim import report

    real = report.write_report

    def interrupted_write(*a, **kw):  # type: ignore[no-untyped-def]
        os.kill(os.getpid(), signal.SIGTERM)  # arrives mid-write
        return real(*a, **kw)

    monkeypatch.setattr(report, "write_report", interrupted_write)
    out = tmp_path / "r"
    rc = main(["sim", "doorway", "--duration", "0.5", *SMALL, "--out", str(out), "--json"])
    captured = capsys.readouterr()
    assert rc == 130
    assert "interrupted while the report was written" in captured.err
    m = json.loads(captured.out)
    assert m["end_reason"] == "duration"
    assert json.loads((out / "metrics.json").read_text())["end_reason"] == "duration"
    assert {p.name for p in out.iterdir()} >= {"metrics.json", "topdown.png", "strip.png"}


def test_an_existing_bag_leaves_no_new_report_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "bag").mkdir()
    out = tmp_path / "new" / "report"
    assert (
        main(["sim", "--duration", "0.25", "--out", str(out), "--bag", str(tmp_path / "bag")]) == 2
    )
    assert "exists already; not overwriting" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()
