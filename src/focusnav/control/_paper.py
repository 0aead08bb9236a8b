"""The reactive controller of Nourbakhsh et al. (1997), section 4, in SI units."""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from focusnav._util import ConfigError, InputError, check_grid, did_you_mean, is_real
from focusnav.control._command import Command

__all__ = [
    "INCH_M",
    "OMEGA_GAIN",
    "OMEGA_GAIN_RAD_S",
    "OMEGA_MAX",
    "OMEGA_MAX_RAD_S",
    "V_MAX_M_S",
    "V_STEP_M_S",
    "PaperController",
]

INCH_M = 0.0254
#: Maximum forward speed, 12 in/s (m/s).
V_MAX_M_S = 0.3048  # = 12 * INCH_M, written exactly
#: Forward-speed reduction per unit of the largest column sum, 3.5 in/s (m/s).
V_STEP_M_S = 0.0889  # = 3.5 * INCH_M
#: Yaw rate per unit of the sum of all column sums, 5 deg/s (rad/s).
OMEGA_GAIN_RAD_S = math.radians(5.0)
#: Yaw-rate limit, 30 deg/s (rad/s); also the rate of the 180 degree dropoff turn.
OMEGA_MAX_RAD_S = math.radians(30.0)
OMEGA_GAIN = OMEGA_GAIN_RAD_S
OMEGA_MAX = OMEGA_MAX_RAD_S

UNKNOWN = -1
INVALID = -2
FAR = 0
MEDIUM = 1

_TURN_EPS_RAD = 1e-9

Rotation = Literal["gated", "literal"]
Tie = Literal["keep", "left", "right"]
UnknownMode = Literal["close", "stop"]
InvalidMode = Literal["stop", "close"]
DuringTurn = Literal["ignore", "resume-when-clear"]
Steer = Literal["hold", "each-cycle"]

#: ``steer="hold"`` lets go of the held direction after this long of clear maps (s).
HOLD_RELEASE_S = 1.0


