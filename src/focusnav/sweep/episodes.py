"""Episode functions a sweep can run: ``fn(episode) -> metrics dict``.

- :func:`simulate_episode` (the default): one closed-loop run of the simulator.
- :func:`synthetic_episode`: a cheap, deterministic stand-in that returns the
  simulator's metric keys with made-up values, for testing the sweep machinery, a
  cluster set-up or the report code without rendering a single frame. Its numbers
  mean nothing about the robot.

Any importable function with this signature can be swept
(``focusnav sweep --episode-fn package.module:function``).
"""

from __future__ import annotations

import math
import os
import time
from typing import Any

import numpy as np

from focusnav._util import ConfigError
from focusnav.sweep._spec import Episode, scenario_digest

__all__ = ["SPEED_BINS_M_S", "simulate_episode", "speed_histogram", "synthetic_episode"]


def simulate_episode(episode: Episode) -> dict[str, Any]:
    """Run the simulator for one episode and return its metrics.

    Calls ``focusnav.sim.run.simulate(scenario, duration_s=..., seed=..., overrides=...)``
    without report, progress bar, snapshots or movie frames, and adds to its metrics:

    - ``events``: every event of the run (``t``, ``kind``, ``x``, ``y``, ``detail``), so a
      report can list each collision, fall and contact with the time that replays it;
    - ``dropoff_approach_detected``: per dropoff approach (aligned with
      ``dropoff_approach_angles_deg``), whether the controller detected it;
    - ``speed_hist``: counts of control cycles per forward-speed bin of
      :data:`SPEED_BINS_M_S` (speeds outside go to the end bins).
    """
    from focusnav.sim.run import simulate

    check_scenario_file(episode)
    result = simulate(
        episode.scenario,
        duration_s=episode.duration_s,
        seed=episode.seed,
        overrides=sim_overrides(episode),
        progress=False,
        snapshots=0,
        movie_frames=0,
    )
    metrics = dict(result.metrics)
    events = [e.to_dict() if hasattr(e, "to_dict") else dict(e) for e in result.events]
    metrics["events"] = events
    metrics["speed_hist"] = speed_histogram(np.asarray(result.path)[:, 4])
    if "dropoff_approach_detected" not in metrics:
        metrics["dropoff_approach_detected"] = approach_detections(events)
    return metrics


#: Edges of the forward-speed histogram bins (m/s): 0 to 0.35 in 0.0125 m/s steps.
SPEED_BINS_M_S = np.round(np.linspace(0.0, 0.35, 29), 6)


def speed_histogram(v: np.ndarray) -> list[int]:
    """Counts of ``v`` (m/s) per bin of :data:`SPEED_BINS_M_S`, clipped into the range."""
    inner = np.clip(np.asarray(v, dtype=np.float64), SPEED_BINS_M_S[0], SPEED_BINS_M_S[-1])
    counts, _ = np.histogram(inner, bins=SPEED_BINS_M_S)
    return [int(c) for c in counts]


def override_value(value: Any) -> Any:
    """A sweep parameter's value as a simulator override (a tuple as a list, like TOML)."""
    return list(value) if isinstance(value, tuple) else value


def check_scenario_file(episode: Episode) -> None:
    """Refuse to run an episode whose scenario file changed since its key was made (the
    result would be stored under the key of the old content).

    Raises
    ------
    ConfigError
        The file's SHA-256 is no longer the episode's ``scenario_sha256``.
    """
    if episode.scenario_sha256 and scenario_digest(episode.scenario) != episode.scenario_sha256:
        raise ConfigError(
            f"scenario file {episode.scenario!r} changed (or is gone) since the sweep "
            "started; run the sweep again to run its episodes on the new content"
        )


def sim_overrides(episode: Episode) -> dict[str, Any]:
    """The episode's parameters as the simulator's overrides (tuples as lists, like TOML)."""
    return {k: override_value(v) for k, v in episode.params}


def approach_detections(events: list[dict[str, Any]]) -> list[bool]:
    """Per ``dropoff_approach`` event (in time order), whether it was detected.

    The simulator emits one ``dropoff_detection`` event for each open, not yet detected
    approach when the controller starts its dropoff turn; each detection is matched to the
    latest approach opened at or before it that has no detection yet.
    """
    approaches = sorted(
        (i for i, e in enumerate(events) if e["kind"] == "dropoff_approach"),
        key=lambda i: (events[i]["t"], i),
    )
    detected = dict.fromkeys(approaches, False)
    for e in sorted((e for e in events if e["kind"] == "dropoff_detection"), key=lambda e: e["t"]):
        open_ = [i for i in approaches if events[i]["t"] <= e["t"] and not detected[i]]
        if open_:
            detected[open_[-1]] = True
    return [detected[i] for i in approaches]


