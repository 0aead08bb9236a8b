"""The Nomad 150: a cylindrical unicycle with acceleration limits and 3-D collisions.

DESIGN §6. The cameras ride on the turret, which turns with the base here, so the robot's
pose ``(x, y, yaw)`` is also the rig's pose. Commands are applied once per control cycle
with one cycle of latency (the loop in :mod:`focusnav.sim.run` holds the command back).

Contact model
-------------
An obstacle (any primitive, including a floor box) touches the robot when its height
range ``(z0, z1)`` overlaps the robot's body ``(base_z + step_tolerance_m, base_z +
body_height_m)`` and its footprint comes within ``radius`` of the robot's centre. So a
table top at 0.72 m (above the cameras' view, below the robot's top) is a collision, and
so is the riser of a step up higher than ``step_tolerance_m``; the floor the robot stands
on is not. A move that would overlap is cut short where it first touches (bisection)
and the linear velocity drops to zero: the robot never passes through anything.

Fall model
----------
The robot's support is its centre. A fall is the floor height under the centre dropping
by more than ``fall_drop_m`` (0.05 m) below the level the robot stands on (a dropoff
edge crossed, or no floor at all). Smaller changes are rolled over.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from typing import Any

from focusnav._util import ConfigError, did_you_mean
from focusnav.sim.primitives import Primitive

__all__ = ["Nomad150", "RobotState", "body_overlaps", "step_robot"]


@dataclass(frozen=True)
class Nomad150:
    """Parameters of the simulated Nomad 150 (SI units).

    Parameters
    ----------
    diameter_m : float, m
        0.4826 (19 in).
    body_height_m : float, m
        Top of the body including the camera mast, above the floor it stands on.
    step_tolerance_m : float, m
        Highest floor lip the wheels roll over; higher risers are collisions.
    fall_drop_m : float, m
        A drop of the floor under the centre larger than this is a fall.
    max_speed_m_s : float, m/s
        Translation limit (0.3048, 12 in/s), forwards and backwards.
    max_omega_rad_s : float, rad/s
        Rotation limit (0.5236, 30 deg/s).
    max_accel_m_s2 : float, m/s^2
        Translational acceleration limit (an assumption: the paper gives none).
    max_alpha_rad_s2 : float, rad/s^2
        Rotational acceleration limit (an assumption).
    cycle_s : float, s
        Control period (0.25 s, 4 Hz).
    latency_cycles : int
        Cycles between a command's image and its application (1).
    substeps : int
        Physics sub-steps per cycle.
    on_fall : {"end", "continue"}
        End the run at a fall, or let the robot carry on from the lower level.
    """

    diameter_m: float = 0.4826
    body_height_m: float = 0.85
    step_tolerance_m: float = 0.02
    fall_drop_m: float = 0.05
    max_speed_m_s: float = 0.3048
    max_omega_rad_s: float = 0.5236
    max_accel_m_s2: float = 0.6
    max_alpha_rad_s2: float = 2.0
    cycle_s: float = 0.25
    latency_cycles: int = 1
    substeps: int = 5
    on_fall: str = "end"

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "on_fall":
                if v not in ("end", "continue"):
                    raise ConfigError(f"robot.on_fall: expected 'end' or 'continue', got {v!r}")
            elif f.name in ("latency_cycles", "substeps"):
                lo = 0 if f.name == "latency_cycles" else 1
                if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                    raise ConfigError(f"robot.{f.name}: expected an integer >= {lo}, got {v!r}")
            else:
                if (
                    isinstance(v, bool)
                    or not isinstance(v, int | float)
                    or not math.isfinite(v)
                    or v < 0
                ):
                    raise ConfigError(f"robot.{f.name}: expected a finite number >= 0, got {v!r}")
                if v == 0 and f.name not in ("step_tolerance_m",):
                    raise ConfigError(f"robot.{f.name}: expected a positive number, got {v!r}")

    @property
    def radius_m(self) -> float:
        """Radius of the round body, m."""
        return self.diameter_m / 2

    def with_updates(self, **changes: Any) -> Nomad150:
        """A copy with fields changed; unknown names raise with a did-you-mean."""
        known = [f.name for f in fields(self)]
        for k in changes:
            if k not in known:
                raise ConfigError(f"robot has no parameter {k!r}{did_you_mean(k, known)}")
        return replace(self, **changes)


@dataclass
class RobotState:
    """Mutable state: pose, level, actual velocities."""

    x: float
    y: float
    yaw: float
    base_z: float = 0.0
    v: float = 0.0
    omega: float = 0.0
    fallen: bool = False


def body_overlaps(p: Primitive, x: float, y: float, base_z: float, robot: Nomad150) -> bool:
    """Whether primitive ``p`` overlaps the robot's body at ``(x, y)`` on level ``base_z``."""
    if p.z1 <= base_z + robot.step_tolerance_m or p.z0 >= base_z + robot.body_height_m:
        return False
    return p.distance_xy(x, y) < robot.radius_m


