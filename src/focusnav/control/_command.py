"""The velocity command every controller returns."""

from __future__ import annotations

import math
from dataclasses import dataclass

from focusnav._util import is_real

__all__ = ["Command"]


@dataclass(frozen=True)
class Command:
    """A velocity command for one control cycle (ROS ``geometry_msgs/Twist`` in 2-D).

    Parameters
    ----------
    v : float, m/s
        Forward (``x``) speed.
    omega : float, rad/s
        Yaw rate, REP-103: counter-clockwise (a left turn) positive. An obstacle on the
        left makes the paper's controller turn right, ``omega < 0``.
    reason : str
        Why the controller chose this command: ``"clear"`` (nothing to avoid),
        ``"avoid"`` (turning away from an obstacle), ``"dropoff-turn"`` (the 180 degree
        turn after a dropoff), ``"unknown"`` (stopped because UNKNOWN cells could hide a
        dropoff or an obstacle), ``"invalid"`` (stopped because of INVALID cells).

    Examples
    --------
    >>> Command(0.3048, 0.0, "clear").to_dict()
    {'v': 0.3048, 'omega': 0.0, 'reason': 'clear'}
    """

    v: float
    omega: float
    reason: str

    def __post_init__(self) -> None:
        for name in ("v", "omega"):
            value = getattr(self, name)
            if not is_real(value):
                raise TypeError(f"Command.{name}: expected a float, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"Command.{name}: expected a finite number, got {value!r}")
            object.__setattr__(self, name, float(value))
        if not isinstance(self.reason, str) or not self.reason:
            raise TypeError(f"Command.reason: expected a non-empty str, got {self.reason!r}")

    def to_dict(self) -> dict[str, float | str]:
        """``{"v": m/s, "omega": rad/s, "reason": str}``, ready for JSON."""
        return {"v": self.v, "omega": self.omega, "reason": self.reason}
