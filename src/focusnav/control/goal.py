"""Goal seeking on top of the paper's avoidance (a documented extension).

The paper's robot only wanders. To drive to a goal (BARN, ``focusnav sim --goal X,Y``)
this controller adds, on top of the *same* depth-map labels and the robot's odometry:

1. **Safety first.** The paper's controller runs every cycle on the labels. Whenever it
   is doing something other than cruising — avoiding (``"avoid"``), the 180 degree dropoff
   turn, or stopping for UNKNOWN/INVALID cells — its command is used unchanged.
2. **Head for the goal when the way is clear.** When the paper's controller reports
   ``"clear"``, the yaw rate becomes a proportional heading law toward the goal,
   ``omega = k * e`` clamped to the paper's +-30 deg/s, and the forward speed is the
   paper's own ``v`` scaled by ``max(cos e, 0)`` (turn in place when the goal is behind).
   Right after an avoidance manoeuvre the robot keeps turning the same way in place for
   ``clear_turn_s`` (the cameras' +-20 degree view loses an obstacle while it still lies
   across the robot's path), then drives on for ``commit_s`` with the paper's command, so
   it does not swing straight back into what it just avoided.
3. **Escape when stuck.** If the distance to the goal has not improved by
   ``stall_progress_m`` within ``stall_window_s``, the robot turns in place for a random
   time in ``escape_turn_s`` (direction drawn from ``rng``; turning in place cannot hit a
   static obstacle with a round robot) and then wanders with the paper's law alone for
   ``escape_go_s`` before seeking the goal again.
4. **Arrival.** Within ``goal_tolerance_m`` of the goal it stops (reason ``"goal"``).

Reasons on the returned :class:`Command`: those of the paper's controller, plus
``"seek"`` (heading for the goal), ``"clear-turn"``, ``"commit"``, ``"escape-turn"``,
``"escape-go"`` and ``"goal"``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from focusnav._util import ConfigError, InputError, is_real
from focusnav.control._command import Command
from focusnav.control.sonar import LabelController

__all__ = ["GoalSeekingController"]

_OMEGA_MAX = math.radians(30.0)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass
class _State:
    best_dist: float = math.inf
    best_time: float = 0.0
    mode: str = "seek"  # seek | clear-turn | commit | escape-turn | escape-go
    mode_until: float = 0.0
    escape_sign: float = 1.0
    avoid_sign: float = 1.0
    escapes: int = 0


class GoalSeekingController:
    """Drive to a goal with the paper's avoidance as the fallback.

    Parameters
    ----------
    goal : (x, y)
        Goal in the odometry (world) frame, m.
    controller : LabelController, optional
        The label-grid avoidance controller; ``focusnav.PaperController()`` by default.
    rng : numpy.random.Generator
        Draws the escape manoeuvres' direction and duration.
    dt : float, s
        Control period (0.25 s, the paper's).
    k_heading : float, 1/s
        Proportional gain of the heading law.
    goal_tolerance_m : float, m
        Distance at which the goal counts as reached.
    clear_turn_s : float, s
        After an avoidance manoeuvre ends (the obstacle has left the field of view), keep
        turning in place the same way for this long: the cameras see only +-20 degrees,
        so an obstacle that just left the view still lies across the robot's path.
    commit_s : float, s
        Time the robot keeps the paper's command after an avoidance manoeuvre.
    stall_window_s, stall_progress_m : float
        Stuck when the best distance to the goal has not improved by ``stall_progress_m``
        for ``stall_window_s``.
    escape_turn_s : (float, float), s
        Range of the escape turn's duration (at 30 deg/s the default 1-6 s turns 30-180
        degrees).
    escape_go_s : float, s
        Time spent wandering with the paper's law after an escape turn.
    """

    def __init__(
        self,
        goal: tuple[float, float],
        *,
        controller: LabelController | None = None,
        rng: np.random.Generator,
        dt: float = 0.25,
        k_heading: float = 1.0,
        goal_tolerance_m: float = 0.25,
        clear_turn_s: float = 0.5,
        commit_s: float = 2.0,
        stall_window_s: float = 20.0,
        stall_progress_m: float = 0.3,
        escape_turn_s: tuple[float, float] = (1.0, 6.0),
        escape_go_s: float = 6.0,
    ) -> None:
        if (
            isinstance(goal, str | bytes)
            or not isinstance(goal, Sequence | np.ndarray)
            or len(goal) != 2
            or not all(is_real(v) for v in goal)
        ):
            raise ConfigError(f"goal: expected (x, y) in metres, got {goal!r}")
        gx, gy = (float(v) for v in goal)
        if not (math.isfinite(gx) and math.isfinite(gy)):
            raise ConfigError(f"goal: expected finite (x, y), got {goal!r}")
        if not isinstance(rng, np.random.Generator):
            raise ConfigError(f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")
        for name, value in (
            ("dt", dt),
            ("k_heading", k_heading),
            ("goal_tolerance_m", goal_tolerance_m),
            ("stall_window_s", stall_window_s),
            ("stall_progress_m", stall_progress_m),
        ):
            if not (is_real(value) and math.isfinite(value) and value > 0):
                raise ConfigError(f"{name}: expected a positive number, got {value!r}")
        for name, value in (
            ("clear_turn_s", clear_turn_s),
            ("commit_s", commit_s),
            ("escape_go_s", escape_go_s),
        ):
            if not (is_real(value) and math.isfinite(value) and value >= 0):
                raise ConfigError(f"{name}: expected a number >= 0, got {value!r}")
        if (
            isinstance(escape_turn_s, str | bytes)
            or not isinstance(escape_turn_s, Sequence | np.ndarray)
            or len(escape_turn_s) != 2
            or not all(is_real(v) for v in escape_turn_s)
        ):
            raise ConfigError(
                f"escape_turn_s: expected (min, max) seconds with 0 < min <= max, got "
                f"{escape_turn_s!r}"
            )
        lo, hi = (float(v) for v in escape_turn_s)
        if not (0 < lo <= hi and math.isfinite(hi)):
            raise ConfigError(f"escape_turn_s: expected 0 < min <= max, got {escape_turn_s!r}")
        if controller is None:
            import focusnav

            controller = focusnav.PaperController()
        self.goal = (gx, gy)
        self.controller = controller
        self.rng = rng
        self.dt = float(dt)
        self.k_heading = float(k_heading)
        self.goal_tolerance_m = float(goal_tolerance_m)
        self.clear_turn_s = float(clear_turn_s)
        self.commit_s = float(commit_s)
        self.stall_window_s = float(stall_window_s)
        self.stall_progress_m = float(stall_progress_m)
        self.escape_turn_s = (lo, hi)
        self.escape_go_s = float(escape_go_s)
        self.t = 0.0
        self._s = _State()

    @property
    def escapes(self) -> int:
        """Number of escape manoeuvres so far."""
        return self._s.escapes

    @property
    def mode(self) -> str:
        """Current mode: ``seek``, ``clear-turn``, ``commit``, ``escape-turn`` or ``escape-go``."""
        return self._s.mode

    def bind(self, pose: Callable[[], tuple[float, float, float]]) -> LabelController:
        """A ``step(labels)`` view of this controller that reads the pose from ``pose()``.

        For loops that only pass labels to their controller (``focusnav.runtime.Pipeline``):
        ``Pipeline(rig=rig, controller=goal.bind(lambda: (x, y, yaw)))``.
        """
        return _Bound(self, pose)

    def distance_to_goal(self, pose: tuple[float, float, float]) -> float:
        """Euclidean distance from the pose to the goal, m."""
        return math.hypot(self.goal[0] - float(pose[0]), self.goal[1] - float(pose[1]))

    def step(self, labels: NDArray[np.int8], pose: tuple[float, float, float]) -> Command:
        """One control cycle.

        Parameters
        ----------
        labels : (rows, cols) int8 ndarray
            The depth map's labels (same as the paper's controller reads).
        pose : (x, y, yaw)
            Odometry pose, m and rad.

        Returns
        -------
        Command
        """
        try:
            x, y, yaw = (float(v) for v in pose)
        except (TypeError, ValueError):
            raise InputError(f"pose: expected (x, y, yaw), got {pose!r}") from None
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            raise InputError(f"pose: expected finite (x, y, yaw), got {pose!r}")
        s = self._s
        now = self.t
        self.t += self.dt
        base = self.controller.step(labels)  # always run: it owns the dropoff state machine
        dist = self.distance_to_goal((x, y, yaw))
        if dist <= self.goal_tolerance_m:
            return Command(0.0, 0.0, "goal")
        if dist < s.best_dist - self.stall_progress_m or not math.isfinite(s.best_dist):
            s.best_dist, s.best_time = dist, now
        if base.reason not in ("clear", "avoid"):
            return base  # dropoff turn, UNKNOWN or INVALID stop: never overridden
        if s.mode in ("seek", "commit") and now - s.best_time >= self.stall_window_s:
            s.mode = "escape-turn"
            s.escapes += 1
            s.escape_sign = 1.0 if self.rng.random() < 0.5 else -1.0
            s.mode_until = now + float(self.rng.uniform(*self.escape_turn_s)) - self.dt / 2
        if s.mode == "escape-turn":
            if now < s.mode_until:
                return Command(0.0, s.escape_sign * _OMEGA_MAX, "escape-turn")
            s.mode, s.mode_until = "escape-go", now + self.escape_go_s - self.dt / 2
        if s.mode == "escape-go":
            if now < s.mode_until:
                return base if base.reason == "avoid" else Command(base.v, base.omega, "escape-go")
            s.mode = "seek"
            s.best_dist, s.best_time = dist, now  # a fresh window after an escape
        if base.reason == "avoid":
            s.avoid_sign = 1.0 if base.omega >= 0 else -1.0
            s.mode, s.mode_until = "clear-turn", now + self.dt / 2 + self.clear_turn_s
            return base
        if s.mode == "clear-turn":
            if now < s.mode_until:
                return Command(0.0, s.avoid_sign * _OMEGA_MAX, "clear-turn")
            s.mode, s.mode_until = "commit", now - self.dt / 2 + self.commit_s
        if s.mode == "commit":
            if now < s.mode_until:
                return Command(base.v, base.omega, "commit")
            s.mode = "seek"
        e = _wrap(math.atan2(self.goal[1] - y, self.goal[0] - x) - yaw)
        omega = max(-_OMEGA_MAX, min(_OMEGA_MAX, self.k_heading * e))
        v = base.v * max(math.cos(e), 0.0)
        return Command(v, omega, "seek")


class _Bound:
    def __init__(
        self, ctl: GoalSeekingController, pose: Callable[[], tuple[float, float, float]]
    ) -> None:
        self.goal_controller = ctl
        self._pose = pose

    def step(self, labels: NDArray[np.int8]) -> Command:
        return self.goal_controller.step(labels, self._pose())