def _limit(target: float, current: float, max_abs: float, max_step: float) -> float:
    t = min(max(target, -max_abs), max_abs)
    return current + min(max(t - current, -max_step), max_step)


def _ramp_integral(start: float, end: float, max_rate: float, dt: float) -> float:
    """Integral over ``dt`` of a speed going from ``start`` to ``end`` at ``max_rate`` (for
    ``|end - start| / max_rate`` seconds, within ``dt`` by :func:`_limit`), then held."""
    ramp = min(abs(end - start) / max_rate, dt)
    return end * dt - 0.5 * (end - start) * ramp


def _blocked(
    prims: Sequence[Primitive], x: float, y: float, base_z: float, robot: Nomad150
) -> list[int]:
    return [i for i, p in enumerate(prims) if body_overlaps(p, x, y, base_z, robot)]


def step_robot(
    state: RobotState,
    v_cmd: float,
    omega_cmd: float,
    dt: float,
    *,
    robot: Nomad150,
    solids: Sequence[Primitive],
    floor_height: Any,
) -> tuple[list[int], bool]:
    """Advance the robot by ``dt`` under a velocity command, in place.

    Parameters
    ----------
    state : RobotState
        Updated in place.
    v_cmd, omega_cmd : float, m/s and rad/s
        Commanded velocities (clamped to the limits; reached under the acceleration limits).
    dt : float, s
    robot : Nomad150
    solids : sequence of Box or Cylinder
        Everything the body can hit (floors included: only their risers count).
    floor_height : callable ``(x, y) -> float``
        The world's floor height.

    Returns
    -------
    blockers : list of int
        Indices into ``solids`` that stopped the move (empty when it was free).
    fell : bool
        Whether this step was a fall.
    """
    if state.fallen:
        state.v = state.omega = 0.0
        return [], False
    v0, w0 = state.v, state.omega
    state.v = _limit(v_cmd, v0, robot.max_speed_m_s, robot.max_accel_m_s2 * dt)
    state.omega = _limit(omega_cmd, w0, robot.max_omega_rad_s, robot.max_alpha_rad_s2 * dt)
    # the speeds ramp at the acceleration limits, then hold: what the wheels cover is the
    # area under that ramp (a stop from v takes v^2 / 2a, whatever dt), not v_end * dt
    ds = _ramp_integral(v0, state.v, robot.max_accel_m_s2, dt)
    dyaw = _ramp_integral(w0, state.omega, robot.max_alpha_rad_s2, dt)
    yaw_mid = state.yaw + 0.5 * dyaw
    dx, dy = ds * math.cos(yaw_mid), ds * math.sin(yaw_mid)
    state.yaw = math.atan2(math.sin(state.yaw + dyaw), math.cos(state.yaw + dyaw))
    if dx == 0.0 and dy == 0.0:
        return [], False
    nx, ny = state.x + dx, state.y + dy
    blockers = _blocked(solids, nx, ny, state.base_z, robot)
    if blockers:
        # Something already overlapping (a person who stepped in) must not pin the robot.
        already = set(_blocked(solids, state.x, state.y, state.base_z, robot))
        blockers = [i for i in blockers if i not in already]
        if already:
            solids = [p for i, p in enumerate(solids) if i not in already]
    if blockers:
        # Advance to where the body first touches (bisection on the free fraction).
        lo, hi = 0.0, 1.0
        for _ in range(12):
            mid = 0.5 * (lo + hi)
            if _blocked(solids, state.x + mid * dx, state.y + mid * dy, state.base_z, robot):
                hi = mid
            else:
                lo = mid
        nx, ny = state.x + lo * dx, state.y + lo * dy
        state.v = 0.0
    state.x, state.y = nx, ny
    h = float(floor_height(nx, ny))
    if h < state.base_z - robot.fall_drop_m:
        state.base_z = h if math.isfinite(h) else state.base_z - 10.0
        if robot.on_fall == "end":
            state.fallen = True
        state.v = state.omega = 0.0
        return blockers, True
    if h > state.base_z:
        state.base_z = h  # a lip within step_tolerance_m (higher ones block above)
    elif h < state.base_z:
        state.base_z = h  # a small drop, rolled over
    return blockers, False
