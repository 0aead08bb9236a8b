"""The live loop, driven by real video files and a fake clock; the live CLI."""

from __future__ import annotations

import io
import json
import socket
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from _bags import noisy_stacks, read_mcap
from _media import keyboard, write_video

from focusnav.cli import main
from focusnav.io import JsonLinesSink, UdpSink, VideoSource, make_pipeline, run_live


class FakeClock:
    """Every reading advances 2 ms (so processing takes measurable time); sleep jumps ahead."""

    def __init__(self, t0: float = 100.0, tick: float = 0.002) -> None:
        self.t = t0
        self.tick = tick
        self.slept: list[float] = []

    def __call__(self) -> float:
        self.t += self.tick
        return self.t

    def sleep(self, dt: float) -> None:
        assert dt > 0
        self.slept.append(dt)
        self.t += dt


@pytest.fixture(scope="module")
def clips(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    d = tmp_path_factory.mktemp("live")
    stacks = noisy_stacks(keyboard(["32", "16", "01"]), 8, seed=3)
    return [write_video(d / f"cam{k}.avi", [s[k] for s in stacks], fps=30.0) for k in range(3)]


@pytest.fixture()
def no_self_test(tmp_path: Path) -> Path:
    p = tmp_path / "safety.toml"
    p.write_text("[safety]\nfloor_self_test = false\n")
    return p


@pytest.fixture()
def no_timing_faults(tmp_path: Path) -> Path:
    """Safety thresholds for CLI runs on the real clock whose timing is not under test.

    On a loaded machine a sweep's three grabs can spread by most of a second and a frame
    can be seconds old at the decision, which latches ``desync`` or ``latency`` (rightly,
    on a robot). Generous watchdogs keep such runs about what they test; the stopping
    check then needs a slow robot (5 mm/s).
    """
    p = tmp_path / "safety_timing.toml"
    p.write_text(
        "[safety]\nfloor_self_test = false\nlatency_budget_s = 30.0\nframe_timeout_s = 30.0\n"
        "sync_slop_s = 30.0\nv_max_m_s = 0.005\n"
    )
    return p


def test_run_live_paces_and_measures_with_fake_clock(clips: list[Path], no_self_test: Path) -> None:
    clock = FakeClock()
    out = io.StringIO()
    receiver = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    receiver.bind(("127.0.0.1", 0))
    receiver.settimeout(5.0)
    udp = UdpSink("127.0.0.1", receiver.getsockname()[1])
    pipeline = make_pipeline(n_cameras=3, safety=no_self_test)
    try:
        with VideoSource(clips) as src:
            report = run_live(
                src,
                pipeline,
                rate=4.0,
                sinks=[JsonLinesSink(out), udp],
                clock=clock,
                sleep=clock.sleep,
            )
        datagrams = [json.loads(receiver.recv(65536)) for _ in range(10)]
    finally:
        udp.close()
        receiver.close()
    lines = [json.loads(x) for x in out.getvalue().splitlines()]
    # 8 stacks, one more cycle without a frame when the videos end, then the shutdown zero
    assert len(lines) == 10 and datagrams == lines
    assert [r["index"] for r in lines] == [*range(8), None, None]
    assert lines[-1]["reason"] == "shutdown" and lines[-1]["v"] == 0.0 and lines[-1]["omega"] == 0.0
    assert all(r["labels"] is not None for r in lines[:8])
    assert np.asarray(lines[0]["labels"])[0].tolist().count(0) >= 6  # far at the top
    times = np.array([r["t"] for r in lines[:8]])
    np.testing.assert_allclose(np.diff(times), 0.25, atol=0.005)  # paced at 4 Hz
    assert report.steps == 9 and report.overruns == 0 and report.dropped_frames == 0
    assert len(report.latencies_s) == 8
    # the fake clock is read once between the frame's delivery and the command leaving
    assert report.percentile_ms(50) == pytest.approx(2.0)
    assert report.percentile_ms(99) == pytest.approx(2.0)
    assert report.ended == "the source has no more frames"
    assert "p50" in report.summary_line() and "0 dropped frames" in report.summary_line()


def test_summary_line_names_the_faults_that_latched() -> None:
    from focusnav.io.loop import LiveReport

    quiet = LiveReport(steps=3, ended="3 cycles done")
    assert "faults" not in quiet.summary_line()
    fault = "desync: stamps spread 301.1 ms > slop 120.0 ms"
    report = LiveReport(steps=3, faults=[fault], ended="3 cycles done")
    assert report.summary_line().endswith(f"3 cycles done; faults: {fault}")


def test_run_live_counts_overruns(clips: list[Path], no_self_test: Path) -> None:
    clock = FakeClock(tick=0.2)  # every clock reading costs 0.2 s: each cycle overruns 0.25 s
    pipeline = make_pipeline(n_cameras=3, safety=no_self_test)
    with VideoSource(clips) as src:
        report = run_live(src, pipeline, rate=4.0, clock=clock, sleep=clock.sleep, max_steps=3)
    assert report.steps == 3 and report.overruns == 3 and clock.slept == []
    assert report.ended == "3 cycles done"
    # one clock reading between the frame's delivery and the command leaving
    assert report.latencies_s == pytest.approx([0.2, 0.2, 0.2])


def test_live_cli_on_video_cameras(
    clips: list[Path], no_timing_faults: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cams = ",".join(str(c) for c in clips)
    code = main(
        [
            "live",
            "--cameras",
            cams,
            "--rate",
            "40",
            "--safety",
            str(no_timing_faults),
            "--slop",
            "30",  # grab-time pairing is not under test here (a loaded machine)
            "--max-steps",
            "5",
            "--json",
            "--focus",
            "250,120,60",
        ]
    )
    captured = capsys.readouterr()
    assert code == 0, captured.err
    lines = [json.loads(x) for x in captured.out.splitlines()]
    summary = lines[-1]["summary"]
    assert summary["steps"] == 5 and summary["latency_p50_ms"] > 0
    assert summary["latency_p99_ms"] >= summary["latency_p50_ms"]
    assert [r["index"] for r in lines[:5]] == [0, 1, 2, 3, 4]
    assert lines[5]["reason"] == "shutdown"
    assert "focus 250 did NOT take" in captured.err and "latency p50" in captured.err


def test_live_cli_video_file_runs_out(
    clips: list[Path], no_timing_faults: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # a recording that reaches its end ends the run normally (a device that stops
    # delivering stays a failure: test_live_cli_device_that_stops_is_a_failure)
    cams = ",".join(str(c) for c in clips)
    code = main(
        [
            "live",
            "--cameras",
            cams,
            "--rate",
            "50",
            "--safety",
            str(no_timing_faults),
            "--slop",
            "1.0",  # grab-time pairing is not under test here (a loaded machine)
            "--bag",
            str(tmp_path / "run"),
        ]
    )
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert f"the file source {str(clips[0])!r} has no more frames" in captured.err
    assert "delivered no frame" not in captured.err
    assert captured.out == ""  # --bag alone: nothing on stdout
    msgs = read_mcap(tmp_path / "run")
    topics = {m[0] for m in msgs}
    assert {
        "/focusnav/camera/near/image_raw",
        "/focusnav/depth_map",
        "/cmd_vel",
        "/cmd_vel_stamped",
    } <= topics
    near = [m[3] for m in msgs if m[0] == "/focusnav/camera/near/image_raw"]
    assert len(near) == 8 and (near[0].height, near[0].width, near[0].encoding) == (
        180,
        320,
        "mono8",
    )
    cmds = [m for m in msgs if m[0] == "/cmd_vel"]
    assert len(cmds) == 10 and cmds[-1][3].linear.x == 0.0
    logs = [m[2] for m in cmds]
    assert logs == sorted(logs)


def test_live_cli_sweep_reports_motion(
    tmp_path: Path, no_timing_faults: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = keyboard(["32", "16", "01"])
    frames = [f for s in noisy_stacks(base, 3, seed=9) for f in s]
    sweep = write_video(tmp_path / "sweep.avi", frames)
    code = main(
        [
            "live",
            "--sweep",
            str(sweep),
            "--focus",
            "200,100,40",
            "--rate",
            "50",
            "--safety",
            str(no_timing_faults),
            "--slop",
            "30",  # the grabs' spread is not under test here (a loaded machine)
            "--max-steps",
            "3",
        ]
    )
    captured = capsys.readouterr()
    assert code == 0, captured.err
    lines = [json.loads(x) for x in captured.out.splitlines()]
    assert len(lines[0]["motion_px"]) == 2 and max(lines[0]["motion_px"]) < 1.0
    # a recorded sweep has its focus steps in its frames: no warning that focus never took
    assert "did not vary focus" not in captured.err


def test_live_cli_no_camera_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["live", "--cameras", "97,98,99"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.splitlines() == [
        "focusnav: error: no camera at device 97 (OpenCV could not open it)"
    ]


def test_live_cli_show_needs_gui(capsys: pytest.CaptureFixture[str]) -> None:
    import cv2

    if "GUI:                           NONE" not in cv2.getBuildInformation():
        pytest.skip("this OpenCV has a GUI")
    code = main(["live", "--cameras", "0,1,2", "--show"])
    err = capsys.readouterr().err
    assert code == 2 and "--show needs an OpenCV with a GUI" in err


def test_live_cli_bad_udp(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["live", "--cameras", "0,1,2", "--udp", "localhost"]) == 2
    assert "expected HOST:PORT" in capsys.readouterr().err


def test_sigterm_ends_a_live_run_with_its_bag_finished(
    tmp_path: Path, no_timing_faults: Path
) -> None:
    """``systemctl stop`` or ``kill`` sends SIGTERM: the run ends at the next cycle as Ctrl-C
    does, with the final stop sent and the bag closed (metadata written, readable)."""
    import signal
    import subprocess
    import sys
    import time

    from focusnav.io import bag_topics

    stacks = noisy_stacks(keyboard(["32", "16", "01"]), 8, seed=3)
    # long videos: the run is still going when the signal comes
    cams = [
        write_video(tmp_path / f"c{k}.avi", [s[k] for s in stacks] * 40, fps=30.0) for k in range(3)
    ]
    bag = tmp_path / "run"
    cmd = [sys.executable, "-m", "focusnav", "live", "--cameras", ",".join(map(str, cams))]
    cmd += ["--rate", "4", "--safety", str(no_timing_faults), "--slop", "30", "--bag", str(bag)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not bag.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        time.sleep(2.0)  # a few cycles recorded
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert "terminated (SIGTERM)" in err and "Traceback" not in err, err
    assert (bag / "metadata.yaml").is_file()
    topics = bag_topics(bag)
    assert "/cmd_vel" in topics
    msgs = read_mcap(bag)
    assert len([m for m in msgs if m[0] == "/cmd_vel"]) >= 2


def test_a_live_bag_keeps_each_cameras_capture_stamp(
    tmp_path: Path, clips: list[Path], no_timing_faults: Path
) -> None:
    from focusnav.io import BagSink, CameraSource

    pipe = make_pipeline(n_cameras=3, safety=no_timing_faults, sync_slop_s=30.0)
    sink = BagSink(tmp_path / "bag")
    try:
        run_live(CameraSource(clips, slop=30.0), pipe, rate=40, sinks=[sink], max_steps=4)
    finally:
        sink.close()
    assert sink.stamps_on_clock  # a camera stamps its grabs on the loop's clock
    msgs = read_mcap(tmp_path / "bag")

    def ns(m):  # type: ignore[no-untyped-def]
        return m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec

    cams = sorted({t for t, *_ in msgs if t.startswith("/focusnav/camera/")})
    per_cam = [[ns(m) for t, _, _, m in msgs if t == c] for c in cams]
    cmd = [ns(m) for t, _, _, m in msgs if t == "/cmd_vel_stamped"]
    assert len(cams) == 3 and all(len(p) == len(per_cam[0]) >= 3 for p in per_cam)
    stacks = list(zip(*per_cam, strict=True))
    # grabbed one after another: the stamps of a stack differ, and none is after its cycle
    assert any(len(set(s)) > 1 for s in stacks)
    assert all(max(s) <= c for s, c in zip(stacks, cmd, strict=False))


def test_a_bag_of_video_files_stamps_each_stack_with_its_cycle(
    tmp_path: Path, clips: list[Path], no_self_test: Path
) -> None:
    from focusnav.io import BagSink

    pipe = make_pipeline(n_cameras=3, safety=no_self_test)
    sink = BagSink(tmp_path / "bag")
    try:
        run_live(VideoSource(clips), pipe, rate=40, sinks=[sink], max_steps=3)
    finally:
        sink.close()
    assert not sink.stamps_on_clock  # file stamps are frame times, not the loop's clock
    msgs = read_mcap(tmp_path / "bag")

    def ns(m: Any) -> int:
        return m.header.stamp.sec * 10**9 + m.header.stamp.nanosec

    cams = [f"/focusnav/camera/{name}/image_raw" for name in ("near", "medium", "far")]
    assert {t for t, *_ in msgs if t.startswith("/focusnav/camera/")} == set(cams)
    # three cycles, then the final (imageless) shutdown stop; one distinct stamp each
    cmd = [ns(m) for t, _, _, m in msgs if t == "/cmd_vel_stamped"]
    assert len(cmd) == 4 and cmd == sorted(set(cmd))
    for c in cams:
        # one image per cycle, each stamped (in full) with the time of its own cycle
        assert [ns(m) for t, _, _, m in msgs if t == c] == cmd[:3]


def test_a_bag_of_float_images_warns_once_and_keeps_the_rest(
    tmp_path: Path, no_self_test: Path
) -> None:
    from focusnav.io import BagSink
    from focusnav.io.stack import FrameSource, Stack

    frames = [s.astype(np.float32) for s in noisy_stacks(keyboard(["32", "16", "01"]), 3)]

    class FloatStacks(FrameSource):
        n = 3

        def __iter__(self):  # type: ignore[no-untyped-def]
            for i, images in enumerate(frames):
                yield Stack(images, np.full(3, 0.25 * i), i)

    sink = BagSink(tmp_path / "bag")
    with pytest.warns(UserWarning, match="float32 images are not recorded") as seen:
        try:
            run_live(FloatStacks(), make_pipeline(n_cameras=3, safety=no_self_test), rate=40,
                     sinks=[sink], max_steps=3)  # fmt: skip
        finally:
            sink.close()
    assert len([w for w in seen if "not recorded" in str(w.message)]) == 1
    assert sink.skipped_float_stacks == 3
    topics = {t for t, *_ in read_mcap(tmp_path / "bag")}
    assert not any(t.startswith("/focusnav/camera/") for t in topics)
    assert {"/cmd_vel", "/focusnav/depth_map", "/focusnav/status"} <= topics
