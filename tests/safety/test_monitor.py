"""SafetyMonitor on its own (no vision code): watchdogs, camera health, stops, clamp.

Frames come from a cheap synthetic source; depth maps are given as label arrays, so every
test here exercises the monitor's own guards.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from _safety_synth import FLOOR

from focusnav import Command, ConfigError, Rig, SafetyConfig, SafetyMonitor
from focusnav.safety import clamp_command

DT = 0.25
SHAPE = (3, 24, 32)


def frames(rng: np.random.Generator, *, mean: float = 120.0, spread: float = 40.0) -> np.ndarray:
    """A noisy stack (sensor noise makes every frame differ)."""
    return np.clip(rng.normal(mean, spread, SHAPE), 0, 255).astype(np.uint8)


def monitor(**cfg: object) -> SafetyMonitor:
    cfg.setdefault("floor_self_test", False)
    return SafetyMonitor(SafetyConfig(**cfg), rig=Rig())  # type: ignore[arg-type]


def cycle(m: SafetyMonitor, t: float, images, labels=FLOOR, raw=None, stamps=None, sharp=None):
    """One monitor cycle; returns the Decision."""
    stack = m.check_frames(t, images, stamps)
    if stack is not None and labels is not None:
        m.check_depth(t, SimpleNamespace(labels=labels, sharpness=sharp))
    go = Command(0.3048, 0.1, "clear") if raw is None else raw
    return m.command(t, go if stack is not None else None)


def kinds(decision) -> list[str]:
    return [e.split(":", 1)[0] for e in decision.events]


def run_ok(m: SafetyMonitor, rng, n: int = 4, t0: float = 0.0) -> float:
    for k in range(n):
        d = cycle(m, t0 + k * DT, frames(rng))
        assert d.state == "ok", d
    return t0 + n * DT


# ------------------------------------------------------------------ watchdog
def test_dead_camera_never_delivers_faults_after_timeout() -> None:
    m = monitor()
    states = [cycle(m, k * DT, None) for k in range(5)]
    # t = 0 .. 0.5: inside the 0.6 s timeout, nothing to drive on; t = 0.75: latched
    assert [d.state for d in states[:3]] == ["obstacle_stop"] * 3
    assert all(d.command.v == 0 and d.command.omega == 0 for d in states)
    assert kinds(states[3]) == ["frame_timeout"] and states[3].state == "fault"
    assert states[4].state == "fault" and states[4].events == ()


def test_camera_stops_mid_run(rng) -> None:
    m = monitor()
    t = run_ok(m, rng, 8)
    ds = [cycle(m, t + k * DT, None) for k in range(4)]
    assert [d.state for d in ds] == ["ok", "ok", "fault", "fault"]
    assert ds[0].command.v > 0  # isolated drop: last command held (inside the budget)
    assert ds[2].command == Command(0.0, 0.0, "fault:frame_timeout")


def test_intermittent_dropped_frames_no_stop_inside_timeout(rng) -> None:
    m = monitor()
    t = 0.0
    for k in range(40):
        images = None if k % 3 == 1 else frames(rng)  # one drop in three
        d = cycle(m, t, images)
        assert d.state == "ok" and d.command.v > 0, (k, d)
        t += DT


def test_stale_stamps_latch_after_timeout(rng) -> None:
    m = monitor()
    t = run_ok(m, rng, 2)
    old = [t - DT] * 3
    states = []
    for k in range(4):
        states.append(cycle(m, t + k * DT, frames(rng), stamps=[old[0], old[1], old[2]]))
    assert [d.state for d in states] == ["ok", "ok", "fault", "fault"]
    assert kinds(states[2]) == ["stale", "stale", "stale"]


# ------------------------------------------------------------ camera health
def test_frozen_frame_latches(rng) -> None:
    m = monitor()
    t = run_ok(m, rng, 3)
    stuck = frames(rng)
    ds = [cycle(m, t + k * DT, stuck) for k in range(3)]
    assert [d.state for d in ds] == ["ok", "ok", "fault"]
    assert kinds(ds[2]) == ["frozen", "frozen", "frozen"]


def test_frozen_one_camera_only(rng) -> None:
    m = monitor()
    stuck = frames(rng)[1]
    for k in range(3):
        f = frames(rng)
        f[1] = stuck
        d = cycle(m, k * DT, f)
    assert d.state == "fault" and [e for e in d.events if e.startswith("frozen")] == [
        "frozen: camera 1 repeated bit-identical frames 2 times in its last 3 frames"
    ]


@pytest.mark.parametrize(
    ("pattern", "latched_at"),
    [
        ([0, 1, 0, 1, 0, 1], 3),  # ping-pong between two stale buffers
        ([0, 1, 2, 0, 1, 2], 4),  # a ring of three
        ([0, 0, 1, 1, 2, 2], 3),  # each frame delivered twice (with new stamps)
    ],
)
def test_a_camera_cycling_stale_buffers_is_frozen(rng, pattern, latched_at) -> None:
    """Not only a frame equal to the previous one: any of the camera's last 8 frames."""
    m = monitor()
    bufs = [frames(rng)[1] for _ in range(3)]
    states = []
    for k, b in enumerate(pattern):
        f = frames(rng)
        f[1] = bufs[b]
        states.append(cycle(m, k * DT, f).state)
    assert states.index("fault") == latched_at
    assert [e.kind for e in m.faults] == ["frozen"]