def synthetic_episode(episode: Episode) -> dict[str, Any]:
    """A cheap deterministic episode with the simulator's metric keys.

    Parameters of the episode that steer it (all optional):

    - ``synthetic.work_s``: seconds of CPU time spent in a busy loop (process time, so a
      loaded machine stretches the wall time), to measure parallel speed-up;
    - ``synthetic.sleep_s``: seconds of sleep (wall time without CPU);
    - ``synthetic.fail_seed``: raise ``RuntimeError`` when the seed equals it;
    - ``synthetic.crash_seed``: kill the worker process (``os._exit``) when the seed
      equals it, to test a worker that dies.

    Other parameters are accepted and change the result only through the seed stream
    (they are hashed with the seed), like real overrides would.

    Returns
    -------
    metrics : dict
        The simulator's keys (``scenario``, ``seed``, ``simulated_time_s``, ...,
        ``wall_time_s``) with values drawn from a generator seeded by the episode key,
        plus ``events`` (a list of dicts with ``kind`` and ``t_s``).
    """
    p = episode.overrides
    work_s = float(p.get("synthetic.work_s", 0.0))  # type: ignore[arg-type]
    sleep_s = float(p.get("synthetic.sleep_s", 0.0))  # type: ignore[arg-type]
    if not (math.isfinite(work_s) and work_s >= 0 and math.isfinite(sleep_s) and sleep_s >= 0):
        raise ConfigError(
            f"synthetic_episode: work_s and sleep_s must be >= 0, got {work_s!r}, {sleep_s!r}"
        )
    if p.get("synthetic.crash_seed") == episode.seed:
        os._exit(17)
    t0 = time.perf_counter()
    if sleep_s:
        time.sleep(sleep_s)
    cpu0 = time.process_time()  # CPU time: a busy machine stretches the wall time
    while time.process_time() - cpu0 < work_s:
        sum(math.sin(i) for i in range(2000))
    if p.get("synthetic.fail_seed") == episode.seed:
        raise RuntimeError(f"synthetic failure at seed {episode.seed}")
    rng = np.random.default_rng(int(episode.key, 16))
    t = float(episode.duration_s)
    speed = float(rng.uniform(0.18, 0.28))
    n_app = int(rng.poisson(t / 300.0))
    t_app = np.sort(rng.uniform(0.0, t, n_app))
    angles = [float(a) for a in np.round(rng.uniform(0.0, 70.0, n_app), 1)]
    detected = [bool(rng.random() > 0.05 * a / 60.0) for a in angles]
    crowd = float(p.get("world.crowd", 1))  # type: ignore[arg-type]
    contacts = int(rng.poisson(t / 7200.0 * crowd))
    events: list[dict[str, Any]] = []

    def _event(kind: str, ts: float, detail: str = "") -> None:
        xy = rng.uniform(-5.0, 5.0, 2)
        events.append(
            {
                "t": round(ts, 4),
                "kind": kind,
                "x": float(xy[0]),
                "y": float(xy[1]),
                "detail": detail,
            }
        )

    for ta, a, d in zip(t_app, angles, detected, strict=True):
        _event("dropoff_approach", float(ta), f"{a:.0f} deg")
        _event("dropoff_detection" if d else "fall", float(ta) + 0.5)
    for _ in range(contacts):
        _event("human_contact", float(rng.uniform(0.0, t)))
    events.sort(key=lambda e: float(e["t"]))
    falls = sum(1 for d in detected if not d)
    return {
        "scenario": episode.scenario,
        "seed": episode.seed,
        "simulated_time_s": t,
        "distance_m": speed * t,
        "mean_speed_m_s": speed,
        "static_collisions": 0,
        "human_contacts": contacts,
        "falls": falls,
        "dropoff_approaches": n_app,
        "dropoff_detections": sum(detected),
        "dropoff_approach_angles_deg": angles,
        "dropoff_approach_detected": detected,
        "false_dropoff_stops": int(rng.poisson(t / 36000.0)),
        "doorway_passes": int(rng.poisson(t / 120.0)) if episode.scenario == "doorway" else 0,
        "time_stuck_s": float(rng.exponential(2.0)),
        "min_clearance_m": float(rng.uniform(0.05, 0.6)),
        "time_in_danger_s": float(rng.exponential(5.0)),
        "frames": int(t * 4),
        "wall_time_s": time.perf_counter() - t0,
        "events": events,
        "speed_hist": speed_histogram(rng.normal(speed, 0.04, int(t * 4))),
    }


