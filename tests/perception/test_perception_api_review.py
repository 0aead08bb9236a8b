"""Bad input to the perception API found by a review of its public functions."""

from __future__ import annotations

import json

import numpy as np
import pytest

from focusnav import ConfigError, DepthMap, GainNormalisation, InputError, Rig, depth_map
from focusnav.rig import blur_diameter_m


@pytest.mark.parametrize("shape", [(120, 160, 3), (64, 64, 4), (480, 640, 3)])
def test_a_colour_frame_of_any_size_is_named(shape: tuple[int, int, int]) -> None:
    frame = np.zeros(shape, np.uint8)
    with pytest.raises(InputError, match=r"is one colour frame .*split_rgb"):
        depth_map(frame)
    with pytest.raises(InputError, match=r"is one colour frame"):
        depth_map(frame, grid=(1, 1))  # no silent map of 120 images 3 px wide
    if shape[-1] == 4:
        with pytest.raises(InputError, match=r"drop the alpha channel first"):
            depth_map(frame)


def test_a_tiny_stack_of_tiny_images_is_still_a_stack() -> None:
    stack = np.arange(4 * 3 * 3, dtype=np.uint8).reshape(4, 3, 3)
    assert depth_map(stack, grid=(1, 1)).n_images == 4


def test_ragged_images_are_named() -> None:
    with pytest.raises(InputError, match=r"images\[0\]: expected a 2-D image .*ragged list"):
        depth_map([[[1, 2], [3]], [[1, 2], [3, 4]]])


def test_a_hand_built_depth_map_leaves_the_callers_arrays_alone() -> None:
    labels = np.zeros((5, 8), np.int8)
    d = DepthMap(labels, np.zeros((3, 5, 8)), np.ones((5, 8)), "sad", (5, 8))
    assert labels.flags.writeable and not d.labels.flags.writeable
    labels[0, 0] = 2
    assert d.labels[0, 0] == 0
    assert (
        DepthMap([[0] * 8] * 5, np.zeros((3, 5, 8)), np.ones((5, 8)), "sad", (5, 8)).labels.dtype
        == np.int8
    )
    with pytest.raises(InputError, match="DepthMap labels: expected an array of numbers"):
        DepthMap([[0] * 8, [0]], np.zeros((3, 5, 8)), np.ones((5, 8)), "sad", (5, 8))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"gain": "abc", "offset": [0, 0]}, r"gain: expected one number per camera"),
        ({"gain": ["1", "2"], "offset": [0, 0]}, r"gain: expected one number per camera"),
        ({"gain": [True, True], "offset": [0, 0]}, r"gain: expected one number per camera"),
        ({"gain": [[1, 1], [1, 1]], "offset": [0, 0, 0, 0]}, r"gain: expected one number"),
        ({"gain": [1, 1], "offset": {"a": 1}}, r"offset: expected one number per camera"),
    ],
)
def test_gain_normalisation_values_are_checked(kwargs: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        GainNormalisation(**kwargs)


@pytest.mark.parametrize("n", ["3", -1, 2.5, True, 1])
def test_identity_needs_a_camera_count(n: object) -> None:
    with pytest.raises(ConfigError, match="expected n >= 2 cameras"):
        GainNormalisation.identity(n)  # type: ignore[arg-type]


def test_fit_arguments_are_checked() -> None:
    with pytest.raises(InputError, match=r"expected a sequence of .* got NoneType"):
        GainNormalisation.fit(None)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="make a list of it first"):
        GainNormalisation.fit(x for x in [np.zeros((3, 64, 64), np.uint8)])  # type: ignore[arg-type]
    for bad in (-1, 5, "x", None):
        with pytest.raises(ConfigError, match="max_clipped_fraction: expected a fraction"):
            GainNormalisation.fit([np.zeros((3, 64, 64), np.uint8)], max_clipped_fraction=bad)  # type: ignore[arg-type]


def test_save_and_load_name_their_file(tmp_path) -> None:  # type: ignore[no-untyped-def]
    norm = GainNormalisation.identity(3)
    with pytest.raises(InputError, match="cannot write the gain normalisation"):
        norm.save(tmp_path / "missing" / "g.json")
    with pytest.raises(InputError, match="expected a file path, got None"):
        norm.save(None)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="expected a file path, got None"):
        GainNormalisation.load(None)  # type: ignore[arg-type]
    f = tmp_path / "g.json"
    norm.save(f)
    data = json.loads(f.read_text())
    for key, value, match in (
        ("version", 99, "version 99"),
        ("gain", ["1", "1", "1"], "gain: expected a list of numbers"),
        ("offset", [True, 0, 0], "offset: expected a list of numbers"),
    ):
        f.write_text(json.dumps({**data, key: value}))
        with pytest.raises(ConfigError, match=match):
            GainNormalisation.load(f)