def test_noisy_static_scene_does_not_trip_frozen(rng) -> None:
    m = monitor()
    scene = rng.normal(120, 40, SHAPE)
    for k in range(200):  # static scene, read noise 0.8 DN
        f = np.clip(np.rint(scene + rng.normal(0, 0.8, SHAPE)), 0, 255).astype(np.uint8)
        assert cycle(m, k * DT, f).state == "ok"


def test_unsynchronised_stack(rng) -> None:
    m = monitor()
    t = run_ok(m, rng, 2)
    d = cycle(m, t, frames(rng), stamps=[t, t - 0.05, t])
    assert d.state == "fault" and kinds(d) == ["desync"]
    # inside the slop is fine
    m2 = monitor()
    assert cycle(m2, 0.0, frames(rng), stamps=[0.0, -0.015, 0.0]).state == "ok"
    # exactly the slop (20 ms, inexact in binary) is not more than the slop
    m3 = monitor()
    assert cycle(m3, 1.77, frames(rng), stamps=[1.75, 1.77, 1.75]).state == "ok"
    m4 = monitor()
    d = cycle(m4, 1.7701, frames(rng), stamps=[1.75, 1.7701, 1.75])
    assert kinds(d) == ["desync"]


def test_stamps_later_than_now_latch_clock(rng) -> None:
    # stamps on another clock (epoch seconds against a monotonic t) read as frames from the
    # future: their age t - stamp is negative and would hide any latency
    m = monitor()
    d = cycle(m, 0.0, frames(rng), stamps=[1.7e9] * 3)
    assert d.state == "fault" and kinds(d) == ["clock"]
    assert "later than now" in d.events[0]
    m2 = monitor()
    d = cycle(m2, 5.0, frames(rng), stamps=[5.0, 5.0, 5.01])  # one camera 10 ms ahead
    assert kinds(d) == ["clock"]
    # equal to now (replay: t is the newest stamp) is fine
    m3 = monitor()
    assert cycle(m3, 5.0, frames(rng), stamps=[5.0, 4.995, 5.0]).state == "ok"


def test_a_compute_time_that_is_no_number_latches_latency(rng) -> None:
    from focusnav.control import Command

    for bad in (float("nan"), "0.1", None):
        m = monitor(count_compute_latency=True)
        t = run_ok(m, rng, 1)
        m.check_frames(t, frames(rng))
        d = m.command(t, Command(0.1, 0.0, "clear"), compute_s=bad)  # type: ignore[arg-type]
        assert d.state == "fault" and kinds(d) == ["latency"], bad


