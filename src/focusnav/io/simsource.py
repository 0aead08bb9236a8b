"""The simulator as a frame source: stacks rendered along given robot poses."""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from focusnav._util import InputError
from focusnav.io.stack import FrameSource, Stack

__all__ = ["SimSource"]


class SimSource(FrameSource):
    """Stacks rendered by :mod:`focusnav.sim` of a scenario's static world, pose by pose.

    Useful to feed the same code paths as real footage (``calibrate``, the live loop, a
    bag) with images whose truth is known: e.g. clear-floor calibration clips of a rig
    before it is built.

    Parameters
    ----------
    scenario : str, Path or Scenario
        A shipped scenario name, a scenario file, or a loaded scenario.
    poses : sequence of (x, y, yaw)
        Robot poses (m, m, rad) in the world frame, one stack each.
    seed : int
        Seeds the sensor noise (same seed, same images).
    period : float, s, optional
        Time between stacks (default the robot's control cycle).
    overrides : mapping, optional
        ``--set``-style key paths for a scenario name or file (e.g. ``{"rig.width_px": 320}``).
    """

    def __init__(
        self,
        scenario: Any,
        *,
        poses: Sequence[tuple[float, float, float]],
        seed: int = 0,
        period: float | None = None,
        overrides: Mapping[str, Any] | None = None,
    ) -> None:
        super().__init__()
        from focusnav.sim.run import _build_renderer
        from focusnav.sim.scenarios import load_scenario

        if isinstance(scenario, str | Path):
            scenario = load_scenario(scenario, overrides=overrides)
        elif overrides:
            raise InputError("overrides: apply to a scenario name or path, not a loaded Scenario")
        self.scenario = scenario
        self.poses = [tuple(float(v) for v in p) for p in poses]
        for k, p in enumerate(self.poses):
            if len(p) != 3 or not all(math.isfinite(v) for v in p):
                raise InputError(f"poses[{k}]: expected a finite (x, y, yaw), got {poses[k]!r}")
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise InputError(f"seed: expected an integer >= 0, got {seed!r}")
        self.seed = seed
        cycle = scenario.robot.cycle_s if period is None else period
        if not (isinstance(cycle, int | float) and math.isfinite(cycle) and cycle > 0):
            raise InputError(f"period: expected a positive number of seconds, got {period!r}")
        self.period = float(cycle)
        self.n = scenario.rig.n_cameras
        self._renderer = _build_renderer(scenario)

    def __len__(self) -> int:
        return len(self.poses)

    def __iter__(self) -> Iterator[Stack]:
        rng = np.random.default_rng(self.seed)
        world = self.scenario.world
        scene = world.scene(())
        for k, (x, y, yaw) in enumerate(self.poses):
            rr = self._renderer.render(
                scene, pose=(x, y, yaw), rng=rng, base_z=world.floor_height(x, y)
            )
            yield Stack(
                images=np.asarray(rr.images),
                stamps=np.full(self.n, k * self.period),
                index=k,
                extra={"pose": (x, y, yaw)},
            )
