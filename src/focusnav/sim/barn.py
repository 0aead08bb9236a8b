"""BARN (Perille et al., SSRR 2020): loader, world builder, protocol and scoring.

Files of a BARN dataset directory (DESIGN §9): ``grid_files/grid_i.npy`` (int64 30x30,
1 = obstacle; rows 0 and 29 are the side walls), ``path_files/path_i.npy`` (int64
``(n, 2)`` (row, col) cells of a reference path from column 0 to column 29),
``metrics_files/metrics_i.npy`` (5 difficulty metrics) and ``ordered_sim_trials.csv``
(line ``i``: 10 traversal times of a reference planner in world ``i``).

Coordinates (the BARN challenge's own ``path_coord_to_gazebo_coord``): cell ``(row, col)``
has its centre at

    x = 0.15 row - 4.575,    y = 0.15 col + 5.075      (m, world frame)

so the rows are lateral (rows 0 and 29 are walls at x = -4.575 and -0.225 m) and the
columns run along the direction of travel (+y, yaw = pi/2): the field spans
y = 5.075 ... 9.425 m. The robot starts at (-2.25, 3) m facing +y, 2 m before the field;
the goal is 10 m ahead at (-2.25, 13) m, 3.6 m past it. The tests check this convention
against the path files: every path cell is free, consecutive cells are 8-neighbours, the
path runs from column 0 to column 29, and its ends connect to the start and the goal
through free space.

Protocol. Success = the robot's centre within 1 m of the goal, without a collision,
inside the time limit. BARN's limit is 100 s for a Jackal (2 m/s); our Nomad 150 is
limited to 0.3048 m/s, so the limit is scaled by the speed ratio:
``100 s x 2 / 0.3048 = 656 s`` (:func:`time_limit_s`). A collision ends the run.

Score (the challenge's): ``success x OT / clip(AT, 2 OT, 8 OT)`` with ``OT = L / 2 m/s``,
``L`` the length of start -> reference path cells -> goal and ``AT`` the time taken. With
our slow robot ``AT >= L / 0.3048 = 6.6 OT``, so we also report the score with time
normalised by our own maximum speed: ``AT_norm = AT x v_max / 2 m/s``, scored by the same
formula (``score_normalised``).
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from focusnav._util import ConfigError, InputError, is_real
from focusnav.control._command import Command
from focusnav.rig import Rig
from focusnav.sim.primitives import Material
from focusnav.sim.robot import Nomad150, RobotState, step_robot
from focusnav.sim.world import World, WorldBuilder

__all__ = [
    "BARN_SPEED_M_S",
    "BARN_TIME_LIMIT_S",
    "CELL_M",
    "CYLINDER_HEIGHT_M",
    "CYLINDER_RADIUS_M",
    "FLOOR_MARGIN_M",
    "GOAL",
    "N_WORLDS",
    "START",
    "SUCCESS_RADIUS_M",
    "BarnWorld",
    "available_worlds",
    "build_world",
    "cell_to_world",
    "challenge_score",
    "load_world",
    "parse_worlds",
    "path_length_m",
    "run_barn",
    "run_world",
    "summary",
    "time_limit_s",
    "world_to_cell",
]

#: BARN's worlds are numbered 0-299.
N_WORLDS = 300
CELL_M = 0.15
CYLINDER_RADIUS_M = 0.075
CYLINDER_HEIGHT_M = 1.0
GRID_SHAPE = (30, 30)
#: Start pose (x, y, yaw): facing +y.
START = (-2.25, 3.0, math.pi / 2)
#: Goal, 10 m ahead of the start.
GOAL = (-2.25, 13.0)
SUCCESS_RADIUS_M = 1.0
#: How far the floor runs past the field, the start and the goal on every side (m).
#: BARN's Gazebo ground plane has no edge; a floor that ended 1.5 m behind the start let
#: a robot that wandered out of the field's open end fall off the simulated world.
FLOOR_MARGIN_M = 25.0
#: The reference robot's speed (Jackal, 2 m/s) and BARN's time limit for it.
BARN_SPEED_M_S = 2.0
BARN_TIME_LIMIT_S = 100.0
_X0 = -CYLINDER_RADIUS_M - GRID_SHAPE[0] * CELL_M  # -4.575
_Y0 = CYLINDER_RADIUS_M + 5.0  # 5.075


def cell_to_world(row: Any, col: Any) -> tuple[Any, Any]:
    """Centre of grid cell ``(row, col)`` in the world frame, m (arrays broadcast)."""
    return np.asarray(row) * CELL_M + _X0, np.asarray(col) * CELL_M + _Y0


def world_to_cell(x: Any, y: Any) -> tuple[Any, Any]:
    """Nearest grid cell ``(row, col)`` of a world point (may lie outside 0..29)."""
    r = np.rint((np.asarray(x) - _X0) / CELL_M).astype(np.int64)
    c = np.rint((np.asarray(y) - _Y0) / CELL_M).astype(np.int64)
    return r, c


def time_limit_s(max_speed_m_s: float) -> float:
    """BARN's 100 s limit scaled to a robot of ``max_speed_m_s``: ``100 x 2 / v_max``.

    >>> round(time_limit_s(0.3048), 1)
    656.2
    """
    if not (is_real(max_speed_m_s) and math.isfinite(max_speed_m_s) and max_speed_m_s > 0):
        raise ConfigError(f"max_speed_m_s: expected a positive speed, got {max_speed_m_s!r}")
    return BARN_TIME_LIMIT_S * BARN_SPEED_M_S / max_speed_m_s


def challenge_score(success: bool, actual_time_s: float, optimal_time_s: float) -> float:
    """BARN's score ``success x OT / clip(AT, 2 OT, 8 OT)`` (0 for a failure).

    >>> challenge_score(True, 10.0, 2.0), challenge_score(True, 100.0, 2.0)
    (0.2, 0.125)
    >>> challenge_score(True, 1.0, 2.0), challenge_score(False, 5.0, 2.0)
    (0.5, 0.0)
    """
    if not isinstance(success, bool | np.bool_):  # "no" is truthy: not a success
        raise InputError(f"success: expected True or False, got {success!r}")
    if not (is_real(optimal_time_s) and math.isfinite(optimal_time_s) and optimal_time_s > 0):
        raise InputError(f"optimal_time_s: expected a positive time, got {optimal_time_s!r}")
    if not success:
        return 0.0
    if not (is_real(actual_time_s) and math.isfinite(actual_time_s) and actual_time_s >= 0):
        raise InputError(f"actual_time_s: expected a time >= 0, got {actual_time_s!r}")
    at = min(max(actual_time_s, 2.0 * optimal_time_s), 8.0 * optimal_time_s)
    return float(optimal_time_s / at)


@dataclass(frozen=True)
class BarnWorld:
    """One BARN world.

    Attributes
    ----------
    index : int
    grid : (30, 30) int64 ndarray
        1 = obstacle cell.
    path : (n, 2) int64 ndarray
        Reference path cells (row, col).
    metrics : (5,) ndarray or None
        Difficulty metrics (None when the file is absent).
    trial_times_s : (10,) ndarray or None
        The reference planner's traversal times (None when absent).
    """

    index: int
    grid: NDArray[np.int64]
    path: NDArray[np.int64]
    metrics: NDArray[np.float64] | None = None
    trial_times_s: NDArray[np.float64] | None = None

    def obstacle_centres(self) -> NDArray[np.float64]:
        """World (x, y) of every occupied cell's cylinder, (k, 2) m."""
        r, c = np.nonzero(self.grid)
        x, y = cell_to_world(r, c)
        return np.stack([x, y], axis=1).astype(np.float64)

    def path_world(self) -> NDArray[np.float64]:
        """The reference path in the world frame, (n, 2) m."""
        x, y = cell_to_world(self.path[:, 0], self.path[:, 1])
        return np.stack([x, y], axis=1).astype(np.float64)

    @property
    def path_length_m(self) -> float:
        """Length of start -> reference path -> goal (BARN's ``path_length``), m."""
        return path_length_m(self.path_world())

    @property
    def optimal_time_s(self) -> float:
        """BARN's ``OT``: path length at 2 m/s."""
        return self.path_length_m / BARN_SPEED_M_S