def test_black_frame(rng) -> None:
    m = monitor()
    t = run_ok(m, rng, 2)
    f = frames(rng)
    f[2] = 0
    d = cycle(m, t, f)
    assert d.state == "fault" and kinds(d) == ["dark"] and "camera 2" in d.events[0]


def test_saturated_frame(rng) -> None:
    m = monitor()
    t = run_ok(m, rng, 2)
    f = frames(rng)
    f[0] = 255
    d = cycle(m, t, f)
    assert d.state == "fault" and kinds(d) == ["saturated"]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_nan_inf_pixels(rng, bad: float) -> None:
    m = monitor()
    f = frames(rng).astype(np.float32)
    cycle(m, 0.0, f.copy())
    f[1, 3, 4] = bad
    d = cycle(m, DT, f)
    assert d.state == "fault" and kinds(d) == ["nonfinite"] and "1 NaN/Inf" in d.events[0]


def test_mismatched_sizes(rng) -> None:
    m = monitor()
    f = frames(rng)
    d = cycle(m, 0.0, [f[0], f[1], f[2][:, :-1]])
    assert d.state == "fault" and kinds(d) == ["shape_mismatch"]


def test_shape_and_dtype_change_during_run(rng) -> None:
    m = monitor()
    cycle(m, 0.0, frames(rng))
    d = cycle(m, DT, np.zeros((3, 30, 40), np.uint8) + frames(rng)[:, :1, :1])
    assert kinds(d) == ["shape_change"]
    m = monitor()
    cycle(m, 0.0, frames(rng))
    d = cycle(m, DT, frames(rng).astype(np.float32))
    assert kinds(d) == ["dtype_change"]


def test_brightness_of_one_camera_departs(rng) -> None:
    m = monitor()
    t = run_ok(m, rng, 2)
    for k in range(2):  # suspect_cycles = 2
        f = frames(rng)
        f[1] //= 4
        d = cycle(m, t + k * DT, f)
    assert d.state == "fault" and kinds(d) == ["brightness_mismatch"]
    assert "camera 1" in d.events[0]


def test_gain_mismatch_of_ten_percent_does_not_trip_brightness(rng) -> None:
    m = monitor()
    for k in range(20):
        f = frames(rng).astype(np.float64)
        f[0] *= 1.1
        f[2] *= 0.9
        assert cycle(m, k * DT, np.clip(f, 0, 255).astype(np.uint8)).state == "ok"


def test_sharpness_collapse_of_one_lens(rng) -> None:
    m = monitor()
    sharp = np.ones((3, 5, 8)) * np.array([3.0, 5.0, 4.0])[:, None, None]
    t = run_ok(m, rng, 1)
    assert cycle(m, t, frames(rng), sharp=sharp).state == "ok"
    sharp = sharp.copy()
    sharp[2, :, :6] = 0.1  # camera 2 near zero in 75 % of the cells
    assert cycle(m, t + DT, frames(rng), sharp=sharp).state == "ok"  # one cycle: suspect
    d = cycle(m, t + 2 * DT, frames(rng), sharp=sharp)
    assert d.state == "fault" and kinds(d) == ["sharpness_collapse"]


def test_a_flapping_obstruction_still_latches(rng) -> None:
    """Collapsed every other cycle: one good cycle between does not clear the suspicion."""
    m = monitor()
    good = np.ones((3, 5, 8)) * np.array([3.0, 5.0, 4.0])[:, None, None]
    bad = good.copy()
    bad[2, :, :6] = 0.1
    t = run_ok(m, rng, 1)
    states = [
        cycle(m, t + k * DT, frames(rng), sharp=bad if k % 2 == 0 else good).state for k in range(3)
    ]
    assert states == ["ok", "ok", "fault"]
    assert [f.kind for f in m.faults] == ["sharpness_collapse"]


