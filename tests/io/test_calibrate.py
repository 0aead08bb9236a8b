"""Calibration from footage: fit, refuse, file round trip, and use by replay."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from _bags import TOPICS, noisy_stacks, write_rosbags
from _media import keyboard, write_video

from focusnav import ConfigError
from focusnav.cli import main
from focusnav.io import CalibrationRefused, calibrate_floor, load_calibration, make_pipeline


@pytest.fixture(scope="module")
def floor() -> list[np.ndarray]:
    # the keyboard stack is a textured plane tilted away from the camera, read like a floor:
    # far at the top, close at the bottom
    return noisy_stacks(keyboard(["32", "16", "01"]), 6, seed=1)


def _videos(
    d: Path, stacks: list[np.ndarray], gains: tuple[float, ...] = (1.0, 1.0, 1.0)
) -> list[str]:
    paths = []
    for k in range(3):
        frames = [np.clip(s[k] * gains[k], 0, 255).astype(np.uint8) for s in stacks]
        paths.append(str(write_video(d / f"cam{k}.avi", frames)))
    return paths


def test_calibrate_cli_writes_a_file_that_loads(
    tmp_path: Path, floor: list[np.ndarray], capsys: pytest.CaptureFixture[str]
) -> None:
    videos = _videos(tmp_path, floor, gains=(1.0, 0.85, 1.0))  # the medium camera is 15 % dim
    out = tmp_path / "rig.toml"
    code = main(["calibrate", *videos, "--out", str(out), "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    report = json.loads(captured.out)
    assert report["accepted"] is True and report["floor_labels"] == [0, 1, 1, 2, 2]
    cal = load_calibration(out)
    assert cal.floor_labels == (0, 1, 1, 2, 2) and cal.grid == (5, 8) and cal.frames == 6
    assert (cal.width_px, cal.height_px) == (320, 180)
    g = cal.normalisation.gain
    # the fit undoes the dimming: medium's gain ~ 1/0.85 relative to the others
    assert g[1] / g[0] == pytest.approx(1 / 0.85, rel=0.03)
    assert g[1] / g[2] == pytest.approx(1 / 0.85, rel=0.03)
    assert all(m >= 1.05 for m in cal.row_margin)
    assert cal.floor_cells.shape == (5, 8)
    monitor = cal.monitor()
    assert monitor.expected_floor == (0, 1, 1, 2, 2)


def test_calibrate_from_bag_and_glob(
    tmp_path: Path, floor: list[np.ndarray], capsys: pytest.CaptureFixture[str]
) -> None:
    bag = write_rosbags(tmp_path / "floor", floor)
    assert (
        main(
            [
                "calibrate",
                str(bag),
                "--image-topics",
                ",".join(TOPICS),
                "--out",
                str(tmp_path / "a.toml"),
            ]
        )
        == 0
    )
    assert "floor labels per row (top to bottom): [0, 1, 1, 2, 2]" in capsys.readouterr().out
    for i, s in enumerate(floor):
        for k in range(3):
            cv2.imwrite(str(tmp_path / f"f{i:02d}_{k}.png"), s[k])
    assert main(["calibrate", str(tmp_path / "f*.png"), "--out", str(tmp_path / "b.toml")]) == 0
    a, b = load_calibration(tmp_path / "a.toml"), load_calibration(tmp_path / "b.toml")
    np.testing.assert_array_equal(a.floor_cells, b.floor_cells)
    np.testing.assert_allclose(a.normalisation.gain, b.normalisation.gain)


def test_refuses_textureless_floor(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rng = np.random.default_rng(4)
    flat = [
        np.stack(
            [
                np.full((180, 320), 120, np.uint8) + rng.integers(0, 2, (180, 320), dtype=np.uint8)
                for _ in range(3)
            ]
        )
        for _ in range(5)
    ]
    videos = _videos(tmp_path, flat)
    out = tmp_path / "rig.toml"
    code = main(["calibrate", *videos, "--out", str(out), "--no-gain"])
    err = capsys.readouterr().err
    assert code == 1 and "refused" in err and "reads UNKNOWN" in err and "too little texture" in err
    assert not out.exists()


def test_refuses_unstable_and_upside_down(floor: list[np.ndarray]) -> None:
    flipped = [s[:, ::-1, :] for s in floor]
    with pytest.raises(CalibrationRefused) as err:
        calibrate_floor(flipped)
    assert any("not a floor" in r for r in err.value.reasons)
    with pytest.raises(CalibrationRefused) as err:
        calibrate_floor([*floor[:3], *flipped[:3]])
    assert any("unstable" in r for r in err.value.reasons)
    with pytest.raises(CalibrationRefused) as err:
        calibrate_floor(floor, min_margin=1.2)
    assert any("margin" in r and "below 1.2" in r for r in err.value.reasons)
    assert err.value.calibration.floor_labels == (0, 1, 1, 2, 2)


def test_calibration_file_errors(tmp_path: Path, floor: list[np.ndarray]) -> None:
    from focusnav.io import save_calibration

    path = save_calibration(calibrate_floor(floor), tmp_path / "rig.toml")
    text = path.read_text()
    (tmp_path / "typo.toml").write_text(text.replace("row_margin =", "row_margn ="))
    with pytest.raises(
        ConfigError, match=r"unknown key floor\.row_margn; did you mean 'row_margin'"
    ):
        load_calibration(tmp_path / "typo.toml")
    (tmp_path / "other.toml").write_text("[safety]\nfloor_self_test = false\n")
    with pytest.raises(ConfigError, match="not a focusnav calibration"):
        load_calibration(tmp_path / "other.toml")
    (tmp_path / "bad.toml").write_text(
        text.replace("labels = [0, 1, 1, 2, 2]", "labels = [0, 1, 7, 2, 2]")
    )
    with pytest.raises(ConfigError, match=r"floor\.labels must be 5 labels in 0\.\.2"):
        load_calibration(tmp_path / "bad.toml")
    with pytest.raises(ConfigError, match="made for 3 cameras, the source delivers 2"):
        make_pipeline(n_cameras=2, calibration=path)


def test_replay_passes_the_floor_self_test_with_calibration(
    tmp_path: Path, floor: list[np.ndarray]
) -> None:
    bag = write_rosbags(tmp_path / "in", noisy_stacks(keyboard(["32", "16", "01"]), 6, seed=8))
    args = ["replay", str(bag), "--image-topics", ",".join(TOPICS)]
    # default rig: the self-test expects the paper's floor (far/medium) and sees close rows
    assert main([*args, "--out", str(tmp_path / "o1")]) == 1
    cal = tmp_path / "rig.toml"
    assert (
        main(
            [
                "calibrate",
                str(write_rosbags(tmp_path / "floor", floor)),
                "--image-topics",
                ",".join(TOPICS),
                "--out",
                str(cal),
            ]
        )
        == 0
    )
    assert main([*args, "--out", str(tmp_path / "o2"), "--calibration", str(cal)]) == 0
    summary = json.loads((tmp_path / "o2" / "focusnav_summary.json").read_text())
    assert summary["faults"] == [] and "fault" not in summary["states"]


def test_depth_cli_takes_the_calibration(
    tmp_path: Path, floor: list[np.ndarray], capsys: pytest.CaptureFixture[str]
) -> None:
    from focusnav.io import save_calibration
    from focusnav.perception import depth_map

    dim = [np.stack([s[0], (s[1] * 0.8).astype(np.uint8), s[2]]) for s in floor]
    cal = calibrate_floor(dim)
    path = save_calibration(cal, tmp_path / "rig.toml")
    names = []
    for k in range(3):
        names.append(str(tmp_path / f"{k}.png"))
        cv2.imwrite(names[-1], dim[0][k])
    assert main(["depth", *names, "--calibration", str(path), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)["labels"]
    want = depth_map(dim[0], normalisation=load_calibration(path).normalisation).labels
    assert got == want.tolist()
    assert main(["depth", *names, "--calibration", str(tmp_path / "nope.toml")]) == 2
    assert "no such file" in capsys.readouterr().err
    small = []
    for k in range(3):  # footage of another size than the calibration's
        small.append(str(tmp_path / f"small{k}.png"))
        cv2.imwrite(small[-1], dim[0][k][::2, ::2])
    assert main(["depth", *small, "--calibration", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("focusnav: error:") and "the focal stack is 160x90 px" in err


def test_calibration_values_are_whole_and_in_range(tmp_path: Path, floor: list[np.ndarray]) -> None:
    import dataclasses

    from focusnav import ConfigError, InputError
    from focusnav.io import save_calibration

    cal = calibrate_floor(floor)
    odd = dataclasses.replace(
        cal, source="cam\r1\x7f", row_margin=np.array([np.inf, *cal.row_margin[1:]])
    )
    back = load_calibration(save_calibration(odd, tmp_path / "odd.toml"))
    assert back.source == "cam\r1\x7f" and back.row_margin[0] == np.inf
    text = save_calibration(cal, tmp_path / "rig.toml").read_text()
    for old, new, match in (
        ("frames = ", "frames = 'six' # ", r"frames: expected an integer >= 0, got 'six'"),
        ("n_cameras = 3", "n_cameras = 3.5", r"rig\.n_cameras: expected an integer >= 2"),
        ("width_px = ", "width_px = -", r"rig\.width_px: expected an integer >= 1"),
    ):
        f = tmp_path / "bad.toml"
        f.write_text(text.replace(old, new, 1))
        with pytest.raises(ConfigError, match=match):
            load_calibration(f)
    cells = text[text.index("cells = [") :].split("]", 2)
    bad_cell = text.replace(
        cells[0] + "]", cells[0].replace("[", "[7, ", 2).replace("[7, ", "[", 1) + "]", 1
    )
    f = tmp_path / "cell.toml"
    f.write_text(bad_cell)
    with pytest.raises(ConfigError, match=r"floor\.cells: expected labels -2\.\.2"):
        load_calibration(f)
    with pytest.raises(InputError, match="is a folder"):
        save_calibration(cal, tmp_path)
    with pytest.raises(InputError, match="cannot write it"):
        save_calibration(cal, tmp_path / "missing" / "c.toml")
    with pytest.raises(InputError, match="expected a Calibration"):
        save_calibration(None, tmp_path / "c.toml")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="expected a file path"):
        load_calibration(None)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"min_frames": 0}, "min_frames: expected an integer >= 1"),
        ({"floor_rows": 0}, "floor_rows: expected an integer >= 1"),
        ({"floor_rows": 9}, "floor_rows: 9 is more than the grid's 5 rows"),
        ({"min_agreement": float("nan")}, r"min_agreement: expected a fraction 0\.\.1"),
        ({"min_agreement": -1}, r"min_agreement: expected a fraction 0\.\.1"),
    ],
)
def test_calibrate_floor_checks_its_options(kwargs: dict, match: str) -> None:
    from focusnav import InputError

    with pytest.raises(InputError, match=match):
        calibrate_floor([], **kwargs)


def test_calibrate_floor_takes_a_sources_stacks(floor: list[np.ndarray]) -> None:
    """A source's Stack objects calibrate exactly as their image arrays do: every field of
    the result agrees (floor cells, row margins, gains, stability), and an unstable clip
    given as Stacks is refused for the same reasons as the arrays."""
    from focusnav.io import Stack

    def as_stacks(frames: list[np.ndarray]) -> list[Stack]:
        return [Stack(images=f, stamps=np.zeros(len(f)), index=i) for i, f in enumerate(frames)]

    got, want = calibrate_floor(as_stacks(floor)), calibrate_floor(floor)
    assert got.floor_labels == want.floor_labels == (0, 1, 1, 2, 2)
    np.testing.assert_array_equal(got.floor_cells, want.floor_cells)
    for name in ("row_margin", "row_min_margin", "row_stability", "row_agreement"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    np.testing.assert_array_equal(got.normalisation.gain, want.normalisation.gain)
    np.testing.assert_array_equal(got.normalisation.offset, want.normalisation.offset)
    for name in ("n_cameras", "grid", "measure", "width_px", "height_px", "frames", "source"):
        assert getattr(got, name) == getattr(want, name), name
    assert got.report() == want.report()

    flipped = [s[:, ::-1, :] for s in floor]
    unstable = [*floor[:3], *flipped[:3]]
    with pytest.raises(CalibrationRefused) as arrays:
        calibrate_floor(unstable)
    with pytest.raises(CalibrationRefused) as objects:
        calibrate_floor(as_stacks(unstable))
    assert any("unstable" in r for r in objects.value.reasons)
    assert objects.value.reasons == arrays.value.reasons
