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
from focusnav.sweep._spec import Episode

__all__ = ["simulate_episode", "synthetic_episode"]


def simulate_episode(episode: Episode) -> dict[str, Any]:
    """Run the simulator for one episode and return its metrics.

    Calls ``focusnav.sim.run.simulate(scenario, duration_s=..., seed=..., overrides=...)``
    without a report folder or progress bar.
    """
    from focusnav.sim.run import simulate

    metrics = simulate(
        episode.scenario,
        duration_s=episode.duration_s,
        seed=episode.seed,
        overrides=episode.overrides,
        progress=False,
    )
    return dict(metrics)


def synthetic_episode(episode: Episode) -> dict[str, Any]:
    """A cheap deterministic episode with the simulator's metric keys.

    Parameters of the episode that steer it (all optional):

    - ``synthetic.work_s``: seconds of CPU work (a busy loop), to measure parallel
      speed-up;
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
    while time.perf_counter() - t0 < sleep_s + work_s:
        sum(math.sin(i) for i in range(2000))
    if p.get("synthetic.fail_seed") == episode.seed:
        raise RuntimeError(f"synthetic failure at seed {episode.seed}")
    rng = np.random.default_rng(int(episode.key, 16))
    t = float(episode.duration_s)
    speed = float(rng.uniform(0.18, 0.28))
    approaches = int(rng.poisson(t / 300.0))
    detected = approaches - int(rng.random() < 0.05 * approaches)
    contacts = int(rng.poisson(t / 7200.0))
    times = [("dropoff_stop", float(rng.uniform(0, t))) for _ in range(detected)]
    times += [("human_contact", float(rng.uniform(0, t))) for _ in range(contacts)]
    events = [{"kind": k, "t_s": ts} for k, ts in sorted(times, key=lambda e: e[1])]
    return {
        "scenario": episode.scenario,
        "seed": episode.seed,
        "simulated_time_s": t,
        "distance_m": speed * t,
        "mean_speed_m_s": speed,
        "static_collisions": 0,
        "human_contacts": contacts,
        "falls": approaches - detected,
        "dropoff_approaches": approaches,
        "dropoff_detections": detected,
        "false_dropoff_stops": int(rng.poisson(t / 36000.0)),
        "doorway_passes": int(rng.poisson(t / 120.0)) if episode.scenario == "doorway" else 0,
        "time_stuck_s": float(rng.exponential(2.0)),
        "min_clearance_m": float(rng.uniform(0.05, 0.6)),
        "time_in_danger_s": float(rng.exponential(5.0)),
        "frames": int(t * 4),
        "wall_time_s": time.perf_counter() - t0,
        "events": events,
    }
