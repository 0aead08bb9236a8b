"""The safety monitor: watchdogs, camera health, floor self-test, stop logic, final clamp.

The monitor sits between the controller and the actuator and knows nothing about vision:
it judges the raw stacks (shape, dtype, stamps, exposure, repeats), the depth map's labels
and per-camera sharpness, exceptions reported to it, and the controller's command. One
control cycle is::

    stack = monitor.check_frames(t, images, stamps)   # None: nothing usable this cycle
    if stack is not None:
        depth = depth_map(stack, ...)                  # exceptions -> monitor.report_error
        monitor.check_depth(t, depth)
        raw = controller.step(depth.labels)
    decision = monitor.command(t, raw)                 # the only command to actuate

:class:`focusnav.runtime.Pipeline` runs exactly this and is what sim, replay and live use.

Semantics (DESIGN §8): STOP = zero command from the next cycle on; LATCH = stays stopped until
:meth:`SafetyMonitor.reset`; AUTO-RESUME = releases after ``resume_cycles`` clean cycles.
Obstacle stops (UNKNOWN or INVALID cells in the forward corridor) auto-resume; fault stops
latch.
"""

from __future__ import annotations

import hashlib
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from focusnav._util import ConfigError, check_grid, is_real
from focusnav.control._command import Command
from focusnav.safety._config import SafetyConfig
from focusnav.safety._floor import expected_floor_labels
from focusnav.safety._frames import StackProblem, as_stack, exposure, full_scale_of

if TYPE_CHECKING:
    from focusnav.rig import Rig

__all__ = ["FAULT_KINDS", "Decision", "SafetyEvent", "SafetyMonitor", "State", "clamp_command"]

State = Literal["ok", "obstacle_stop", "fault"]

#: How many events :attr:`SafetyMonitor.log` keeps.
LOG_LENGTH = 1000

#: Every kind of latching fault the monitor raises, with what it means.
FAULT_KINDS: dict[str, str] = {
    "frame_timeout": "no stack arrived within frame_timeout_s",
    "stale": "stacks arrive but a camera's stamps stopped advancing for frame_timeout_s",
    "frozen": "a camera delivered bit-identical repeats of its frame",
    "desync": "the per-camera stamps of a stack spread more than sync_slop_s",
    "latency": "frame age at the decision exceeded latency_budget_s",
    "dark": "a camera's frame is (nearly) black",
    "saturated": "a camera's frame is (nearly) saturated",
    "nonfinite": "NaN or Inf pixels",
    "bad_input": "wrong type, ndim, camera count, empty or too small frames",
    "dtype": "unsupported or mixed dtypes",
    "shape_mismatch": "cameras of different sizes in one stack",
    "shape_change": "frame size changed during the run",
    "dtype_change": "frame dtype changed during the run",
    "brightness_mismatch": "one camera's mean brightness departs from the others' (obstruction)",
    "sharpness_collapse": "one camera's sharpness collapsed in most cells (obstruction)",
    "floor_self_test": "the floor did not read the expected pattern at start",
    "floor_anomaly": "the floor rows read farther than expected for floor_anomaly_s",
    "perception_error": "an exception inside perception",
    "controller_error": "an exception inside the controller",
    "monitor_error": "an exception inside the safety layer itself",
    "bad_depth": "a depth map of the wrong shape or type",
    "nonfinite_command": "the controller returned a NaN or Inf command",
    "clock": "non-finite or backwards time, or frame stamps later than now",
}

#: The lens-obstruction threshold ``sharpness_ratio`` is a ratio of ``sad`` sharpness. A
#: measure that squares the gradients falls far faster with defocus: on the shipped
#: scenarios' bare floors the near camera's ``tenengrad`` is 0.066-0.09x the others' where
#: its ``sad`` is 0.43-0.64x, so it is judged against the ratio squared.
_RATIO_POWER: dict[str, int] = {"tenengrad": 2}


#: How much later than ``t`` a frame stamp may be (s): float rounding of stamps and times
#: converted from integer nanoseconds at epoch scale (~0.2 us), not a real clock offset.
_FUTURE_TOLERANCE_S = 1e-6


