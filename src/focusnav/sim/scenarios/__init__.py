"""Shipped scenarios (one per experiment of the paper) and the scenario file format.

A scenario is one TOML file::

    name = "doorway"
    description = "One line for `focusnav scenarios`."
    duration_s = 120.0          # default run length

    [rig]                       # any focusnav.Rig field (short aliases: height, pitch, ...)
    height_m = 0.82
    [robot]                     # any focusnav.sim.Nomad150 field
    max_speed_m_s = 0.3048
    [sensor]                    # any focusnav.sim.sensor.SensorModel field
    [safety]                    # any focusnav.safety.SafetyConfig field
    [controller]                # options of focusnav.PaperController (CONTROLLER_OPTIONS)
    steer = "each-cycle"
    [render]                    # options of focusnav.sim.render.Renderer (RENDER_OPTIONS)
    fill_occlusion = "summed"
    [world]                     # see focusnav.sim.world.world_from_dict
    bounds = [-1, -3, 9, 3]
    [[world.floors]]
    rect = [-1, -3, 9, 3]

Overrides (``focusnav sim --set KEY=VALUE``) are applied to the parsed file before it is
validated, so ``rig.height=0.70``, ``world.illuminance=0.5`` and
``world.obstacles[2].radius=0.3`` all work, and unknown keys get a did-you-mean.
``controller.steer=each-cycle`` sets an option of the paper's controller (its period and
label count follow ``robot.cycle_s`` and the rig's cameras). ``render.fill_occlusion=over``
renders with the disocclusion fill the simulator had before the "summed" one became the
default.
"""

from __future__ import annotations

import json
import math
import os
import re
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any

from focusnav._util import ConfigError, did_you_mean
from focusnav.rig import Rig
from focusnav.sim.robot import Nomad150
from focusnav.sim.scenarios._yaml import read_yaml
from focusnav.sim.world import World, world_from_dict

__all__ = [
    "CONTROLLER_OPTIONS",
    "DEFAULT_SCENARIO",
    "MAX_DURATION_S",
    "RENDER_OPTIONS",
    "Scenario",
    "apply_overrides",
    "check_duration",
    "check_scenario",
    "check_start",
    "controller_kwargs",
    "list_scenarios",
    "load_scenario",
    "parse_value",
    "scenario_from_dict",
]

#: What ``focusnav sim`` runs without arguments.
DEFAULT_SCENARIO = "empty-floor"

#: The options of :class:`focusnav.PaperController` a scenario's ``[controller]`` table (or
#: ``--set controller.KEY=VALUE``) may set. ``period_s`` and ``n_labels`` are not among
#: them: the simulator takes them from ``robot.cycle_s`` and the rig's camera count.
CONTROLLER_OPTIONS = (
    "rotation",
    "tie",
    "unknown",
    "invalid",
    "corridor",
    "during_turn",
    "steer",
    "dropoff_far_cells",
)

#: The options of :class:`focusnav.sim.render.Renderer` a scenario's ``[render]`` table (or
#: ``--set render.KEY=VALUE``) may set: the ones that change the images (not ``threads``,
#: ``backend`` or ``reuse_static``, which only change how fast they are made).
RENDER_OPTIONS = ("fill_occlusion", "step_px", "base_sigma_px", "fill", "margin_px")

_SUFFIXES = ("_m", "_deg", "_px", "_m_s", "_rad_s", "_m_s2", "_rad_s2", "_s", "_dn")


@dataclass(frozen=True)
class Scenario:
    """A world, the robot and the rig that drives through it.

    Parameters
    ----------
    name, description : str
    world : World
    rig : focusnav.Rig
    robot : Nomad150
    sensor : dict
        Keyword arguments of ``focusnav.sim.sensor.SensorModel``.
    duration_s : float, s
        Default run length.
    source : str
        Where it was loaded from.
    safety : dict
        Settings of ``focusnav.safety.SafetyConfig`` over the simulator's defaults.
    faults : tuple
        Fault specs (``focusnav.sim.faults``) injected into the camera frames.
    controller : dict
        Options of ``focusnav.PaperController`` (:data:`CONTROLLER_OPTIONS`).
    render : dict
        Options of ``focusnav.sim.render.Renderer`` (:data:`RENDER_OPTIONS`) over its
        defaults.
    """

    name: str
    description: str
    world: World
    rig: Rig
    robot: Nomad150
    sensor: dict[str, Any] = field(default_factory=dict)
    duration_s: float = 180.0
    source: str = ""
    safety: dict[str, Any] = field(default_factory=dict)
    faults: tuple[Any, ...] = ()
    controller: dict[str, Any] = field(default_factory=dict)
    render: dict[str, Any] = field(default_factory=dict)


