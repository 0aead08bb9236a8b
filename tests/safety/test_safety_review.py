"""Gaps a review of the safety layer found (2026-12-21): a speed floor that made a stop move,
a fresh stack never judged that held the last command, a pipeline whose rig the stopping
check never saw, a time too large for a float."""

from __future__ import annotations

import numpy as np
import pytest
from _safety_synth import FLOOR, SMALL_RIG

from focusnav import Command, ConfigError, PaperController, Rig, SafetyConfig, SafetyMonitor
from focusnav.runtime import Pipeline
from focusnav.safety._monitor import clamp_command

DT = 0.25
LIMITS = {"v_min": 0.1, "v_max": 0.3048, "omega_max": 0.5236, "reason": "r"}


def test_a_speed_floor_never_makes_a_stop_move() -> None:
    assert clamp_command(0.0, 0.5, **LIMITS)[0] == Command(0.0, 0.5, "r")
    assert clamp_command(-0.2, 0.0, **LIMITS)[0] == Command(0.0, 0.0, "r")
    assert clamp_command(0.05, 0.0, **LIMITS)[0] == Command(0.1, 0.0, "r")
    assert clamp_command(1.0, 9.0, **LIMITS)[0] == Command(0.3048, 0.5236, "r")


def test_the_dropoff_turn_stays_in_place_with_a_speed_floor(floor_source, rng) -> None:
    """The paper's controller stops and turns at a dropoff; a monitor with v_min_m_s > 0
    had sent it forward at v_min, towards the edge."""
    drop = FLOOR.copy()
    drop[3:, :] = 0  # the floor rows read far: a dropoff ahead
    turn = PaperController().step(drop)
    assert turn.v == 0.0 and turn.omega > 0 and turn.reason == "dropoff-turn"

    class DropoffAt6:
        k = 0

        def step(self, labels):  # type: ignore[no-untyped-def]
            self.k += 1
            return Command(0.3048, 0.0, "clear") if self.k < 6 else turn

    cfg = SafetyConfig(v_min_m_s=0.1)
    p = Pipeline(rig=SMALL_RIG, controller=DropoffAt6(), monitor=SafetyMonitor(cfg, rig=SMALL_RIG))
    rs = [p.step(k * DT, floor_source.frame(rng)) for k in range(8)]
    assert rs[4].state == "ok" and rs[4].command.v > 0
    assert all(r.command == turn for r in rs[5:])


def test_a_fresh_stack_without_a_depth_map_stops(floor_source, rng) -> None:
    """A perception that returns no map (a custom one) held the last command forever: the
    stacks kept the frame watchdog fed."""
    from focusnav import depth_map

    calls: list[int] = []

    def perception(images, **kw):  # type: ignore[no-untyped-def]
        calls.append(1)
        return depth_map(images, **kw) if len(calls) <= 6 else None

    p = Pipeline(rig=SMALL_RIG, perception=perception)
    rs = [p.step(k * DT, floor_source.frame(rng)) for k in range(12)]
    assert rs[5].state == "ok" and rs[5].command.v > 0
    assert all(
        r.state == "obstacle_stop" and r.command == Command(0.0, 0.0, "no_depth") for r in rs[6:]
    )
    assert any("no depth map judged" in e for e in rs[6].events)
    # the map comes back: the stop releases after resume_cycles clean cycles, as others do
    calls.clear()
    rs = [p.step((12 + k) * DT, floor_source.frame(rng)) for k in range(4)]
    assert [r.command.v > 0 for r in rs] == [False, False, True, True]


def test_a_pipeline_checks_its_monitor_against_its_own_rig() -> None:
    near = Rig(width_px=160, height_px=120, focus_m=(0.3, 0.6, 2.0))  # close band ~0.40 m
    with pytest.raises(ConfigError, match="built for another rig"):
        Pipeline(rig=near, monitor=SafetyMonitor(SafetyConfig(), rig=SMALL_RIG))
    # a monitor built without a rig: the stopping check runs against the pipeline's
    bare = SafetyMonitor(SafetyConfig(floor_self_test=False), n_cameras=3, grid=(5, 8))
    with pytest.raises(ConfigError, match=r"stopping distance 0\.504 m .* close band 0\.399 m"):
        Pipeline(rig=near, monitor=bare)
    Pipeline(rig=SMALL_RIG, monitor=bare)  # the paper's rig: 0.504 m fits in 0.569 m


