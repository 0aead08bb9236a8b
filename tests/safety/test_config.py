"""SafetyConfig: validation at load, did-you-mean, the stopping-distance check."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from focusnav import ConfigError, Rig, SafetyConfig, SafetyMonitor


def test_defaults_fit_the_close_band() -> None:
    b = SafetyConfig().check_stopping(Rig())
    # the worst case from the capture of the last clear stack: it is up to the latency
    # budget old (0.25 s) when judged, held until a tick finds the gap over the timeout (up
    # to 0.6 + 0.25 s), and the stop acts one cycle later (0.25 s): 1.35 s at v_max
    assert b.reaction_m == pytest.approx(0.3048 * (0.25 + 0.6 + 0.25 + 0.25))
    assert b.braking_m == pytest.approx(0.3048**2 / 1.0)
    assert b.close_band_m == pytest.approx(0.569, abs=1e-3)
    assert b.stopping_m == pytest.approx(0.50439, abs=1e-4)
    assert b.fits


@pytest.mark.parametrize("timeout", [0, 0.0, -1.0, math.nan, math.inf])
def test_frame_timeout_zero_or_negative_is_an_error_not_disabled(timeout: float) -> None:
    with pytest.raises(ConfigError, match="frame_timeout_s"):
        SafetyConfig(frame_timeout_s=timeout)


def test_invalid_configuration_unknown_key_did_you_mean() -> None:
    with pytest.raises(
        ConfigError,
        match=r"unknown safety setting 'frame_timout_s'.*did you mean "
        r"'frame_timeout_s'",
    ):
        SafetyConfig.from_dict({"frame_timout_s": 0.5})


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("v_max_m_s", "fast", "v_max_m_s: expected a number"),
        ("v_max_m_s", True, "v_max_m_s: expected a number"),
        ("resume_cycles", 0, "resume_cycles: expected an integer >= 1"),
        ("resume_cycles", 2.5, "resume_cycles"),
        ("clear_cycles", 0, "clear_cycles: expected an integer >= 1"),
        ("dark_fraction", 1.5, r"dark_fraction: expected a fraction in \(0, 1\]"),
        ("corridor_cols", [5, 2], "corridor_cols"),
        ("expected_floor", [0, -1], "expected_floor"),
        ("floor_self_test", "yes", "floor_self_test: expected true or false"),
        ("v_min_m_s", -0.1, "v_min_m_s"),
    ],
)
def test_invalid_configuration_values_name_the_key(key: str, value: object, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        SafetyConfig.from_dict({key: value})


def test_stopping_distance_check_fails_loudly_at_load() -> None:
    # 0.6 m/s: 0.6 * 0.85 + 0.36 = 0.87 m > 0.569 m
    with pytest.raises(
        ConfigError,
        match=r"stopping distance 1\.170 m .* exceeds the close "
        r"band 0\.569 m",
    ):
        SafetyMonitor(SafetyConfig(v_max_m_s=0.6), rig=Rig())
    # an explicit close band is checked at construction already
    with pytest.raises(ConfigError, match=r"exceeds the close band 0\.300 m"):
        SafetyConfig(close_band_m=0.3)
    # a long timeout alone can break it too: 0.3048 * (0.25 + 1.5 + 0.5) + 0.093 = 0.78 m
    with pytest.raises(ConfigError, match=r"frame_timeout_s=1\.5"):
        SafetyConfig(frame_timeout_s=1.5).check_stopping(Rig())


def test_stopping_check_uses_the_rig_close_band() -> None:
    cfg = SafetyConfig(v_max_m_s=0.33)  # 0.33 * 1.35 + 0.109 = 0.554 m
    cfg.check_stopping(Rig())  # fits in 0.569 m
    with pytest.raises(ConfigError, match="exceeds the close band"):
        SafetyConfig(v_max_m_s=0.4).check_stopping(Rig())  # 0.70 m
    near = Rig(focus_m=(0.3, 0.6, 2.0))  # crossover ~0.40 m
    with pytest.raises(ConfigError, match="exceeds the close band"):
        SafetyMonitor(cfg, rig=near)


def test_toml_round_trip_and_errors(tmp_path: Path) -> None:
    p = tmp_path / "safety.toml"
    p.write_text("[safety]\nframe_timeout_s = 0.5\ncorridor_cols = [2, 6]\n")
    cfg = SafetyConfig.from_toml(p)
    assert cfg.frame_timeout_s == 0.5 and cfg.corridor_cols == (2, 6)
    assert SafetyConfig.from_dict(cfg.to_dict()) == cfg
    p.write_text("frame_timeout_s = 0\n")
    with pytest.raises(
        ConfigError,
        match=r"safety\.toml: safety\.frame_timeout_s: expected a "
        r"number > 0, got 0 \(a timeout cannot be disabled\)",
    ):
        SafetyConfig.from_toml(p)
    p.write_text("frame_timeout_s = [\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        SafetyConfig.from_toml(p)
    with pytest.raises(ConfigError, match="not found"):
        SafetyConfig.from_toml(tmp_path / "missing.toml")


def test_monitor_needs_floor_expectation_or_explicit_opt_out() -> None:
    with pytest.raises(ConfigError, match="floor self-test needs"):
        SafetyMonitor(n_cameras=3, grid=(5, 8))
    SafetyMonitor(SafetyConfig(floor_self_test=False), n_cameras=3, grid=(5, 8))
    with pytest.raises(ConfigError, match="expected_floor"):
        SafetyMonitor(n_cameras=3, grid=(5, 8), expected_floor=[0, 0, 1])


# ------------------------------------------------- construction checks (API review)
def test_unknown_stop_cells_beyond_the_corridor_is_refused() -> None:
    from focusnav import Rig, SafetyMonitor

    SafetyMonitor(SafetyConfig(unknown_stop_cells=16), rig=Rig())  # 2 rows x 8 columns
    with pytest.raises(ConfigError, match=r"unknown_stop_cells: 17 is more than the 16 cells"):
        SafetyMonitor(SafetyConfig(unknown_stop_cells=17), rig=Rig())
    with pytest.raises(ConfigError, match=r"more than the 4 cells .*2 rows x 2 columns"):
        SafetyMonitor(SafetyConfig(unknown_stop_cells=5, corridor_cols=(3, 5)), rig=Rig())


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"rig": "paper"}, r"rig: expected a focusnav\.Rig, got 'paper'"),
        ({"n_cameras": 3, "grid": 5}, r"grid: expected \(rows, cols\) of integers >= 1, got 5"),
        ({"n_cameras": 3, "grid": (True, 8)}, r"grid: expected \(rows, cols\)"),
    ],
)
def test_monitor_arguments_are_checked(kwargs: dict, match: str) -> None:
    from focusnav import SafetyMonitor

    with pytest.raises(ConfigError, match=match):
        SafetyMonitor(SafetyConfig(floor_self_test=False), **kwargs)


def test_numpy_numbers_are_settings_like_python_ones() -> None:
    import json

    import numpy as np

    cfg = SafetyConfig(cycle_s=np.float32(0.25), resume_cycles=np.int64(2))
    assert cfg.cycle_s == 0.25 and type(cfg.cycle_s) is float
    assert cfg.resume_cycles == 2 and type(cfg.resume_cycles) is int
    json.dumps(cfg.to_dict())
    with pytest.raises(ConfigError, match="floor_self_test: expected true or false"):
        SafetyConfig(floor_self_test=np.bool_(True))  # type: ignore[arg-type]


def test_a_rig_that_sees_over_the_horizon_gets_far_rows() -> None:
    from focusnav import Rig, SafetyMonitor
    from focusnav.safety import expected_floor_labels

    rig = Rig(pitch_deg=3)
    assert -1 in rig.floor_labels()
    assert expected_floor_labels(rig) == tuple(max(x, 0) for x in rig.floor_labels())
    SafetyMonitor(rig=rig)  # no error blaming safety.expected_floor


def test_from_toml_names_a_folder_and_a_file_that_is_not_text(tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ConfigError, match="is a folder"):
        SafetyConfig.from_toml(tmp_path)
    bad = tmp_path / "s.toml"
    bad.write_bytes(b"v_max_m_s = 0.2\n\xff\xfe\n")
    with pytest.raises(ConfigError, match=r"s\.toml: not valid TOML \(not UTF-8"):
        SafetyConfig.from_toml(bad)
    with pytest.raises(ConfigError, match="expected a file path, got None"):
        SafetyConfig.from_toml(None)  # type: ignore[arg-type]
