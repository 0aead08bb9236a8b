"""The closed loop: render -> depth map -> controller -> safety -> Nomad 150, at 4 Hz.

Each control cycle ``k`` at ``t = k * cycle_s``:

1. the scene at ``t`` (static world plus the people where they are) is rendered from the
   robot's pose by the three defocused cameras (:class:`focusnav.sim.render.Renderer`);
2. optional fault injection alters the render or the frames (``faults``);
3. :class:`focusnav.runtime.Pipeline` turns the images into a depth map
   (``focusnav.depth_map``), a controller command (``PaperController``) and a safe command;
4. the command is queued: the robot actuates the command of cycle ``k - latency_cycles``
   (one cycle of latency), under its velocity and acceleration limits, over
   ``robot.substeps`` physics sub-steps, while the people move;
5. collisions, falls and the metrics are accounted per sub-step.

The depth map always comes from the rendered images: nothing here reads depth from the
geometry. A run is deterministic in its ``seed``: the people's and the renderer's random
streams are spawned from it, so the same seed gives the same frames (see
``SimResult.frames_sha256``) and the same metrics.
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from focusnav._util import ConfigError
from focusnav.sim import FRAMES_MODEL
from focusnav.sim.metrics import MetricsRecorder
from focusnav.sim.people import Crowd
from focusnav.sim.robot import RobotState, step_robot
from focusnav.sim.scenarios import (
    Scenario,
    check_duration,
    check_scenario,
    load_scenario,
)

__all__ = ["FaultSource", "SimResult", "Snapshot", "simulate"]


class FaultSource(Protocol):
    """What the loop needs from a fault injector (``focusnav.sim.faults.FaultInjector``)."""

    def render_overrides(self, t: float) -> dict[str, Any]: ...

    def apply(
        self, t: float, images: NDArray[Any], stamps: Any = None
    ) -> tuple[NDArray[Any] | None, NDArray[np.float64]]: ...

    def observe(self, result: Any) -> None: ...

    def summary(self) -> dict[str, Any]: ...


@dataclass(frozen=True)
class Snapshot:
    """One moment kept for the report: the camera images and the depth map."""

    t: float
    pose: tuple[float, float, float]
    images: NDArray[np.uint8]
    labels: NDArray[np.int8] | None
    reason: str
    state: str
    why: str = ""
    #: the reason of the command the safety layer let through, when it is not the
    #: controller's (``self_test``, ``no_frame``, ``fault:...``)
    safe_reason: str = ""


@dataclass
class SimResult(Mapping[str, Any]):
    """What :func:`simulate` returns; as a mapping it reads as its ``metrics``.

    Attributes
    ----------
    metrics : dict
        The metrics object (``metrics.json``).
    events : list of Event
    path : (k, 7) ndarray of float64
        Per cycle: ``t, x, y, yaw, v, omega, base_z`` (s, m, m, rad, m/s, rad/s, m).
    snapshots : list of Snapshot
        A few moments (evenly spaced, plus the first detections and contacts).
    movie : list of dict
        Sub-sampled frames for the animation: ``t``, ``pose``, ``people`` (primitives),
        ``image`` (middle camera), ``labels``.
    frames_sha256 : str or None
        Hash of every rendered frame, in order (determinism check); None with a baseline
        sensor (``ideal``, ``sonar``), which renders no frames for the controller.
    final_pose : (x, y, yaw) or None
        The robot's pose at the end of the run (``path`` holds the pose at the start of
        each cycle, so its last row is one cycle before the end).
    final_people : list of Primitive
        The people at the end of the run (for drawing).
    """

    scenario: Scenario
    seed: int
    metrics: dict[str, Any]
    events: list[Any]
    path: NDArray[np.float64]
    snapshots: list[Snapshot] = field(default_factory=list)
    movie: list[dict[str, Any]] = field(default_factory=list)
    frames_sha256: str | None = ""
    final_pose: tuple[float, float, float] | None = None
    final_people: list[Any] = field(default_factory=list)

    def __getitem__(self, key: str) -> Any:
        return self.metrics[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.metrics)

    def __len__(self) -> int:
        return len(self.metrics)


def _build_pipeline(scenario: Scenario, pipeline: Any) -> Any:
    if pipeline is not None:
        return pipeline
    try:
        from focusnav.runtime import Pipeline
    except ImportError as exc:  # pragma: no cover - the runtime ships with the package
        raise ConfigError(f"the closed loop needs focusnav.runtime.Pipeline: {exc}") from None
    from focusnav import PaperController
    from focusnav.sim.scenarios import controller_kwargs

    controller = PaperController(**controller_kwargs(scenario))
    from focusnav.safety import SafetyConfig, SafetyMonitor

    r = scenario.robot
    # The sim runs on simulated time: the wall-clock compute time of a cycle is not latency
    # here (and counting it would make runs depend on the machine's load).
    limits = {
        "cycle_s": r.cycle_s,
        "v_max_m_s": r.max_speed_m_s,
        "omega_max_rad_s": r.max_omega_rad_s,
        "count_compute_latency": False,
    }
    own = getattr(scenario, "safety", {})
    try:
        cfg = SafetyConfig.from_dict(
            {**limits, **own}, source=f"{scenario.source or scenario.name}: safety"
        )
        monitor = SafetyMonitor(cfg, rig=scenario.rig)
    except ConfigError as exc:
        # name where a limit taken from the robot came from (robot.max_speed_m_s, which a
        # --set may have raised), not only the safety key it became
        robot_keys = {"v_max_m_s": "max_speed_m_s", "omega_max_rad_s": "max_omega_rad_s"}
        taken = [
            f"{key} is robot.{robot_keys[key]} = {limits[key]}"
            for key in robot_keys
            if key not in own and key in str(exc)
        ]
        if not taken:
            raise
        raise ConfigError(f"{exc} (here {'; '.join(taken)})") from None
    return Pipeline(rig=scenario.rig, controller=controller, measure="sad", monitor=monitor)


def _build_faults(scenario: Scenario, faults: Any, rng: np.random.Generator) -> FaultSource:
    from focusnav.sim.faults import FaultInjector

    if faults is None:
        faults = list(getattr(scenario, "faults", ()))
    if isinstance(faults, str):
        faults = [faults]  # one spec, "black:camera=1:at=2", as --fault takes it
    if isinstance(faults, Sequence):
        from focusnav.sim.sensor import SensorModel

        gains = SensorModel(**scenario.sensor).camera_gains(scenario.rig.n_cameras)
        return FaultInjector(
            list(faults),
            n_cameras=scenario.rig.n_cameras,
            rng=rng,
            focus_m=scenario.rig.focus_m,
            gains=gains.tolist(),
        )
    if not all(
        callable(getattr(faults, m, None))
        for m in ("render_overrides", "apply", "observe", "summary")
    ):
        raise ConfigError(
            "simulate: faults: expected fault specs (a string such as 'black:camera=1:at=2', "
            f"or a list of them) or a fault injector, got {type(faults).__name__}"
        )
    return faults


def _build_renderer(scenario: Scenario) -> Any:
    from focusnav.sim.render import Renderer
    from focusnav.sim.sensor import SensorModel

    try:
        sensor = SensorModel(**scenario.sensor)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{scenario.source}: sensor: {exc}") from None
    return Renderer(scenario.rig, sensor=sensor, **getattr(scenario, "render", {}))


def simulate(
    scenario: Scenario | str | Path,
    *,
    duration_s: float | None = None,
    seed: int = 0,
    overrides: Mapping[str, Any] | None = None,
    faults: FaultSource | Sequence[Any] | None = None,
    pipeline: Any = None,
    renderer: Any = None,
    progress: bool = False,
    snapshots: int = 4,
    movie_frames: int = 120,
    on_cycle: Callable[[int, float], None] | None = None,
    interruptible: bool = False,
    recorder: Any = None,
    sensor: str = "dff",
    goal: tuple[float, float] | None = None,
) -> SimResult:
    """Run a scenario in closed loop and measure it.

    Parameters
    ----------
    scenario : Scenario, str or Path
        A loaded scenario, a shipped scenario's name or a scenario file.
    duration_s : float, s, optional
        Simulated time (default: the scenario's ``duration_s``).
    seed : int
        Seeds the people and the sensor noise.
    overrides : mapping, optional
        ``--set`` style key paths (only when ``scenario`` is a name or a path).
    faults : FaultSource or sequence of str / FaultSpec, optional
        Fault injection (render overrides and frame corruption per cycle), e.g.
        ``["black:camera=1:at=5"]`` (see :mod:`focusnav.sim.faults`); default: the
        scenario's ``[[faults]]``. The metrics gain ``faults``, ``hold_stop_fraction`` and
        ``false_stop_fraction`` (always, with no faults too).
    pipeline : object, optional
        A ``focusnav.runtime.Pipeline`` (default: one with ``PaperController`` and the
        default safety monitor for the scenario's rig).
    renderer : object, optional
        A ``focusnav.sim.render.Renderer`` (default: one for the scenario's rig and sensor).
    progress : bool
        Show a tqdm bar on stderr.
    snapshots : int
        Evenly spaced moments kept for the report (plus first events).
    movie_frames : int
        At most this many frames are kept for the animation (0: none).
    on_cycle : callable ``(k, t)``, optional
        Called after every cycle.
    interruptible : bool
        On ``KeyboardInterrupt`` (Ctrl-C), stop and return the metrics of the cycles done
        (``end_reason = "interrupted"``) instead of raising.
    recorder : object, optional
        Called every cycle as ``recorder.cycle(t, images=, result=, pose=, v=, omega=)``
        with what the pipeline saw, its StepResult and the robot's pose and speeds
        (e.g. :class:`focusnav.io.SimBagRecorder` for a rosbag2 MCAP of the run).

    sensor : {"dff", "ideal", "sonar"}
        What the controller reads (:mod:`focusnav.sim.sensors`): ``dff`` (default) renders
        and runs the pipeline; the ``ideal`` and ``sonar`` baselines compute their labels
        from the geometry, bypass the camera pipeline and its safety monitor (and camera
        faults), and render only the frames the report or ``recorder`` keeps.
    goal : (x, y), m, optional
        Drive to this point with :class:`focusnav.control.goal.GoalSeekingController`; the
        run ends when it is reached (``end_reason = "goal"``; metrics gain ``goal``).

    Returns
    -------
    SimResult
    """
    if isinstance(scenario, str | Path):
        scenario = load_scenario(scenario, overrides=overrides)
    elif overrides:
        raise ConfigError(
            "simulate: overrides apply to a scenario name or path, not a loaded Scenario"
        )
    else:  # built in Python: the checks the file path makes when it is loaded
        check_scenario(scenario)
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ConfigError(f"simulate: seed: expected an integer >= 0, got {seed!r}")
    for name, count in (("snapshots", snapshots), ("movie_frames", movie_frames)):
        if isinstance(count, bool) or not isinstance(count, int | np.integer) or count < 0:
            raise ConfigError(f"simulate: {name}: expected an integer >= 0, got {count!r}")
    # the hooks are called after the first frame: a wrong one would fail only then
    for name, obj, method in (
        ("pipeline", pipeline, "step"),
        ("renderer", renderer, "render"),
        ("recorder", recorder, "cycle"),
    ):
        if obj is not None and not callable(getattr(obj, method, None)):
            raise ConfigError(
                f"simulate: {name}: expected an object with a {method}() method, got "
                f"{type(obj).__name__}"
            )
    if on_cycle is not None and not callable(on_cycle):
        raise ConfigError(f"simulate: on_cycle: expected a callable (k, t), got {on_cycle!r}")
    if duration_s is None:
        T = scenario.duration_s
    else:
        if isinstance(duration_s, np.floating | np.integer) and not isinstance(duration_s, bool):
            duration_s = duration_s.item()
        T = check_duration(duration_s, "simulate: duration_s")
    robot, world = scenario.robot, scenario.world
    cycle = robot.cycle_s
    n_cycles = max(1, math.floor(T / cycle + 0.5))  # the nearest cycle, a tie rounded up
    ss = np.random.SeedSequence(int(seed))
    people_ss, render_ss, fault_ss, goal_ss = ss.spawn(4)
    people_rng, render_rng = np.random.default_rng(people_ss), np.random.default_rng(render_ss)
    injector: FaultSource = _build_faults(scenario, faults, np.random.default_rng(fault_ss))

    if renderer is not None and getattr(scenario, "render", None):
        raise ConfigError(
            f"simulate: a renderer was given and scenario {scenario.name!r} has render options "
            f"{scenario.render} (its [render] table or --set render.*), which it would ignore: "
            "build the renderer with them (Renderer(rig, **scenario.render)), or drop them "
            "(dataclasses.replace(scenario, render={}))"
        )
    renderer = renderer if renderer is not None else _build_renderer(scenario)
    # interlace and motion blur need the robot's velocity; without them the renderer is
    # given none, as always (the frames of a run without them do not depend on it)
    cam = getattr(renderer, "sensor", None)
    pass_velocity = bool(getattr(cam, "interlace", False)) or (
        float(getattr(cam, "exposure_s", 0.0) or 0.0) > 0
    )
    pipe = _build_pipeline(scenario, pipeline)
    from focusnav.sim.sensors import SimHooks

    hooks = SimHooks(
        scenario,
        sensor=sensor,
        goal=goal,
        rng=np.random.default_rng(goal_ss),
        pose=lambda: (state.x, state.y, state.yaw),  # type: ignore[has-type]
    )
    pipe = hooks.pipeline(pipe, pipeline)
    crowd = Crowd(world, rng=people_rng)
    sx, sy, syaw = world.start
    state = RobotState(sx, sy, syaw, base_z=world.floor_height(sx, sy))
    rec = MetricsRecorder(world, robot, scenario=scenario.name, seed=int(seed))
    statics = list(world.primitives)
    from focusnav.control import Command

    queue: list[Any] = [Command(0.0, 0.0, "startup")] * robot.latency_cycles
    digest = hashlib.sha256()
    path = np.zeros((n_cycles, 7))
    snaps: list[Snapshot] = []
    snap_at = {round((i + 0.5) * n_cycles / max(snapshots, 1)) for i in range(snapshots)}
    firsts: set[str] = set()
    movie: list[dict[str, Any]] = []
    movie_every = max(1, math.ceil(n_cycles / movie_frames)) if movie_frames > 0 else 0
    dt = cycle / robot.substeps
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=n_cycles, unit="cycle", desc=scenario.name, leave=False, dynamic_ncols=True
        )
    wall0 = time.perf_counter()
    end_reason = "duration"
    k_done = 0
    try:
        for k in range(n_cycles):
            t = k * cycle
            people = crowd.primitives()
            scene = world.scene(people)
            pose0, base0 = (state.x, state.y, state.yaw), state.base_z

            vel0 = {"velocity": (state.v, state.omega)} if pass_velocity else {}

            def render_now(
                scene: Any = scene, pose0: Any = pose0, base0: float = base0, vel0: Any = vel0
            ) -> Any:
                return np.asarray(
                    renderer.render(scene, pose=pose0, rng=render_rng, base_z=base0, **vel0).images
                )

            if hooks.sensor is None:
                render_kw = dict(injector.render_overrides(t))
                if pass_velocity:
                    render_kw.setdefault("velocity", (state.v, state.omega))
                rr = renderer.render(
                    scene,
                    pose=(state.x, state.y, state.yaw),
                    rng=render_rng,
                    base_z=state.base_z,
                    **render_kw,
                )
                images: Any = np.asarray(rr.images)
                digest.update(images.tobytes())
                frame, stamps = injector.apply(t, images)
                res = pipe.step(t, frame, stamps=stamps)
                injector.observe(res)
            else:  # a baseline sensor: no camera pipeline; render only what is kept
                res = hooks.step(t, scene, pose0, rng=render_rng, base_z=base0)
                keep = (
                    recorder is not None or k in snap_at or (movie_every and k % movie_every == 0)
                )
                images = frame = render_now() if keep else None
            queue.append(res.command)
            command = queue.pop(0)
            raw_reason = res.raw.reason if res.raw is not None else None
            labels = None if res.depth is None else np.asarray(res.depth.labels)
            # the events of this cycle (dropoff detections, false stops) count as new too
            n_events = len(rec.events)
            rec.cycle(
                t,
                state,
                got_frame=frame is not None or hooks.sensor is not None,
                got_depth=res.depth is not None,
                reason=raw_reason,
                pipeline_state=str(res.state),
                safety_events=tuple(getattr(res, "events", ())),
            )
            path[k] = (t, state.x, state.y, state.yaw, state.v, state.omega, state.base_z)
            if recorder is not None:
                recorder.cycle(
                    t,
                    images=frame,
                    result=res,
                    pose=(state.x, state.y, state.yaw),
                    v=state.v,
                    omega=state.omega,
                )
            near = _near(statics, state, robot)
            # physics over [t, t + cycle] with the command of cycle k - latency
            for j in range(robot.substeps):
                ts = t + (j + 1) * dt
                crowd.step(ts, dt, state.x, state.y, state.yaw, robot.radius_m)
                people = crowd.primitives()
                prev = (state.x, state.y)
                _, fell = step_robot(
                    state,
                    command.v,
                    command.omega,
                    dt,
                    robot=robot,
                    solids=near + people,
                    floor_height=world.floor_height,
                )
                rec.substep(ts, dt, prev, state, near, people, fell)
            k_done = k + 1
            new_kinds = (
                {e.kind for e in rec.events[n_events:]}
                - firsts
                - {"doorway_pass", "dropoff_approach", "safety"}
            )
            # ... and the first cycle of each controller reason other than "clear"
            if raw_reason and raw_reason != "clear" and f"reason:{raw_reason}" not in firsts:
                new_kinds.add(f"reason:{raw_reason}")
            if k in snap_at or new_kinds:
                firsts |= new_kinds
                images = render_now() if images is None else images
                snaps.append(
                    Snapshot(
                        t,
                        (float(path[k, 1]), float(path[k, 2]), float(path[k, 3])),
                        _seen(images, frame),
                        labels,
                        str(raw_reason or ""),
                        str(res.state),
                        ", ".join(sorted(k.removeprefix("reason:") for k in new_kinds)),
                        safe_reason=_safe_reason(res, raw_reason),
                    )
                )
            if movie_every and k % movie_every == 0:
                movie.append(
                    {
                        "t": t,
                        "pose": tuple(path[k, 1:4]),
                        "people": crowd_snapshot(crowd),
                        "image": _seen(images, frame, camera=len(images) // 2),
                        "labels": labels,
                        "reason": str(raw_reason or ""),
                        "state": str(res.state),
                    }
                )
            if bar is not None:
                bar.update(1)
            if on_cycle is not None:
                on_cycle(k, t)
            if state.fallen:
                end_reason = "fall"
                break
            if hooks.reached(t + cycle, (state.x, state.y, state.yaw)):
                end_reason = "goal"
                break
    except KeyboardInterrupt:
        if not interruptible:
            raise
        end_reason = "interrupted"  # keep what ran: metrics cover the cycles done
        path = path[:k_done]
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - wall0
    extra: dict[str, Any] = {
        "end_reason": end_reason,
        "sim_speed_x": round(k_done * cycle / wall, 3) if wall else None,
        "render_size_px": [scenario.rig.width_px, scenario.rig.height_px],
        "frames_model": FRAMES_MODEL,
        # a baseline sensor renders only the frames the report keeps: no frames to hash
        "frames_sha256": digest.hexdigest() if hooks.sensor is None else None,
    }
    extra.update(injector.summary())
    extra.update(hooks.metrics((state.x, state.y, state.yaw)))
    metrics = rec.result(wall_time_s=wall, extra=extra)
    return SimResult(
        scenario=scenario,
        seed=int(seed),
        metrics=metrics,
        events=list(rec.events),
        path=path[:k_done],
        snapshots=snaps,
        movie=movie,
        frames_sha256=digest.hexdigest() if hooks.sensor is None else None,
        final_pose=(float(state.x), float(state.y), float(state.yaw)),
        final_people=crowd_snapshot(crowd),
    )


_NEAR_M = 1.5  # statics farther than this from the body cannot be reached within a cycle


def _near(statics: list[Any], state: RobotState, robot: Any) -> list[Any]:
    """The static primitives within :data:`_NEAR_M` of the body (collisions, clearance).

    When none of those overlaps the body's height range (only the floor is near), also the
    ones that do and are nearest (all within one cycle's travel, twice, of the nearest), so
    that ``min_clearance_m`` stays exact. They are too far to touch within the cycle.
    """
    r = robot.radius_m
    x, y = state.x, state.y
    lo, hi = state.base_z + robot.step_tolerance_m, state.base_z + robot.body_height_m
    near: list[Any] = []
    body: list[tuple[float, Any]] = []
    reached = False
    for p in statics:
        d = p.distance_xy(x, y)
        overlaps = p.z1 > lo and p.z0 < hi
        if d - r < _NEAR_M:
            near.append(p)
            reached = reached or overlaps
        elif overlaps:
            body.append((d, p))
    if reached or not body:
        return near
    nearest = min(d for d, _ in body)
    reach = 2 * robot.max_speed_m_s * robot.cycle_s + 1e-6
    return near + [p for d, p in body if d <= nearest + reach]


def _safe_reason(res: Any, raw_reason: str | None) -> str:
    """The safe command's reason when the safety layer replaced the controller's."""
    command = getattr(res, "command", None)
    reason = str(getattr(command, "reason", "") or "")
    return "" if reason == str(raw_reason or "") else reason


def _seen(images: Any, frame: Any, camera: int | None = None) -> NDArray[np.uint8]:
    """A copy of what the pipeline saw (the stack after an injected fault; the clean render
    when no stack was delivered), as 8-bit images for the report; one camera's only, with
    ``camera``."""
    shown = np.asarray(images if frame is None else frame)
    if camera is not None:
        shown = shown[camera]
    if shown.dtype != np.uint8:  # a float stack (fault injection)
        return np.clip(np.rint(shown), 0, 255).astype(np.uint8)
    return np.array(shown, copy=True)


def crowd_snapshot(crowd: Crowd) -> list[Any]:
    """The people's primitives now (for drawing)."""
    return crowd.primitives()
