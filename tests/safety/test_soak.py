"""Soak: many closed-loop steps through one Pipeline with random faults, reset after each.

The default suite runs a short version (a few thousand steps, seconds). The full soak is
opt-in: ``FOCUSNAV_SOAK=1 pytest tests/safety/test_soak.py`` runs at least 50,000 steps
(``FOCUSNAV_SOAK_STEPS`` to change it). Checked: no exception ever reaches the loop, every
injected fault is detected by its guard and latches a stop, commands stay finite and within
limits, and traced memory stays flat.
"""

from __future__ import annotations

import gc
import math
import os
import tracemalloc

import numpy as np
import pytest
from _safety_synth import FLOOR, SMALL_RIG, SynthStack, defocused

from focusnav import SafetyConfig, SafetyMonitor
from focusnav.runtime import Pipeline
from focusnav.sim.faults import DETECTORS, FaultInjector

DT = 0.25
SOAK = os.environ.get("FOCUSNAV_SOAK") == "1"
STEPS = int(os.environ.get("FOCUSNAV_SOAK_STEPS", "50000")) if SOAK else 2500


def _random_fault(rng: np.random.Generator, t0: float) -> str:
    """A fault that the monitor must catch, starting a little after the self-test."""
    kind = str(
        rng.choice(
            [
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
            ]
        )
    )
    cam = int(rng.integers(0, 3))
    at = t0 + (0.0 if kind == "defocus" else float(rng.uniform(1.5, 4.0)))
    at = round(at / DT) * DT
    extra = {
        "obstruct": f":fraction={rng.uniform(0.6, 1.0):.2f}",
        "gain": f":factor={rng.choice([rng.uniform(0.15, 0.5), rng.uniform(2.0, 3.0)]):.2f}",
        "defocus": ":focus_m=2.5" if cam == 1 else "",
        "desync": f":offset={rng.uniform(0.05, 0.5):.2f}",
        "nan": f":fraction={rng.uniform(1e-4, 0.05):.4f}",
        "drop": ":p=1:for=2",
        "delay": f":s={rng.uniform(0.5, 2.0):.2f}",
    }.get(kind, "")
    if kind == "defocus" and cam != 1:
        kind, extra = "freeze", ""
    where = "" if kind in ("drop", "delay") else f":camera={cam}"
    return f"{kind}{where}:at={at:g}{extra}"


def soak(steps: int, *, seed: int = 0) -> dict[str, object]:
    rng = np.random.default_rng(seed)
    sources = [SynthStack(FLOOR, seed=s) for s in range(3)]
    obstacle = FLOOR.copy()
    obstacle[:2, 2:5] = 2  # something close high up: the controller slows and turns
    sources.append(SynthStack(obstacle, seed=9))
    # Wall-clock compute time is not part of the soak's clock: on a shared machine a
    # scheduler stall would be a (correct) latency fault with no injected cause.
    cfg = SafetyConfig(count_compute_latency=False)
    pipe = Pipeline(rig=SMALL_RIG, monitor=SafetyMonitor(cfg, rig=SMALL_RIG))
    false_faults: list[tuple[float, tuple[str, ...]]] = []
    t, k = 0.0, 0
    episodes: list[dict[str, object]] = []
    mem: list[int] = []
    tracemalloc.start()
    try:
        while k < steps:
            src = sources[int(rng.integers(len(sources)))]
            spec = _random_fault(rng, t)
            inj = FaultInjector([spec], n_cameras=3, rng=rng, focus_m=(0.4, 1.0, 2.0))
            t_end = t + 14.0
            detected_at = None
            while t < t_end and k < steps:
                ov = inj.render_overrides(t)
                clean = defocused(src, ov["focus_m"]) if "focus_m" in ov else src.clean
                gains = np.asarray(ov.get("gains", [1.0] * 3))[:, None, None]
                img = clean * gains + rng.normal(0.0, src.noise, clean.shape)
                img = np.clip(np.rint(img), 0, 255).astype(np.uint8)
                frame, stamps = inj.apply(t, img)
                r = pipe.step(t, frame, stamps=stamps)
                inj.observe(r)
                c = r.command
                assert math.isfinite(c.v) and math.isfinite(c.omega)
                assert 0.0 <= c.v <= 0.3048 and abs(c.omega) <= 0.5236
                if r.state == "fault" and detected_at is None:
                    detected_at = t
                    if t < inj.specs[0].at_s:
                        false_faults.append((t, r.events))
                t += DT
                k += 1
                if detected_at is not None and t - detected_at > 1.0:
                    break
            (rep,) = inj.report()
            episodes.append(rep)
            pipe.reset()
            if len(episodes) % 25 == 0:
                gc.collect()
                mem.append(tracemalloc.get_traced_memory()[0])
    finally:
        tracemalloc.stop()
    return {"episodes": episodes, "memory": mem, "steps": k, "false_faults": false_faults}


@pytest.mark.slow
def test_soak_random_faults_all_detected_memory_flat() -> None:
    out = soak(STEPS)
    assert out["steps"] >= STEPS
    assert out["false_faults"] == []
    eps = out["episodes"]
    assert isinstance(eps, list) and len(eps) >= STEPS // 60
    missed = [
        e
        for e in eps
        if not (
            e["detected"]
            and e["latched"]
            and e["time_to_stop_s"] is not None
            and e["detector"] in DETECTORS[e["kind"]]
        )
    ]
    # the last episode may have been cut short by the step budget
    assert missed in ([], [eps[-1]]), missed[:5]
    mem = out["memory"]
    assert isinstance(mem, list)
    if len(mem) >= 4:
        base = mem[len(mem) // 4]
        assert max(mem[len(mem) // 4 :]) - base < 2_000_000, mem  # flat: < 2 MB drift