def test_a_suspicion_clears_after_clear_cycles_clean_cycles(rng) -> None:
    """Isolated suspicious cycles, each followed by ``clear_cycles`` clean ones, never latch;
    one clean cycle fewer and they do."""
    good = np.ones((3, 5, 8)) * np.array([3.0, 5.0, 4.0])[:, None, None]
    bad = good.copy()
    bad[2, :, :6] = 0.1

    def run(clean: int, clear_cycles: int) -> list[str]:
        m = monitor(clear_cycles=clear_cycles)
        t = run_ok(m, rng, 1)
        pattern = ([bad] + [good] * clean) * 4
        return [cycle(m, t + k * DT, frames(rng), sharp=s).state for k, s in enumerate(pattern)]

    assert set(run(3, 3)) == {"ok"}
    assert set(run(5, 5)) == {"ok"}
    assert "fault" in run(2, 3)
    assert "fault" in run(4, 5)


def test_a_flapping_brightness_fault_still_latches(rng) -> None:
    m = monitor()
    t = run_ok(m, rng, 2)
    states = []
    for k in range(3):
        f = frames(rng)
        if k % 2 == 0:
            f[1] //= 4
        states.append(cycle(m, t + k * DT, f).state)
    assert states == ["ok", "ok", "fault"]
    assert [f.kind for f in m.faults] == ["brightness_mismatch"]


def test_sharpness_collapse_threshold_is_squared_for_tenengrad(rng) -> None:
    """Legitimate defocus: the near camera's tenengrad is ~0.07-0.1x the others' on a bare
    floor (its sad ~0.5x); an obstruction is far below 0.15**2 = 0.0225."""

    def run(ratio: float, measure: str) -> str:
        m = monitor()
        sharp = np.ones((3, 5, 8)) * np.array([ratio, 1.0, 1.2])[:, None, None]
        t = run_ok(m, rng, 1)
        for k in range(3):
            m.check_frames(t + k * DT, frames(rng), None)
            m.check_depth(
                t + k * DT, SimpleNamespace(labels=FLOOR, sharpness=sharp, measure=measure)
            )
            d = m.command(t + k * DT, Command(0.3048, 0.1, "clear"))
        return d.state

    assert run(0.07, "tenengrad") == "ok"
    assert run(0.07, "sad") == "fault"
    assert run(0.01, "tenengrad") == "fault"
    assert run(0.2, "sad") == "ok"


def test_latency_over_budget(rng) -> None:
    m = monitor(count_compute_latency=False)
    assert cycle(m, 0.0, frames(rng), stamps=[-0.2] * 3).state == "ok"
    d = cycle(m, DT, frames(rng), stamps=[DT - 0.3] * 3)
    assert d.state == "fault" and kinds(d) == ["latency"]


def test_bad_clock_latches(rng) -> None:
    m = monitor()
    cycle(m, 1.0, frames(rng))
    assert cycle(m, 0.5, frames(rng)).state == "fault"
    assert "clock" in [e.kind for e in m.faults]


@pytest.mark.parametrize("t", ["0", True, None, float("nan")])
def test_a_time_that_is_not_a_number_latches(rng, t) -> None:
    m = monitor()
    assert cycle(m, t, frames(rng)).state == "fault"
    assert [e.kind for e in m.faults] == ["clock"]


# --------------------------------------------------------------- obstacles
def test_unknown_in_corridor_is_an_obstacle_stop_with_turn_allowed(rng) -> None:
    m = monitor()
    lab = FLOOR.copy()
    lab[4, 3] = -1
    d = cycle(m, 0.0, frames(rng), labels=lab, raw=Command(0.2, -0.3, "avoid"))
    assert d.state == "obstacle_stop" and kinds(d) == ["obstacle_stop"]
    assert d.command == Command(0.0, -0.3, "obstacle_stop")
    m2 = monitor(obstacle_stop_turn=False)
    d = cycle(m2, 0.0, frames(rng), labels=lab, raw=Command(0.2, -0.3, "avoid"))
    assert d.command == Command(0.0, 0.0, "obstacle_stop")


