"""The runtime pipeline shared by ``sim``, ``replay`` and ``live``.

One call of :meth:`Pipeline.step` is one control cycle: frame checks, perception, control,
safety, and the command to actuate. Nothing raised inside perception or the controller
reaches the caller: it becomes a latched fault and a zero command.

Examples
--------
>>> import numpy as np
>>> from focusnav import Rig
>>> from focusnav.runtime import Pipeline
>>> p = Pipeline(rig=Rig())
>>> r = p.step(0.0, None)          # no frame yet: the robot stays still
>>> (r.command.v, r.command.omega, r.state)
(0.0, 0.0, 'obstacle_stop')
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from focusnav._util import ConfigError, FocusnavError, check_grid, is_real
from focusnav.control._command import Command
from focusnav.rig import Rig
from focusnav.safety._config import SafetyConfig
from focusnav.safety._monitor import SafetyMonitor, State

__all__ = ["Pipeline", "StepResult"]


@dataclass(frozen=True)
class StepResult:
    """What one control cycle produced.

    Attributes
    ----------
    t : float, s
        The cycle's time (the caller's clock).
    depth : DepthMap or None
        Perception's output, ``None`` when perception did not run or failed.
    raw : Command or None
        The controller's command before safety, ``None`` when the controller did not run.
    command : Command
        The safe command: the only one to actuate.
    state : {"ok", "obstacle_stop", "fault"}
        ``fault`` latches until :meth:`Pipeline.reset`; ``obstacle_stop`` releases by itself
        after ``resume_cycles`` clean cycles (also used while the floor self-test runs).
    events : tuple of str
        Faults and stops raised this cycle, each ``"kind: message"``.
    latency_s : float, s
        Wall-clock processing time of this cycle.
    """

    t: float
    depth: Any
    raw: Command | None
    command: Command
    state: State
    events: tuple[str, ...]
    latency_s: float


class Pipeline:
    """Frame checks -> ``depth_map`` -> controller -> :class:`~focusnav.SafetyMonitor`.

    Parameters
    ----------
    rig : Rig
        The camera rig (camera count, grid, floor prediction, close band).
    controller : object with ``step(labels) -> Command``, optional
        Default :class:`focusnav.PaperController`.
    monitor : SafetyMonitor, optional
        Default ``SafetyMonitor(SafetyConfig(), rig=rig, grid=grid)``.
    measure : str
        Focus measure passed to ``depth_map``.
    grid : (rows, cols), optional
        Depth-map grid; default ``rig.grid``.
    normalisation : GainNormalisation, optional
        Per-camera gain normalisation passed to ``depth_map``.
    depth_options : mapping, optional
        Further keyword options of ``depth_map``.
    perception : callable, optional
        Replaces ``focusnav.depth_map`` (same signature); for tests and custom perception.
    """

    def __init__(
        self,
        *,
        rig: Rig,
        controller: Any = None,
        monitor: SafetyMonitor | None = None,
        measure: str = "sad",
        grid: tuple[int, int] | None = None,
        normalisation: Any = None,
        depth_options: Mapping[str, Any] | None = None,
        perception: Callable[..., Any] | None = None,
    ) -> None:
        if not isinstance(rig, Rig):
            raise ConfigError(f"rig: expected a focusnav.Rig, got {type(rig).__name__}")
        self.rig = rig
        self.grid: tuple[int, int] = rig.grid if grid is None else check_grid(grid, "grid")
        if monitor is None:
            monitor = SafetyMonitor(SafetyConfig(), rig=rig, grid=self.grid)
        elif not isinstance(monitor, SafetyMonitor):
            raise ConfigError(f"monitor: expected a SafetyMonitor, got {type(monitor).__name__}")
        if monitor.grid != self.grid or monitor.n_cameras != rig.n_cameras:
            raise ConfigError(
                f"monitor: built for {monitor.n_cameras} cameras and grid {monitor.grid}, but the "
                f"pipeline has {rig.n_cameras} cameras and grid {self.grid}"
            )
        if monitor.rig is not None and monitor.rig != rig:
            raise ConfigError(
                "monitor: built for another rig than the pipeline's (its close band and its "
                "floor self-test's labels follow that rig); build it with rig= the pipeline's"
            )
        if monitor.rig is None:
            # the robot must be able to stop inside this rig's close band (a monitor built
            # with a rig has checked it)
            monitor.config.check_stopping(rig)
        self.monitor = monitor
        from focusnav import PaperController

        n_labels = max(rig.n_cameras, 3)
        if controller is None:
            controller = PaperController(n_labels=n_labels)
        if isinstance(controller, type) or not callable(getattr(controller, "step", None)):
            what = f"the class {controller.__name__}" if isinstance(controller, type) else None
            raise ConfigError(
                "controller: expected an object with step(labels) -> Command, got "
                f"{what or type(controller).__name__}"
                + ("; pass an instance, e.g. PaperController()" if what else "")
            )
        if isinstance(controller, PaperController):
            if controller.grid is not None and controller.grid != self.grid:
                raise ConfigError(
                    f"controller: built for grid {controller.grid}, but the pipeline's depth "
                    f"maps have grid {self.grid}"
                )
            if controller.options["n_labels"] != n_labels:
                raise ConfigError(
                    f"controller: n_labels={controller.options['n_labels']}, but the rig's "
                    f"{rig.n_cameras} cameras give labels for n_labels={n_labels}"
                )
            if controller.grid is None:  # its corridor mask and dropoff count, on our grid
                try:
                    PaperController(**{**controller.options, "grid": self.grid})
                except ConfigError as exc:
                    raise ConfigError(f"controller: {exc}") from None
        self.controller = controller
        if perception is None:
            from focusnav import depth_map

            perception = depth_map
            default_perception = True
        else:
            if not callable(perception):
                raise ConfigError(f"perception: expected a callable, got {perception!r}")
            default_perception = False
        self._perceive = perception
        if depth_options is not None and not isinstance(depth_options, Mapping):
            raise ConfigError(f"depth_options: expected a mapping, got {depth_options!r}")
        self._options: dict[str, Any] = dict(depth_options or {})
        for key in ("grid", "measure", "normalisation"):
            if key in self._options:
                raise ConfigError(
                    f"depth_options: {key!r} is an argument of Pipeline itself (Pipeline("
                    f"{key}=...)), not a depth option"
                )
        self._options["grid"] = self.grid
        self._options["measure"] = measure
        if normalisation is not None:
            self._options["normalisation"] = normalisation
        if default_perception:
            # the options, the measure and the normalisation's camera count are checked now,
            # on a blank stack of the rig's size, not as a perception fault on the first cycle
            blank = np.zeros((rig.n_cameras, rig.height_px, rig.width_px), np.uint8)
            try:
                perception(blank, **self._options)
            except FocusnavError as exc:
                raise ConfigError(f"Pipeline: {exc}") from None
        self._broken: str | None = None

    @property
    def state(self) -> State:
        return "fault" if self._broken else self.monitor.state

    def reset(self) -> None:
        """Explicitly clear latched faults (and re-run the floor self-test)."""
        self._broken = None
        self.monitor.reset()

    def step(
        self,
        t: float,
        images: NDArray[Any] | Sequence[NDArray[Any]] | None,
        *,
        stamps: Sequence[float] | NDArray[Any] | None = None,
    ) -> StepResult:
        """Run one control cycle.

        Parameters
        ----------
        t : float, s
            Now, on the clock of ``stamps``; non-decreasing.
        images : (n, H, W) ndarray, sequence of (H, W) ndarrays, or None
            The stack, nearest focus first (uint8, uint16, float32 or float64; floats on the
            0-255 scale unless ``SafetyConfig.full_scale`` says otherwise). ``None``: no stack
            arrived this cycle (the watchdog decides). Never written.
        stamps : sequence of n float, s, optional
            Capture time per camera; default ``t`` for all.

        Returns
        -------
        StepResult
        """
        t0 = time.perf_counter()
        depth: Any = None
        raw: Command | None = None
        mon = self.monitor
        try:
            stack = mon.check_frames(t, images, stamps)
            if stack is not None:
                try:
                    depth = self._perceive(stack, **self._options)
                except Exception as exc:
                    mon.report_error(t, "perception", exc)
                    depth = None
                if depth is not None:
                    mon.check_depth(t, depth)
                    try:
                        raw = self.controller.step(np.asarray(depth.labels))
                    except Exception as exc:
                        mon.report_error(t, "controller", exc)
                        raw = None
            decision = mon.command(t, raw, compute_s=time.perf_counter() - t0)
            command, state, events = decision.command, decision.state, decision.events
        except Exception as exc:
            first = self._broken is None
            self._broken = self._broken or f"monitor_error: {type(exc).__name__}: {exc}"
            command, state = Command(0.0, 0.0, "fault:monitor_error"), "fault"
            events = (self._broken,) if first else ()
        if self._broken is not None and state != "fault":
            command, state = Command(0.0, 0.0, "fault:monitor_error"), "fault"
        try:
            tf = float(t) if is_real(t) else math.nan
        except OverflowError:  # an integer too large for a float
            tf = math.nan
        return StepResult(tf, depth, raw, command, state, events, time.perf_counter() - t0)