def _choice(name: str, value: object, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        hint = did_you_mean(value, choices) if isinstance(value, str) else ""
        raise ConfigError(
            f"PaperController {name}: expected one of {', '.join(map(repr, choices))}, "
            f"got {value!r}{hint}"
        )
    return value


class PaperController:
    """The paper's control law: depth-map labels in, one velocity command out per cycle.

    Implements section 4 of Nourbakhsh, Andre, Tomasi and Genesereth (1997) for the
    labels of :func:`focusnav.depth_map` (``n-1`` nearest ... ``0`` far, ``-1`` UNKNOWN,
    ``-2`` INVALID; row 0 is the top of the image, column 0 its left):

    1. **Dropoff.** More than four 'far' (0) cells in the bottom two rows: stop and turn
       180 degrees in place at the maximum rate (30 deg/s, 24 cycles of 0.25 s), then
       resume. Only true 'far' cells count, not UNKNOWN ones (a textureless patch must not
       send the robot round; see *UNKNOWN* below for how it is still kept safe).
    2. Otherwise set 'medium' (1) to 'far' (0) in the bottom two rows (the floor's expected
       reading) and sum each column.
    3. If any column sum exceeds 1 (two 'medium' cells or one 'close' cell), turn away:
       right (``omega < 0``, REP-103) when the left half of the columns sums to more than
       the right half, left otherwise.
    4. ``|omega| = 5 deg/s x (sum of all column sums)``, clamped to 30 deg/s;
       ``v = 12 - 3.5 m`` in/s with ``m`` the largest column sum, clamped to [0, 12] in/s.

    Generalisation and the paper's ambiguities (each one an option):

    - **Other grids.** "Bottom two rows" stays two rows (one for a one-row grid). The
      paper's dropoff threshold, 4 of the 16 bottom cells, becomes a quarter of the
      bottom-two-row cells rounded down (``dropoff_far_cells``). "Left four / right four"
      becomes the left ``cols // 2`` versus the right ``cols // 2`` columns: with an odd
      column count the middle column (straight ahead) adds to the turn rate and the speed
      but votes for neither side.
    - **Other n.** Labels are a closeness scale: 0 is 'far' (beyond the last crossover)
      and 1 is 'medium', the band the floor reads in the bottom rows of the paper's rig;
      larger labels are nearer bands and weigh more in the column sums. The turn-away
      threshold stays "a column sum above 1". At least three labels are needed (with two,
      'medium' would be the nearest band and the substitution would erase close obstacles
      at the robot's feet), so ``n_labels < 3`` is a :class:`ConfigError`.
    - ``rotation``: ``"gated"`` (default) rotates only when the turn-away test (step 3)
      fires, so one 'medium' cell (a distant wall, a far table) slows the robot but does
      not make it weave; the paper's sentence "the control system turns away" makes the
      turn conditional, and step 4 gives its magnitude. ``"literal"`` always rotates by
      5 deg/s x the total, whether or not a column sum exceeds 1.
    - ``tie`` (left and right halves sum equally while turning): ``"keep"`` (default)
      turns the way the robot last turned, so it does not dither in front of a centred
      obstacle (left, CCW, before any turn); ``"left"`` or ``"right"`` always pick that side.
    - ``steer`` (the turn direction while turning in place): ``"hold"`` (default) keeps
      the direction of the first in-place turn-away (``v = 0``) until the maps have read
      ``"clear"`` for ``HOLD_RELEASE_S`` (1 s, 4 cycles), or a dropoff turn starts; while
      the robot moves (``v > 0``) the direction is chosen every cycle as the paper says.
      Without it, a robot facing a corner sees one wall on its left, turns right, sees
      the other wall on its right, turns back, and rocks between the two for ever (in the
      lecture-room scenario, stuck for most of a 10-minute run). One clear map is not
      enough to let go: beside a wall, a few degrees of turn show a clear view, the wall
      comes back and the robot would turn back. ``"each-cycle"`` is the literal rule.
      Turning in place moves no part of the cylindrical body, so holding the direction
      cannot bring the robot nearer an obstacle; speeds are never changed by it.
    - ``unknown`` (UNKNOWN cells): ``"close"`` (default) counts every UNKNOWN cell as the
      nearest label ``n-1``, i.e. an obstacle (DESIGN §8: UNKNOWN in the forward corridor
      counts as an obstacle; counting it everywhere is what keeps the speed monotone).
      ``"stop"`` additionally stops (``v = 0``, still turning away) while any UNKNOWN cell
      lies in the forward corridor. In both modes the dropoff count of step 1 uses true
      'far' cells only, but when far + UNKNOWN + INVALID cells in the bottom two rows
      exceed the threshold the robot stops (``v = 0``, reason ``"unknown"``) and turns away
      without committing to the 180 degree turn: UNKNOWN cells could hide a dropoff, and
      without this an UNKNOWN cell could turn a dropoff stop into forward motion.
    - ``invalid`` (INVALID cells): ``"stop"`` (default) commands ``v = omega = 0`` while
      any INVALID cell lies in the forward corridor (outside it the cell counts as
      UNKNOWN); ``"close"`` treats INVALID exactly like UNKNOWN.
    - ``corridor`` (the forward corridor for ``unknown`` and ``invalid``): ``"middle"``
      (default), the middle half of the columns (``cols // 4`` to ``cols - cols // 4``:
      columns 2-5 of 8; about the robot's width at mid range on the paper's rig) in every
      row; ``"all"``, every cell; or a boolean mask of shape ``(cols,)`` or ``(rows, cols)``.
    - ``during_turn`` (vision during the 180 degree turn): ``"ignore"`` (default, the
      paper's reading: the turn always completes; labels are still validated);
      ``"resume-when-clear"`` ends the turn early on the first map whose command would
      be ``"clear"``.

    Safety properties (tested): commands are always finite with ``0 <= v <= V_MAX_M_S``
    and ``|omega| <= OMEGA_MAX_RAD_S``; INVALID in the corridor gives ``v = 0`` (default
    ``invalid``); from the same state, a change toward danger never raises ``v``. In the
    top rows toward danger means nearer or UNKNOWN/INVALID; in the bottom two rows, where
    'medium' is the floor and both directions away from it are dangerous, it means
    medium to far, medium or nearer to nearer, or anything to UNKNOWN/INVALID. (Far to
    medium in the bottom rows is evidence *against* a dropoff; far to close swaps one
    danger for another and may turn the dropoff stop into the paper's slow avoid.)

    Parameters
    ----------
    period_s : float, s
        Control period (the paper: 0.25 s); sets the number of cycles of the 180 degree turn.
    n_labels : int
        Number of depth categories (cameras), ``>= 3``; labels must lie in ``[0, n_labels)``
        or be -1/-2.
    rotation, tie, steer, unknown, invalid, corridor, during_turn
        See above.
    dropoff_far_cells : int, optional
        Dropoff when *more than* this many bottom-row cells read 'far'. Default: a quarter
        of the bottom-two-row cells (4 for 8 columns, as in the paper).
    grid : (rows, cols), optional
        Expected label shape. When omitted, the first map fixes it until :meth:`reset`.

    Examples
    --------
    >>> import numpy as np
    >>> ctrl = PaperController()
    >>> floor = np.array([[0] * 8] * 3 + [[1] * 8] * 2, dtype=np.int8)  # FFF/MM
    >>> ctrl.step(floor)
    Command(v=0.3048, omega=0.0, reason='clear')
    >>> floor[4, 0] = 2  # something close at the bottom left: slow, turn right
    >>> cmd = ctrl.step(floor)
    >>> import math
    >>> round(cmd.v / 0.0254, 6), round(math.degrees(cmd.omega), 6), cmd.reason
    (5.0, -10.0, 'avoid')
    """

    def __init__(
        self,
        *,
        period_s: float = 0.25,
        n_labels: int = 3,
        rotation: Rotation = "gated",
        tie: Tie = "keep",
        unknown: UnknownMode = "close",
        invalid: InvalidMode = "stop",
        corridor: str | ArrayLike = "middle",
        during_turn: DuringTurn = "ignore",
        steer: Steer = "hold",
        dropoff_far_cells: int | None = None,
        grid: tuple[int, int] | None = None,
    ) -> None:
        if not is_real(period_s):
            raise ConfigError(f"PaperController period_s: expected seconds, got {period_s!r}")
        period = float(period_s)
        if not math.isfinite(period) or period <= 0:
            raise ConfigError(
                f"PaperController period_s: expected a positive finite period, got {period_s!r}"
            )
        self._period = period
        if isinstance(n_labels, bool) or not isinstance(n_labels, int | np.integer) or n_labels < 3:
            raise ConfigError(
                f"PaperController n_labels: expected an integer >= 3 (far, medium, close), "
                f"got {n_labels!r}"
            )
        self._n = int(n_labels)
        self._rotation = _choice("rotation", rotation, ("gated", "literal"))
        self._tie = _choice("tie", tie, ("keep", "left", "right"))
        self._unknown = _choice("unknown", unknown, ("close", "stop"))
        self._invalid = _choice("invalid", invalid, ("stop", "close"))
        self._during_turn = _choice("during_turn", during_turn, ("ignore", "resume-when-clear"))
        self._steer = _choice("steer", steer, ("hold", "each-cycle"))
        self._release_cycles = max(1, math.ceil(HOLD_RELEASE_S / period - 1e-9))
        self._corridor_spec = self._check_corridor(corridor)
        if dropoff_far_cells is not None and (
            isinstance(dropoff_far_cells, bool)
            or not isinstance(dropoff_far_cells, int | np.integer)
            or dropoff_far_cells < 0
        ):
            raise ConfigError(
                f"PaperController dropoff_far_cells: expected an integer >= 0 or None, "
                f"got {dropoff_far_cells!r}"
            )
        self._dropoff_far = None if dropoff_far_cells is None else int(dropoff_far_cells)
        self._grid_option: tuple[int, int] | None = None
        if grid is not None:
            g = check_grid(grid, "PaperController grid")
            self._grid_option = g
            spec = self._corridor_spec
            if not isinstance(spec, str) and spec.shape not in (g[1:], tuple(g)):
                raise ConfigError(
                    f"PaperController corridor: a mask of shape {spec.shape} does not fit "
                    f"grid {g}; expected shape ({g[1]},) or "
                    f"({g[0]}, {g[1]})"
                )
            bottom = min(2, g[0]) * g[1]  # the dropoff test's cells
            if self._dropoff_far is not None and self._dropoff_far >= bottom:
                raise ConfigError(
                    f"PaperController dropoff_far_cells: {self._dropoff_far} of the {bottom} "
                    f"bottom-row cells of grid {g}: a dropoff needs more "
                    "far cells than that, so the robot could never stop at one"
                )
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget the turn in progress, the last and held turn directions and the grid."""
        self._turn_remaining = 0.0
        self._turn_sign = 0
        self._hold_sign = 0
        self._clear_cycles = 0
        self._last_sign = 0
        self._grid = self._grid_option
        self._corridor: NDArray[np.bool_] | None = None

    @property
    def period_s(self) -> float:
        """Control period (s)."""
        return self._period

    @property
    def n_labels(self) -> int:
        """Number of depth labels the controller reads (0 far ... n - 1 close)."""
        return self._n

    @property
    def grid(self) -> tuple[int, int] | None:
        """The (rows, cols) the controller expects, or ``None`` before the first map."""
        return self._grid

    @property
    def turning(self) -> bool:
        """Whether the 180 degree dropoff turn is in progress (continues next cycle)."""
        return self._turn_remaining > _TURN_EPS_RAD

    @property
    def turn_remaining_rad(self) -> float:
        """Angle of the dropoff turn still to go after the last command (rad, >= 0)."""
        return self._turn_remaining if self.turning else 0.0

    @property
    def last_turn_sign(self) -> int:
        """Sign of the last non-zero yaw rate commanded: +1 left, -1 right, 0 none yet."""
        return self._last_sign

    @property
    def options(self) -> dict[str, Any]:
        """The options this controller was built with (JSON-ready)."""
        spec = self._corridor_spec
        return {
            "period_s": self._period,
            "n_labels": self._n,
            "rotation": self._rotation,
            "tie": self._tie,
            "unknown": self._unknown,
            "invalid": self._invalid,
            "corridor": spec if isinstance(spec, str) else spec.tolist(),
            "during_turn": self._during_turn,
            "steer": self._steer,
            "dropoff_far_cells": self._dropoff_far,
            "grid": None if self._grid_option is None else list(self._grid_option),
        }

    # ------------------------------------------------------------------- step
    def step(self, labels: ArrayLike) -> Command:
        """One control cycle: labels of the newest depth map in, a command out.

        Parameters
        ----------
        labels : (rows, cols) array_like of int, or an object with a ``labels`` attribute
            Depth-map labels as produced by :func:`focusnav.depth_map` (``n_labels - 1``
            nearest ... 0 far, -1 UNKNOWN, -2 INVALID); row 0 is the image top.

        Returns
        -------
        Command
            ``v`` (m/s), ``omega`` (rad/s, CCW positive) and ``reason``.

        Raises
        ------
        InputError
            If ``labels`` is not a 2-D integer array of the expected grid with values in
            ``{-2, -1, 0, ..., n_labels - 1}``.
        """
        lab = self._validate(labels)
        if self.turning:
            if self._during_turn == "resume-when-clear":
                cmd = self._law(lab)
                if isinstance(cmd, Command) and cmd.reason == "clear":
                    self._turn_remaining = 0.0
                    return self._remember(cmd)
            return self._turn_cycle()
        out = self._law(lab)
        if isinstance(out, Command):
            return self._remember(self._steered(out))
        self._hold_sign = 0
        self._turn_sign = out
        self._turn_remaining = math.pi
        return self._turn_cycle()

    # --------------------------------------------------------------- internals
    def _remember(self, cmd: Command) -> Command:
        if cmd.omega != 0.0:
            self._last_sign = 1 if cmd.omega > 0 else -1
        return cmd

    def _steered(self, cmd: Command) -> Command:
        """Apply ``steer="hold"``: keep the first in-place turn's direction until clear."""
        if cmd.reason == "clear":
            self._clear_cycles += 1
            if self._clear_cycles >= self._release_cycles:
                self._hold_sign = 0
            return cmd
        self._clear_cycles = 0
        turning_in_place = cmd.v == 0.0 and cmd.omega != 0.0 and cmd.reason in ("avoid", "unknown")
        if self._steer != "hold" or not turning_in_place:
            return cmd
        if self._hold_sign == 0:
            self._hold_sign = 1 if cmd.omega > 0 else -1
            return cmd
        return Command(0.0, self._hold_sign * abs(cmd.omega), cmd.reason)

    def _turn_cycle(self) -> Command:
        step = min(OMEGA_MAX_RAD_S, self._turn_remaining / self._period)
        self._turn_remaining -= step * self._period
        if self._turn_remaining <= _TURN_EPS_RAD:
            self._turn_remaining = 0.0
        return self._remember(Command(0.0, self._turn_sign * step, "dropoff-turn"))

    def _side(self, left: float, right: float) -> int:
        """+1 (turn left) when the right side is heavier, -1 when the left is, else tie rule."""
        if left > right:
            return -1
        if right > left:
            return 1
        if self._tie == "right":
            return -1
        if self._tie == "keep" and self._last_sign != 0:
            return self._last_sign
        return 1

    def _law(self, lab: NDArray[np.int8]) -> Command | int:
        """The command for ``lab``, or the turn sign (+1/-1) when a dropoff starts a turn.

        Has no side effects, so it can be evaluated during a turn.
        """
        rows, cols = lab.shape
        corridor = self._corridor
        if corridor is None:  # pragma: no cover - _validate always sets it
            raise RuntimeError("PaperController: corridor not initialised")
        bottom = lab[max(rows - 2, 0) :]
        half = cols // 2

        far = int(np.count_nonzero(bottom == FAR))
        suspect = far + int(np.count_nonzero(bottom < 0))
        limit = self._dropoff_far if self._dropoff_far is not None else bottom.size // 4

        if far > limit:
            # Dropoff: the turn's direction, away from the side with more 'far' cells.
            b_far = bottom == FAR
            return self._side(
                float(np.count_nonzero(b_far[:, :half])),
                float(np.count_nonzero(b_far[:, cols - half :])),
            )

        # Closeness values: UNKNOWN (and INVALID) count as the nearest label.
        val = lab.astype(np.int64)
        val[val < 0] = self._n - 1
        vb = val[max(rows - 2, 0) :]
        vb[bottom == MEDIUM] = FAR
        colsum = val.sum(axis=0)
        m = int(colsum.max())
        total = int(colsum.sum())

        v = min(V_MAX_M_S, max(0.0, V_MAX_M_S - V_STEP_M_S * m))
        rate = min(OMEGA_MAX_RAD_S, OMEGA_GAIN_RAD_S * total)
        blocked = m > 1
        side = self._side(float(colsum[:half].sum()), float(colsum[cols - half :].sum()))
        omega = side * rate if (blocked or self._rotation == "literal") and total > 0 else 0.0

        if (self._invalid == "stop") and bool(np.any((lab == INVALID) & corridor)):
            return Command(0.0, 0.0, "invalid")
        if suspect > limit:
            return Command(0.0, omega, "unknown")
        if self._unknown == "stop" and bool(np.any((lab < 0) & corridor)):
            return Command(0.0, omega, "unknown")
        return Command(v, omega, "avoid" if blocked else "clear")

    @staticmethod
    def _check_corridor(corridor: str | ArrayLike) -> str | NDArray[np.bool_]:
        if isinstance(corridor, str):
            return _choice("corridor", corridor, ("middle", "all"))
        try:
            mask = np.asarray(corridor)
        except ValueError:  # ragged nested lists
            raise ConfigError(
                "PaperController corridor: expected 'middle', 'all' or a boolean mask of shape "
                f"(cols,) or (rows, cols), got ragged rows {corridor!r}"
            ) from None
        if mask.dtype != np.bool_ or mask.ndim not in (1, 2) or mask.size == 0:
            raise ConfigError(
                "PaperController corridor: expected 'middle', 'all' or a boolean mask of shape "
                f"(cols,) or (rows, cols), got {mask.dtype} array of shape {mask.shape}"
            )
        return mask.copy()

    def _corridor_for(self, rows: int, cols: int) -> NDArray[np.bool_]:
        spec = self._corridor_spec
        if isinstance(spec, str):
            mask = np.zeros((rows, cols), dtype=np.bool_)
            if spec == "all":
                mask[:] = True
            else:
                mask[:, cols // 4 : cols - cols // 4] = True
            return mask
        if spec.shape == (cols,):
            return np.broadcast_to(spec, (rows, cols)).copy()
        if spec.shape == (rows, cols):
            return spec
        raise InputError(
            f"labels: shape {(rows, cols)} does not match the corridor mask of shape {spec.shape}"
        )

    def _validate(self, labels: ArrayLike) -> NDArray[np.int8]:
        raw = getattr(labels, "labels", labels)
        arr = np.asarray(raw)
        if arr.dtype.kind not in "iu":
            raise InputError(
                "labels: expected an integer array (int8 from focusnav.depth_map), "
                f"got dtype {arr.dtype}"
            )
        if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] < 1:
            raise InputError(
                f"labels: expected a non-empty 2-D (rows, cols) array, got shape {arr.shape}"
            )
        shape = (int(arr.shape[0]), int(arr.shape[1]))
        if self._grid is not None and shape != self._grid:
            raise InputError(
                f"labels: expected shape {self._grid} (the controller's grid), got {shape}"
            )
        lo, hi = int(arr.min()), int(arr.max())
        if lo < INVALID or hi > self._n - 1:
            bad = arr[(arr < INVALID) | (arr > self._n - 1)]
            raise InputError(
                f"labels: expected values in -2 (INVALID), -1 (UNKNOWN) or 0..{self._n - 1}, "
                f"got {int(bad.flat[0])}"
            )
        if self._corridor is None or self._corridor.shape != shape:
            self._corridor = self._corridor_for(*shape)
        self._grid = shape
        return arr.astype(np.int8)