def test_invalid_in_corridor_stops(rng) -> None:
    m = monitor()
    lab = FLOOR.copy()
    lab[3, 7] = -2
    assert cycle(m, 0.0, frames(rng), labels=lab).command.v == 0.0


def test_unknown_outside_corridor_does_not_stop(rng) -> None:
    m = monitor()
    lab = FLOOR.copy()
    lab[0, :] = -1  # far rows
    assert cycle(m, 0.0, frames(rng), labels=lab).state == "ok"


def test_recovery_obstacle_stop_resumes_fault_stays_latched(rng) -> None:
    m = monitor(resume_cycles=3)
    lab = FLOOR.copy()
    lab[4, 4] = -1
    t = run_ok(m, rng, 2)
    assert cycle(m, t, frames(rng), labels=lab).state == "obstacle_stop"
    states = [cycle(m, t + (k + 1) * DT, frames(rng)).state for k in range(4)]
    assert states == ["obstacle_stop", "obstacle_stop", "ok", "ok"]  # 3 clean cycles
    # a fault: stays latched through any number of clean cycles, until reset()
    f = frames(rng)
    f[0] = 0
    t += 5 * DT
    assert cycle(m, t, f).state == "fault"
    for k in range(1, 30):
        d = cycle(m, t + k * DT, frames(rng))
        assert d.state == "fault" and d.command == Command(0.0, 0.0, "fault:dark")
    m.reset()
    t += 30 * DT
    assert cycle(m, t, frames(rng)).state == "ok"


def test_flicker_at_a_decision_threshold_is_debounced(rng) -> None:
    m = monitor(resume_cycles=3)
    lab = FLOOR.copy()
    lab[4, 4] = -1
    vs = []
    for k in range(20):  # an UNKNOWN cell flickering every other cycle
        vs.append(cycle(m, k * DT, frames(rng), labels=lab if k % 2 == 0 else FLOOR).command.v)
    assert vs == [0.0] * 20  # stays stopped, no stop-go oscillation
    # the controller's own speed flickering between two values: no speed-up before it holds
    m = monitor(resume_cycles=3)
    slow, fast = Command(0.127, 0.0, "avoid"), Command(0.3048, 0.0, "clear")
    out = [cycle(m, k * DT, frames(rng), raw=slow if k % 2 else fast).command.v for k in range(12)]
    assert out[0] == 0.3048 and out[1:] == [0.127] * 11


# -------------------------------------------------------------- final clamp
@pytest.mark.parametrize(
    ("v", "omega", "expected"),
    [
        (1.0, 0.0, (0.3048, 0.0)),
        (-0.5, 2.0, (0.0, 0.5236)),
        (0.1, -9.0, (0.1, -0.5236)),
        (math.nan, 0.1, (0.0, 0.0)),
        (0.1, math.inf, (0.0, 0.0)),
        ("x", 0.0, (0.0, 0.0)),
        ("0.1", 0.0, (0.0, 0.0)),  # a string is no speed, even one float() would take
        (True, 0.0, (0.0, 0.0)),  # nor is a bool
        (0.1, np.bool_(True), (0.0, 0.0)),
        (None, 0.0, (0.0, 0.0)),
        (np.float32(0.25), np.array(-0.25), (0.25, -0.25)),  # NumPy numbers are numbers
    ],
)
def test_final_clamp(v, omega, expected) -> None:
    cmd, _ = clamp_command(v, omega, v_min=0.0, v_max=0.3048, omega_max=0.5236, reason="r")
    assert (cmd.v, cmd.omega) == expected


@pytest.mark.parametrize(
    "limits",
    [
        {"v_min": 0.5, "v_max": 0.3, "omega_max": 0.5},
        {"v_min": 0.0, "v_max": 0.3, "omega_max": -0.5},
        {"v_min": -0.1, "v_max": 0.3, "omega_max": 0.5},
    ],
)
def test_final_clamp_refuses_limits_it_cannot_keep(limits) -> None:
    with pytest.raises(ConfigError, match="clamp_command: expected limits"):
        clamp_command(0.1, 0.0, reason="r", **limits)


