"""Safety configuration: every threshold of the monitor, validated once at load.

A :class:`SafetyConfig` is built from keyword arguments, a dict (:meth:`SafetyConfig.from_dict`)
or a TOML file (:meth:`SafetyConfig.from_toml`). Unknown keys, wrong types and out-of-range
values raise :class:`~focusnav.ConfigError` naming the key (with a did-you-mean), and the
stopping-distance check (:meth:`SafetyConfig.check_stopping`) fails loudly when the robot
could not stop inside the close band.
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from focusnav._util import ConfigError, did_you_mean

if TYPE_CHECKING:
    from focusnav.rig import Rig

__all__ = ["SafetyConfig", "StoppingBudget"]

# Paper figures (DESIGN §2): 12 in/s and 30 deg/s.
_V_MAX = 0.3048
_OMEGA_MAX = 0.5236


@dataclass(frozen=True)
class StoppingBudget:
    """The stopping-distance budget of a configuration (all in metres).

    ``reaction_m = v_max * (latency budget + frame timeout + 2 cycles)`` is the distance
    driven at full speed, in the worst case, from the capture of the last stack that saw the
    way clear until a stop takes effect: that stack may be a latency budget old when it is
    judged; its command is held while no stack comes, until a cycle finds the gap over the
    frame timeout (up to a cycle after the timeout ends, as the ticks fall); and that stop acts
    a cycle later (the command latency). ``braking_m = v_max**2 / (2 a)``.
    """

    reaction_m: float
    braking_m: float
    close_band_m: float

    @property
    def stopping_m(self) -> float:
        """Reaction plus braking distance, m."""
        return self.reaction_m + self.braking_m

    @property
    def fits(self) -> bool:
        """Whether the robot stops inside the close band."""
        return self.stopping_m <= self.close_band_m


@dataclass(frozen=True)
class SafetyConfig:
    """Thresholds of :class:`~focusnav.SafetyMonitor`.

    Fractions of full scale refer to the image dtype's range (``full_scale``). Times are in
    seconds of the caller's clock (the one passed to ``Pipeline.step`` and used for stamps).

    Parameters
    ----------
    cycle_s : float, s
        Control period (0.25 s, the paper's 4 Hz).
    frame_timeout_s : float, s
        A fault latches when no fresh stack arrived for longer than this. Must be > 0: a
        timeout cannot be disabled. Judged at each control cycle: with stacks arriving on
        the 4 Hz ticks (the simulator) the default (0.6 s) rides out two dropped stacks;
        ``focusnav replay`` judges every gap at the moment it passes the timeout.
    latency_budget_s : float, s
        Largest accepted frame age at the decision (``t - oldest stamp``, plus compute time
        when ``count_compute_latency``); more latches a ``latency`` fault.
    count_compute_latency : bool
        Add the measured (wall-clock) processing time of the cycle to the frame age.
    v_max_m_s, v_min_m_s : float, m/s
        Final clamp of the forward speed (the paper: 0 to 12 in/s; no reversing).
    omega_max_rad_s : float, rad/s
        Final clamp of ``|omega|`` (the paper: 30 deg/s).
    decel_m_s2 : float, m/s^2
        Braking deceleration the robot is known to achieve (for the stopping check).
    close_band_m : float or None, m
        Distance inside which obstacles read "close". ``None``: the rig's near crossover
        (0.569 m for the paper's rig).
    sync_slop_s : float, s
        Largest accepted spread of the per-camera stamps of one stack.
    freeze_repeats : int
        A camera delivering this many repeats within its last ``freeze_history`` frames
        latches ``frozen`` (a repeat: a frame bit-identical to one of those frames).
    freeze_history : int
        How many of a camera's last frames a new one is compared with (8: a driver cycling
        up to 8 stale buffers, or delivering each frame twice, is caught too).
    dark_level, dark_fraction : float
        A frame with at least ``dark_fraction`` of its pixels at or below ``dark_level`` (of
        full scale) is ``dark``.
    saturated_level, saturated_fraction : float
        Same for pixels at or above ``saturated_level`` (``saturated``).
    full_scale : float or None
        Full scale of the pixel values; ``None``: 255 for uint8 and float input (floats are
        taken on the 0-255 scale), 65535 for uint16.
    brightness_ratio : float
        A camera whose mean brightness is below ``brightness_ratio`` times, or above
        ``1 / brightness_ratio`` times, the median of the cameras' means is suspect
        (obstruction or gain fault).
    sharpness_ratio, sharpness_fraction : float
        A camera whose sharpness is below ``sharpness_ratio`` times the smallest of the other
        cameras' in at least ``sharpness_fraction`` of the judged cells is suspect
        (obstruction). Legitimate defocus never goes that low: the most defocused camera is
        always an extreme of the focus order and keeps a sizeable fraction of the next one's
        sharpness.
    suspect_cycles : int
        A suspicion (brightness or sharpness) latches on its ``suspect_cycles``-th
        suspicious cycle ...
    clear_cycles : int
        ... counted since it was last cleared: a suspicion, and the run-time floor anomaly's
        timer, clear only after this many clean cycles in a row. A fault that flaps (bad,
        good, bad, ...) still latches, where a reset after one good cycle never would.
    corridor_rows : int
        The forward corridor is the bottom ``corridor_rows`` rows of the depth map ...
    corridor_cols : tuple of int or None
        ... and the columns ``[c0, c1)`` (``None``: all columns).
    unknown_stop_cells : int
        This many UNKNOWN or INVALID cells in the corridor make an obstacle stop.
    close_stop : bool
        Also stop (an obstacle stop) for any CLOSE cell in the corridor: a stop zone of the
        monitor's own, independent of the controller, as Nav2's collision monitor has. Off
        by default: the paper's controller slows and turns away from close cells rather
        than stopping, and every shipped figure was made without it.
    resume_cycles : int
        An obstacle stop releases after this many clean cycles in a row (hysteresis).
    obstacle_stop_turn : bool
        During an obstacle stop keep the controller's (clamped) turn rate, so the robot can
        turn in place away from the obstacle (the Nomad's round footprint does not sweep new
        ground when turning in place). ``False``: full zero command.
    floor_self_test : bool
        Run the floor self-test at start. Turning it off removes a guard; do so knowingly.
    self_test_frames : int
        Number of stacks the self-test judges (the robot does not drive before it passes).
    floor_rows : int
        Bottom rows judged by the self-test and the run-time floor check (the paper's two).
    self_test_match : float
        Fraction of floor cells (over all self-test frames) that must read the expected label.
    floor_anomaly_s : float, s
        A run-time floor anomaly (at least ``floor_anomaly_fraction`` of the floor cells reading
        farther than expected) latches when it persists this long (``clear_cycles`` clean
        cycles in a row restart the timer). Real dropoffs make the
        controller stop and turn away within the 180 degree turn (~6 s), so only a drifted
        focus or a broken camera keeps the floor reading far for long.
    floor_anomaly_fraction : float
    expected_floor : tuple of int or None
        Expected label per depth-map row, top to bottom (from a calibration). ``None``: the
        rig's prediction.
    """

    cycle_s: float = 0.25
    frame_timeout_s: float = 0.6
    latency_budget_s: float = 0.25
    count_compute_latency: bool = True
    v_max_m_s: float = _V_MAX
    v_min_m_s: float = 0.0
    omega_max_rad_s: float = _OMEGA_MAX
    decel_m_s2: float = 0.5
    close_band_m: float | None = None
    sync_slop_s: float = 0.02
    freeze_repeats: int = 2
    freeze_history: int = 8
    dark_level: float = 0.03
    dark_fraction: float = 0.95
    saturated_level: float = 0.98
    saturated_fraction: float = 0.9
    full_scale: float | None = None
    brightness_ratio: float = 0.65
    sharpness_ratio: float = 0.15
    sharpness_fraction: float = 0.6
    suspect_cycles: int = 2
    clear_cycles: int = 3
    corridor_rows: int = 2
    corridor_cols: tuple[int, int] | None = None
    unknown_stop_cells: int = 1
    close_stop: bool = False
    resume_cycles: int = 3
    obstacle_stop_turn: bool = True
    floor_self_test: bool = True
    self_test_frames: int = 4
    floor_rows: int = 2
    self_test_match: float = 0.8
    floor_anomaly_s: float = 15.0
    floor_anomaly_fraction: float = 0.8
    expected_floor: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        for f in fields(self):  # NumPy numbers (np.float32(0.25), np.int64(2)) as Python ones
            v = getattr(self, f.name)
            if isinstance(v, np.generic) and not isinstance(v, np.bool_):
                object.__setattr__(self, f.name, v.item())
        for name in (
            "cycle_s",
            "frame_timeout_s",
            "latency_budget_s",
            "v_max_m_s",
            "omega_max_rad_s",
            "decel_m_s2",
            "sync_slop_s",
            "floor_anomaly_s",
        ):
            _positive(name, getattr(self, name))
        _number("v_min_m_s", self.v_min_m_s)
        if not 0.0 <= self.v_min_m_s <= self.v_max_m_s:
            raise ConfigError(
                f"safety.v_min_m_s: expected 0 <= v_min_m_s <= v_max_m_s ({self.v_max_m_s}), "
                f"got {self.v_min_m_s!r}"
            )
        if self.close_band_m is not None:
            _positive("close_band_m", self.close_band_m)
        if self.full_scale is not None:
            _positive("full_scale", self.full_scale)
        for name in (
            "dark_level",
            "dark_fraction",
            "saturated_level",
            "saturated_fraction",
            "brightness_ratio",
            "sharpness_ratio",
            "sharpness_fraction",
            "self_test_match",
            "floor_anomaly_fraction",
        ):
            _fraction(name, getattr(self, name))
        if self.dark_level >= self.saturated_level:
            raise ConfigError(
                f"safety.dark_level ({self.dark_level}) must be below saturated_level "
                f"({self.saturated_level})"
            )
        for name in (
            "freeze_repeats",
            "freeze_history",
            "suspect_cycles",
            "clear_cycles",
            "corridor_rows",
            "unknown_stop_cells",
            "resume_cycles",
            "self_test_frames",
            "floor_rows",
        ):
            _count(name, getattr(self, name))
        for name in (
            "count_compute_latency",
            "obstacle_stop_turn",
            "floor_self_test",
            "close_stop",
        ):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(
                    f"safety.{name}: expected true or false, got {getattr(self, name)!r}"
                )
        if self.corridor_cols is not None:
            cc = self.corridor_cols
            if (
                not isinstance(cc, tuple | list)
                or len(cc) != 2
                or not all(isinstance(c, int) and not isinstance(c, bool) for c in cc)
                or not 0 <= cc[0] < cc[1]
            ):
                raise ConfigError(
                    f"safety.corridor_cols: expected [first, end) column indices with "
                    f"0 <= first < end, got {cc!r}"
                )
            object.__setattr__(self, "corridor_cols", (int(cc[0]), int(cc[1])))
        if self.expected_floor is not None:
            ef = self.expected_floor
            if (
                not isinstance(ef, tuple | list)
                or not ef
                or not all(isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in ef)
            ):
                raise ConfigError(
                    f"safety.expected_floor: expected a list of labels >= 0 per row, top to "
                    f"bottom, got {ef!r}"
                )
            object.__setattr__(self, "expected_floor", tuple(int(x) for x in ef))
        if self.close_band_m is not None:
            self.check_stopping()

    # ------------------------------------------------------------------ loading
    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "safety") -> SafetyConfig:
        """Build from a mapping; unknown keys raise with a did-you-mean.

        Parameters
        ----------
        data : mapping
            Keys are the field names of :class:`SafetyConfig`.
        source : str
            Named in error messages (a file name, ``"safety"``, ...).
        """
        if not isinstance(data, Mapping):
            raise ConfigError(f"{source}: expected a table of safety settings, got {data!r}")
        known = [f.name for f in fields(cls)]
        for key in data:
            if key not in known:
                raise ConfigError(
                    f"{source}: unknown safety setting {key!r}{did_you_mean(str(key), known)}"
                )
        kwargs = dict(data)
        for key in ("corridor_cols", "expected_floor"):
            if isinstance(kwargs.get(key), list):
                kwargs[key] = tuple(kwargs[key])
        try:
            return cls(**kwargs)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None

    @classmethod
    def from_toml(cls, path: str | Path) -> SafetyConfig:
        """Load from a TOML file: either flat keys or a ``[safety]`` table."""
        if not isinstance(path, str | os.PathLike):
            raise ConfigError(f"safety configuration: expected a file path, got {path!r}")
        p = Path(path)
        try:
            with p.open("rb") as fh:
                data = tomllib.load(fh)
        except FileNotFoundError:
            raise ConfigError(f"{p}: safety configuration file not found") from None
        except IsADirectoryError:
            raise ConfigError(f"{p}: is a folder, not a safety configuration file") from None
        except UnicodeDecodeError as exc:
            raise ConfigError(f"{p}: not valid TOML (not UTF-8 text: {exc})") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{p}: not valid TOML: {exc}") from None
        if "safety" in data:
            others = [k for k in data if k != "safety"]
            if others:
                raise ConfigError(
                    f"{p}: keys {others!r} outside the [safety] table; put them inside it"
                )
            data = data["safety"]
        return cls.from_dict(data, source=str(p))

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (TOML/JSON friendly) that :meth:`from_dict` accepts back."""
        d = asdict(self)
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items() if v is not None}

    def check_grid(self, grid: tuple[int, int]) -> None:
        """Raise :class:`ConfigError` when the settings do not fit a depth-map ``grid``: the
        corridor's and floor's rows, the corridor's columns, and an ``unknown_stop_cells``
        larger than the corridor (which could then never stop the robot)."""
        rows, cols = grid
        if self.corridor_rows > rows or self.floor_rows > rows:
            raise ConfigError(
                f"safety: corridor_rows ({self.corridor_rows}) and floor_rows "
                f"({self.floor_rows}) must not exceed the grid's {rows} rows"
            )
        if self.corridor_cols is not None and self.corridor_cols[1] > cols:
            raise ConfigError(
                f"safety.corridor_cols: {self.corridor_cols} exceeds the grid's {cols} columns"
            )
        c0, c1 = self.corridor_cols if self.corridor_cols is not None else (0, cols)
        corridor_cells = self.corridor_rows * (c1 - c0)
        if self.unknown_stop_cells > corridor_cells:
            raise ConfigError(
                f"safety.unknown_stop_cells: {self.unknown_stop_cells} is more than the "
                f"{corridor_cells} cells of the forward corridor ({self.corridor_rows} rows x "
                f"{c1 - c0} columns), so the corridor could never stop the robot"
            )

    # ------------------------------------------------------------- stopping check
    def close_band_for(self, rig: Rig | None) -> float:
        """The close band in metres: ``close_band_m`` or the rig's near crossover."""
        if self.close_band_m is not None:
            return float(self.close_band_m)
        from focusnav.rig import Rig

        if rig is None:
            rig = Rig()
        elif not isinstance(rig, Rig):
            raise ConfigError(f"rig: expected a focusnav.Rig, got {rig!r}")
        return float(rig.crossovers_m()[0])

    def stopping_budget(self, rig: Rig | None = None) -> StoppingBudget:
        """The stopping-distance budget against the close band of ``rig``."""
        react = self.v_max_m_s * (self.latency_budget_s + self.frame_timeout_s + 2.0 * self.cycle_s)
        brake = self.v_max_m_s * self.v_max_m_s / (2.0 * self.decel_m_s2)  # inf, no OverflowError
        return StoppingBudget(react, brake, self.close_band_for(rig))

    def check_stopping(self, rig: Rig | None = None) -> StoppingBudget:
        """Raise :class:`ConfigError` when the robot cannot stop inside the close band.

        ``v_max * (latency budget + frame timeout + 2 cycles) + v_max**2 / (2 decel)`` must
        not exceed the close band (see :class:`StoppingBudget`).
        """
        b = self.stopping_budget(rig)
        if not b.fits:
            m = _metres
            raise ConfigError(
                f"safety: stopping distance {m(b.stopping_m)} m (reaction "
                f"{m(b.reaction_m)} m at v_max_m_s={self.v_max_m_s} over latency_budget_s="
                f"{self.latency_budget_s} s + frame_timeout_s={self.frame_timeout_s} s + 2 "
                f"cycles of {self.cycle_s} s, plus braking {m(b.braking_m)} m at "
                f"decel_m_s2={self.decel_m_s2}) exceeds the close band {b.close_band_m:.3f} m; "
                f"lower v_max_m_s or frame_timeout_s, or raise decel_m_s2"
            )
        return b


def _metres(x: float) -> str:
    """A distance for a message: mm precision, or 4 significant digits past a km."""
    return f"{x:.3f}" if abs(x) < 1e3 else f"{x:.4g}"


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"safety.{name}: expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(f"safety.{name}: expected a finite number, got {value!r}")
    return v


def _positive(name: str, value: Any) -> None:
    if _number(name, value) <= 0:
        hint = " (a timeout cannot be disabled)" if "timeout" in name else ""
        raise ConfigError(f"safety.{name}: expected a number > 0, got {value!r}{hint}")


def _fraction(name: str, value: Any) -> None:
    v = _number(name, value)
    if not 0.0 < v <= 1.0:
        raise ConfigError(f"safety.{name}: expected a fraction in (0, 1], got {value!r}")


def _count(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(f"safety.{name}: expected an integer >= 1, got {value!r}")
