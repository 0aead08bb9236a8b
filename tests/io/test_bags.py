"""ROS 2 bags: sources over bags written by other tools, replay, independent read-back."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from _bags import (
    TOPICS,
    noisy_stacks,
    read_mcap,
    stamps,
    write_mcap_ros2,
    write_rosbags,
)
from _media import keyboard

from focusnav import InputError
from focusnav.cli import main
from focusnav.io.bags import (
    DEPTH_INVALID,
    DEPTH_UNKNOWN,
    BagRecorder,
    BagSource,
    labels_to_mono8,
    mono8_to_labels,
)
from focusnav.perception import depth_map


@pytest.fixture(scope="module")
def stacks() -> list[np.ndarray]:
    return noisy_stacks(keyboard(["32", "16", "01"]), 6)


@pytest.fixture()
def no_self_test(tmp_path: Path) -> Path:
    # the keyboard is not a floor: switch the floor self-test off, knowingly, for replay tests
    p = tmp_path / "safety.toml"
    p.write_text("[safety]\nfloor_self_test = false\n")
    return p


def test_labels_mono8_roundtrip() -> None:
    labels = np.array([[0, 1, 2], [-1, -2, 0]], dtype=np.int8)
    img = labels_to_mono8(labels)
    assert img.dtype == np.uint8
    assert (
        img.tolist() == [[0, 1, 2], [DEPTH_UNKNOWN, DEPTH_INVALID, 0]] == [[0, 1, 2], [255, 254, 0]]
    )
    np.testing.assert_array_equal(mono8_to_labels(img), labels)


@pytest.mark.parametrize(
    ("storage", "encoding", "compressed"),
    [
        ("mcap", "mono8", None),
        ("sqlite3", "mono8", None),
        ("mcap", "rgb8", None),
        ("sqlite3", "bgr8", None),
        ("mcap", "mono16", None),
        ("mcap", None, "png"),
        ("sqlite3", None, "jpg"),
    ],
)
def test_bag_source_decodes(
    tmp_path: Path,
    stacks: list[np.ndarray],
    storage: str,
    encoding: str | None,
    compressed: str | None,
) -> None:
    bag = write_rosbags(
        tmp_path / "in",
        stacks[:3],
        storage=storage,
        encoding=encoding or "mono8",
        compressed=compressed,
    )
    with BagSource(bag, topics=TOPICS) as src:
        got = list(src)
    assert len(got) == 3 and src.dropped == 0
    for i, s in enumerate(got):
        assert s.stamps_ns is not None
        assert s.stamps_ns.tolist() == [stamps(i, k)[0] for k in range(3)]
        assert np.asarray(s.extra["log_ns"]).tolist() == [stamps(i, k)[1] for k in range(3)]
        want = stacks[i]
        if encoding == "mono16":
            assert s.images.dtype == np.uint16
            np.testing.assert_array_equal(s.images, want.astype(np.uint16) * 257)
        elif compressed == "jpg":  # lossy: close, not equal
            assert np.abs(s.images.astype(int) - want).mean() < 3
        else:
            np.testing.assert_array_equal(s.images, want)


def test_bare_mcap_from_another_writer(tmp_path: Path, stacks: list[np.ndarray]) -> None:
    path = write_mcap_ros2(tmp_path / "other.mcap", stacks[:2])
    with BagSource(path, topics=TOPICS) as src:
        got = list(src)
    assert len(got) == 2
    np.testing.assert_array_equal(got[1].images, stacks[1])


def test_bad_topics_list_what_the_bag_has(tmp_path: Path, stacks: list[np.ndarray]) -> None:
    bag = write_rosbags(tmp_path / "in", stacks[:1])
    with pytest.raises(InputError) as err:
        BagSource(bag, topics=[TOPICS[0], TOPICS[1], "/cam/farr/image_raw"])
    msg = str(err.value)
    assert "'/cam/farr/image_raw' is not in the bag" in msg and "did you mean" in msg
    assert "/cam/far/image_raw (sensor_msgs/msg/Image)" in msg
    assert "/rosout_like (std_msgs/msg/String)" in msg
    with pytest.raises(InputError, match=r"'/rosout_like' is std_msgs/msg/String, expected"):
        BagSource(bag, topics=[TOPICS[0], "/rosout_like"])


def test_unsupported_encoding_is_named(tmp_path: Path, stacks: list[np.ndarray]) -> None:
    bag = write_rosbags(tmp_path / "in", stacks[:1], encoding="yuv422")
    with (
        pytest.raises(InputError, match=r"encoding 'yuv422' is not supported.*mono8"),
        BagSource(bag, topics=TOPICS) as src,
    ):
        list(src)


def test_pairing_drops_a_lone_frame(tmp_path: Path, stacks: list[np.ndarray]) -> None:
    bag = write_rosbags(tmp_path / "in", stacks[:3])
    # with 1 ms slop the 1.5 ms-jittered cameras never pair
    with BagSource(bag, topics=TOPICS, slop=0.001) as src:
        assert list(src) == []
    assert src.dropped == 9
    with BagSource(bag, topics=TOPICS, slop=0.0031) as src:
        assert len(list(src)) == 3


def test_recorder_refuses_to_overwrite(tmp_path: Path) -> None:
    (tmp_path / "out").mkdir()
    with pytest.raises(InputError, match="exists already"):
        BagRecorder(tmp_path / "out").open()


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_replay_cli_writes_a_bag_an_independent_reader_decodes(
    tmp_path: Path,
    stacks: list[np.ndarray],
    no_self_test: Path,
    storage: str,
    capsys: pytest.CaptureFixture[str],
) -> None:
    from focusnav.io.loop import make_pipeline

    bag = write_rosbags(tmp_path / "in", stacks, storage=storage)
    out = tmp_path / "out"
    code = main(
        [
            "replay",
            str(bag),
            "--image-topics",
            ",".join(TOPICS),
            "--out",
            str(out),
            "--safety",
            str(no_self_test),
            "--json",
        ]
    )
    captured = capsys.readouterr()
    assert code == 0, captured.err
    summary = json.loads(captured.out)
    assert summary["stacks"] == 6 and summary["dropped"] == 0

    msgs = read_mcap(out)
    by_topic: dict[str, list] = {}
    for topic, schema, log, decoded in msgs:
        by_topic.setdefault(topic, []).append((schema, log, decoded))
    assert {t: v[0][0] for t, v in by_topic.items()} == {
        "/focusnav/depth_map": "sensor_msgs/msg/Image",
        "/cmd_vel": "geometry_msgs/msg/Twist",
        "/cmd_vel_stamped": "geometry_msgs/msg/TwistStamped",
        "/focusnav/status": "std_msgs/msg/String",
    }
    # the same stacks through a pipeline built here give the same maps and commands
    reference = make_pipeline(n_cameras=3, safety=no_self_test)
    for i, stack in enumerate(stacks):
        newest_stamp = max(stamps(i, k)[0] for k in range(3))
        newest_log = max(stamps(i, k)[1] for k in range(3))
        t = newest_stamp * 1e-9
        expected = reference.step(t, stack, stamps=[stamps(i, k)[0] * 1e-9 for k in range(3)])
        _, log, dm = by_topic["/focusnav/depth_map"][i]
        assert log == newest_log
        assert dm.header.stamp.sec * 10**9 + dm.header.stamp.nanosec == newest_stamp
        assert (dm.encoding, dm.height, dm.width, dm.step) == ("mono8", 5, 8, 8)
        labels = mono8_to_labels(np.frombuffer(bytes(dm.data), np.uint8).reshape(5, 8))
        np.testing.assert_array_equal(labels, depth_map(stack).labels)
        np.testing.assert_array_equal(labels, expected.depth.labels)
        assert (labels[0] == 0).sum() >= 6 and (labels[-1] == 2).sum() >= 6  # far top, close bottom
        _, log, tw = by_topic["/cmd_vel"][i]
        assert log == newest_log
        assert (tw.linear.x, tw.angular.z) == (expected.command.v, expected.command.omega)
        _, _, tws = by_topic["/cmd_vel_stamped"][i]
        assert tws.header.stamp.sec * 10**9 + tws.header.stamp.nanosec == newest_stamp
        assert (tws.twist.linear.x, tws.twist.angular.z) == (
            expected.command.v,
            expected.command.omega,
        )
        status = json.loads(by_topic["/focusnav/status"][i][2].data)
        assert status["state"] == expected.state
    with open(out / "focusnav_summary.csv", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6 and int(rows[2]["stamp_ns"]) == max(stamps(2, k)[0] for k in range(3))
    assert float(rows[2]["v"]) == by_topic["/cmd_vel"][2][2].linear.x
    full = json.loads((out / "focusnav_summary.json").read_text())
    assert full["rows"][0]["labels"] == depth_map(stacks[0]).labels.tolist()


def test_replay_from_bare_mcap_and_compressed(
    tmp_path: Path, stacks: list[np.ndarray], no_self_test: Path
) -> None:
    src = write_mcap_ros2(tmp_path / "other.mcap", stacks[:3])
    assert (
        main(
            [
                "replay",
                str(src),
                "--image-topics",
                ",".join(TOPICS),
                "--out",
                str(tmp_path / "o1"),
                "--safety",
                str(no_self_test),
            ]
        )
        == 0
    )
    assert len([m for m in read_mcap(tmp_path / "o1") if m[0] == "/cmd_vel"]) == 3
    bag = write_rosbags(tmp_path / "in", stacks[:3], compressed="png")
    assert (
        main(
            [
                "replay",
                str(bag),
                "--image-topics",
                ",".join(TOPICS),
                "--out",
                str(tmp_path / "o2"),
                "--safety",
                str(no_self_test),
            ]
        )
        == 0
    )
    dms = [m for m in read_mcap(tmp_path / "o2") if m[0] == "/focusnav/depth_map"]
    got = mono8_to_labels(np.frombuffer(bytes(dms[1][3].data), np.uint8).reshape(5, 8))
    np.testing.assert_array_equal(got, depth_map(stacks[1]).labels)


def test_replay_exit_codes(
    tmp_path: Path, stacks: list[np.ndarray], capsys: pytest.CaptureFixture[str]
) -> None:
    bag = write_rosbags(tmp_path / "in", stacks)
    code = main(
        [
            "replay",
            str(bag),
            "--image-topics",
            "/nope,/cam/far/image_raw",
            "--out",
            str(tmp_path / "x"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert (
        "topic '/nope' is not in the bag" in err
        and "/cam/near/image_raw (sensor_msgs/msg/Image)" in err
    )
    assert not (tmp_path / "x").exists()
    code = main(
        [
            "replay",
            str(tmp_path / "missing"),
            "--image-topics",
            "/a,/b",
            "--out",
            str(tmp_path / "y"),
        ]
    )
    assert code == 2 and "no such file or directory" in capsys.readouterr().err
    # with the floor self-test on, a keyboard is not the floor the rig predicts: fault, exit 1
    code = main(
        ["replay", str(bag), "--image-topics", ",".join(TOPICS), "--out", str(tmp_path / "z")]
    )
    captured = capsys.readouterr()
    assert code == 1 and "fault" in captured.err
    cmds = [m[3] for m in read_mcap(tmp_path / "z") if m[0] == "/cmd_vel"]
    assert len(cmds) == 6 and all(c.linear.x == 0.0 for c in cmds)
