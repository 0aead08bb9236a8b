"""Sensor selection for the simulator: what the controller reads, from three sensors.

Every sensor turns the scene at the robot's pose into the same thing, a depth-map label
grid ``(rows, cols)`` int8 (row 0 = image top, column 0 = image left; ``n-1`` close ...
0 far, -1 UNKNOWN, -2 INVALID), so the *same* controller drives in all three cases and a
comparison isolates the sensor:

``dff``
    Depth from focus, the system under test: the renderer produces the rig's defocused,
    noisy camera images and :func:`focusnav.depth_map` labels them. Nothing here looks
    at the geometry.
``ideal``
    A perfect coarse depth sensor (a baseline): the true axial depth of the middle
    camera's view, ray cast at ``samples x samples`` pixels spread evenly over each cell;
    a cell's depth is the **median** of its samples, quantised with the rig's crossovers
    (``close < 0.569 m <= medium < 1.332 m <= far`` for the paper's rig). Rays that hit
    nothing are far. It never says UNKNOWN or INVALID. This is the best the paper's
    controller could do with a perfect sensor of the same resolution.
``sonar``
    The Nomad 150's ring (:class:`focusnav.sim.sonar.SonarRing`), turned into the
    equivalent label grid by :class:`focusnav.control.sonar.SonarController` (see there
    for the mapping). A sonar sees no floor, so its grid always claims an intact one.

Only the two baselines compute labels from geometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from focusnav._util import ConfigError, did_you_mean
from focusnav.control.sonar import SonarController, quantise_depth
from focusnav.rig import Rig
from focusnav.sim.primitives import Scene
from focusnav.sim.sonar import SonarReading, SonarRing, cast_rays

__all__ = [
    "SENSORS",
    "BaselineStep",
    "DffSensor",
    "IdealSensor",
    "Observation",
    "Sensor",
    "SimHooks",
    "SonarSensor",
    "camera_rays",
    "make_sensor",
]

SENSORS = ("dff", "ideal", "sonar")


@dataclass(frozen=True)
class Observation:
    """What one sensor reading gives the controller.

    Attributes
    ----------
    labels : (rows, cols) int8 ndarray
        The label grid the controller consumes.
    images : (n, H, W) uint8 ndarray or None
        The rendered camera images (``dff`` only).
    depth_m : (rows, cols) ndarray or None, m
        The true cell depth (``ideal`` only).
    sonar : SonarReading or None
        The ring's readings (``sonar`` only).
    extra : dict
        Anything else a sensor wants to report (e.g. the depth map object).
    """

    labels: NDArray[np.int8]
    images: NDArray[np.uint8] | None = None
    depth_m: NDArray[np.float64] | None = None
    sonar: SonarReading | None = None
    extra: dict[str, Any] = field(default_factory=dict)


class Sensor(Protocol):
    """A simulated sensor: scene and pose in, an :class:`Observation` out."""

    name: str

    def observe(
        self,
        scene: Scene,
        pose: tuple[float, float, float],
        *,
        rng: np.random.Generator,
        base_z: float = 0.0,
    ) -> Observation: ...


def camera_rays(
    rig: Rig,
    pose: tuple[float, float, float],
    *,
    camera: int | None = None,
    samples: int = 8,
    base_z: float = 0.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Pinhole rays of one camera at ``samples x samples`` pixels per depth-map cell.

    The camera sits at the rig's offset on the robot (``Rig.camera_offsets()``), at
    ``rig.height_m`` above ``base_z``, pitched down by ``rig.pitch_deg`` and toed in by its
    vergence yaw; pixel ``(row, col)`` looks through its centre ``(col + 0.5, row + 0.5)``
    with focal length ``Rig.focal_px(camera)`` and the principal point at the image centre.

    Returns
    -------
    origin : (3,) ndarray, m
    directions : (rows, cols, samples*samples, 3) ndarray
        Unit ray directions, grouped by cell.
    axis : (3,) ndarray
        The camera's optical axis (unit), so that axial depth = ``t * (d . axis)``.
    """
    cam = rig.n_cameras // 2 if camera is None else camera
    rows, cols = rig.grid
    w, h = rig.width_px, rig.height_px
    f = rig.focal_px(cam)
    fx, fy, toe = rig.camera_offsets()[cam]
    x, y, yaw = (float(v) for v in pose)
    heading = yaw + toe
    p = rig.pitch_rad
    ch, sh = math.cos(heading), math.sin(heading)
    fwd = np.array([ch, sh, 0.0])
    left = np.array([-sh, ch, 0.0])
    up = np.array([0.0, 0.0, 1.0])
    axis = math.cos(p) * fwd - math.sin(p) * up
    down = -(math.sin(p) * fwd + math.cos(p) * up)
    right = -left
    cy_, sy_ = math.cos(yaw), math.sin(yaw)
    origin = np.array([x + cy_ * fx - sy_ * fy, y + sy_ * fx + cy_ * fy, base_z + rig.height_m])
    # Sample pixel centres evenly inside every cell (edges at r*H//rows, c*W//cols).
    r_edges = np.array([r * h // rows for r in range(rows + 1)], dtype=np.float64)
    c_edges = np.array([c * w // cols for c in range(cols + 1)], dtype=np.float64)
    frac = (np.arange(samples) + 0.5) / samples
    vv = r_edges[:-1, None] + frac[None, :] * np.diff(r_edges)[:, None]  # (rows, s)
    uu = c_edges[:-1, None] + frac[None, :] * np.diff(c_edges)[:, None]  # (cols, s)
    du = uu - w / 2  # pixels right of centre
    dv = vv - h / 2  # pixels below centre
    d = (
        f * axis[None, None, None, None, :]
        + du[None, :, None, :, None] * right
        + dv[:, None, :, None, None] * down
    )  # (rows, cols, s_v, s_u, 3)
    d = d.reshape(rows, cols, samples * samples, 3)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    return origin, d, axis


class IdealSensor:
    """Perfect coarse depth: the true median depth per cell, quantised (a baseline).

    Parameters
    ----------
    rig : Rig
    samples : int
        Rays per cell side (``samples**2`` per cell).
    """

    name = "ideal"

    def __init__(self, *, rig: Rig | None = None, samples: int = 8) -> None:
        if not isinstance(samples, int) or samples < 1:
            raise ConfigError(f"ideal sensor samples: expected a positive integer, got {samples!r}")
        self.rig = rig if rig is not None else Rig()
        self.samples = samples
        self._crossovers = self.rig.crossovers_m()
        # Any point the camera sees at a horizontal distance beyond `reach` is axially
        # farther than the last crossover (the ray-to-axis angle is at most the half
        # diagonal field of view), so it is far: cull and cap rays there.
        f = self.rig.focal_px(self.rig.n_cameras // 2)
        half_diag = math.atan(math.hypot(self.rig.width_px, self.rig.height_px) / 2 / f)
        self._reach = self._crossovers[-1] / math.cos(half_diag) * 1.01

    def cell_depth_m(
        self, scene: Scene, pose: tuple[float, float, float], *, base_z: float = 0.0
    ) -> NDArray[np.float64]:
        """Median true axial depth per cell, (rows, cols) m; ``inf`` beyond reach.

        Depths beyond the last crossover are reported as ``inf`` (far is all the
        quantisation needs, and the rays are cut there).
        """
        origin, dirs, axis = camera_rays(self.rig, pose, samples=self.samples, base_z=base_z)
        rows, cols, k, _ = dirs.shape
        ox, oy = float(origin[0]), float(origin[1])
        prims = [p for p in scene.primitives if p.distance_xy(ox, oy) <= self._reach]
        flat = dirs.reshape(-1, 3)
        hits = cast_rays(prims, np.broadcast_to(origin, flat.shape), flat, max_range_m=self._reach)
        axial = hits.t * (flat @ axis)
        axial[axial > self._crossovers[-1]] = np.inf
        return np.median(axial.reshape(rows, cols, k), axis=2)

    def observe(
        self,
        scene: Scene,
        pose: tuple[float, float, float],
        *,
        rng: np.random.Generator,
        base_z: float = 0.0,
    ) -> Observation:
        """The ideal label grid (``rng`` unused: the sensor is noiseless)."""
        depth = self.cell_depth_m(scene, pose, base_z=base_z)
        return Observation(labels=quantise_depth(depth, self._crossovers), depth_m=depth)


class SonarSensor:
    """The sonar ring, read out as the equivalent label grid (a baseline).

    Parameters
    ----------
    rig : Rig
        Grid, crossovers and field of view of the equivalent grid.
    ring : SonarRing
    """

    name = "sonar"

    def __init__(self, *, rig: Rig | None = None, ring: SonarRing | None = None) -> None:
        self.rig = rig if rig is not None else Rig()
        self.ring = ring if ring is not None else SonarRing()
        # Only its readings-to-grid translation (labels) is used here; the controller that
        # consumes the grid is the caller's.
        self._to_grid = SonarController(rig=self.rig, ring=self.ring)

    def observe(
        self,
        scene: Scene,
        pose: tuple[float, float, float],
        *,
        rng: np.random.Generator,
        base_z: float = 0.0,
    ) -> Observation:
        reading = self.ring.read(scene, pose, rng=rng, base_z=base_z)
        return Observation(labels=self._to_grid.labels(reading), sonar=reading)


class DffSensor:
    """Depth from focus: render the rig's images, then :func:`focusnav.depth_map`.

    Parameters
    ----------
    rig : Rig
    renderer : object, optional
        A renderer with ``render(scene, pose, *, rng, base_z) -> result`` whose result has
        ``images`` (n, H, W) uint8; ``focusnav.sim.render.Renderer(rig)`` by default.
    depth_options : dict
        Keyword options passed to :func:`focusnav.depth_map` (e.g. ``measure``).
    """

    name = "dff"

    def __init__(
        self,
        *,
        rig: Rig | None = None,
        renderer: Any = None,
        depth_options: dict[str, Any] | None = None,
    ) -> None:
        self.rig = rig if rig is not None else Rig()
        if renderer is None:
            from focusnav.sim.render import Renderer  # type: ignore[attr-defined,import-not-found,unused-ignore]

            renderer = Renderer(self.rig)
        self.renderer = renderer
        self.depth_options = dict(depth_options or {})

    def observe(
        self,
        scene: Scene,
        pose: tuple[float, float, float],
        *,
        rng: np.random.Generator,
        base_z: float = 0.0,
    ) -> Observation:
        import focusnav

        result = self.renderer.render(scene, pose, rng=rng, base_z=base_z)
        dm = focusnav.depth_map(result.images, grid=self.rig.grid, **self.depth_options)  # type: ignore[attr-defined,unused-ignore]
        return Observation(
            labels=np.asarray(dm.labels, dtype=np.int8),
            images=result.images,
            extra={"depth_map": dm},
        )


def make_sensor(name: str, *, rig: Rig | None = None, **options: Any) -> Sensor:
    """A sensor by name: ``"dff"``, ``"ideal"`` or ``"sonar"``.

    Raises
    ------
    ConfigError
        For an unknown name (with a did-you-mean).
    """
    if name == "dff":
        return DffSensor(rig=rig, **options)
    if name == "ideal":
        return IdealSensor(rig=rig, **options)
    if name == "sonar":
        return SonarSensor(rig=rig, **options)
    raise ConfigError(
        f"sensor: expected one of {', '.join(SENSORS)}, got {name!r}"
        + did_you_mean(str(name), SENSORS)
    )


@dataclass(frozen=True)
class BaselineStep:
    """A control cycle driven by a baseline sensor (mirrors ``runtime.StepResult``).

    The baselines bypass the camera pipeline and its safety monitor (which checks camera
    frames they do not have); their commands come straight from the paper's controller
    (always within the robot's limits).
    """

    t: float
    depth: Observation
    raw: Any
    command: Any
    state: str = "ok"


class SimHooks:
    """What ``focusnav.sim.run.simulate`` needs for ``--sensor`` and ``--goal``.

    Parameters
    ----------
    scenario : Scenario
        Supplies the rig and the robot.
    sensor : {"dff", "ideal", "sonar"}
    goal : (x, y) or None
        Drive to this point with :class:`focusnav.control.goal.GoalSeekingController`.
    rng : numpy.random.Generator
        For the goal controller's escape manoeuvres.
    pose : callable () -> (x, y, yaw)
        The robot's odometry pose now.
    """

    def __init__(
        self,
        scenario: Any,
        *,
        sensor: str = "dff",
        goal: tuple[float, float] | None = None,
        rng: np.random.Generator,
        pose: Any,
    ) -> None:
        from focusnav.control._paper import PaperController
        from focusnav.control.goal import GoalSeekingController
        from focusnav.sim.scenarios import controller_kwargs

        self.rig: Rig = scenario.rig
        self.cycle_s = float(scenario.robot.cycle_s)
        self.name = sensor
        self.sensor: Sensor | None = None if sensor == "dff" else make_sensor(sensor, rig=self.rig)
        paper = PaperController(**controller_kwargs(scenario))
        self.goal: GoalSeekingController | None = None
        self.controller: Any = paper
        if goal is not None:
            self.goal = GoalSeekingController(goal, controller=paper, rng=rng, dt=self.cycle_s)
            self.controller = self.goal.bind(pose)
        self._time_to_goal: float | None = None

    def pipeline(self, default: Any, given: Any) -> Any:
        """The camera pipeline to use for ``dff`` (one driving the goal controller if any)."""
        if self.goal is None:
            return default
        if given is not None:
            raise ConfigError("simulate: goal: cannot drive a caller-supplied pipeline")
        from focusnav.runtime import Pipeline

        # Same rig, measure and safety monitor as the default pipeline; our controller.
        return Pipeline(
            rig=self.rig, controller=self.controller, measure="sad", monitor=default.monitor
        )

    def step(
        self,
        t: float,
        scene: Scene,
        pose: tuple[float, float, float],
        *,
        rng: np.random.Generator,
        base_z: float,
    ) -> BaselineStep:
        """One cycle of a baseline sensor: observe, then control."""
        if self.sensor is None:
            raise RuntimeError("SimHooks.step: the dff sensor runs through the pipeline")
        obs = self.sensor.observe(scene, pose, rng=rng, base_z=base_z)
        cmd = self.controller.step(obs.labels)
        return BaselineStep(t=t, depth=obs, raw=cmd, command=cmd)

    def reached(self, t: float, pose: tuple[float, float, float]) -> bool:
        """Whether the goal (if any) is reached; remembers the first time."""
        if self.goal is None:
            return False
        if self.goal.distance_to_goal(pose) <= self.goal.goal_tolerance_m:
            if self._time_to_goal is None:
                self._time_to_goal = t
            return True
        return False

    def metrics(self, pose: tuple[float, float, float]) -> dict[str, Any]:
        """Metrics to add to the run's: ``sensor`` and, with a goal, ``goal``."""
        out: dict[str, Any] = {"sensor": self.name}
        if self.goal is not None:
            out["goal"] = {
                "xy": list(self.goal.goal),
                "reached": self._time_to_goal is not None,
                "time_to_goal_s": self._time_to_goal,
                "final_distance_m": round(self.goal.distance_to_goal(pose), 4),
                "escapes": self.goal.escapes,
            }
        return out