def test_a_bool_or_string_speed_from_a_controller_latches_a_stop(rng) -> None:
    for v in (True, "0.25"):
        m = monitor()
        d = cycle(m, 0.0, frames(rng), raw=SimpleNamespace(v=v, omega=0.0, reason="mine"))
        assert d.state == "fault" and d.command == Command(0.0, 0.0, "fault:nonfinite_command")


def test_nan_command_latches_a_stop(rng) -> None:
    m = monitor()
    d = cycle(m, 0.0, frames(rng), raw=SimpleNamespace(v=math.nan, omega=0.0, reason="bug"))
    assert d.state == "fault" and d.command == Command(0.0, 0.0, "fault:nonfinite_command")


# -------------------------------------------------------- floor self-test
def test_floor_self_test_passes_on_the_expected_floor(rng) -> None:
    m = SafetyMonitor(rig=Rig())
    ds = [cycle(m, k * DT, frames(rng)) for k in range(6)]
    assert [d.command.reason for d in ds[:3]] == ["self_test"] * 3  # refuses to drive before
    assert [d.state for d in ds[3:]] == ["ok"] * 3
    assert m.self_test_passed


def test_focus_drift_caught_by_floor_self_test(rng) -> None:
    m = SafetyMonitor(rig=Rig())
    drifted = np.array([[0] * 8] * 5, dtype=np.int8)  # medium camera drifted: floor reads far
    ds = [cycle(m, k * DT, frames(rng), labels=drifted) for k in range(6)]
    assert [d.state for d in ds] == ["obstacle_stop"] * 3 + ["fault"] * 3
    assert kinds(ds[3]) == ["floor_self_test"] and "refusing to drive" in ds[3].events[0]
    assert all(d.command.v == 0 for d in ds)


def test_floor_anomaly_at_run_time_needs_persistence(rng) -> None:
    m = monitor(floor_anomaly_s=10.0)
    far = np.zeros((5, 8), dtype=np.int8)
    t = run_ok(m, rng, 2)
    # a dropoff seen for 6 s (the 180 degree turn), then the floor again: no fault
    for k in range(24):
        assert cycle(m, t + k * DT, frames(rng), labels=far).state == "ok"
    t += 24 * DT
    t = run_ok(m, rng, 2, t0=t)
    # close things on the floor rows (an obstacle) never count
    close = FLOOR.copy()
    close[3:] = 2
    for k in range(60):
        assert cycle(m, t + k * DT, frames(rng), labels=close).state == "ok"
    t += 60 * DT
    # far for more than 10 s: latched
    states = [cycle(m, t + k * DT, frames(rng), labels=far).state for k in range(45)]
    assert states[:40] == ["ok"] * 40 and states[-1] == "fault"
    assert [f.kind for f in m.faults] == ["floor_anomaly"]


def test_a_flapping_floor_anomaly_still_latches(rng) -> None:
    """A drifted focus that reads the floor far in every other cycle latches after
    ``floor_anomaly_s``; the same with a clean stretch of ``clear_cycles`` cycles in every
    8 s does not."""
    far = np.zeros((5, 8), dtype=np.int8)
    m = monitor(floor_anomaly_s=10.0)
    t = run_ok(m, rng, 2)
    states = [
        cycle(m, t + k * DT, frames(rng), labels=far if k % 2 == 0 else FLOOR).state
        for k in range(44)
    ]
    assert states[:40] == ["ok"] * 40 and states[40] == "fault"
    assert [f.kind for f in m.faults] == ["floor_anomaly"]
    assert "never 3 clean cycles in a row" in m.faults[0].message
    m = monitor(floor_anomaly_s=10.0)
    t = run_ok(m, rng, 2)
    for k in range(120):
        labels = FLOOR if k % 32 >= 29 or k % 2 else far  # 3 clean cycles every 8 s
        assert cycle(m, t + k * DT, frames(rng), labels=labels).state == "ok", k
