"""Replay's watchdog on the bag's clock, bad frames, clean-up, and up-front option checks."""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from pathlib import Path

import cv2
import numpy as np
import pytest
from _bags import TOPICS, noisy_stacks, write_rosbags
from _media import keyboard

from focusnav.cli import main
from focusnav.io import make_pipeline, run_live, save_calibration
from focusnav.io.stack import FrameSource, Stack

T0_NS = 1_700_000_000_000_000_000


@pytest.fixture(scope="module")
def stacks() -> list[np.ndarray]:
    return noisy_stacks(keyboard(["32", "16", "01"]), 12, seed=7)


@pytest.fixture()
def no_self_test(tmp_path: Path) -> Path:
    # the keyboard is not a floor: switch the floor self-test off, knowingly
    p = tmp_path / "safety.toml"
    p.write_text("[safety]\nfloor_self_test = false\n")
    return p


def write_bag(
    path: Path,
    stacks: Sequence[np.ndarray],
    *,
    times_s: Sequence[float],
    offsets_s: Sequence[float] = (0.0, 0.0015, 0.003),
    skip: Sequence[tuple[int, int]] = (),
    corrupt: Sequence[tuple[int, int]] = (),
    cut: Sequence[tuple[int, int]] = (),
) -> Path:
    """Image messages of stack i, camera k at ``times_s[i] + offsets_s[k]``; ``skip`` lists
    (i, k) not written, ``corrupt`` (i, k) written with a truncated buffer, ``cut`` (i, k)
    written as a message whose serialised bytes are cut short (it does not deserialise)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    msgs = []
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = [writer.add_connection(t, "sensor_msgs/msg/Image", typestore=ts) for t in TOPICS]
        for i, stack in enumerate(stacks):
            for k, img in enumerate(stack):
                if (i, k) in skip:
                    continue
                st = T0_NS + round((times_s[i] + offsets_s[k]) * 1e9)
                h, w = img.shape
                data = img.reshape(-1)[: 10 if (i, k) in corrupt else None]
                msg = T["sensor_msgs/msg/Image"](
                    header=T["std_msgs/msg/Header"](
                        stamp=T["builtin_interfaces/msg/Time"](sec=st // 10**9, nanosec=st % 10**9),
                        frame_id="c",
                    ),
                    height=h,
                    width=w,
                    encoding="mono8",
                    is_bigendian=0,
                    step=w,
                    data=np.ascontiguousarray(data),
                )
                raw = ts.serialize_cdr(msg, msg.__msgtype__)
                msgs.append((st + 1_000_000, conns[k], raw[:60] if (i, k) in cut else raw))
        for log, conn, data in sorted(msgs, key=lambda m: m[0]):
            writer.write(conn, log, data)
    return path


def replay(bag: Path, out: Path, *extra: str) -> int:
    return main(["replay", str(bag), "--image-topics", ",".join(TOPICS), "--out", str(out), *extra])


def summary(out: Path) -> dict:
    return json.loads((out / "focusnav_summary.json").read_text())


# ------------------------------------------------------------- finding 1: the watchdog


def test_replay_gap_in_the_bag_latches_frame_timeout(
    tmp_path: Path, stacks: list[np.ndarray], no_self_test: Path, capsys: pytest.CaptureFixture
) -> None:
    times = [0.25 * i for i in range(6)] + [1.25 + 3.25 + 0.25 * i for i in range(6)]
    bag = write_bag(tmp_path / "gap", stacks, times_s=times)
    code = replay(bag, tmp_path / "out", "--safety", str(no_self_test))
    err = capsys.readouterr().err
    assert code == 1 and "frame_timeout: no stack for 0.601 s" in err
    s = summary(tmp_path / "out")
    assert s["missed_cycles"] == 12 and s["stacks"] == 12
    missed = [r for r in s["rows"] if r["index"] is None]
    assert missed and missed[-1]["state"] == "fault" and missed[-1]["v"] == 0.0


def test_replay_camera_that_stops_latches_frame_timeout_at_the_end(
    tmp_path: Path, stacks: list[np.ndarray], no_self_test: Path, capsys: pytest.CaptureFixture
) -> None:
    skip = [(i, 1) for i in range(5, 12)]  # the medium camera stops after stack 4
    bag = write_bag(tmp_path / "stop", stacks, times_s=[0.25 * i for i in range(12)], skip=skip)
    code = replay(bag, tmp_path / "out", "--safety", str(no_self_test))
    err = capsys.readouterr().err
    assert code == 1 and "frame_timeout" in err
    assert summary(tmp_path / "out")["stacks"] == 5


@pytest.mark.parametrize(("gap_s", "fault"), [(0.59, False), (0.7, True), (0.8, True)])
def test_replay_gap_just_past_the_timeout_latches_whatever_the_cycle_phase(
    tmp_path: Path, stacks: list[np.ndarray], no_self_test: Path, gap_s: float, fault: bool
) -> None:
    # 0.6 s frame timeout; 0.7 and 0.8 s gaps fall between the 0.25 s cycles' judging points
    times = [0.25 * i for i in range(6)] + [1.25 + gap_s + 0.25 * i for i in range(6)]
    bag = write_bag(tmp_path / "gap", stacks, times_s=times)
    code = replay(bag, tmp_path / "out", "--safety", str(no_self_test))
    assert code == (1 if fault else 0)
    assert any("frame_timeout" in f for f in summary(tmp_path / "out")["faults"]) == fault


def test_replay_regular_bag_has_no_missed_cycles(
    tmp_path: Path, stacks: list[np.ndarray], no_self_test: Path
) -> None:
    # 4 Hz with a few ms of jitter, one dropped stack (0.5 s gap, ridden out as in live)
    times = [0.25 * i + 0.004 * (i % 3) for i in range(12) if i != 7]
    bag = write_bag(tmp_path / "ok", stacks[:11], times_s=times)
    assert replay(bag, tmp_path / "out", "--safety", str(no_self_test)) == 0
    s = summary(tmp_path / "out")
    assert s["missed_cycles"] == 1 and s["faults"] == [] and len(s["rows"]) == 12


# ------------------------------------------------ findings 2, 4: options checked up front


def test_replay_unknown_measure_is_bad_input_before_anything_runs(
    tmp_path: Path, stacks: list[np.ndarray], capsys: pytest.CaptureFixture
) -> None:
    bag = write_rosbags(tmp_path / "in", stacks[:4])
    assert replay(bag, tmp_path / "out", "--measure", "nope") == 2
    err = capsys.readouterr().err
    assert "--measure: unknown focus measure 'nope'" in err and "sad" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("slop", ["-1", "nan", "0"])
def test_replay_bad_slop_is_bad_input(
    tmp_path: Path, stacks: list[np.ndarray], slop: str, capsys: pytest.CaptureFixture
) -> None:
    bag = write_rosbags(tmp_path / "in", stacks[:4])
    assert replay(bag, tmp_path / "out", "--slop", slop) == 2
    assert "--slop" in capsys.readouterr().err and not (tmp_path / "out").exists()


def test_replay_slop_is_also_the_monitors_sync_slop(
    tmp_path: Path, stacks: list[np.ndarray], no_self_test: Path, capsys: pytest.CaptureFixture
) -> None:
    bag = write_bag(
        tmp_path / "jit", stacks, times_s=[0.25 * i for i in range(12)], offsets_s=(0, 0.015, 0.03)
    )
    assert replay(bag, tmp_path / "o1", "--slop", "0.01") == 2
    assert "try a larger --slop" in capsys.readouterr().err
    assert replay(bag, tmp_path / "o2", "--slop", "0.05", "--safety", str(no_self_test)) == 0
    assert summary(tmp_path / "o2")["faults"] == []


# ------------------------------------------------ finding 3: bad frames and clean-up


def test_replay_one_corrupt_frame_is_a_sensor_fault_and_the_summary_is_written(
    tmp_path: Path, stacks: list[np.ndarray], no_self_test: Path, capsys: pytest.CaptureFixture
) -> None:
    bag = write_bag(
        tmp_path / "bad", stacks, times_s=[0.25 * i for i in range(12)], corrupt=[(6, 1)]
    )
    code = replay(bag, tmp_path / "out", "--safety", str(no_self_test))
    err = capsys.readouterr().err
    assert code == 1
    assert "bad frame: /cam/medium/image_raw at" in err and "needs 57600 bytes" in err
    assert "bad_input: images[1]" in err
    s = summary(tmp_path / "out")
    assert s["stacks"] == 12 and len(s["bad_frames"]) == 1 and len(s["rows"]) == 12
    assert s["rows"][6]["state"] == "fault" and s["rows"][5]["state"] != "fault"


def test_replay_a_message_that_does_not_deserialise_is_a_bad_frame_of_its_camera(
    tmp_path: Path, stacks: list[np.ndarray], no_self_test: Path, capsys: pytest.CaptureFixture
) -> None:
    bag = write_bag(tmp_path / "cut", stacks, times_s=[0.25 * i for i in range(12)], cut=[(6, 2)])
    code = replay(bag, tmp_path / "out", "--safety", str(no_self_test))
    err = capsys.readouterr().err
    assert code == 1, err
    assert "bad frame: /cam/far/image_raw: cannot deserialise the message at log time" in err
    assert "bad_input: images[2]" in err  # the camera whose message was cut
    s = summary(tmp_path / "out")
    assert len(s["bad_frames"]) == 1 and s["stacks"] == 12  # 11 stacks and the bad frame
    states = [r["state"] for r in s["rows"]]
    first = states.index("fault")
    assert "fault" not in states[:first] and all(x == "fault" for x in states[first:])
    assert s["rows"][first]["stamp_ns"] >= s["rows"][first - 1]["stamp_ns"]


def test_replay_bad_input_removes_only_the_output_it_created(
    tmp_path: Path, stacks: list[np.ndarray], capsys: pytest.CaptureFixture
) -> None:
    every = [(i, k) for i in range(4) for k in range(3)]
    bag = write_bag(
        tmp_path / "bad", stacks[:4], times_s=[0.25 * i for i in range(4)], corrupt=every
    )
    assert replay(bag, tmp_path / "out", "--stamp", "header") == 2
    err = capsys.readouterr().err
    assert "none of the 4 stacks" in err and "needs 57600 bytes" in err
    assert not (tmp_path / "out").exists()
    # an empty bag (no message on the topics)
    empty = write_bag(tmp_path / "empty", [], times_s=[])
    assert replay(empty, tmp_path / "out2") == 2
    assert "no stack of" in capsys.readouterr().err and not (tmp_path / "out2").exists()
    # the next run is not refused for a leftover, and something that existed is kept
    good = write_rosbags(tmp_path / "good", stacks[:4])
    keep = tmp_path / "keep"
    keep.mkdir()
    (keep / "mine.txt").write_text("x")
    assert replay(good, keep) == 2
    assert "exists already" in capsys.readouterr().err and (keep / "mine.txt").exists()


def test_replay_unsupported_encoding_leaves_no_output(
    tmp_path: Path, stacks: list[np.ndarray], capsys: pytest.CaptureFixture
) -> None:
    bag = write_rosbags(tmp_path / "in", stacks[:3], encoding="yuv422")
    assert replay(bag, tmp_path / "out") == 2
    assert "'yuv422' is not supported" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


# ------------------------------------------------ finding 9: empty image message


def test_empty_image_message_says_empty() -> None:
    from types import SimpleNamespace

    from focusnav.io.bags import CorruptMessage, decode_image

    msg = SimpleNamespace(
        encoding="mono8", height=0, width=0, step=0, data=np.zeros(0, np.uint8), is_bigendian=0
    )
    with pytest.raises(CorruptMessage, match=r"/cam/a at 5 ns: the image is empty \(height 0"):
        decode_image(msg, "sensor_msgs/msg/Image", what="/cam/a at 5 ns")


# ------------------------------------------------ finding 8: calibration size


def test_replay_refuses_a_calibration_of_another_size(
    tmp_path: Path, stacks: list[np.ndarray], capsys: pytest.CaptureFixture
) -> None:
    from focusnav.io import calibrate_floor

    cal = tmp_path / "rig.toml"
    save_calibration(calibrate_floor(stacks, fit_gain=False, min_stability=0.5), cal)
    text = cal.read_text().replace("width_px = 320", "width_px = 640")
    cal.write_text(text)
    bag = write_rosbags(tmp_path / "in", stacks[:4])
    assert replay(bag, tmp_path / "out", "--calibration", str(cal)) == 2
    err = capsys.readouterr().err
    assert "calibration: made from 640x180 px footage" in err and "is 320x180 px" in err
    assert not (tmp_path / "out").exists()


# ------------------------------------------------ findings 2, 5: live options


@pytest.mark.parametrize(
    ("option", "value"),
    [
        ("--max-steps", "-1"),
        ("--max-steps", "0"),
        ("--duration", "-1"),
        ("--duration", "0"),
        ("--duration", "nan"),
        ("--measure", "nope"),
        ("--slop", "-1"),
        ("--rate", "nan"),
    ],
)
def test_live_rejects_nonsense_options_before_opening_a_device(
    option: str, value: str, capsys: pytest.CaptureFixture
) -> None:
    # device 99 does not exist: the options must be refused before it is looked for
    assert main(["live", "--cameras", "98,99", f"{option}={value}"]) == 2
    err = capsys.readouterr().err
    assert f"focusnav: error: {option}:" in err and "no camera" not in err


# ------------------------------------------------ live: a stalled source


class _StallingSource(FrameSource):
    """Three stacks; the clock jumps ``stall_s`` while the third is awaited."""

    def __init__(self, base: list[np.ndarray], clock: _Clock, stall_s: float) -> None:
        super().__init__()
        self.n = 3
        self.base, self.clock, self.stall_s = base, clock, stall_s

    def __iter__(self) -> Iterator[Stack]:
        for i, images in enumerate(self.base[:3]):
            if i == 2:
                self.clock.t += self.stall_s
            yield Stack(images=images, stamps=np.zeros(3), index=i)


class _Clock:
    def __init__(self) -> None:
        self.t = 10.0

    def __call__(self) -> float:
        self.t += 0.001
        return self.t

    def sleep(self, dt: float) -> None:
        self.t += dt


def test_run_live_judges_a_source_that_stalls(stacks: list[np.ndarray], no_self_test: Path) -> None:
    clock = _Clock()
    src = _StallingSource(stacks, clock, stall_s=2.0)
    pipe = make_pipeline(n_cameras=3, safety=no_self_test)
    report = run_live(src, pipe, rate=4.0, clock=clock, sleep=clock.sleep)
    assert any(f.startswith("frame_timeout: no stack for 2.") for f in report.faults)
    # a source that keeps up never gets such a cycle
    clock2 = _Clock()
    pipe2 = make_pipeline(n_cameras=3, safety=no_self_test)
    ok = run_live(
        _StallingSource(stacks, clock2, 0.0), pipe2, rate=4.0, clock=clock2, sleep=clock2.sleep
    )
    assert ok.faults == [] and ok.steps == 4  # 3 stacks + the end-of-source cycle


def test_run_live_rejects_bad_limits(stacks: list[np.ndarray], no_self_test: Path) -> None:
    from focusnav import InputError

    pipe = make_pipeline(n_cameras=3, safety=no_self_test)
    with pytest.raises(InputError, match="max_steps"):
        run_live(_StallingSource(stacks, _Clock(), 0.0), pipe, rate=4.0, max_steps=-1)
    with pytest.raises(InputError, match="duration_s"):
        run_live(_StallingSource(stacks, _Clock(), 0.0), pipe, rate=4.0, duration_s=float("nan"))


# ------------------------------------------------ finding 6: a device that stops


def test_camera_device_that_stops_delivering_is_still_a_failure(
    tmp_path: Path, stacks: list[np.ndarray], monkeypatch: pytest.MonkeyPatch
) -> None:
    from _media import write_video

    from focusnav.io import camera

    paths = [str(write_video(tmp_path / f"c{k}.avi", [s[k] for s in stacks[:3]])) for k in range(3)]
    monkeypatch.setattr(camera, "_is_file", lambda device: False)  # as if /dev/video0
    with camera.CameraSource(paths, slop=1.0) as src:
        assert len(list(src)) == 3
    assert src.ended is None and src.error is not None and "delivered no frame" in src.error


# ------------------------------------------------ finding 7: calibrate


def _write_pngs(d: Path, clip: Sequence[np.ndarray]) -> str:
    d.mkdir()
    for i, s in enumerate(clip):
        for k, img in enumerate(s):
            cv2.imwrite(str(d / f"s{i:02d}_c{k}.png"), img)
    return str(d / "*.png")


def test_calibrate_refuses_gains_a_uniform_floor_does_not_determine(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    # identical cameras (same mean brightness), fine texture defocused by different amounts:
    # block means vary only with texture, which defocus changes; a least-squares gain fit
    # then shrinks towards 0 (the tester's 1.00/0.93/0.84) - refused, not written
    rng = np.random.default_rng(0)
    clip = []
    for _ in range(5):
        base = rng.normal(100, 30, (240, 320))
        imgs = [cv2.GaussianBlur(base, (0, 0), s) if s else base for s in (0.0, 2.0, 4.0)]
        clip.append(np.stack([np.clip(im, 1, 254) for im in imgs]).astype(np.uint8))
    glob = _write_pngs(tmp_path / "clip", clip)
    out = tmp_path / "cal.toml"
    assert main(["calibrate", glob, "--n", "3", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "gain normalisation: camera 1's block brightness correlates only" in err
    assert "--no-gain" in err and not out.exists()


def test_calibrate_checks_out_and_slop_before_the_work(
    tmp_path: Path, stacks: list[np.ndarray], capsys: pytest.CaptureFixture
) -> None:
    glob = _write_pngs(tmp_path / "clip", stacks[:4])
    assert main(["calibrate", glob, "--out", str(tmp_path / "no" / "dir" / "c.toml")]) == 2
    assert "--out" in capsys.readouterr().err
    d = tmp_path / "adir"
    d.mkdir()
    assert main(["calibrate", glob, "--out", str(d), "--force"]) == 2
    assert "is a directory" in capsys.readouterr().err
    assert main(["calibrate", glob, "--out", str(tmp_path / "c.toml"), "--slop", "-1"]) == 2
    assert "--slop" in capsys.readouterr().err
    assert main(["calibrate", glob, "--out", str(tmp_path / "c.toml"), "--measure", "x"]) == 2
    assert "--measure" in capsys.readouterr().err and not (tmp_path / "c.toml").exists()


def test_calibrate_refuses_two_cameras_whose_floor_reads_far(stacks: list[np.ndarray]) -> None:
    from focusnav.io import CalibrationRefused, calibrate_floor

    # the far camera is the sharper one everywhere: the whole floor reads far (label 0)
    far = [np.stack([cv2.GaussianBlur(s[2], (0, 0), 2.0), s[2]]) for s in stacks[:6]]
    with pytest.raises(CalibrationRefused, match="the floor rows read far"):
        calibrate_floor(far, fit_gain=False, min_margin=1.0)


# ------------------------------------------------------- Python API review (focusnav.io)
def test_replay_refuses_topics_that_do_not_match_the_rig(
    tmp_path: Path, stacks: list[np.ndarray], no_self_test: Path
) -> None:
    from focusnav import InputError
    from focusnav.io import replay_bag

    bag = write_bag(tmp_path / "in", stacks[:4], times_s=[0.25 * i for i in range(4)])
    pipe = make_pipeline(n_cameras=3, safety=no_self_test)
    with pytest.raises(InputError, match="2 image topics, but the pipeline's rig has 3"):
        replay_bag(bag, topics=TOPICS[:2], out=tmp_path / "o", pipeline=pipe, progress=False)
    assert not (tmp_path / "o").exists()
    for kwargs, match in (
        ({"pipeline": None}, "pipeline: expected a focusnav.runtime.Pipeline"),
        ({"pipeline": pipe, "expect_size": (320,)}, r"expect_size: expected \(width, height\)"),
        ({"pipeline": pipe, "out": None}, "out: expected a folder path"),
    ):
        args = {"topics": TOPICS, "out": tmp_path / "o2", "progress": False, **kwargs}
        with pytest.raises(InputError, match=match):
            replay_bag(bag, **args)
    assert not (tmp_path / "o2").exists()


def test_run_live_refuses_a_source_with_another_camera_count(
    tmp_path: Path, stacks: list[np.ndarray], no_self_test: Path
) -> None:
    from focusnav import InputError
    from focusnav.io import ImageFileSource

    files = []
    for k in range(2):
        f = tmp_path / f"0_{k}.png"
        cv2.imwrite(str(f), stacks[0][k])
        files.append(f)
    pipe = make_pipeline(n_cameras=3, safety=no_self_test)
    with pytest.raises(
        InputError, match="delivers 2 images per stack, but the pipeline's rig has 3"
    ):
        run_live(ImageFileSource(files, n=2), pipe, rate=4)
    with pytest.raises(InputError, match=r"source: expected a focusnav\.io FrameSource"):
        run_live(None, pipe, rate=4)  # type: ignore[arg-type]


def test_a_two_camera_rig_runs_with_its_calibration(
    tmp_path: Path, stacks: list[np.ndarray], no_self_test: Path
) -> None:
    """A 2-image clip (the near and far keyboard frames) calibrates; a pipeline made with
    that calibration file and a 2-camera rig steps 2-camera stacks: the calibrated
    normalisation gives the labels, and the floor self-test passes on the calibrated floor
    (an uncalibrated pipeline's faults). Without the rig, or with a bad grid: ConfigError."""
    from focusnav import ConfigError, Rig, depth_map
    from focusnav.io import calibrate_floor

    two = [s[[0, 2]] for s in stacks]
    cal = calibrate_floor(two[:6])
    assert cal.n_cameras == 2 and cal.floor_labels == (0, 0, 0, 1, 1)
    path = save_calibration(cal, tmp_path / "two.toml")
    rig = Rig(focus_m=(0.4, 2.0))
    pipe = make_pipeline(n_cameras=2, rig=rig, calibration=path)
    assert pipe.rig.n_cameras == 2 and pipe.rig.focus_m == (0.4, 2.0) and pipe.grid == (5, 8)
    assert pipe.monitor.expected_floor == (0, 0, 0, 1, 1)
    results = []
    for i, stack in enumerate(two[6:10]):
        res = pipe.step(0.25 * i, stack)
        want = depth_map(stack, grid=cal.grid, measure=cal.measure, normalisation=cal.normalisation)
        np.testing.assert_array_equal(res.depth.labels, want.labels)
        results.append(res)
    # the self-test holds the robot for its first stacks, then the floor passes it
    assert [r.command.reason for r in results[:3]] == ["self_test"] * 3
    assert results[3].state == "ok" and results[3].command.v > 0
    assert not any("floor_self_test" in e for r in results for e in r.events)
    # positive control: the same stacks without the calibration fail the floor self-test
    bare = make_pipeline(n_cameras=2, rig=rig)
    last = [bare.step(0.25 * i, stack) for i, stack in enumerate(two[6:10])][-1]
    assert last.state == "fault" and last.command.reason == "fault:floor_self_test"

    with pytest.raises(ConfigError, match=r"rig=Rig\(focus_m=\.\.\.\)"):
        make_pipeline(n_cameras=2, safety=no_self_test)
    with pytest.raises(ConfigError, match=r"grid: expected \(rows, cols\)"):
        make_pipeline(n_cameras=3, safety=no_self_test, grid=(5, 8, 2))


@pytest.mark.parametrize("port", [0, 99999, -1, True, "9870"])
def test_udp_sink_checks_its_port(port: object) -> None:
    from focusnav import InputError
    from focusnav.io import UdpSink

    with pytest.raises(InputError, match=r"UdpSink port: expected a port in 1\.\.65535"):
        UdpSink("127.0.0.1", port)  # type: ignore[arg-type]


def test_image_files_of_different_depths_are_refused(
    tmp_path: Path, stacks: list[np.ndarray]
) -> None:
    from focusnav import InputError
    from focusnav.io import ImageFileSource

    files = []
    for k in range(3):
        f = tmp_path / f"0_{k}.png"
        img = stacks[0][k]
        cv2.imwrite(str(f), img.astype(np.uint16) * 257 if k == 2 else img)
        files.append(f)
    with pytest.raises(
        InputError, match=r"images differ in depth: 0_0\.png uint8, .*0_2\.png uint16"
    ):
        next(iter(ImageFileSource(files)))


def test_layout_rgb_refuses_a_greyscale_video(tmp_path: Path, stacks: list[np.ndarray]) -> None:
    from focusnav import InputError
    from focusnav.io import VideoSource

    f = tmp_path / "grey.avi"
    h, w = stacks[0][0].shape
    vw = cv2.VideoWriter(str(f), cv2.VideoWriter_fourcc(*"FFV1"), 30.0, (w, h), isColor=False)
    for s in stacks[:3]:
        vw.write(s[0])
    vw.release()
    with pytest.raises(InputError, match=r"layout .rgb. needs colour frames .* identical"):
        list(VideoSource([f], layout="rgb"))


def test_io_argument_types_are_named() -> None:
    from focusnav import InputError
    from focusnav.io import BagRecorder, BagSource, CameraSource, ImageFileSource, VideoSource
    from focusnav.io.bags import labels_to_mono8, mono8_to_labels
    from focusnav.io.stack import StampPairer, bgr_to_grey

    cases = [
        (lambda: VideoSource(None), "paths: expected a video file"),  # type: ignore[arg-type]
        (lambda: VideoSource("x.avi", fps=-1), "fps: expected a positive frame rate"),
        (lambda: bgr_to_grey(np.zeros((4, 4, 3))), "expected uint8, uint16 or float32 colour"),
        (lambda: bgr_to_grey([[1]]), "expected an ndarray of pixels"),  # type: ignore[arg-type]
        (lambda: StampPairer(2, slop=True), "slop: expected a finite number"),
        (lambda: StampPairer(2, slop=0.1, max_queue=0), "max_queue: expected an integer >= 1"),
        (lambda: labels_to_mono8(np.array([[np.nan, 1.0]])), "expected integer labels"),
        (lambda: mono8_to_labels(np.array([[300]])), r"expected mono8 pixels 0\.\.255, got 300"),
        (lambda: ImageFileSource(per_camera="a/*.png"), "per_camera: expected one glob or list"),
        (lambda: ImageFileSource(123), "files: expected a file, a glob or a list"),  # type: ignore[arg-type]
        (lambda: CameraSource("/dev/video0"), "devices: expected a list of camera indices"),  # type: ignore[arg-type]
        (lambda: BagSource("x", topics="/a"), "topics: expected a list of image topics"),  # type: ignore[arg-type]
        (lambda: BagSource(None, topics=["/a", "/b"]), "bag: expected a rosbag2 folder"),  # type: ignore[arg-type]
        (lambda: BagRecorder(None), "expected a folder path for the bag"),  # type: ignore[arg-type]
    ]
    for make, match in cases:
        with pytest.raises(InputError, match=match):
            make()


def test_bag_recorder_checks_stamps_before_it_writes(tmp_path: Path) -> None:
    from focusnav import ConfigError, InputError
    from focusnav.io import BagRecorder

    with pytest.raises(ConfigError, match="camera_topics: expected a list of topic names"):
        BagRecorder(tmp_path / "a", camera_topics="/cam")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="camera_topics: expected distinct topics"):
        BagRecorder(tmp_path / "a", camera_topics=["/x", "/x", "/y"])
    img = np.zeros((3, 8, 8), np.uint8)
    t0 = 1_700_000_000_000_000_000
    with BagRecorder(tmp_path / "b") as b:
        for stamp, match in (
            (1.7e18, "expected integer nanoseconds"),
            ("123", "expected integer nanoseconds"),
            ([t0, -5, t0], r"stamp_ns\[1\]: expected nanoseconds >= 0"),
        ):
            with pytest.raises(InputError, match=match):
                b.write_images(stamp, img)  # type: ignore[arg-type]
        with pytest.raises(InputError, match="stamp_ns: expected nanoseconds >= 0"):
            b.write_cmd(-1, 0.1, 0.0)
        with pytest.raises(InputError, match="v: expected a finite command"):
            b.write_cmd(t0, "0.1", 0.0)  # type: ignore[arg-type]
        with pytest.raises(InputError, match="stamp_ns: expected an integer"):
            b.write_status("abc", "x")  # type: ignore[arg-type]
        assert b.counts == {}  # nothing half-written