@dataclass(frozen=True)
class SafetyEvent:
    """One fault or stop the monitor raised.

    ``kind`` is a key of :data:`FAULT_KINDS` (latching) or ``"obstacle_stop"``.
    """

    t: float
    kind: str
    message: str
    camera: int | None = None

    @property
    def latching(self) -> bool:
        """Whether this event is a fault that latches (stays until ``reset()``)."""
        return self.kind in FAULT_KINDS

    def __str__(self) -> str:
        return f"{self.kind}: {self.message}"


@dataclass(frozen=True)
class Decision:
    """The monitor's verdict for one cycle: the command to actuate, the state, new events."""

    command: Command
    state: State
    events: tuple[str, ...]


class _Suspicion:
    """Bad cycles counted since a suspicion last cleared; it clears only after ``clear``
    clean cycles in a row, so a fault that flaps (bad, good, bad, ...) keeps counting."""

    __slots__ = ("_clean", "clear", "count")

    def __init__(self, clear: int) -> None:
        self.clear = clear
        self.count = 0
        self._clean = 0

    def observe(self, bad: bool) -> int:
        """Record one judged cycle; the bad cycles since the suspicion last cleared."""
        if bad:
            self.count += 1
            self._clean = 0
        else:
            self._clean += 1
            if self._clean >= self.clear:
                self.count = 0
        return self.count


def _is_number(x: Any) -> bool:
    """:func:`~focusnav._util.is_real`, a 0-d array (what a NumPy controller may return)
    included."""
    return is_real(x[()] if isinstance(x, np.ndarray) and x.ndim == 0 else x)


def clamp_command(
    v: Any, omega: Any, *, v_min: float, v_max: float, omega_max: float, reason: str
) -> tuple[Command, bool]:
    """``(Command within limits, finite)``; a non-finite or non-numeric input gives a stop.

    The returned command always satisfies ``v == 0 or v_min <= v <= v_max`` (a stop, or a
    reverse speed, stays a stop: the floor ``v_min`` never makes one move) and
    ``|omega| <= omega_max``. ``finite`` is False when either input was not a finite real
    number (NaN, Inf, a bool, a string, None), in which case the command is ``(0, 0)``.

    Raises
    ------
    ConfigError
        When the limits do not satisfy ``0 <= v_min <= v_max`` and ``omega_max >= 0``.
    """
    if not (0 <= v_min <= v_max and omega_max >= 0):
        raise ConfigError(
            "clamp_command: expected limits 0 <= v_min <= v_max and omega_max >= 0, got "
            f"v_min={v_min!r}, v_max={v_max!r}, omega_max={omega_max!r}"
        )
    if not (_is_number(v) and _is_number(omega)):  # a bool or a string is no speed
        return Command(0.0, 0.0, "nonfinite_command"), False
    fv, fo = float(v), float(omega)
    if not (math.isfinite(fv) and math.isfinite(fo)):
        return Command(0.0, 0.0, "nonfinite_command"), False
    fv = 0.0 if fv <= 0.0 else min(max(fv, v_min), v_max)
    fo = min(max(fo, -omega_max), omega_max)
    return Command(fv, fo, reason or "clamped"), True


