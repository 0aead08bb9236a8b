"""``simulate(..., sensor=..., goal=...)``: the baselines and the goal mode in the closed loop."""

from __future__ import annotations

import pytest

from focusnav import ConfigError
from focusnav._util import did_you_mean
from focusnav.sim.run import simulate


@pytest.mark.parametrize("sensor", ["ideal", "sonar"])
def test_baseline_runs_and_is_deterministic(sensor: str) -> None:
    kw = dict(duration_s=10.0, seed=1, sensor=sensor, snapshots=0, movie_frames=0)
    a = simulate("empty-floor", **kw)
    b = simulate("empty-floor", **kw)
    assert a.metrics["sensor"] == sensor
    assert a.metrics["distance_m"] > 1.0 and a.metrics["static_collisions"] == 0
    drop = {"wall_time_s", "sim_speed_x"}
    assert {k: v for k, v in a.metrics.items() if k not in drop} == {
        k: v for k, v in b.metrics.items() if k not in drop
    }


def test_goal_mode_reaches_a_goal_and_stops_the_run() -> None:
    r = simulate(
        "empty-floor",
        duration_s=60.0,
        sensor="ideal",
        goal=(2.0, -1.5),
        snapshots=0,
        movie_frames=0,
    )
    assert r.metrics["end_reason"] == "goal"
    g = r.metrics["goal"]
    assert g["reached"] and g["final_distance_m"] <= 0.25
    assert 0 < g["time_to_goal_s"] < 60.0


def test_baseline_keeps_report_frames() -> None:
    small = {"rig.width_px": 64, "rig.height_px": 48}
    r = simulate(
        "empty-floor", duration_s=1.0, sensor="sonar", snapshots=1, movie_frames=0, overrides=small
    )
    assert len(r.snapshots) == 1 and r.snapshots[0].images.ndim == 3


def test_unknown_sensor() -> None:
    with pytest.raises(ConfigError, match="did you mean 'ideal'"):
        simulate("empty-floor", duration_s=1.0, sensor="idael")


def test_a_far_sensor_name_gets_no_suggestion() -> None:
    # 'lidar' scores 0.6 against 'ideal' but starts with another letter: no guess
    with pytest.raises(ConfigError, match=r"got 'lidar'$"):
        simulate("empty-floor", duration_s=1.0, sensor="lidar")


@pytest.mark.parametrize(
    ("word", "choices", "expected"),
    [
        ("lidar", ["dff", "ideal", "sonar"], ""),
        ("idael", ["dff", "ideal", "sonar"], "; did you mean 'ideal'?"),
        ("pich", ["height_m", "pitch_deg"], "; did you mean 'pitch_deg'?"),
        ("empty", ["doorway", "empty-floor"], "; did you mean 'empty-floor'?"),
        ("zzz", ["doorway", "empty-floor"], ""),
    ],
)
def test_did_you_mean(word: str, choices: list[str], expected: str) -> None:
    assert did_you_mean(word, choices) == expected


def test_cli_sim_sensor_and_goal(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    import json

    from focusnav.cli import main

    argv = [
        "sim",
        "empty-floor",
        "--sensor",
        "ideal",
        "--goal",
        "1.5,0.5",
        "--duration",
        "30",
        "--no-movie",
        "--quiet",
        "--json",
        "--out",
        str(tmp_path),
        "--set",
        "rig.width_px=64",
        "--set",
        "rig.height_px=48",
    ]
    assert main(argv) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["sensor"] == "ideal" and m["goal"]["reached"] and m["end_reason"] == "goal"
    assert main(["sim", "--goal", "1", "--duration", "1"]) == 2
    assert "--goal: expected X,Y" in capsys.readouterr().err