def _scenario_dir() -> Path:
    return Path(str(resources.files("focusnav.sim.scenarios")))


def list_scenarios() -> list[dict[str, str]]:
    """The shipped scenarios as ``[{"name": ..., "description": ...}]``, sorted by name."""
    out = []
    for p in sorted(_scenario_dir().glob("*.toml")):
        with p.open("rb") as fh:
            data = tomllib.load(fh)
        out.append(
            {"name": str(data.get("name", p.stem)), "description": str(data.get("description", ""))}
        )
    return out


def _resolve(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    shipped = {q.stem: q for q in _scenario_dir().glob("*.toml")}
    if p.is_dir() and str(name_or_path) in shipped:
        # a bare shipped name is the shipped scenario, even beside a folder of that name
        # (say, the report of `focusnav sim doorway --out doorway`)
        return shipped[str(name_or_path)]
    if p.suffix.lower() in (".toml", *_YAML) or p.exists():
        if not p.exists():
            raise ConfigError(f"scenario file {str(p)!r} does not exist")
        if not p.is_file():
            what = "a directory" if p.is_dir() else "not a regular file"
            raise ConfigError(f"scenario file {str(p)!r} is {what}; expected a .toml or .yaml file")
        return p
    if str(name_or_path) not in shipped:
        raise ConfigError(
            f"unknown scenario {str(name_or_path)!r}{did_you_mean(str(name_or_path), shipped)} "
            f"(shipped: {', '.join(sorted(shipped))}; or give a path to a .toml or .yaml file)"
        )
    return shipped[str(name_or_path)]


def load_scenario(
    name_or_path: str | Path,
    *,
    overrides: Mapping[str, Any] | None = None,
    what: str = "overrides",
) -> Scenario:
    """Load a shipped scenario by name, or a scenario TOML file by path.

    Parameters
    ----------
    name_or_path : str or Path
        ``"empty-floor"``, ``"memorial-court"``, ... (see :func:`list_scenarios`) or a file.
    overrides : mapping of str to value, optional
        Dotted key paths to set before validation (see :func:`apply_overrides`).
    what : str
        What to call the overrides in errors: ``"--set"`` on the command line (an error
        then reads ``--set rig.height=9 (on doorway.toml): ...``).

    Raises
    ------
    ConfigError
        Unknown scenario (with did-you-mean), TOML syntax errors (with line and column),
        invalid values or unknown keys (naming the file and key path).
    """
    if not isinstance(name_or_path, str | os.PathLike):
        raise ConfigError(
            f"scenario: expected a scenario name or a scenario file's path, got {name_or_path!r}"
        )
    p = _resolve(name_or_path)
    base = _read_toml(p)
    source = str(p) if p.parent != _scenario_dir() else p.name
    if not overrides:
        return scenario_from_dict(base, source=source)
    data = apply_overrides(base, overrides, source=what)
    try:
        return scenario_from_dict(data, source=source)
    except ConfigError as exc:
        raise _blame_override(exc, base, overrides, source, what) from None


def _setting(key: str, value: Any, what: str = "--set") -> str:
    """``--set KEY=VALUE`` as the user would have typed it (the value in TOML); an override
    given in Python as ``overrides KEY=VALUE``."""

    def toml(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list | tuple):
            return "[" + ",".join(toml(x) for x in v) + "]"
        return str(v)

    return f"{what} {key}={toml(value)}"


def _blame_override(
    exc: ConfigError,
    base: dict[str, Any],
    overrides: Mapping[str, Any],
    source: str,
    what: str = "--set",
) -> ConfigError:
    """The error of a scenario with overrides, blamed on the first override that causes it
    (the file itself when it fails without them)."""
    msg = str(exc).removeprefix(f"{source}: ")
    try:
        scenario_from_dict(base, source=source)
    except ConfigError:
        return exc  # the file is bad by itself
    items = list(overrides.items())
    for n in range(1, len(items) + 1):
        try:
            scenario_from_dict(apply_overrides(base, dict(items[:n])), source=source)
        except ConfigError:
            key, value = items[n - 1]
            return ConfigError(f"{_setting(key, value, what)} (on {source}): {msg}")
    joined = ", ".join(_setting(k, v, what) for k, v in items)
    return ConfigError(f"{joined} (on {source}): {msg}")


#: Hostile-input limits of scenario/world files, checked before parsing.
MAX_FILE_BYTES = 8 * 1024 * 1024
MAX_NESTING = 32


_YAML = (".yaml", ".yml")


def _read_toml(p: Path) -> dict[str, Any]:
    """Parse a scenario file (TOML, or YAML for a .yaml/.yml name) after checking its size and
    bracket nesting (a deeply nested or huge file is rejected before the parser allocates or
    recurses)."""
    try:
        size = p.stat().st_size
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {exc.strerror or exc}") from None
    if size > MAX_FILE_BYTES:
        raise ConfigError(f"{p}: {size} bytes is larger than the {MAX_FILE_BYTES}-byte limit")
    raw = p.read_bytes()
    depth = deepest = 0
    quote: int | None = None
    for ch in raw:
        if quote is not None:
            if ch == quote or ch == 10:  # end of a (single-line) string
                quote = None
        elif ch in (34, 39):  # " or '
            quote = ch
        elif ch in (91, 123):  # [ {
            depth += 1
            deepest = max(deepest, depth)
            if deepest > MAX_NESTING:
                raise ConfigError(f"{p}: nested deeper than {MAX_NESTING} levels of [ or {{")
        elif ch in (93, 125):  # ] }
            depth = max(depth - 1, 0)
        elif ch == 35:  # a comment: skip to the end of the line
            quote = 10
    if not raw.strip():
        raise ConfigError(f"{p}: the file is empty (expected a scenario: name, [world], ...)")
    try:
        text = raw.decode("utf-8-sig")  # a byte-order mark is harmless
        data = read_yaml(p, text) if p.suffix.lower() in _YAML else tomllib.loads(text)
        _check_big_ints(data, f"{p}: ")
        return data
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{p}: nested too deeply") from None


#: Largest integer a file or --set may hold: every count, size and seed of a scenario is far
#: smaller, and a float (which most values become) holds integers exactly up to 2**53.
_MAX_INT = 2**53


def _check_big_ints(value: Any, pre: str, path: str = "") -> None:
    """Refuse integers beyond :data:`_MAX_INT` anywhere in parsed data, naming the key."""
    if isinstance(value, dict):
        for k, v in value.items():
            _check_big_ints(v, pre, f"{path}.{k}" if path else str(k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _check_big_ints(v, pre, f"{path}[{i}]")
    elif isinstance(value, int) and not isinstance(value, bool) and abs(value) > _MAX_INT:
        d = int(abs(value).bit_length() * math.log10(2))  # str() of it may be refused
        digits = d + 1 if abs(value) >= 10**d else d
        raise ConfigError(
            f"{pre}{path or 'value'}: an integer of {digits} digits is out of range (at most "
            f"2**53 = {_MAX_INT} in size)"
        )


def parse_value(text: str) -> Any:
    """A ``--set`` value: a TOML value (``0.7``, ``true``, ``[0.4, 1, 2]``), a bare comma
    list of TOML values (``0.4,1,2`` is ``[0.4, 1, 2]``) or a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        pass
    if "," in text and "\n" not in text:
        try:
            return tomllib.loads(f"v = [{text}]")["v"]
        except tomllib.TOMLDecodeError:
            pass
    return text


#: Short names that would match two fields but have one documented meaning:
#: ``rig.height`` is the mount height (``height_m``, as in the README's examples); the image
#: height is ``rig.height_px``.
_PREFERRED = {("rig", "height"): "height_m"}

_INDEX = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\[(\d+)\]$")


def _dataclass_key(section: str, key: str) -> str:
    """Resolve ``key`` (maybe a short alias) against the fields of a section's dataclass.

    An alias must name one field: ``sensor.exposure`` could be ``exposure_dn`` or
    ``exposure_s`` and is an error listing both.
    """
    known: list[str]
    if section == "rig":
        known = [f.name for f in fields(Rig)]
    elif section == "robot":
        known = [f.name for f in fields(Nomad150)]
    else:
        from focusnav.sim.sensor import SensorModel

        known = [f.name for f in fields(SensorModel) if f.init and not f.name.startswith("_")]
    if key in known:
        return key
    if (section, key) in _PREFERRED:
        return _PREFERRED[section, key]
    matches = [key + suf for suf in _SUFFIXES if key + suf in known]
    if len(matches) == 1:
        return matches[0]
    if matches:
        raise ConfigError(
            f"ambiguous short name {key!r}; did you mean "
            f"{' or '.join(f'{section}.{m}' for m in matches)}?"
        )
    raise ConfigError(
        f"{section} has no parameter {key!r}{did_you_mean(key, known)} (known: {', '.join(known)})"
    )


def canonical_key(key: str) -> str:
    """The full field name of an override key: ``rig.focus`` -> ``rig.focus_m``,
    ``rig.height`` -> ``rig.height_m``; other keys (and ones that name no single field,
    which loading reports) as they are. Two spellings of one field are one sweep parameter."""
    parts = key.split(".")
    if len(parts) == 2 and parts[0] in ("rig", "robot", "sensor"):
        try:
            return f"{parts[0]}.{_dataclass_key(parts[0], parts[1])}"
        except ConfigError:
            return key
    return key


#: The arrays of tables a world may hold (``world.NAME[i].key`` overrides).
_WORLD_ARRAYS = ("floors", "stairs", "walls", "obstacles", "people", "crowds", "rings")


def apply_overrides(
    data: Mapping[str, Any], overrides: Mapping[str, Any], *, source: str = ""
) -> dict[str, Any]:
    """A copy of a scenario table with dotted key paths set.

    ``rig.height=0.70`` (aliases drop the unit suffix), ``robot.max_speed_m_s=0.2``,
    ``sensor.read_noise_dn=2``, ``world.illuminance=0.5``, ``world.obstacles[2].radius=0.3``,
    ``duration_s=60``. Rig, robot and sensor names are checked here; world keys when the
    world is validated.
    """
    import copy

    out: dict[str, Any] = copy.deepcopy(dict(data))
    pre = f"{source}: " if source else ""
    label = pre or "overrides: "
    if not isinstance(overrides, Mapping):
        raise ConfigError(
            f"{label}expected a mapping of dotted keys to values, such as "
            f"{{'rig.height_m': 0.7}}, got {overrides!r}"
        )
    for dotted, value in overrides.items():
        if not isinstance(dotted, str):
            raise ConfigError(f"{label}expected dotted keys such as 'rig.height_m', got {dotted!r}")
        if isinstance(value, tuple):  # as a list, the form a file gives (world.start, ...)
            value = list(value)
        _check_big_ints(value, pre, dotted)
        parts = dotted.split(".")
        if not all(parts):
            raise ConfigError(f"{pre}{dotted!r}: expected a dotted key such as rig.height_m")
        if parts[0] in ("rig", "robot", "sensor"):
            if len(parts) != 2:
                raise ConfigError(f"{pre}{dotted!r}: expected {parts[0]}.NAME")
            try:
                parts[1] = _dataclass_key(parts[0], parts[1])
            except ConfigError as exc:
                raise ConfigError(f"{pre}{dotted}: {exc}") from None
            if parts[0] == "rig" and isinstance(value, list):
                value = tuple(value)
        elif parts[0] == "controller":
            if len(parts) != 2:
                raise ConfigError(f"{pre}{dotted!r}: expected controller.NAME")
            if parts[1] not in CONTROLLER_OPTIONS:
                raise ConfigError(f"{pre}{dotted}: {_unknown_option(parts[1])}")
        elif parts[0] == "render":
            if len(parts) != 2:
                raise ConfigError(f"{pre}{dotted!r}: expected render.NAME")
            if parts[1] not in RENDER_OPTIONS:
                raise ConfigError(f"{pre}{dotted}: {_unknown_render_option(parts[1])}")
        elif parts[0] not in ("world", "name", "description", "duration_s", "safety"):
            top = [*_SECTIONS, "duration_s"]
            raise ConfigError(
                f"{pre}{dotted!r}: unknown section {parts[0]!r}{did_you_mean(parts[0], top)}"
            )
        node: Any = out
        walked = []
        if "[" in parts[-1]:
            raise ConfigError(
                f"{pre}{dotted}: set one key of the table, e.g. {dotted}.x, not the table itself"
            )
        for part in parts[:-1]:
            m = _INDEX.match(part)
            if m is None and "[" in part:
                raise ConfigError(
                    f"{pre}{dotted}: {part!r}: expected NAME[i] with i a whole number from 0"
                )
            key, idx = (m.group(1), int(m.group(2))) if m else (part, None)
            walked.append(part)
            if key not in node:
                if idx is None and part in _SECTIONS:
                    node[key] = {}
                elif idx is not None and key in _WORLD_ARRAYS:
                    raise ConfigError(f"{pre}{'.'.join(walked)}: this world has no {key}")
                else:
                    raise ConfigError(
                        f"{pre}{'.'.join(walked)}: no such table{did_you_mean(key, node)}"
                    )
            node = node[key]
            if idx is not None:
                if not isinstance(node, list) or idx >= len(node):
                    n = len(node) if isinstance(node, list) else 0
                    raise ConfigError(f"{pre}{'.'.join(walked)}: index out of range ({n} items)")
                node = node[idx]
            if not isinstance(node, dict):
                raise ConfigError(f"{pre}{'.'.join(walked)}: not a table")
        node[parts[-1]] = value
    return out


#: Longest run (s): the per-cycle path, metrics and events of a run are kept in memory
#: (4 cycles a second); 1e6 s is 11.6 days, 4 million cycles, ~0.25 GB of path alone, and
#: about a month of computing at the default rig's speed.
MAX_DURATION_S = 1e6


def check_duration(value: Any, what: str) -> float:
    """A run length in seconds: a number in ``(0, MAX_DURATION_S]`` (not a bool or string)."""
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not math.isfinite(value)
        or value <= 0
    ):
        raise ConfigError(f"{what}: expected a positive number of seconds, got {value!r}")
    if value > MAX_DURATION_S:
        raise ConfigError(
            f"{what}: {value:g} s is longer than the {MAX_DURATION_S:g} s limit (a run keeps "
            "its per-cycle path, metrics and events in memory; split a long run into seeds)"
        )
    return float(value)


#: A rig the closed loop can drive with: the paper's controller needs three labels
#: (near, medium, far) and focusnav.depth_map needs regions of at least 3 x 3 pixels.
_MIN_CAMERAS = 3
_MIN_REGION_PX = 3


def _check_rig_for_loop(rig: Rig, pre: str) -> None:
    if rig.n_cameras < _MIN_CAMERAS:
        raise ConfigError(
            f"{pre}rig.focus_m: the closed loop needs >= {_MIN_CAMERAS} cameras (the paper's "
            f"controller reads near, medium and far labels), got {len(rig.focus_m)}: "
            f"{list(rig.focus_m)}"
        )
    rows, cols = rig.grid
    for name, px, n, what, extent in (
        ("height_px", rig.height_px, rows, "rows", "tall"),
        ("width_px", rig.width_px, cols, "columns", "wide"),
    ):
        smallest = min((i + 1) * px // n - i * px // n for i in range(n))
        if smallest < _MIN_REGION_PX:
            raise ConfigError(
                f"{pre}rig.{name}: {px} px in {n} grid {what} leaves regions {smallest} px "
                f"{extent}; focusnav.depth_map needs >= {_MIN_REGION_PX} px (at least "
                f"{_MIN_REGION_PX * n} px, or fewer grid {what} via rig.grid)"
            )


_SECTIONS = ("rig", "robot", "sensor", "world", "safety", "controller", "render")
_TOP = ("name", "description", "duration_s", *_SECTIONS, "faults")


def scenario_from_dict(data: Mapping[str, Any], *, source: str = "") -> Scenario:
    """Validate a parsed scenario table into a :class:`Scenario` (see the module doc)."""
    pre = f"{source}: " if source else ""
    for k in data:
        if k not in _TOP:
            raise ConfigError(f"{pre}{k}: unknown key{did_you_mean(k, _TOP)}")
    name = data.get("name")
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{pre}name: expected a non-empty string, got {name!r}")
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise ConfigError(f"{pre}description: expected a string, got {desc!r}")
    dur = data.get("duration_s", 180.0)
    try:
        check_duration(dur, "duration_s")
    except ConfigError as exc:
        raise ConfigError(f"{pre}{exc}") from None
    sections: dict[str, dict[str, Any]] = {}
    for sec in ("rig", "robot", "sensor"):
        raw = data.get(sec, {})
        if not isinstance(raw, Mapping):
            raise ConfigError(f"{pre}{sec}: expected a table, got {raw!r}")
        sections[sec] = {}
        for k, v in raw.items():
            try:
                key = _dataclass_key(sec, k)
            except ConfigError as exc:
                raise ConfigError(f"{pre}{sec}.{k}: {exc}") from None
            sections[sec][key] = tuple(v) if isinstance(v, list) else v
    try:
        rig = Rig(**sections["rig"])
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{pre}rig: {exc}") from None
    _check_rig_for_loop(rig, pre)
    try:
        robot = Nomad150(**sections["robot"])
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{pre}{exc}") from None
    _check_sensor(sections["sensor"], pre)
    if "world" not in data:
        raise ConfigError(f"{pre}world: missing (a [world] table is required)")
    world = world_from_dict(data["world"], source=source, path="world")
    check_start(world, robot, source=source)
    safety, faults = _safety_and_faults(data, pre, rig)
    controller = _controller_options(data, rig, robot, pre)
    render = _render_options(data.get("render", {}), rig, pre)
    if not world.name:
        world = _renamed(world, name)
    return Scenario(
        name=name,
        description=desc,
        world=world,
        rig=rig,
        robot=robot,
        sensor=sections["sensor"],
        duration_s=float(dur),
        source=source,
        safety=safety,
        faults=faults,
        controller=controller,
        render=render,
    )


def check_start(
    world: World,
    robot: Nomad150,
    *,
    source: str = "",
    pose: tuple[float, float] | None = None,
    what: str = "world.start",
) -> None:
    """Reject a start pose where the robot's body overlaps a static primitive (a wall, a
    piece of furniture, the riser of a step) or a person, and a person who starts inside
    an obstacle or over no floor: the robot never passes through
    anything, so it cannot start inside something either, and a walking person it starts
    touching would count as a contact it never drove into (a crowd is placed more than
    1 m from the start).

    ``pose``: check the robot at ``(x, y)`` instead, against the static primitives only
    (``focusnav render --pose``: the people have walked on by then), named ``what``.

    Raises
    ------
    ConfigError
        Naming ``source``, ``what`` (``world.start``) and what the body overlaps (its name
        is the world file's key path unless the file named it).
    """
    from focusnav.sim.metrics import CONTACT_M
    from focusnav.sim.primitives import Cylinder

    pre = f"{source}: " if source else ""
    x, y = world.start[:2] if pose is None else pose
    base = world.floor_height(x, y)
    solids: list[Any] = list(world.primitives)
    for ps in world.people if pose is None else ():
        z = world.floor_height(ps.x, ps.y)
        z = z if math.isfinite(z) else 0.0
        solids.append(Cylinder(ps.x, ps.y, ps.radius_m, z, z + ps.height_m, name=ps.name))
    # a body within CONTACT_M of a primitive is touching it: the metrics would count a
    # collision at the first cycle of a robot that never moved
    lo, hi = base + robot.step_tolerance_m, base + robot.body_height_m  # as body_overlaps
    for p in solids:
        gap = p.distance_xy(x, y)
        if p.z1 > lo and p.z0 < hi and gap < robot.radius_m + CONTACT_M:
            verb = "overlaps" if gap < robot.radius_m else "touches"
            fix = (
                "collision or a contact); move the start, the obstacle or the person"
                if pose is None
                else "collision); pick a pose clear of it"
            )
            raise ConfigError(
                f"{pre}{what}: the robot's body (radius {robot.radius_m:g} m) at "
                f"({x:g}, {y:g}) {verb} {p.name or type(p).__name__!r} (its footprint is "
                f"{gap:.3g} m from the centre; a gap under {CONTACT_M * 1e3:g} mm counts as a "
                f"{fix}"
            )
    if pose is None:
        _check_people(world, pre)


def _check_people(world: World, pre: str) -> None:
    """Reject a person who starts inside an obstacle or over no floor: people do not walk
    through the world (:class:`focusnav.sim.people.Footing`), so they could never leave."""
    from focusnav.sim.people import Footing

    footing = Footing(world)
    for ps in world.people:
        z = world.floor_height(ps.x, ps.y)
        if not math.isfinite(z):
            raise ConfigError(f"{pre}{ps.name}: ({ps.x:g}, {ps.y:g}) is not over any floor")
        b = footing.blocker(ps.x, ps.y, ps.radius_m, ps.height_m, z)
        if b is not None:
            raise ConfigError(
                f"{pre}{ps.name}: a person of radius {ps.radius_m:g} m at ({ps.x:g}, "
                f"{ps.y:g}) stands inside {b.name or type(b).__name__!r}; people do not walk "
                "through obstacles, so move the person or the obstacle"
            )


def _safety_and_faults(
    data: Mapping[str, Any], pre: str, rig: Rig
) -> tuple[dict[str, Any], tuple[Any, ...]]:
    """The ``[safety]`` table (validated as a SafetyConfig, on the rig's grid) and the
    ``[[faults]]`` list."""
    from focusnav.sim.faults import parse_faults

    safety = _check_safety(data.get("safety", {}), rig, pre)
    faults = data.get("faults", [])
    if not isinstance(faults, list):
        raise ConfigError(f"{pre}faults: expected a list of [[faults]] tables, got {faults!r}")
    try:
        specs = tuple(parse_faults(faults))
    except ConfigError as exc:
        raise ConfigError(f"{pre}{exc}") from None
    return safety, specs


def _check_sensor(sensor: Any, pre: str) -> None:
    """The ``[sensor]`` table, checked by building the sensor model it describes."""
    from focusnav.sim.sensor import SensorModel

    if not isinstance(sensor, Mapping):
        raise ConfigError(f"{pre}sensor: expected a table, got {sensor!r}")
    known = [f.name for f in fields(SensorModel) if f.init and not f.name.startswith("_")]
    for key in sensor:
        if key not in known:  # (a file's short names are resolved before this)
            raise ConfigError(
                f"{pre}sensor: no parameter {key!r}{did_you_mean(str(key), known)} "
                f"(known: {', '.join(known)})"
            )
    try:
        SensorModel(**sensor)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{pre}sensor: {exc}") from None


def _check_safety(safety: Any, rig: Rig, pre: str) -> dict[str, Any]:
    """The ``[safety]`` table, checked as a SafetyConfig on the rig's grid."""
    from focusnav.safety import SafetyConfig

    if not isinstance(safety, Mapping):
        raise ConfigError(f"{pre}safety: expected a table, got {safety!r}")
    cfg = SafetyConfig.from_dict(safety, source=f"{pre}safety")
    try:
        cfg.check_grid(rig.grid)
    except ConfigError as exc:
        raise ConfigError(f"{pre}{exc}") from None
    return dict(safety)


def check_scenario(scenario: Any) -> None:
    """Check a :class:`Scenario` built or changed in Python as a scenario file is checked
    when it is loaded: its parts' types, ``duration_s``, the sensor, safety and controller
    tables, the rig for the closed loop, and the start pose.

    Raises
    ------
    ConfigError
        Naming the scenario and the part (``scenario 'mine': controller: ...``).
    """
    if not isinstance(scenario, Scenario):
        raise ConfigError(
            "scenario: expected a scenario name, a scenario file's path or a Scenario, got "
            f"{scenario!r}"
        )
    pre = f"scenario {scenario.name!r}: "
    for name, kind in (("world", World), ("rig", Rig), ("robot", Nomad150)):
        value = getattr(scenario, name)
        if not isinstance(value, kind):
            raise ConfigError(f"{pre}{name}: expected a {kind.__name__}, got {value!r}")
    check_duration(scenario.duration_s, f"{pre}duration_s")
    _check_sensor(scenario.sensor, pre)
    _check_safety(scenario.safety, scenario.rig, pre)
    _controller_options({"controller": scenario.controller}, scenario.rig, scenario.robot, pre)
    _render_options(scenario.render, scenario.rig, pre)
    _check_rig_for_loop(scenario.rig, pre)
    check_start(scenario.world, scenario.robot, source=f"scenario {scenario.name!r}")


def _unknown_option(key: str) -> str:
    hint = {"period_s": "robot.cycle_s", "n_labels": "the rig's camera count (rig.focus_m)"}
    if key in hint:
        return f"not a controller option here: the simulator takes it from {hint[key]}"
    return (
        f"PaperController has no option {key!r}{did_you_mean(key, CONTROLLER_OPTIONS)} "
        f"(options: {', '.join(CONTROLLER_OPTIONS)})"
    )


def _unknown_render_option(key: str) -> str:
    if key == "sensor":
        return "the sensor model is the scenario's [sensor] table (--set sensor.NAME=VALUE)"
    if key in ("threads", "backend", "reuse_static", "defocus"):
        return (
            f"{key!r} does not change the images, only how fast they are made; the simulator "
            "chooses it (set it on a Renderer passed to focusnav.sim.simulate)"
        )
    return (
        f"Renderer has no option {key!r}{did_you_mean(key, RENDER_OPTIONS)} "
        f"(options: {', '.join(RENDER_OPTIONS)})"
    )


def _options_table(
    raw: Any, section: str, known: tuple[str, ...], unknown: Callable[[str], str], pre: str
) -> dict[str, Any]:
    """A ``[section]`` table of options, each one of ``known`` (``unknown(key)`` says why
    another is not)."""
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{pre}{section}: expected a table, got {raw!r}")
    for key in raw:
        if key not in known:
            raise ConfigError(f"{pre}{section}.{key}: {unknown(str(key))}")
    return dict(raw)


def _render_options(raw: Any, rig: Rig, pre: str) -> dict[str, Any]:
    """The ``[render]`` table, checked by building the renderer it describes."""
    from focusnav.sim.render import Renderer

    opts = _options_table(raw, "render", RENDER_OPTIONS, _unknown_render_option, pre)
    for key, kind, what in (("fill", bool, "true or false"), ("fill_occlusion", str, "a string"),
                            ("margin_px", int, "a whole number")):  # fmt: skip
        value = opts.get(key)
        if key in opts and (
            not isinstance(value, kind) or (kind is not bool and isinstance(value, bool))
        ):
            raise ConfigError(f"{pre}render.{key}: expected {what}, got {value!r}")
    for key in ("step_px", "base_sigma_px"):
        if key in opts and (isinstance(opts[key], bool) or not isinstance(opts[key], int | float)):
            raise ConfigError(f"{pre}render.{key}: expected a number, got {opts[key]!r}")
    if not opts:
        return opts  # the renderer's defaults (no renderer built just to check them)
    try:
        Renderer(rig, threads=1, **opts)
    except (TypeError, ValueError) as exc:  # ConfigError is a ValueError
        # the renderer names the option first ("step_px: expected ..."): render.step_px
        named = str(exc).split(":", 1)[0] in RENDER_OPTIONS
        raise ConfigError(f"{pre}render{'.' if named else ': '}{exc}") from None
    return opts


def controller_kwargs(scenario: Scenario) -> dict[str, Any]:
    """Keyword arguments of the scenario's :class:`focusnav.PaperController`: its
    ``[controller]`` options, the period from ``robot.cycle_s`` and one label per camera
    (at least 3)."""
    return {
        "period_s": scenario.robot.cycle_s,
        "n_labels": max(scenario.rig.n_cameras, 3),
        **getattr(scenario, "controller", {}),
    }


def _controller_options(
    data: Mapping[str, Any], rig: Rig, robot: Nomad150, pre: str
) -> dict[str, Any]:
    """The ``[controller]`` table, checked by building the controller it describes (on the
    rig's grid, so that a corridor mask of another shape is refused here)."""
    from focusnav import PaperController

    raw = data.get("controller", {})
    opts = _options_table(raw, "controller", CONTROLLER_OPTIONS, _unknown_option, pre)
    try:
        PaperController(
            period_s=robot.cycle_s, n_labels=max(rig.n_cameras, 3), grid=rig.grid, **opts
        )
    except (TypeError, ValueError) as exc:  # ConfigError is a ValueError
        raise ConfigError(f"{pre}controller: {exc}") from None
    return opts


def _renamed(world: World, name: str) -> World:
    from dataclasses import replace

    return replace(world, name=name)