def test_a_time_too_large_for_a_float_is_a_fault_not_an_exception(floor_source, rng) -> None:
    p = Pipeline(rig=SMALL_RIG)
    r = p.step(10**400, floor_source.frame(rng))
    assert r.state == "fault" and r.command.v == 0.0 and np.isnan(r.t)


def test_a_stopped_clock_latches(floor_source, rng) -> None:
    """The same t every cycle and no stacks: the watchdog, which measures gaps in t, saw no
    gap and held the last command forever."""
    p = Pipeline(rig=SMALL_RIG)
    rs = [p.step(k * DT, floor_source.frame(rng)) for k in range(5)]
    assert rs[-1].state == "ok" and rs[-1].command.v > 0
    rs = [p.step(5 * DT, None) for _ in range(6)]
    # ceil(0.6 / 0.25) + 1 = 4 calls at one t: the fourth repeat latches
    assert [r.state for r in rs] == ["ok"] * 4 + ["fault"] * 2
    assert rs[4].command == Command(0.0, 0.0, "fault:clock")
    assert any("has not advanced for 4 cycles" in e for e in rs[4].events)


def test_a_float32_time_latches() -> None:
    """At epoch times a float32 steps in 128 s: the watchdog could not see a gap."""
    m = SafetyMonitor(SafetyConfig(floor_self_test=False), rig=SMALL_RIG)
    assert m.check_frames(np.float32(1.7e9), None) is None
    d = m.command(np.float32(1.7e9), Command(0.3, 0.0, "clear"))
    assert d.state == "fault" and d.command.reason == "fault:clock"
    assert any("float32, too coarse" in e for e in d.events)
    ok = SafetyMonitor(SafetyConfig(floor_self_test=False), rig=SMALL_RIG)
    ok.check_frames(np.float64(1.7e9), None)  # a float64 is a time
    assert ok.command(np.float64(1.7e9), None).state != "fault"


@pytest.mark.parametrize("close_stop", [False, True])
def test_close_stop_is_a_stop_zone_of_the_monitors_own(floor_source, rng, close_stop) -> None:
    """With close_stop a controller that drives on into CLOSE cells is stopped (turning
    still allowed); without it (the default, as the experiments ran) it is only clamped."""
    close = FLOOR.copy()
    close[4, 3:5] = 2  # an obstacle straight ahead in the bottom row

    class Reckless:
        def step(self, labels):  # type: ignore[no-untyped-def]
            return Command(1.0, 0.2, "reckless")

    def perception(images, **kw):  # type: ignore[no-untyped-def]
        from focusnav import depth_map

        d = depth_map(images, **kw)
        if len(seen) >= 5:  # the obstacle appears after the self-test
            object.__setattr__(d, "labels", close)
        seen.append(1)
        return d

    seen: list[int] = []
    cfg = SafetyConfig(close_stop=close_stop)
    p = Pipeline(
        rig=SMALL_RIG,
        controller=Reckless(),
        perception=perception,
        monitor=SafetyMonitor(cfg, rig=SMALL_RIG),
    )
    rs = [p.step(k * DT, floor_source.frame(rng)) for k in range(8)]
    assert rs[4].state == "ok" and rs[4].command.v == pytest.approx(0.3048)
    if close_stop:
        assert all(r.state == "obstacle_stop" for r in rs[5:])
        assert all(r.command.v == 0.0 and r.command.omega == pytest.approx(0.2) for r in rs[5:])
        assert any("2 CLOSE cells in the forward corridor" in e for e in rs[5].events)
    else:
        assert all(r.state == "ok" and r.command.v == pytest.approx(0.3048) for r in rs[5:])