def _row_letter(row: np.ndarray) -> str:
    """Majority letter of one depth-map row; ``?`` when no label holds a majority."""
    from focusnav.sweep._replay import _LETTER

    vals, counts = np.unique(np.asarray(row, dtype=np.int64), return_counts=True)
    best = int(np.argmax(counts))
    if counts[best] * 2 <= len(row):
        return "?"
    return _LETTER.get(int(vals[best]), "?")


def floor_class(pattern: str, paper: str) -> str:
    """Classify a bare floor's row pattern (top row first) for the rig envelope.

    - ``paper``: exactly the paper's pattern (e.g. ``FFFMM``): full speed, dropoffs seen;
    - ``slow``: bottom two rows medium, no close or unknown row, but more medium rows than
      the paper's: dropoffs are seen, yet the controller slows on a bare floor;
    - ``phantom``: some row reads close: the bare floor looks like an obstacle;
    - ``false-dropoff``: a bottom row reads far: the bare floor looks like a dropoff;
    - ``blind``: a row is unknown or invalid: the floor cannot be judged.
    """
    if "?" in pattern or "X" in pattern:
        return "blind"
    if "C" in pattern:
        return "phantom"
    if pattern == paper:
        return "paper"
    if pattern[-2:] != "MM":
        return "false-dropoff"
    return "slow"


def floor_pattern_episode(episode: Episode) -> dict[str, Any]:
    """What the bare floor reads: one control cycle of ``episode.scenario`` at its start.

    The first camera stack of the run goes through the same pipeline as in the closed loop
    (render, sensor model, ``depth_map``); the result is compared with the rig
    calculator's prediction (:meth:`focusnav.Rig.floor_prediction`) for the same rig.

    Returns
    -------
    metrics : dict
        ``floor_labels`` (rows x cols), ``row_pattern`` (majority letter per row, top
        first, e.g. ``"FFFMM"``), ``predicted_pattern`` and ``predicted_margin`` (rig
        calculator), ``paper_pattern``, ``matches_paper``, ``matches_prediction``,
        ``floor_class`` (see :func:`floor_class`), cell counts ``unknown_cells``,
        ``close_cells``, ``bottom_far_cells`` (far cells in the bottom two rows; the paper's
        controller stops for a dropoff above four), and ``median_margin``.
    """
    from focusnav.sim import run as simrun
    from focusnav.sim.scenarios import load_scenario
    from focusnav.sweep._replay import _LETTER, _Tap, label_text

    t0 = time.perf_counter()
    scen = load_scenario(episode.scenario, overrides=sim_overrides(episode), what="sweep parameter")
    tap = _Tap(simrun._build_pipeline(scen, None), keep=1)
    simrun.simulate(
        scen,
        duration_s=scen.robot.cycle_s,
        seed=episode.seed,
        pipeline=tap,
        snapshots=0,
        movie_frames=0,
    )
    cyc = tap.log[-1]
    if cyc["labels"] is None:
        raise RuntimeError(f"no depth map on the first cycle (pipeline state {cyc['state']})")
    labels = np.asarray(cyc["labels"], dtype=np.int64)
    rig = scen.rig
    pred = rig.floor_prediction()
    pattern = "".join(_row_letter(r) for r in labels)
    predicted = "".join(_LETTER.get(int(v), "?") for v in pred.labels)
    paper = "".join(_LETTER[int(v)] for v in rig.paper_pattern())
    margins = cyc["margin"]
    finite = margins[np.isfinite(margins)] if margins is not None else np.array([])
    margin = float(np.median(finite)) if finite.size else None
    return {
        "scenario": episode.scenario,
        "seed": episode.seed,
        "simulated_time_s": float(scen.robot.cycle_s),
        "rig_height_m": rig.height_m,
        "rig_pitch_deg": rig.pitch_deg,
        "rig_f_number": rig.f_number,
        "floor_labels": labels.tolist(),
        "floor_rows": label_text(labels, n_cameras=rig.n_cameras),
        "row_pattern": pattern,
        "predicted_pattern": predicted,
        "predicted_margin": [None if not np.isfinite(m) else float(m) for m in pred.margin],
        "paper_pattern": paper,
        "matches_paper": pattern == paper,
        "matches_prediction": pattern == predicted,
        "floor_class": floor_class(pattern, paper),
        "predicted_class": floor_class(predicted, paper),
        "unknown_cells": int(np.sum(labels < 0)),
        "close_cells": int(np.sum(labels == rig.n_cameras - 1)),
        "bottom_far_cells": int(np.sum(labels[-2:] == 0)),
        "median_margin": margin,
        "wall_time_s": time.perf_counter() - t0,
    }