def path_length_m(path_xy: NDArray[np.float64]) -> float:
    """Length of the polyline start -> ``path_xy`` -> goal, m."""
    pts = np.vstack([np.array(START[:2]), np.asarray(path_xy, dtype=np.float64), np.array(GOAL)])
    return float(np.hypot(*np.diff(pts, axis=0).T).sum())


def _load_npy(path: Path, what: str) -> NDArray[Any]:
    if not path.is_file():
        raise InputError(f"{what}: no such file {str(path)!r}")
    try:
        with path.open("rb") as f:
            magic = f.read(6)
    except OSError as exc:
        raise InputError(f"{what}: cannot read {str(path)!r}: {exc}") from None
    if magic != b"\x93NUMPY":  # np.load would try it as a pickle, and say so
        what_is = "an empty file" if not magic else "not a NumPy .npy file"
        raise InputError(f"{what}: {str(path)!r} is {what_is}")
    try:
        return np.asarray(np.load(path, allow_pickle=False))
    except (OSError, ValueError, EOFError) as exc:
        raise InputError(f"{what}: cannot read {str(path)!r}: {exc}") from None


def _trial_times(dataset: Path, index: int) -> NDArray[np.float64] | None:
    f = dataset / "ordered_sim_trials.csv"
    if not f.is_file():
        return None
    with f.open(newline="") as fh:
        for i, row in enumerate(csv.reader(fh)):
            if i == index:
                try:
                    return np.array([float(v) for v in row if v.strip()])
                except ValueError:
                    raise InputError(f"{str(f)!r} line {i + 1}: expected numbers") from None
    return None


