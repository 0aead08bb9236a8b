"""Fault injection: parsing, what each kind does to the frames, and closed-loop detection."""

from __future__ import annotations

import numpy as np
import pytest
from _safety_synth import closed_loop

from focusnav import ConfigError
from focusnav.sim.faults import KINDS, FaultInjector, FaultSpec, parse_fault, parse_faults


def test_parse_fault_examples() -> None:
    assert parse_fault("black:camera=1:at=5") == FaultSpec("black", 1, 5.0, None, {})
    assert parse_fault("freeze:camera=0:at=3") == FaultSpec("freeze", 0, 3.0, None, {})
    s = parse_fault("drop:p=0.5:at=2:for=3")
    assert (s.kind, s.camera, s.at_s, s.duration_s, dict(s.params)) == (
        "drop",
        None,
        2.0,
        3.0,
        {"p": 0.5},
    )
    assert parse_fault("gain:camera=2").params == {"factor": 0.5}
    assert str(parse_fault("desync:camera=1:at=2:offset=0.2")) == (
        "desync:camera=1:at=2:offset=0.2"
    )
    assert [f.kind for f in parse_faults(["nan", {"kind": "delay", "s": 1.0}])] == ["nan", "delay"]


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("blak:camera=1", r"unknown fault kind 'blak'; did you mean 'black'\?"),
        ("black:camra=1", r"black has no key 'camra'; did you mean 'camera'\?"),
        ("black:camera", "expected key=value"),
        ("black:at=soon", "at='soon' is not a number"),
        ("black:at=-1", "at=-1 must be >= 0"),
        ("black:camera=1.5", "camera index"),
        ("drop:camera=1", "hits the whole stack"),
        ("drop:p=2", "probability"),
        ("black:at=1:at=2", "given twice"),
        ("", "expected KIND"),
        ("nan:fraction=inf", "must be finite"),
    ],
)
def test_parse_fault_errors(text: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_fault(text)


def test_injector_rejects_missing_camera() -> None:
    with pytest.raises(ConfigError, match=r"camera 3 does not exist \(cameras 0\.\.2\)"):
        FaultInjector(["black:camera=3"], n_cameras=3, rng=np.random.default_rng(0))


def _stack(rng, dtype=np.uint8):
    return rng.integers(10, 240, (3, 12, 16)).astype(dtype)


def test_injector_frame_faults_and_input_never_written() -> None:
    rng = np.random.default_rng(0)
    inj = FaultInjector(
        ["black:camera=0:at=1", "saturate:camera=1:at=1:for=1", "desync:camera=2:at=1"],
        n_cameras=3,
        rng=rng,
    )
    a = _stack(rng)
    keep = a.copy()
    out, st = inj.apply(0.0, a)
    assert out is a and st.tolist() == [0.0, 0.0, 0.0]
    out, st = inj.apply(1.0, a)
    assert (a == keep).all()  # the clean render is never written
    assert (out[0] == 0).all() and (out[1] == 255).all() and (out[2] == a[2]).all()
    assert st.tolist() == [1.0, 1.0, 0.9]
    out, _ = inj.apply(2.0, a)
    assert (out[1] == a[1]).all()  # saturate lasted for=1 s


def test_injector_stale_freeze_dead_drop_delay_nan() -> None:
    rng = np.random.default_rng(1)
    frames = [_stack(rng) for _ in range(6)]
    inj = FaultInjector(["stale:camera=1:at=0.5", "freeze:camera=2:at=0.5"], n_cameras=3, rng=rng)
    outs = [inj.apply(0.25 * k, f) for k, f in enumerate(frames)]
    # stale: camera 1 re-sends frame 1 with stamp 0.25; freeze: frame 2 again, new stamps
    assert all((o[0][1] == frames[1][1]).all() and o[1][1] == 0.25 for o in outs[2:])
    assert all((o[0][2] == frames[2][2]).all() for o in outs[2:])
    assert [o[1][2] for o in outs] == [0.25 * k for k in range(6)]
    dead = FaultInjector(["dead:at=0.5"], n_cameras=3, rng=rng)
    assert [dead.apply(0.25 * k, f)[0] is None for k, f in enumerate(frames)] == [
        False,
        False,
        True,
        True,
        True,
        True,
    ]
    drop = FaultInjector(["drop:p=1:at=0.25:for=0.25"], n_cameras=3, rng=rng)
    assert [drop.apply(0.25 * k, f)[0] is None for k, f in enumerate(frames)] == [
        False,
        True,
        False,
        False,
        False,
        False,
    ]
    delay = FaultInjector(["delay:s=0.5"], n_cameras=3, rng=rng)
    outs = [delay.apply(0.25 * k, f) for k, f in enumerate(frames)]
    assert outs[0][0] is None and outs[1][0] is None
    assert (outs[4][0] == frames[2]).all() and outs[4][1].tolist() == [0.5] * 3
    nan = FaultInjector(["nan:camera=1:at=0.5:fraction=0.1"], n_cameras=3, rng=rng)
    outs = [nan.apply(0.25 * k, f)[0] for k, f in enumerate(frames)]
    assert all(o.dtype == np.float32 for o in outs)  # float for the whole run
    assert np.isfinite(outs[1]).all() and np.isnan(outs[3][1]).any()
    assert np.isfinite(outs[3][[0, 2]]).all()


def test_render_overrides_gain_and_defocus() -> None:
    inj = FaultInjector(
        ["gain:camera=1:at=1:factor=0.8", "defocus:camera=2:at=2"],
        n_cameras=3,
        rng=np.random.default_rng(0),
        focus_m=(0.4, 1.0, 2.0),
        gains=(1.0, 1.1, 1.0),
    )
    assert inj.render_overrides(0.0) == {}
    assert inj.render_overrides(1.0) == {"gains": [1.0, pytest.approx(0.88), 1.0]}
    assert inj.render_overrides(2.0)["focus_m"] == [0.4, 1.0, 5.0]
    with pytest.raises(ConfigError, match="nominal focus_m"):
        FaultInjector(["defocus:camera=1"], n_cameras=3, rng=np.random.default_rng(0))


# Every kind, injected at 5 s into a clean closed loop over synthetic frames: detected by the
# expected guard, and the robot stopped (the measured time to stop is in the report).
_EXPECT = {
    "dead": ("frame_timeout", 0.5),
    "stale": ("stale", 0.5),
    "freeze": ("frozen", 0.5),
    "black": ("dark", 0.0),
    "saturate": ("saturated", 0.0),
    "obstruct": ("brightness_mismatch", 0.0),
    "gain": ("brightness_mismatch", 0.25),
    "desync": ("desync", 0.0),
    "nan": ("nonfinite", 0.0),
    "delay": ("latency", 0.5),
}


@pytest.mark.parametrize("kind", sorted(_EXPECT))
def test_closed_loop_fault_detected_and_stopped(kind: str) -> None:
    camera = "" if kind in ("dead", "delay") else ":camera=1"
    inj, pipe = closed_loop([f"{kind}:at=5{camera}"], steps=36)
    (rep,) = inj.report()
    detector, stop = _EXPECT[kind]
    assert rep["detected"] and rep["detector"] == detector and rep["latched"], rep
    assert rep["time_to_stop_s"] == stop
    assert pipe.state == "fault"


def test_closed_loop_defocus_at_start_refuses_to_drive() -> None:
    inj, _ = closed_loop(["defocus:camera=1:at=0:focus_m=2.5"], steps=12)
    (rep,) = inj.report()
    assert rep["detected"] and rep["detector"] == "floor_self_test"
    assert inj.summary()["hold_stop_fraction"] == 1.0


def test_closed_loop_isolated_drops_do_not_stop() -> None:
    # p = 1 for single cycles spaced out: each drop is isolated
    specs = [f"drop:p=1:at={t}:for=0.25" for t in (3, 5, 7.5, 9)]
    inj, _ = closed_loop(specs, steps=48)
    assert not any(r["detected"] for r in inj.report())
    s = inj.summary()
    assert s["false_stop_fraction"] == 0.0 and s["hold_stop_fraction"] == 3 / 48  # self-test


def test_fault_metrics_definitions() -> None:
    inj, _ = closed_loop([], steps=20)
    assert inj.summary() == {"faults": [], "hold_stop_fraction": 3 / 20, "false_stop_fraction": 0.0}
    inj, _ = closed_loop(["black:camera=0:at=2.5"], steps=20)  # 10 cycles ok, then latched
    s = inj.summary()
    assert s["hold_stop_fraction"] == (3 + 10) / 20 and s["false_stop_fraction"] == 0.0


def test_every_kind_is_listed() -> None:
    assert set(KINDS) == {
        "dead",
        "stale",
        "freeze",
        "black",
        "saturate",
        "obstruct",
        "gain",
        "defocus",
        "desync",
        "nan",
        "drop",
        "delay",
    }