class SafetyMonitor:
    """Judge each cycle's inputs and the controller's command; output the safe command.

    Parameters
    ----------
    config : SafetyConfig, optional
        Thresholds; default ``SafetyConfig()``. The stopping-distance check runs here against
        the rig's close band and raises :class:`~focusnav.ConfigError` when it fails.
    rig : Rig, optional
        Gives the camera count, the grid, the close band and the floor's expected labels.
        Without a rig, ``n_cameras``, ``grid`` and (for the floor test) ``expected_floor``
        (or ``config.expected_floor``) must be given.
    n_cameras : int, optional
    grid : (rows, cols), optional
        Override the rig's grid (must match what perception produces).
    expected_floor : sequence of int, optional
        Expected label per row, top to bottom (e.g. from a calibration); overrides the rig's
        prediction and ``config.expected_floor``.

    Examples
    --------
    >>> import numpy as np
    >>> from focusnav import Rig, SafetyConfig, SafetyMonitor
    >>> m = SafetyMonitor(SafetyConfig(floor_self_test=False), rig=Rig())
    >>> m.check_frames(0.0, None)  # no frame yet
    >>> m.command(0.0, None).command
    Command(v=0.0, omega=0.0, reason='no_frame')
    """

    def __init__(
        self,
        config: SafetyConfig | None = None,
        *,
        rig: Rig | None = None,
        n_cameras: int | None = None,
        grid: tuple[int, int] | None = None,
        expected_floor: Sequence[int] | None = None,
    ) -> None:
        cfg = SafetyConfig() if config is None else config
        if not isinstance(cfg, SafetyConfig):
            raise ConfigError(f"config: expected a SafetyConfig, got {type(cfg).__name__}")
        from focusnav.rig import Rig

        if rig is not None and not isinstance(rig, Rig):
            raise ConfigError(f"SafetyMonitor: rig: expected a focusnav.Rig, got {rig!r}")
        self.config = cfg
        self.rig = rig
        self.budget = cfg.check_stopping(rig)
        if n_cameras is None:
            if rig is None:
                raise ConfigError("SafetyMonitor: give rig= or n_cameras=")
            n_cameras = rig.n_cameras
        if grid is None:
            if rig is None:
                raise ConfigError("SafetyMonitor: give rig= or grid=")
            grid = rig.grid
        if (
            isinstance(n_cameras, bool)
            or not isinstance(n_cameras, int | np.integer)
            or n_cameras < 2
        ):
            raise ConfigError(
                f"SafetyMonitor: n_cameras must be an integer >= 2, got {n_cameras!r}"
            )
        self.n_cameras = int(n_cameras)
        self.grid: tuple[int, int] = check_grid(grid, "SafetyMonitor: grid")
        rows = self.grid[0]
        cfg.check_grid(self.grid)
        floor: tuple[int, ...] | None
        if expected_floor is not None:
            if (
                isinstance(expected_floor, str | bytes)
                or not isinstance(expected_floor, Sequence | np.ndarray)
                or not all(
                    isinstance(x, int | np.integer) and not isinstance(x, bool | np.bool_)
                    for x in expected_floor
                )
            ):
                raise ConfigError(
                    f"SafetyMonitor: expected_floor: expected one integer label per row, top to "
                    f"bottom, got {expected_floor!r}"
                )
            floor = tuple(int(x) for x in expected_floor)
        elif cfg.expected_floor is not None:
            floor = cfg.expected_floor
        elif rig is not None:
            floor = expected_floor_labels(rig) if tuple(rig.grid) == self.grid else None
        else:
            floor = None
        if floor is None and cfg.floor_self_test:
            raise ConfigError(
                "SafetyMonitor: the floor self-test needs the expected floor labels: give a rig "
                "whose grid matches, expected_floor=, or set floor_self_test = false knowingly"
            )
        if floor is not None:
            if len(floor) != rows or any(x < 0 or x >= self.n_cameras for x in floor):
                raise ConfigError(
                    f"safety.expected_floor: expected {rows} labels in 0..{self.n_cameras - 1} "
                    f"(top to bottom), got {floor!r}"
                )
        self.expected_floor = floor
        self._log: deque[SafetyEvent] = deque(maxlen=LOG_LENGTH)
        self._full_reset()

    # ------------------------------------------------------------------ state
    def _full_reset(self) -> None:
        n = self.n_cameras
        self._faults: list[SafetyEvent] = []
        self._cycle_events: list[SafetyEvent] = []
        self._last_t: float | None = None
        self._same_t = 0
        self._last_fresh_t: float | None = None
        self._last_stamps: NDArray[np.float64] | None = None
        # per camera: digests of its last frames, and which of them repeated an earlier one
        window = max(self.config.freeze_history, self.config.freeze_repeats)
        self._frame_digests: list[deque[bytes]] = [deque(maxlen=window) for _ in range(n)]
        self._frame_repeated: list[deque[bool]] = [deque(maxlen=window) for _ in range(n)]
        clear = self.config.clear_cycles
        self._bright_suspect = [_Suspicion(clear) for _ in range(n)]
        self._sharp_suspect = [_Suspicion(clear) for _ in range(n)]
        self._ref_shape: tuple[int, ...] | None = None
        self._ref_dtype: np.dtype[Any] | None = None
        self._fresh = False
        self._frame_age = 0.0
        self._judged = False
        self._obstacle_why: str | None = None
        self._stop_active = False
        self._clean = 0
        self._last_cmd: Command | None = None
        self._last_state: State = "ok"
        self._speed_window: deque[float] = deque(maxlen=self.config.resume_cycles)
        self._self_test_done = not self.config.floor_self_test
        self._self_test_frames = 0
        self._self_test_hits = 0
        self._self_test_cells = 0
        self._self_test_far_close = 0
        self._self_test_far_cells = 0
        self._anomaly = _Suspicion(clear)
        self._anomaly_since: float | None = None

    def reset(self) -> None:
        """Explicitly clear latched faults and re-arm every check (and the floor self-test).

        The watchdog restarts from the next cycle's time; the event log is kept.
        """
        self._full_reset()

    @property
    def state(self) -> State:
        """The state of the last decided cycle."""
        return self._last_state

    @property
    def faults(self) -> tuple[SafetyEvent, ...]:
        """The latched faults (first occurrence of each kind/camera), oldest first."""
        return tuple(self._faults)

    @property
    def log(self) -> tuple[SafetyEvent, ...]:
        """The last :data:`LOG_LENGTH` fault and stop events (kept across resets; bounded so a
        long-running loop does not grow)."""
        return tuple(self._log)

    @property
    def self_test_passed(self) -> bool:
        """Whether the floor self-test has run and passed (True when it is turned off)."""
        return self._self_test_done and not any(f.kind == "floor_self_test" for f in self._faults)

    def _latch(self, t: float, kind: str, message: str, camera: int | None = None) -> None:
        for f in self._faults:
            if f.kind == kind and f.camera == camera:
                return
        ev = SafetyEvent(t, kind, message, camera)
        self._faults.append(ev)
        self._cycle_events.append(ev)
        self._log.append(ev)

    def _clock(self, t: float) -> bool:
        # a number, not text or a bool that float() would take
        tf = float(t) if is_real(t) else math.nan
        if not math.isfinite(tf) or (self._last_t is not None and tf < self._last_t):
            self._latch(
                self._last_t or 0.0,
                "clock",
                f"time {t!r} is not a finite number of seconds, or went backwards "
                f"(last {self._last_t})",
            )
            return False
        if isinstance(t, np.floating) and np.finfo(t.dtype).bits < 64:
            # float32 steps 128 s at epoch times: the watchdog could not see a gap
            self._latch(
                tf,
                "clock",
                f"time {t!r} is a {t.dtype.name}, too coarse for seconds; give a float",
            )
            return False
        self._same_t = self._same_t + 1 if tf == self._last_t else 0
        limit = max(3, math.ceil(self.config.frame_timeout_s / self.config.cycle_s) + 1)
        if self._same_t >= limit:
            # a clock that stopped: the watchdog, which measures gaps in t, is blind
            self._latch(tf, "clock", f"time has not advanced for {self._same_t} cycles (t = {tf})")
            return False
        self._last_t = tf
        if self._last_fresh_t is None:
            self._last_fresh_t = tf
        return True

    # ------------------------------------------------------------- frames
    def check_frames(
        self,
        t: float,
        images: NDArray[Any] | Sequence[NDArray[Any]] | None,
        stamps: Sequence[float] | NDArray[Any] | None = None,
    ) -> NDArray[Any] | None:
        """Judge this cycle's stack; return it as an (n, H, W) array when usable, else None.

        Parameters
        ----------
        t : float, s
            Now, on the same clock as ``stamps``.
        images : (n, H, W) ndarray, sequence of n (H, W) ndarrays, or None
            The stack, nearest focus first; ``None`` when no stack arrived this cycle.
        stamps : sequence of n float, s, optional
            Capture time of each camera's frame; ``None`` means "captured at ``t``" (stale
            and desync checks then cannot see anything).

        Returns
        -------
        stack : (n, H, W) ndarray or None
            The input (not copied, never written) when it is fresh and passed every check.
        """
        self._fresh = False
        self._judged = False
        self._obstacle_why = None
        if not self._clock(t):
            return None
        t = float(t)
        cfg = self.config
        assert self._last_fresh_t is not None  # set by _clock
        if images is None:
            gap = t - self._last_fresh_t
            if gap > cfg.frame_timeout_s:
                self._latch(
                    t,
                    "frame_timeout",
                    f"no stack for {gap:.3f} s (timeout {cfg.frame_timeout_s} s)",
                )
            return None
        try:
            stack = as_stack(images, n_cameras=self.n_cameras, grid=self.grid)
        except StackProblem as p:
            self._latch(t, p.kind, str(p), p.camera)
            return None
        n = self.n_cameras
        # --- stamps: stale (not advancing), desync (spread), age
        if stamps is None:
            st = np.full(n, t, dtype=np.float64)
        else:
            try:
                raw = np.asarray(stamps)
                if raw.dtype.kind not in "iuf" or raw.ndim != 1:  # bools and text are no time
                    raise TypeError
                st = raw.astype(np.float64)
            except (TypeError, ValueError):
                self._latch(t, "bad_input", f"stamps: expected {n} numbers, got {stamps!r}")
                return None
            if st.shape != (n,) or not np.isfinite(st).all():
                self._latch(
                    t, "bad_input", f"stamps: expected {n} finite numbers, got {st.tolist()}"
                )
                return None
        fresh = np.ones(n, dtype=bool) if self._last_stamps is None else st > self._last_stamps
        if not fresh.all():
            gap = t - self._last_fresh_t
            stale = [int(i) for i in np.flatnonzero(~fresh)]
            if gap > cfg.frame_timeout_s:
                for i in stale:
                    self._latch(
                        t,
                        "stale",
                        f"camera {i}'s stamps stopped advancing "
                        f"({gap:.3f} s without a fresh stack)",
                        i,
                    )
            return None
        spread = float(st.max() - st.min())
        # a spread equal to the slop passes: stamps of 1.75 and 1.77 s differ by
        # 0.020000000000000018 in binary floating point, which is not "more than 20 ms"
        if spread > cfg.sync_slop_s + 1e-9:
            self._latch(
                t,
                "desync",
                f"stamps spread {spread * 1e3:.1f} ms > slop "
                f"{cfg.sync_slop_s * 1e3:.1f} ms: {st.tolist()}",
            )
        if st.max() > t + _FUTURE_TOLERANCE_S:
            # a stamp later than now: the stamps are on another clock, and the frame's age
            # (t - stamp) would read negative and hide any latency
            self._latch(
                t,
                "clock",
                f"stamps {st.tolist()} are later than now (t = {t!r}): the stamps and t must "
                "come from one clock",
            )
            return None
        self._last_stamps = st
        self._frame_age = float(t - st.min())
        # --- shape / dtype against the first accepted stack
        if self._ref_shape is None:
            self._ref_shape, self._ref_dtype = stack.shape, stack.dtype
        elif stack.shape != self._ref_shape:
            self._latch(
                t, "shape_change", f"frames changed from {self._ref_shape[1:]} to {stack.shape[1:]}"
            )
        elif stack.dtype != self._ref_dtype:
            assert self._ref_dtype is not None
            self._latch(
                t,
                "dtype_change",
                f"frames changed dtype from {self._ref_dtype.name} to {stack.dtype.name}",
            )
        # --- exposure, finiteness, repeats, brightness balance
        fs = full_scale_of(stack.dtype, cfg.full_scale)
        dark_v, bright_v = cfg.dark_level * fs, cfg.saturated_level * fs
        means = np.empty(n)
        bad_camera = np.zeros(n, dtype=bool)
        for i in range(n):
            frame = stack[i]
            mean, dark_frac, sat_frac, finite = exposure(frame, dark=dark_v, bright=bright_v)
            means[i] = mean
            if not finite:
                bad = int(np.count_nonzero(~np.isfinite(frame)))
                self._latch(t, "nonfinite", f"camera {i}: {bad} NaN/Inf pixels", i)
                bad_camera[i] = True
            if dark_frac >= cfg.dark_fraction:
                self._latch(
                    t,
                    "dark",
                    f"camera {i}: {dark_frac:.0%} of pixels at or below "
                    f"{dark_v:g} (full scale {fs:g})",
                    i,
                )
                bad_camera[i] = True
            if sat_frac >= cfg.saturated_fraction:
                self._latch(
                    t,
                    "saturated",
                    f"camera {i}: {sat_frac:.0%} of pixels at or "
                    f"above {bright_v:g} (full scale {fs:g})",
                    i,
                )
                bad_camera[i] = True
            # a frame bit-identical to one of the camera's last freeze_history frames is a
            # repeat (a frozen driver, or one cycling a few stale buffers); real sensors
            # always show noise
            digest = _frame_digest(frame)
            repeated = digest in self._frame_digests[i]
            self._frame_digests[i].append(digest)
            self._frame_repeated[i].append(repeated)
            if not bad_camera[i]:
                n_rep = sum(self._frame_repeated[i])
                if repeated and n_rep >= cfg.freeze_repeats:
                    self._latch(
                        t,
                        "frozen",
                        f"camera {i} repeated bit-identical frames {n_rep} times in its last "
                        f"{len(self._frame_repeated[i])} frames",
                        i,
                    )
                    bad_camera[i] = True
        ok_means = means[~bad_camera & np.isfinite(means)]
        if ok_means.size >= 2:
            med = float(np.median(means))
            if med > dark_v:
                for i in range(n):
                    ratio = means[i] / med
                    off = not bad_camera[i] and not (
                        cfg.brightness_ratio <= ratio <= 1.0 / cfg.brightness_ratio
                    )
                    if self._bright_suspect[i].observe(off) >= cfg.suspect_cycles and off:
                        self._latch(
                            t,
                            "brightness_mismatch",
                            f"camera {i}'s mean brightness is {ratio:.2f}x the cameras' median",
                            i,
                        )
        if bad_camera.any() or any(
            ev.kind in ("shape_change", "dtype_change", "desync") for ev in self._cycle_events
        ):
            return None
        self._fresh = True
        self._last_fresh_t = t
        return stack

    # -------------------------------------------------------------- depth
    def check_depth(self, t: float, depth: Any) -> None:
        """Judge a depth map: floor self-test, run-time floor check, lens obstruction, and the
        forward corridor (UNKNOWN/INVALID cells -> obstacle stop).

        Parameters
        ----------
        t : float, s
        depth : DepthMap or (rows, cols) int array
            Anything with ``.labels`` (int, -1 UNKNOWN, -2 INVALID) and optionally
            ``.sharpness`` (n, rows, cols), or the labels array itself.
        """
        if not _finite(t):  # as check_frames: a time that is no number latches clock
            self._latch(self._last_t or 0.0, "clock", f"time {t!r} is not a finite number")
            return
        t = float(t)
        cfg = self.config
        labels_raw = getattr(depth, "labels", depth)
        try:
            labels = np.asarray(labels_raw)
        except Exception:
            labels = np.zeros(0)
        if labels.shape != self.grid or labels.dtype.kind not in "iu":
            self._latch(
                t,
                "bad_depth",
                f"labels: expected an integer {self.grid} array, got "
                f"{getattr(labels, 'dtype', '?')} {getattr(labels, 'shape', '?')}",
            )
            return
        labels = labels.astype(np.int64)
        if labels.max() >= self.n_cameras or labels.min() < -2:
            self._latch(
                t,
                "bad_depth",
                f"labels outside -2..{self.n_cameras - 1}: {np.unique(labels).tolist()}",
            )
            return
        self._judged = True
        rows, cols = self.grid
        # --- forward corridor
        c0, c1 = cfg.corridor_cols if cfg.corridor_cols is not None else (0, cols)
        corridor = labels[rows - cfg.corridor_rows :, c0:c1]
        n_unknown = int(np.count_nonzero(corridor == -1))
        n_invalid = int(np.count_nonzero(corridor == -2))
        if n_unknown + n_invalid >= cfg.unknown_stop_cells:
            self._obstacle_why = (
                f"{n_unknown} UNKNOWN and {n_invalid} INVALID cells in the forward corridor"
            )
        elif cfg.close_stop and (n_close := int(np.count_nonzero(corridor == self.n_cameras - 1))):
            self._obstacle_why = f"{n_close} CLOSE cells in the forward corridor (close_stop)"
        # --- lens obstruction: one camera's sharpness collapsed in most judged cells
        sharp = getattr(depth, "sharpness", None)
        if sharp is not None:
            s = np.asarray(sharp, dtype=np.float64)
            if s.shape == (self.n_cameras, rows, cols):
                judged = (labels >= 0) & np.isfinite(s).all(axis=0)
                n_judged = int(np.count_nonzero(judged))
                if n_judged >= max(4, (rows * cols) // 4):
                    sj = s[:, judged]
                    measure = getattr(depth, "measure", None)
                    power = _RATIO_POWER.get(measure, 1) if isinstance(measure, str) else 1
                    ratio = cfg.sharpness_ratio**power
                    for i in range(self.n_cameras):
                        others = np.delete(sj, i, axis=0).min(axis=0)
                        frac = float(np.mean(sj[i] < ratio * others))
                        low = frac >= cfg.sharpness_fraction
                        if self._sharp_suspect[i].observe(low) >= cfg.suspect_cycles and low:
                            self._latch(
                                t,
                                "sharpness_collapse",
                                f"camera {i} is below "
                                f"{ratio:.4g}x the others' {measure or ''} sharpness in "
                                f"{frac:.0%} of the judged cells",
                                i,
                            )
        # --- floor: self-test at start, persistent anomaly at run time
        if self.expected_floor is None:
            return
        exp = np.asarray(self.expected_floor[rows - cfg.floor_rows :], dtype=np.int64)[:, None]
        floor = labels[rows - cfg.floor_rows :, :]
        if not self._self_test_done:
            self._self_test_frames += 1
            self._self_test_hits += int(np.count_nonzero(floor == exp))
            self._self_test_cells += floor.size
            # Rows the rig predicts far must not read close: with the default rig a stack
            # given farthest first leaves the medium floor rows medium but turns far into close.
            far_rows = np.flatnonzero(np.asarray(self.expected_floor) == 0)
            self._self_test_far_close += int(
                np.count_nonzero(labels[far_rows] == self.n_cameras - 1)
            )
            self._self_test_far_cells += far_rows.size * cols
            if self._self_test_frames >= cfg.self_test_frames:
                self._self_test_done = True
                frac = self._self_test_hits / self._self_test_cells
                close_frac = self._self_test_far_close / max(self._self_test_far_cells, 1)
                if close_frac >= 0.5:
                    self._latch(
                        t,
                        "floor_self_test",
                        f"{close_frac:.0%} of the cells the rig predicts far read close "
                        f"(rows {far_rows.tolist()}): a stack not ordered nearest focus first, "
                        f"or something against the lenses; last reading {labels.tolist()}; "
                        f"refusing to drive",
                    )
                elif frac < cfg.self_test_match:
                    self._latch(
                        t,
                        "floor_self_test",
                        f"the bottom {cfg.floor_rows} rows read "
                        f"the expected {exp[:, 0].tolist()} in {frac:.0%} of cells over "
                        f"{cfg.self_test_frames} stacks (need "
                        f"{cfg.self_test_match:.0%}); last reading "
                        f"{floor.tolist()}; refusing to drive",
                    )
            return
        farther = (floor >= 0) & (floor < exp)
        anomalous = float(np.mean(farther)) >= cfg.floor_anomaly_fraction
        if self._anomaly.observe(anomalous) == 0:  # cleared (or never began)
            self._anomaly_since = None
        elif anomalous:
            if self._anomaly_since is None:
                self._anomaly_since = t
            elif t - self._anomaly_since >= cfg.floor_anomaly_s:
                self._latch(
                    t,
                    "floor_anomaly",
                    f"the floor rows read farther than expected "
                    f"{exp[:, 0].tolist()} for {t - self._anomaly_since:.1f} s (never "
                    f"{cfg.clear_cycles} clean cycles in a row): "
                    f"{floor.tolist()}",
                )

    def report_error(self, t: float, where: str, exc: BaseException) -> None:
        """Latch ``<where>_error`` for an exception raised inside perception or control."""
        kind = f"{where}_error"
        if kind not in FAULT_KINDS:
            kind = "monitor_error"
        self._latch(
            float(t) if _finite(t) else (self._last_t or 0.0), kind, f"{type(exc).__name__}: {exc}"
        )

    # ------------------------------------------------------------ command
    def command(self, t: float, raw: Any, *, compute_s: float = 0.0) -> Decision:
        """The command to actuate this cycle: stop, hold, or the clamped controller command.

        Parameters
        ----------
        t : float, s
        raw : Command-like or None
            The controller's command (anything with ``v`` and ``omega``), ``None`` when the
            controller did not run this cycle.
        compute_s : float, s
            Processing time of this cycle (added to the frame age when
            ``config.count_compute_latency``; then a value that is not a finite number
            latches ``latency``, since the age is unknown).
        """
        cfg = self.config
        t = float(t) if _finite(t) else (self._last_t or 0.0)
        clamped: Command | None = None
        if raw is not None:
            reason = getattr(raw, "reason", "") or "controller"
            clamped, finite = clamp_command(
                getattr(raw, "v", math.nan),
                getattr(raw, "omega", math.nan),
                v_min=cfg.v_min_m_s,
                v_max=cfg.v_max_m_s,
                omega_max=cfg.omega_max_rad_s,
                reason=str(reason),
            )
            if not finite:
                self._latch(
                    t,
                    "nonfinite_command",
                    f"controller returned v={getattr(raw, 'v', None)!r}, "
                    f"omega={getattr(raw, 'omega', None)!r}",
                )
        if self._fresh:
            extra = 0.0
            if cfg.count_compute_latency:
                if _is_number(compute_s) and math.isfinite(float(compute_s)):
                    extra = max(float(compute_s), 0.0)
                else:  # an unknown compute time could hide any latency
                    extra = math.inf
            age = self._frame_age + extra
            if not math.isfinite(extra):
                self._latch(
                    t,
                    "latency",
                    f"compute_s={compute_s!r} is not a finite number of seconds, so the frame "
                    "age at the decision is unknown",
                )
            elif age > cfg.latency_budget_s:
                self._latch(
                    t,
                    "latency",
                    f"frame age at decision {age * 1e3:.0f} ms > budget "
                    f"{cfg.latency_budget_s * 1e3:.0f} ms",
                )
        state: State
        if self._faults:
            state = "fault"
            cmd = Command(0.0, 0.0, f"fault:{self._faults[0].kind}")
            self._stop_active, self._clean = False, 0
            self._speed_window.clear()
        elif not self._self_test_done:
            state = "obstacle_stop"
            cmd = Command(0.0, 0.0, "self_test")
        elif self._fresh and not self._judged:
            # a fresh stack whose depth map was never judged (perception gave none, or
            # check_depth was not called): nothing says the way is clear
            state = "obstacle_stop"
            self._obstacle_stop(t, "a fresh stack but no depth map judged")
            cmd = Command(0.0, 0.0, "no_depth")
        elif not (self._fresh and self._judged):
            # No usable stack this cycle, inside the timeout: hold the last safe command (the
            # stopping budget covers it).
            if self._last_cmd is None:
                state, cmd = "obstacle_stop", Command(0.0, 0.0, "no_frame")
            else:
                state = self._last_state if self._last_state != "fault" else "obstacle_stop"
                cmd = self._last_cmd
        elif self._obstacle_why is not None:
            state = "obstacle_stop"
            self._obstacle_stop(t, self._obstacle_why)
            omega = clamped.omega if (clamped is not None and cfg.obstacle_stop_turn) else 0.0
            cmd = Command(0.0, omega, "obstacle_stop")
        elif self._stop_active and self._clean + 1 < cfg.resume_cycles:
            self._clean += 1
            state = "obstacle_stop"
            omega = clamped.omega if (clamped is not None and cfg.obstacle_stop_turn) else 0.0
            cmd = Command(0.0, omega, "obstacle_stop")
        else:
            self._stop_active, self._clean = False, 0
            state = "ok"
            if clamped is None:
                cmd = Command(0.0, 0.0, "no_command")
            else:
                # Debounce speed-ups: slowing acts at once, speeding up only once the higher
                # speed has held for resume_cycles cycles (no oscillation at a threshold).
                self._speed_window.append(clamped.v)
                v = min(self._speed_window)
                cmd = clamped if v == clamped.v else Command(v, clamped.omega, clamped.reason)
        self._last_cmd, self._last_state = cmd, state
        events = tuple(str(e) for e in self._cycle_events)
        self._cycle_events = []
        self._fresh = False
        self._judged = False
        return Decision(cmd, state, events)

    def _obstacle_stop(self, t: float, why: str) -> None:
        """Enter (or stay in) an obstacle stop; its event is logged when it starts."""
        if not self._stop_active:
            ev = SafetyEvent(t, "obstacle_stop", why)
            self._cycle_events.append(ev)
            self._log.append(ev)
        self._stop_active, self._clean = True, 0
        self._speed_window.clear()


def _frame_digest(frame: NDArray[Any]) -> bytes:
    """A digest of a frame's pixels, shape and dtype (equal digests: identical frames)."""
    h = hashlib.blake2b(digest_size=16)
    h.update(f"{frame.shape}{frame.dtype.str}".encode())
    h.update(np.ascontiguousarray(frame).data)
    return h.digest()


def _finite(t: Any) -> bool:
    """A finite real number (not a bool, nor text that float() would read)."""
    return _is_number(t) and math.isfinite(float(t))