@pytest.mark.parametrize("camera", [-1, 3, 1.0, "1", None, True])
def test_rig_camera_indices_are_checked(camera: object) -> None:
    rig = Rig()
    for method in (lambda c: rig.blur_px(1.0, c), rig.focal_px, rig.image_distance_m):
        with pytest.raises(ConfigError, match="camera: expected"):
            method(camera)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"focus_m": 0.01}, r"focus_m: 0\.01 m is not beyond the focal length"),
        ({"focal_length_m": 12.0}, r"not beyond the focal length 12\.0 m .*not millimetres"),
        ({"f_number": 0}, r"f_number: expected a positive finite number"),
        ({"f_number": -2}, r"f_number: expected a positive finite number"),
        ({"focal_length_m": None}, r"focal_length_m: expected a positive number"),
        ({"focus_m": "2"}, r"focus_m: expected a positive number"),
    ],
)
def test_blur_diameter_checks_the_lens(kwargs: dict, match: str) -> None:
    args = {"focus_m": 1.0, "focal_length_m": 0.012, "f_number": 1.4, **kwargs}
    focus = args.pop("focus_m")
    with pytest.raises(ConfigError, match=match):
        blur_diameter_m(1.0, focus, **args)


def test_a_grid_finer_than_the_pixels_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"Rig\.grid: 5 rows do not fit 4 px \(height_px\)"):
        Rig(width_px=40, height_px=4)
    with pytest.raises(ConfigError, match=r"8 columns do not fit 4 px \(width_px\)"):
        Rig(width_px=4, height_px=40)


@pytest.mark.parametrize("bad", ["1.0", True])
def test_depth_options_take_numbers_only(bad: object) -> None:
    stack = np.zeros((3, 60, 80), np.uint8)
    with pytest.raises(ConfigError, match="noise_sigma: expected a number"):
        depth_map(stack, noise_sigma=bad)


@pytest.mark.parametrize("bad", ["0.25", True, None])
def test_controller_period_is_a_number(bad: object) -> None:
    from focusnav import PaperController

    with pytest.raises(ConfigError, match="period_s: expected seconds"):
        PaperController(period_s=bad)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"pattern": "abc"}, "pattern: expected 5 integer labels"),
        ({"pattern": 5}, "pattern: expected 5 integer labels"),
        ({"pattern": [0, 0, 0, 1, 1.7]}, "pattern: expected 5 integer labels"),
        ({"min_margin": "1.1"}, "min_margin: expected a ratio"),
        ({"min_margin": True}, "min_margin: expected a ratio"),
    ],
)
def test_rig_ranges_check_pattern_and_margin(kwargs: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        Rig().height_range_m(**kwargs)


@pytest.mark.parametrize("floor", [5, "abcde", [0, 0, 0, 1.9, 1.9], [0, 0, 0, True, 1]])
def test_monitor_expected_floor_is_integer_labels(floor: object) -> None:
    from focusnav import SafetyMonitor

    with pytest.raises(ConfigError, match="expected_floor: expected one integer label per row"):
        SafetyMonitor(rig=Rig(), expected_floor=floor)  # type: ignore[arg-type]


def test_check_depth_with_a_time_that_is_no_number_latches_clock() -> None:
    from focusnav import SafetyConfig, SafetyMonitor

    m = SafetyMonitor(SafetyConfig(floor_self_test=False), rig=Rig())
    m.check_depth("x", np.zeros((5, 8), np.int8))  # type: ignore[arg-type]
    assert [f.kind for f in m.faults] == ["clock"]
    assert m.command(1.0, None).state == "fault"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"goal": "12"}, r"goal: expected \(x, y\)"),
        ({"dt": "0.25"}, "dt: expected a positive number"),
        ({"commit_s": "2"}, "commit_s: expected a number >= 0"),
        ({"escape_turn_s": 5}, r"escape_turn_s: expected \(min, max\)"),
        ({"escape_turn_s": (1,)}, r"escape_turn_s: expected \(min, max\)"),
    ],
)
def test_goal_controller_arguments(kwargs: dict, match: str) -> None:
    from focusnav.control.goal import GoalSeekingController

    args = {"goal": (1.0, 2.0), "rng": np.random.default_rng(0), **kwargs}
    with pytest.raises(ConfigError, match=match):
        GoalSeekingController(**args)
