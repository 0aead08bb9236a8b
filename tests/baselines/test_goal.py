"""The goal-seeking controller on top of the paper's avoidance."""

from __future__ import annotations

import math

import numpy as np
import pytest

from focusnav import ConfigError, InputError, PaperController
from focusnav.control.goal import GoalSeekingController

FLOOR = np.array([[0] * 8] * 3 + [[1] * 8] * 2, dtype=np.int8)  # FFF/MM: clear
V_MAX = 0.3048
W_MAX = math.radians(30.0)


def obstacle_left() -> np.ndarray:
    lab = FLOOR.copy()
    lab[:, :2] = 2
    return lab


def dropoff() -> np.ndarray:
    lab = FLOOR.copy()
    lab[3:] = 0
    return lab


def ctl(goal=(5.0, 0.0), seed: int = 0, **kw) -> GoalSeekingController:
    return GoalSeekingController(goal, rng=np.random.default_rng(seed), **kw)


def test_goal_straight_ahead_full_speed() -> None:
    cmd = ctl().step(FLOOR, (0.0, 0.0, 0.0))
    assert cmd.reason == "seek"
    assert cmd.v == pytest.approx(V_MAX) and cmd.omega == pytest.approx(0.0)


def test_goal_on_the_left_turns_left_rep103() -> None:
    cmd = ctl(goal=(1.0, 1.0)).step(FLOOR, (0.0, 0.0, 0.0))
    # 45 degrees left: omega = k e = 0.785 rad/s, clamped to 30 deg/s; v = v_max cos 45.
    assert cmd.omega == pytest.approx(W_MAX)
    assert cmd.v == pytest.approx(V_MAX * math.cos(math.pi / 4))
    right = ctl(goal=(1.0, -0.2)).step(FLOOR, (0.0, 0.0, 0.0))
    assert right.omega == pytest.approx(math.atan2(-0.2, 1.0))  # k = 1, unclamped


def test_goal_behind_turns_in_place() -> None:
    cmd = ctl(goal=(-3.0, 0.1)).step(FLOOR, (0.0, 0.0, 0.0))
    assert cmd.v == 0.0 and cmd.omega == pytest.approx(W_MAX)


def test_avoidance_overrides_the_goal() -> None:
    paper = PaperController().step(obstacle_left())
    cmd = ctl(goal=(1.0, 3.0)).step(obstacle_left(), (0.0, 0.0, 0.0))  # goal to the left
    assert cmd == paper and cmd.reason == "avoid" and cmd.omega < 0


def test_dropoff_turn_is_never_overridden() -> None:
    c = ctl()
    first = c.step(dropoff(), (0.0, 0.0, 0.0))
    assert first.reason == "dropoff-turn" and first.v == 0.0
    # The turn continues on a clear map (the paper's controller owns it) ...
    for _ in range(10):
        assert c.step(FLOOR, (0.0, 0.0, 0.0)).reason == "dropoff-turn"


def test_commit_after_avoid_then_seek_again() -> None:
    c = ctl(goal=(1.0, 3.0), clear_turn_s=0.0, commit_s=0.5)
    c.step(obstacle_left(), (0.0, 0.0, 0.0))
    reasons = [c.step(FLOOR, (0.0, 0.0, 0.0)).reason for _ in range(4)]
    assert reasons == ["commit", "commit", "seek", "seek"]


def test_clear_turn_keeps_turning_away_then_commits() -> None:
    c = ctl(goal=(1.0, 3.0), clear_turn_s=0.5, commit_s=0.5)
    assert c.step(obstacle_left(), (0.0, 0.0, 0.0)).omega < 0  # avoid: turn right
    cmds = [c.step(FLOOR, (0.0, 0.0, 0.0)) for _ in range(5)]
    assert [m.reason for m in cmds] == ["clear-turn", "clear-turn", "commit", "commit", "seek"]
    assert all(m.v == 0.0 and m.omega == pytest.approx(-W_MAX) for m in cmds[:2])
    assert cmds[2].v == pytest.approx(V_MAX) and cmds[4].omega > 0  # then back to the goal


def test_goal_reached_stops() -> None:
    cmd = ctl(goal=(0.1, 0.1), goal_tolerance_m=0.2).step(FLOOR, (0.0, 0.0, 0.0))
    assert (cmd.v, cmd.omega, cmd.reason) == (0.0, 0.0, "goal")


def test_stall_triggers_a_timed_escape() -> None:
    c = ctl(stall_window_s=5.0, escape_turn_s=(1.0, 1.0), escape_go_s=2.0)
    # The robot never moves: after 5 s (20 cycles) it escapes.
    reasons = [c.step(FLOOR, (0.0, 0.0, 0.0)).reason for _ in range(40)]
    assert reasons[:20] == ["seek"] * 20
    assert reasons[20:24] == ["escape-turn"] * 4  # 1 s turn at 30 deg/s
    assert reasons[24:32] == ["escape-go"] * 8  # 2 s wandering
    assert reasons[32] == "seek"
    assert c.escapes == 1


def test_escape_turn_command_and_direction_from_rng() -> None:
    signs = set()
    for seed in range(8):
        c = ctl(seed=seed, stall_window_s=0.25, escape_turn_s=(1.0, 1.0))
        c.step(FLOOR, (0.0, 0.0, 0.0))
        cmd = c.step(FLOOR, (0.0, 0.0, 0.0))
        assert (
            cmd.reason == "escape-turn" and cmd.v == 0.0 and abs(cmd.omega) == pytest.approx(W_MAX)
        )
        signs.add(math.copysign(1.0, cmd.omega))
    assert signs == {1.0, -1.0}


def test_progress_prevents_escape() -> None:
    c = ctl(goal=(100.0, 0.0), stall_window_s=2.0)
    for k in range(60):
        x = 0.05 * k  # 0.2 m/s towards the goal
        assert c.step(FLOOR, (x, 0.0, 0.0)).reason == "seek"
    assert c.escapes == 0


def test_same_seed_same_commands() -> None:
    def run(seed: int) -> list:
        c = ctl(seed=seed, stall_window_s=1.0, escape_turn_s=(0.5, 3.0), escape_go_s=0.5)
        return [c.step(FLOOR, (0.0, 0.0, 0.0)) for _ in range(80)]

    assert run(1) == run(1)
    assert run(1) != run(2)


def test_validation() -> None:
    with pytest.raises(ConfigError, match="goal"):
        ctl(goal=(math.nan, 0.0))
    with pytest.raises(ConfigError, match="rng"):
        GoalSeekingController((1.0, 0.0), rng=1)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="escape_turn_s"):
        ctl(escape_turn_s=(2.0, 1.0))
    with pytest.raises(InputError, match="pose"):
        ctl().step(FLOOR, (0.0, math.inf, 0.0))