def _dataset_dir(dataset: str | Path) -> Path:
    root = Path(dataset)
    if root.exists() and not root.is_dir():
        raise InputError(f"dataset: {str(root)!r} is not a directory (expected BARN's "
                         "dataset directory, with grid_files/ and path_files/)")  # fmt: skip
    return root


def check_seed(seed: Any, what: str = "seed") -> int:
    """A seed: an integer >= 0 (NumPy's generators take no negative seeds)."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ConfigError(f"{what}: expected an integer >= 0, got {seed!r}")
    return int(seed)


def load_world(dataset: str | Path, index: int) -> BarnWorld:
    """Load world ``index`` of a BARN dataset directory, validating its files.

    Raises
    ------
    InputError
        Missing or malformed files (the message names the file and what was expected).
    """
    root = _dataset_dir(dataset)
    if not root.is_dir():
        raise InputError(f"dataset: no such directory {str(root)!r}")
    gpath = root / "grid_files" / f"grid_{index}.npy"
    grid = _load_npy(gpath, "BARN grid")
    if grid.shape != GRID_SHAPE or not np.issubdtype(grid.dtype, np.integer):
        raise InputError(
            f"BARN grid {str(gpath)!r}: expected a 30x30 integer array, got "
            f"{grid.dtype} {grid.shape}"
        )
    if not np.isin(grid, (0, 1)).all():
        raise InputError(f"BARN grid {str(gpath)!r}: expected only 0 and 1")
    ppath = root / "path_files" / f"path_{index}.npy"
    path = _load_npy(ppath, "BARN path")
    if path.ndim != 2 or path.shape[1] != 2 or not np.issubdtype(path.dtype, np.integer):
        raise InputError(
            f"BARN path {str(ppath)!r}: expected an (n, 2) integer array, got "
            f"{path.dtype} {path.shape}"
        )
    if path.size and (path.min() < 0 or path.max() >= GRID_SHAPE[0]):
        raise InputError(f"BARN path {str(ppath)!r}: cells outside the 30x30 grid")
    mpath = root / "metrics_files" / f"metrics_{index}.npy"
    metrics = _load_npy(mpath, "BARN metrics").astype(np.float64) if mpath.is_file() else None
    return BarnWorld(
        index=int(index),
        grid=grid.astype(np.int64),
        path=path.astype(np.int64),
        metrics=metrics,
        trial_times_s=_trial_times(root, index),
    )


def available_worlds(dataset: str | Path) -> list[int]:
    """Indices of the worlds whose grid file exists in ``dataset``, sorted."""
    root = _dataset_dir(dataset)
    if not (root / "grid_files").is_dir():
        raise InputError(f"dataset: {str(root)!r} has no grid_files/ directory")
    out = []
    for f in (root / "grid_files").glob("grid_*.npy"):
        m = re.fullmatch(r"grid_(\d+)\.npy", f.name)
        if m:
            out.append(int(m.group(1)))
    return sorted(out)


def parse_worlds(spec: str) -> list[int]:
    """``"0-299"``, ``"0,3,7"`` or ``"0-9,20"`` -> sorted unique indices.

    >>> parse_worlds("3,0-2,7")
    [0, 1, 2, 3, 7]
    """
    out: set[int] = set()
    for part in str(spec).split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)(?:\s*-\s*(\d+))?", part)
        if not m:
            raise InputError(
                f"--worlds: expected indices like '0-299' or '0,3,7', got {spec!r} "
                f"(bad part {part!r})"
            )
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) is not None else lo
        if hi < lo:
            raise InputError(f"--worlds: range {part!r} runs backwards")
        if hi >= N_WORLDS:
            raise InputError(
                f"--worlds: BARN's worlds are 0-{N_WORLDS - 1}, got {part!r} (in {spec!r})"
            )
        out.update(range(lo, hi + 1))
    return sorted(out)


def build_world(
    world: BarnWorld,
    *,
    floor: Material | str = "carpet",
    obstacle: Material | str = "wall_rich",
) -> World:
    """The simulator world of a BARN grid.

    Every occupied cell becomes a textured cylinder (radius 0.075 m, height 1 m) at its
    cell centre, on a textured floor covering the field, the start and the goal with
    :data:`FLOOR_MARGIN_M` to spare (BARN's ground plane has no edge, so leaving the field
    is not a fall). Nothing else is added: BARN's field is open at both ends and bounded
    by the two wall rows of the grid itself. The world's bounds (the top-down plot) keep
    1.5 m around the field, the start and the goal.
    """
    x0, y0 = cell_to_world(0, 0)
    x1, y1 = cell_to_world(GRID_SHAPE[0] - 1, GRID_SHAPE[1] - 1)
    bounds = (
        float(min(x0, START[0])) - 1.5,
        float(min(y0, START[1])) - 1.5,
        float(max(x1, START[0])) + 1.5,
        float(max(y1, GOAL[1])) + 1.5,
    )
    b = WorldBuilder(bounds=bounds, start=START, name=f"barn-{world.index}")
    m = FLOOR_MARGIN_M
    ground = (bounds[0] - m, bounds[1] - m, bounds[2] + m, bounds[3] + m)
    b.floor(ground, z=0.0, material=floor, name="floor")
    for k, (x, y) in enumerate(world.obstacle_centres()):
        b.cylinder(
            float(x),
            float(y),
            radius=CYLINDER_RADIUS_M,
            height=CYLINDER_HEIGHT_M,
            material=obstacle,
            name=f"cell-{k}",
        )
    return b.build()


def run_world(
    world: BarnWorld,
    *,
    sensor: str = "dff",
    seed: int = 0,
    rig: Rig | None = None,
    robot: Nomad150 | None = None,
    time_limit: float | None = None,
    goal_options: dict[str, Any] | None = None,
    sensor_options: dict[str, Any] | None = None,
    record: bool = False,
    on_step: Callable[[], None] | None = None,
) -> dict[str, Any]:
    """Run the BARN protocol in one world with the goal-seeking controller.

    Parameters
    ----------
    world : BarnWorld
    sensor : {"dff", "ideal", "sonar"}
        What the controller reads (see :mod:`focusnav.sim.sensors`).
    seed : int
        Seeds the sensor noise and the escape manoeuvres (same seed, same run).
    rig, robot
        Defaults: the paper's rig and the Nomad 150.
    time_limit : float, s, optional
        Default :func:`time_limit_s` of the robot's top speed (656 s).
    goal_options : dict
        Options of :class:`focusnav.control.goal.GoalSeekingController`.
    sensor_options : dict
        Options of the sensor (e.g. ``samples`` for ``ideal``, ``renderer`` for ``dff``).
    record : bool
        Keep the trajectory (``"trajectory"``: list of ``[t, x, y, yaw]``).
    on_step : callable, optional
        Called once per control cycle (progress bars).

    Returns
    -------
    dict
        ``world``, ``status`` (``success``, ``collision``, ``fall``, ``timeout``),
        ``success``, ``time_s``, ``score``, ``score_normalised``, ``path_length_m``,
        ``optimal_time_s``, ``time_limit_s``, ``distance_m``, ``mean_speed_m_s``,
        ``final_distance_m``, ``escapes``, ``reference_time_s``, ``sensor``, ``seed``.
    """
    from focusnav.control._paper import PaperController
    from focusnav.control.goal import GoalSeekingController
    from focusnav.sim.sensors import make_sensor

    check_seed(seed)
    if not isinstance(world, BarnWorld):
        raise ConfigError(f"world: expected a BarnWorld (load_world), got {world!r}")
    rig = rig if rig is not None else Rig()
    robot = robot if robot is not None else Nomad150()
    if not isinstance(rig, Rig):
        raise ConfigError(f"rig: expected a focusnav.Rig, got {rig!r}")
    if not isinstance(robot, Nomad150):
        raise ConfigError(f"robot: expected a focusnav.sim.Nomad150, got {robot!r}")
    if time_limit is not None and not (is_real(time_limit) and math.isfinite(time_limit)):
        raise ConfigError(f"time_limit: expected a positive number of seconds, got {time_limit!r}")
    limit = time_limit_s(robot.max_speed_m_s) if time_limit is None else float(time_limit)
    if not limit > 0:
        raise ConfigError(f"time_limit: expected a positive number of seconds, got {time_limit!r}")
    for name, opts in (("goal_options", goal_options), ("sensor_options", sensor_options)):
        if opts is not None and not isinstance(opts, Mapping):
            raise ConfigError(f"{name}: expected a dict of options, got {opts!r}")
    w = build_world(world)
    scene = w.scene()
    prims = w.primitives
    try:
        sens = make_sensor(sensor, rig=rig, **(sensor_options or {}))
    except TypeError as exc:  # an option the sensor does not take
        raise ConfigError(f"sensor_options: {exc}") from None
    root = np.random.default_rng(seed)
    sensor_rng, ctl_rng = root.spawn(2)
    try:
        ctl = GoalSeekingController(
            GOAL,
            controller=PaperController(period_s=robot.cycle_s, n_labels=max(rig.n_cameras, 3)),
            rng=ctl_rng,
            dt=robot.cycle_s,
            **(goal_options or {}),
        )
    except TypeError as exc:  # an option the goal controller does not take
        raise ConfigError(f"goal_options: {exc}") from None
    state = RobotState(*START)
    pending = [Command(0.0, 0.0, "start")] * robot.latency_cycles
    dt = robot.cycle_s
    sub = dt / robot.substeps
    reach = robot.radius_m + robot.max_speed_m_s * dt + 0.05
    t, distance, status = 0.0, 0.0, "timeout"
    trajectory: list[list[float]] = []
    n_cycles = math.ceil(limit / dt - 1e-9)
    for _ in range(n_cycles):
        pose = (state.x, state.y, state.yaw)
        if record:
            trajectory.append([t, state.x, state.y, state.yaw])
        obs = sens.observe(scene, pose, rng=sensor_rng, base_z=state.base_z)
        pending.append(ctl.step(obs.labels, pose))
        cmd = pending.pop(0)
        near = [p for p in prims if p.distance_xy(state.x, state.y) <= reach]
        for _s in range(robot.substeps):
            x0, y0 = state.x, state.y
            blockers, fell = step_robot(
                state, cmd.v, cmd.omega, sub, robot=robot, solids=near, floor_height=w.floor_height
            )
            distance += math.hypot(state.x - x0, state.y - y0)
            if blockers:
                status = "collision"
            elif fell:
                status = "fall"
            if status != "timeout":
                break
        t += dt
        if on_step is not None:
            on_step()
        if status != "timeout":
            break
        if math.hypot(GOAL[0] - state.x, GOAL[1] - state.y) <= SUCCESS_RADIUS_M:
            status = "success"
            break
    success = status == "success"
    ot = world.optimal_time_s
    t_norm = t * robot.max_speed_m_s / BARN_SPEED_M_S
    ref = world.trial_times_s
    out: dict[str, Any] = {
        "world": world.index,
        "sensor": sensor,
        "seed": int(seed),
        "status": status,
        "success": success,
        "time_s": t,
        "time_normalised_s": t_norm,
        "score": challenge_score(success, t, ot),
        "score_normalised": challenge_score(success, t_norm, ot),
        "path_length_m": world.path_length_m,
        "optimal_time_s": ot,
        "time_limit_s": limit,
        "distance_m": distance,
        "mean_speed_m_s": distance / t if t > 0 else 0.0,
        "final_distance_m": math.hypot(GOAL[0] - state.x, GOAL[1] - state.y),
        "escapes": ctl.escapes,
        "reference_time_s": None if ref is None or not len(ref) else float(np.median(ref)),
    }
    if record:
        trajectory.append([t, state.x, state.y, state.yaw])
        out["trajectory"] = trajectory
    return out


def summary(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The overall rates of several worlds' results.

    Parameters
    ----------
    rows : sequence of dict
        Per-world results as :func:`run_world` returns them, or the loaded
        ``worlds/world_<i>.json`` files that ``focusnav barn --out`` writes (``{"settings",
        "result"}``: their ``result`` is used), e.g. from several runs over disjoint world
        ranges.

    Returns
    -------
    dict
        ``n_worlds``, ``success_rate``, ``collision_rate``, ``timeout_rate``,
        ``fall_rate``, ``mean_score``, ``mean_score_normalised``, ``mean_time_s`` (all
        0.0 for no rows).
    """
    unwrapped = []
    for i, r in enumerate(rows):
        if isinstance(r, Mapping) and "status" not in r and isinstance(r.get("result"), Mapping):
            r = r["result"]  # a saved worlds/world_<i>.json
        if not isinstance(r, Mapping) or "status" not in r:
            raise InputError(
                f"summary: rows[{i}]: expected a world's result (with 'status') or a saved "
                f"worlds/world_<i>.json object, got {type(r).__name__}"
                + (f" with keys {sorted(r)[:6]}" if isinstance(r, Mapping) else "")
            )
        missing = [k for k in ("score", "score_normalised", "time_s") if k not in r]
        if missing:
            raise InputError(f"summary: rows[{i}]: a world's result lacks {missing}")
        unwrapped.append(r)
    rows = unwrapped
    n = len(rows)

    def rate(key: str) -> float:
        return float(sum(1 for r in rows if r["status"] == key) / n) if n else 0.0

    def mean(key: str) -> float:
        return float(np.mean([r[key] for r in rows])) if n else 0.0

    return {
        "n_worlds": n,
        "success_rate": rate("success"),
        "collision_rate": rate("collision"),
        "timeout_rate": rate("timeout"),
        "fall_rate": rate("fall"),
        "mean_score": mean("score"),
        "mean_score_normalised": mean("score_normalised"),
        "mean_time_s": mean("time_s"),
    }


def run_barn(
    dataset: str | Path,
    worlds: Sequence[int],
    *,
    sensor: str = "dff",
    seed: int = 0,
    progress: Callable[[int], None] | None = None,
    **options: Any,
) -> dict[str, Any]:
    """Run :func:`run_world` over several worlds and summarise.

    Returns
    -------
    dict
        ``success_rate``, ``collision_rate``, ``timeout_rate``, ``fall_rate``,
        ``mean_score``, ``mean_score_normalised``, ``mean_time_s``, ``n_worlds``,
        ``sensor``, ``seed`` and ``worlds`` (the per-world dicts).
    """
    if isinstance(worlds, str | bytes) or not isinstance(worlds, Sequence | range):
        raise ConfigError(
            f"worlds: expected a list of world indices such as range(10) (parse_worlds('0-9') "
            f"reads the command line's form), got {worlds!r}"
        )
    rows = []
    for k, i in enumerate(worlds):
        i = check_seed(i, f"worlds[{k}]")  # a world index: an integer >= 0
        rows.append(run_world(load_world(dataset, i), sensor=sensor, seed=seed + i, **options))
        if progress is not None:
            progress(i)
    out = summary(rows)
    out.update({"sensor": sensor, "seed": int(seed), "worlds": rows})
    return out