def test_an_interrupted_replay_keeps_its_summary(
    tmp_path: Path, stacks: list[np.ndarray], no_self_test: Path
) -> None:
    import json as _json

    from focusnav.io import replay_bag

    bag = write_bag(tmp_path / "in", stacks[:8], times_s=[0.25 * i for i in range(8)])
    pipe = make_pipeline(n_cameras=3, safety=no_self_test)
    calls = []
    real_step = pipe.step

    def step(*args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(1)
        if len(calls) == 5:
            raise KeyboardInterrupt  # Ctrl-C during the fifth cycle
        return real_step(*args, **kwargs)

    pipe.step = step  # type: ignore[method-assign]
    with pytest.raises(KeyboardInterrupt):
        replay_bag(bag, topics=TOPICS, out=tmp_path / "out", pipeline=pipe, progress=False)
    summary = _json.loads((tmp_path / "out" / "focusnav_summary.json").read_text())
    assert summary["stacks"] == 4
    assert (tmp_path / "out" / "metadata.yaml").is_file()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"focus": [float("nan")]}, "focus: expected finite numbers"),
        ({"size": (640,)}, r"size: expected \(width, height\)"),
        ({"size": "640x480"}, r"size: expected \(width, height\)"),
        ({"max_failures": "x"}, "max_failures: expected an integer >= 1"),
        ({"buffer_size": 0}, "buffer_size: expected an integer >= 1"),
    ],
)
def test_camera_source_options_are_checked(tmp_path: Path, kwargs: dict, match: str) -> None:
    from focusnav import InputError
    from focusnav.io import CameraSource

    with pytest.raises(InputError, match=match):
        CameraSource([tmp_path / "none.avi"], **kwargs)


def test_sigterm_ends_a_replay_with_its_bag_and_summary(
    tmp_path: Path,
    stacks: list[np.ndarray],
    no_self_test: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """``kill`` or ``timeout`` sends SIGTERM: it had killed the replay mid-write, leaving an
    MCAP with no metadata that nothing could read and that blocked the rerun."""
    import json as _json
    import os
    import signal

    from focusnav.cli import main
    from focusnav.runtime import Pipeline

    bag = write_bag(tmp_path / "in", stacks[:8], times_s=[0.25 * i for i in range(8)])
    calls: list[int] = []
    real_step = Pipeline.step

    def step(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(1)
        if len(calls) == 5:
            os.kill(os.getpid(), signal.SIGTERM)  # arrives during the fifth cycle
        return real_step(self, *args, **kwargs)

    monkeypatch.setattr(Pipeline, "step", step)
    out = tmp_path / "out"
    rc = main(["replay", str(bag), "--image-topics", ",".join(TOPICS), "--out", str(out),
               "--safety", str(no_self_test)])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 130 and "focusnav: interrupted" in err and "Traceback" not in err
    assert (out / "metadata.yaml").is_file()
    assert 4 <= _json.loads((out / "focusnav_summary.json").read_text())["stacks"] < 8
