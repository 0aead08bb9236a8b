"""Worlds: floors at several heights, walls with doorways, furniture, people, light.

A :class:`World` is the static geometry (a tuple of :mod:`~focusnav.sim.primitives`) plus
the specifications of the moving people, the robot's start pose and the metadata the
metrics need (doorway line segments; dropoff edges are derived from the floors).

Worlds are written as TOML tables (see :func:`world_from_dict`, :func:`load_world`) or
built in Python with :class:`WorldBuilder`::

    world = (
        WorldBuilder(bounds=(-1, -3, 9, 3))
        .floor((-1, -3, 9, 3), z=0.0, material="carpet")
        .wall((4, -3), (4, 3), doorways=[(3.0, 0.838)])
        .cylinder(2.0, 0.5, radius=0.2, height=1.0)
        .build()
    )

Conventions: REP-103 world frame (x, y horizontal, z up, metres); yaw in radians inside,
``_deg`` keys in files. Floors are boxes of ``kind="floor"`` whose top is walkable; the
floor height at a point is the highest floor top containing it (``-inf`` when none).
"""

from __future__ import annotations

import difflib
import math
import numbers
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import Any

from focusnav._util import ConfigError, did_you_mean, is_real
from focusnav.sim.primitives import Box, Cylinder, Kind, Material, Primitive, Scene
from focusnav.sim.textures import texture_names

__all__ = [
    "BEHAVIOURS",
    "TEXTURES",
    "CrowdSpec",
    "Doorway",
    "DropoffEdge",
    "PersonSpec",
    "RingSpec",
    "World",
    "WorldBuilder",
    "world_from_dict",
]

#: Texture names a material may use (the renderer's procedural textures).
TEXTURES: tuple[str, ...] = tuple(texture_names())

#: Behaviours of a moving person.
BEHAVIOURS: tuple[str, ...] = ("static", "random_walk", "approach", "herd")

#: A floor edge counts as a dropoff when the floor beyond it is lower by more than this (m).
DROPOFF_MIN_M = 0.05

Rect = tuple[float, float, float, float]

#: Upper bounds on counts that cost time per step or per floor (a hostile file would
#: otherwise hang the loader or the loop): treads of one flight, people of one crowd,
#: children of one ring.
MAX_STAIR_STEPS = 500
MAX_CROWD = 500
MAX_RING_CHILDREN = 200


def _num(value: Any, what: str, *, positive: bool = False, nonneg: bool = False) -> float:
    """``value`` as a finite float (not a bool or a string); the same messages as a file's."""
    if not (is_real(value) and math.isfinite(float(value))):
        raise ConfigError(f"{what}: expected a finite number, got {value!r}")
    v = float(value)
    if positive and v <= 0:
        raise ConfigError(f"{what}: expected a positive number, got {value!r}")
    if nonneg and v < 0:
        raise ConfigError(f"{what}: expected a number >= 0, got {value!r}")
    return v


def _count(value: Any, what: str, *, minimum: int, maximum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or int(value) < minimum:
        raise ConfigError(f"{what}: expected an integer >= {minimum}, got {value!r}")
    if int(value) > maximum:
        raise ConfigError(f"{what}: {value} is more than the limit of {maximum}")
    return int(value)


# --------------------------------------------------------------------------- records
@dataclass(frozen=True)
class Doorway:
    """The line segment across a doorway's gap (wall centre line), for ``doorway_passes``."""

    x0: float
    y0: float
    x1: float
    y1: float
    name: str = ""

    @property
    def width_m(self) -> float:
        return math.hypot(self.x1 - self.x0, self.y1 - self.y0)


@dataclass(frozen=True)
class DropoffEdge:
    """A floor edge with a drop beyond it.

    ``(nx, ny)`` is the unit normal pointing from the high side to the low side;
    ``drop_m`` the height difference (m); ``z_m`` the height of the high side (m).
    """

    x0: float
    y0: float
    x1: float
    y1: float
    nx: float
    ny: float
    drop_m: float
    z_m: float = 0.0

    def distance(self, px: float, py: float) -> float:
        """Horizontal distance from a point to the segment (m)."""
        dx, dy = self.x1 - self.x0, self.y1 - self.y0
        L2 = dx * dx + dy * dy
        u = 0.0 if L2 == 0 else min(max(((px - self.x0) * dx + (py - self.y0) * dy) / L2, 0.0), 1.0)
        return math.hypot(px - (self.x0 + u * dx), py - (self.y0 + u * dy))

    def signed_offset(self, px: float, py: float) -> float:
        """Offset of a point along the normal (m): < 0 on the high side, > 0 beyond."""
        return (px - self.x0) * self.nx + (py - self.y0) * self.ny


@dataclass(frozen=True)
class PersonSpec:
    """A moving person: a cylinder of ``radius_m`` and ``height_m`` driven by a behaviour.

    Parameters
    ----------
    x, y : float, m
        Start position.
    behaviour : str
        One of :data:`BEHAVIOURS`: ``static``; ``random_walk`` (waypoints in ``area``);
        ``approach`` (walk at the robot within ``area``, stop ``stop_gap_m`` short, wait,
        walk away);
        ``herd`` (walk alongside the robot, slightly ahead, on the side away from ``goal``
        so that the robot turns towards it).
    speed_m_s : float, m/s
        Walking speed (a ``herd`` person catches up at up to 1.5x it).
    radius_m, height_m : float, m
        The person's cylinder.
    area : (x0, y0, x1, y1) or None
        Where waypoints are drawn, and where an ``approach`` person stays (a robot outside
        it is approached to the area's nearest point); None: the world's bounds.
    goal : (x, y) or None
        The herding goal (``herd`` only; None: the side alternates every ~20 s).
    stop_gap_m : float, m
        How far short of the robot an ``approach`` person stops.
    pause_s : float, s
        The wait at a waypoint (``random_walk``: up to it, drawn each time) or after an
        approach (``approach``: it).
    start_s : float, s
        Time the person starts moving.
    material : Material or str
        Their clothes' texture.
    name : str
        For messages (a world file's key path unless it names them).
    """

    x: float
    y: float
    behaviour: str = "random_walk"
    speed_m_s: float = 0.8
    radius_m: float = 0.22
    height_m: float = 1.7
    area: Rect | None = None
    goal: tuple[float, float] | None = None
    stop_gap_m: float = 0.3
    pause_s: float = 2.0
    start_s: float = 0.0
    material: Material = field(default_factory=lambda: Material("cloth", albedo=0.45))
    name: str = ""

    def __post_init__(self) -> None:
        who = f"person {self.name!r}" if self.name else "person"
        _num(self.x, f"{who}: x")
        _num(self.y, f"{who}: y")
        if self.behaviour not in BEHAVIOURS:
            raise ConfigError(
                f"{who}: behaviour: expected one of {BEHAVIOURS}, "
                f"got {self.behaviour!r}{did_you_mean(str(self.behaviour), BEHAVIOURS)}"
            )
        _num(self.speed_m_s, f"{who}: speed_m_s", nonneg=True)
        _num(self.radius_m, f"{who}: radius_m", positive=True)
        _num(self.height_m, f"{who}: height_m", positive=True)
        _num(self.stop_gap_m, f"{who}: stop_gap_m", nonneg=True)
        _num(self.pause_s, f"{who}: pause_s", nonneg=True)
        _num(self.start_s, f"{who}: start_s", nonneg=True)
        if self.area is not None:
            _rect(self.area, f"{who}: area")
        if self.goal is not None:
            _point(self.goal, f"{who}: goal")
        # a texture name becomes its Material, as in the builder's other calls
        object.__setattr__(self, "material", _material(self.material, "cloth"))


@dataclass(frozen=True)
class CrowdSpec:
    """``count`` people placed at random in ``area`` by the episode's rng.

    ``mix`` maps behaviours to relative weights; each person draws one.
    """

    count: int
    area: Rect
    mix: tuple[tuple[str, float], ...] = (("random_walk", 1.0),)
    speed_m_s: tuple[float, float] = (0.5, 1.1)
    goal: tuple[float, float] | None = None
    start_s: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.mix, Mapping):  # {"herd": 0.3, ...}, as a world file writes it
            object.__setattr__(self, "mix", tuple(self.mix.items()))
        _count(self.count, "crowd: count", minimum=0, maximum=MAX_CROWD)
        _rect(self.area, "crowd: area")
        if not self.mix:
            raise ConfigError("crowd: mix: expected positive weights for at least one behaviour")
        if isinstance(self.mix, str) or not all(
            isinstance(item, tuple | list) and len(item) == 2 for item in self.mix
        ):
            raise ConfigError(
                "crowd: mix: expected behaviours and their weights, e.g. {'herd': 1.0} or "
                f"(('herd', 1.0),), got {self.mix!r}"
            )
        for b, w in self.mix:
            if b not in BEHAVIOURS:
                raise ConfigError(
                    f"crowd: mix: unknown behaviour {b!r}{did_you_mean(str(b), BEHAVIOURS)}"
                )
            _num(w, f"crowd: mix.{b}", nonneg=True)
        if sum(w for _, w in self.mix) <= 0:
            raise ConfigError("crowd: mix: expected positive weights for at least one behaviour")
        lo, hi = _point(self.speed_m_s, "crowd: speed_m_s")
        if not 0 <= lo <= hi:
            raise ConfigError(
                f"crowd: speed_m_s: expected (min, max) with 0 <= min <= max, got {(lo, hi)!r}"
            )
        if self.goal is not None:
            _point(self.goal, "crowd: goal")
        _num(self.start_s, "crowd: start_s", nonneg=True)


@dataclass(frozen=True)
class RingSpec:
    """Children holding hands who encircle the robot ("ring around the roses").

    At ``start_s`` the ring forms around the robot's position ``approach_m`` wider than
    ``radius_m`` and closes in at walking pace; it then circles at ``angular_speed_rad_s``
    while its centre follows the robot at up to ``follow_m_s``. The joined hands are thin
    boxes between neighbouring children at ``hand_height_m``.
    """

    children: int = 8
    radius_m: float = 1.0
    child_radius_m: float = 0.15
    height_m: float = 1.15
    hand_height_m: float = 0.7
    angular_speed_rad_s: float = 0.25
    follow_m_s: float = 0.1
    approach_m: float = 1.5
    start_s: float = 0.0
    material: Material = field(default_factory=lambda: Material("cloth", albedo=0.55))

    def __post_init__(self) -> None:
        _count(self.children, "ring: children", minimum=3, maximum=MAX_RING_CHILDREN)
        for name in ("radius_m", "child_radius_m", "height_m", "hand_height_m"):
            _num(getattr(self, name), f"ring: {name}", positive=True)
        _num(self.angular_speed_rad_s, "ring: angular_speed_rad_s")
        for name in ("follow_m_s", "approach_m", "start_s"):
            _num(getattr(self, name), f"ring: {name}", nonneg=True)
        chord = 2 * self.radius_m * math.sin(math.pi / self.children)
        if chord <= 2 * self.child_radius_m:
            raise ConfigError(
                f"ring: radius_m: children (radius {self.child_radius_m} m) overlap on a ring "
                f"of radius {self.radius_m} m"
            )
        object.__setattr__(self, "material", _material(self.material, "cloth"))


# ----------------------------------------------------------------------------- world
@dataclass(frozen=True)
class World:
    """Static geometry plus people specifications and metric metadata.

    Parameters
    ----------
    primitives : tuple of Box or Cylinder
        Static primitives (floors have ``kind="floor"``).
    illuminance : float
        Global light level (1 = bright indoor room).
    sky : float
        Radiance where rays hit nothing.
    bounds : (x0, y0, x1, y1), m
        The region of interest (plots, default waypoint area).
    start : (x, y, yaw), m and rad
        The robot's start pose.
    people, crowds, rings
        Moving people (see :mod:`focusnav.sim.people`).
    doorways : tuple of Doorway
        Gap line segments (``doorway_passes`` counts crossings).
    name : str
    """

    primitives: tuple[Primitive, ...]
    bounds: Rect
    illuminance: float = 1.0
    sky: float = 0.6
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    people: tuple[PersonSpec, ...] = ()
    crowds: tuple[CrowdSpec, ...] = ()
    rings: tuple[RingSpec, ...] = ()
    doorways: tuple[Doorway, ...] = ()
    name: str = ""

    def __post_init__(self) -> None:
        if not self.floors:
            raise ConfigError(f"world {self.name!r}: expected at least one floor, got none")
        x, y, _ = self.start
        if self.floor_height(x, y) == -math.inf:
            raise ConfigError(f"world {self.name!r}: start ({x}, {y}) is not over any floor")

    @property
    def floors(self) -> tuple[Box, ...]:
        """The floor boxes (their tops are the walkable levels)."""
        return tuple(p for p in self.primitives if isinstance(p, Box) and p.kind == "floor")

    @property
    def obstacles(self) -> tuple[Primitive, ...]:
        """Every primitive that is not a floor (walls, furniture, plants)."""
        return tuple(p for p in self.primitives if p.kind != "floor")

    def floor_height(self, x: float, y: float) -> float:
        """Height of the walkable floor at ``(x, y)`` (m); ``-inf`` where there is none."""
        h = -math.inf
        for b in self._floor_list:
            if b.z1 > h and b.contains_xy(x, y):
                h = b.z1
        return h

    @property
    def _floor_list(self) -> tuple[Box, ...]:
        cached = self.__dict__.get("_floors_cache")
        if cached is None:
            cached = self.floors
            object.__setattr__(self, "_floors_cache", cached)
        return cached

    def dropoff_edges(self, *, step_m: float = 0.05) -> tuple[DropoffEdge, ...]:
        """Floor edges beyond which the floor is lower by more than 5 cm.

        Each floor box's four edges are sampled every ``step_m``; a sample is a dropoff
        where the box is the top floor just inside the edge and the floor just outside
        is more than :data:`DROPOFF_MIN_M` lower. Consecutive samples merge into segments.
        The world's outer boundary (no floor beyond) is not a dropoff edge: model a drop
        with a lower floor. Driving off the boundary is still a fall.
        """
        cached = self.__dict__.get("_edges_cache")
        if cached is not None:
            return cached
        eps = 0.02
        edges: list[DropoffEdge] = []
        for b in self.floors:
            c, s = math.cos(b.yaw), math.sin(b.yaw)
            hx, hy = b.lx / 2, b.ly / 2
            # (start corner, end corner, outward normal) in the box frame
            sides = [
                ((-hx, -hy), (hx, -hy), (0.0, -1.0)),
                ((hx, -hy), (hx, hy), (1.0, 0.0)),
                ((hx, hy), (-hx, hy), (0.0, 1.0)),
                ((-hx, hy), (-hx, -hy), (-1.0, 0.0)),
            ]
            for (u0, v0), (u1, v1), (nu, nv) in sides:
                L = math.hypot(u1 - u0, v1 - v0)
                n = max(int(L / step_m), 1)
                nx, ny = c * nu - s * nv, s * nu + c * nv
                run: list[tuple[float, float, float]] = []

                def flush(
                    run: list[tuple[float, float, float]] = run,
                    nx: float = nx,
                    ny: float = ny,
                    top: float = b.z1,
                ) -> None:
                    if len(run) >= 2:
                        (ax, ay, _), (bx, by, _) = run[0], run[-1]
                        drop = min(d for _, _, d in run)
                        edges.append(DropoffEdge(ax, ay, bx, by, nx, ny, drop, top))
                    run.clear()

                for i in range(n + 1):
                    f = i / n
                    u, v = u0 + f * (u1 - u0), v0 + f * (v1 - v0)
                    px, py = b.x + c * u - s * v, b.y + s * u + c * v
                    inside = self.floor_height(px - nx * eps, py - ny * eps)
                    outside = self.floor_height(px + nx * eps, py + ny * eps)
                    if (
                        inside <= b.z1 + 1e-9
                        and math.isfinite(outside)
                        and b.z1 - outside > DROPOFF_MIN_M
                    ):
                        run.append((px, py, b.z1 - outside))
                    else:
                        flush()
                flush()
        out = tuple(edges)
        object.__setattr__(self, "_edges_cache", out)
        return out

    def scene(self, dynamic: Iterable[Primitive] = ()) -> Scene:
        """The :class:`Scene` at one instant: static primitives plus ``dynamic`` ones."""
        return Scene(self.primitives + tuple(dynamic), illuminance=self.illuminance, sky=self.sky)


# --------------------------------------------------------------------------- builder
def _material(m: Material | str | None, default: str) -> Material:
    """A builder's material, checked as a world file's is (texture name, albedo in (0, 1],
    contrast >= 0, scale > 0)."""
    if m is None:
        return Material(default)
    if isinstance(m, str):
        m = Material(m)
    if not isinstance(m, Material):
        raise ConfigError(f"material: expected a texture name or a Material, got {m!r}")
    if m.texture not in TEXTURES:
        raise ConfigError(
            f"material: unknown texture {m.texture!r}{did_you_mean(str(m.texture), TEXTURES)}"
        )
    albedo = _num(m.albedo, "material: albedo", positive=True)
    if albedo > 1:
        raise ConfigError(f"material: albedo: expected a reflectance in (0, 1], got {albedo}")
    _num(m.contrast, "material: contrast", nonneg=True)
    _num(m.scale, "material: scale", positive=True)
    return m


class WorldBuilder:
    """Fluent Python builder of a :class:`World`; every method returns the builder.

    Parameters
    ----------
    bounds : (x0, y0, x1, y1), m
    illuminance, sky : float
    start : (x, y, yaw_rad)
    name : str
    """

    def __init__(
        self,
        *,
        bounds: Sequence[float],
        illuminance: float = 1.0,
        sky: float = 0.6,
        start: Sequence[float] = (0.0, 0.0, 0.0),
        name: str = "",
    ) -> None:
        self._bounds: Rect = _rect(bounds, "WorldBuilder: bounds")
        self._illuminance = _num(illuminance, "WorldBuilder: illuminance", positive=True)
        self._sky = _num(sky, "WorldBuilder: sky", nonneg=True)
        self._start = _pose(start, "WorldBuilder: start")
        self._name = name
        self._floors: list[tuple[Rect, float, Material, float, str]] = []
        self._prims: list[Primitive] = []
        self._people: list[PersonSpec] = []
        self._crowds: list[CrowdSpec] = []
        self._rings: list[RingSpec] = []
        self._doorways: list[Doorway] = []
        self._lights: list[tuple[Rect, float]] = []

    # floors -----------------------------------------------------------------
    def floor(
        self,
        rect: Sequence[float],
        *,
        z: float = 0.0,
        material: Material | str | None = None,
        light: float = 1.0,
        name: str = "",
    ) -> WorldBuilder:
        """A walkable floor region ``rect = (x0, y0, x1, y1)`` with its top at ``z`` (m).

        Floor boxes extend down to below the lowest floor, so a raised region is a
        solid step whose sides are the risers.
        """
        r = _rect(rect, "floor rect")
        self._floors.append(
            (
                r,
                _num(z, "floor: z"),
                _material(material, "carpet"),
                _num(light, "floor: light", nonneg=True),
                name,
            )
        )
        return self

    def stairs(
        self,
        rect: Sequence[float],
        *,
        z_bottom: float,
        z_top: float,
        steps: int,
        up: str = "+x",
        material: Material | str | None = None,
        light: float = 1.0,
        name: str = "stairs",
    ) -> WorldBuilder:
        """A flight of ``steps`` treads in ``rect`` climbing from ``z_bottom`` to ``z_top``.

        ``up`` is the direction of ascent (``"+x"``, ``"-x"``, ``"+y"``, ``"-y"``); tread
        ``k`` (0 first) has its top at ``z_bottom + (k + 1) * rise``. Put the landings
        (floors at ``z_bottom`` and ``z_top``) on either side yourself.
        """
        if up not in ("+x", "-x", "+y", "-y"):
            raise ConfigError(
                f"stairs {name!r}: up: expected one of '+x', '-x', '+y', '-y', got {up!r}"
            )
        _count(steps, f"stairs {name!r}: steps", minimum=1, maximum=MAX_STAIR_STEPS)
        z_bottom = _num(z_bottom, f"stairs {name!r}: z_bottom")
        z_top = _num(z_top, f"stairs {name!r}: z_top")
        light = _num(light, f"stairs {name!r}: light", nonneg=True)
        if not z_top > z_bottom:
            raise ConfigError(
                f"stairs {name!r}: expected z_top > z_bottom, got {z_top} <= {z_bottom}"
            )
        x0, y0, x1, y1 = _rect(rect, "stairs rect")
        rise = (z_top - z_bottom) / steps
        mat = _material(material, "concrete")
        for k in range(steps):
            f0 = k / steps
            if up == "+x":
                r = (x0 + f0 * (x1 - x0), y0, x1, y1)
            elif up == "-x":
                r = (x0, y0, x1 - f0 * (x1 - x0), y1)
            elif up == "+y":
                r = (x0, y0 + f0 * (y1 - y0), x1, y1)
            else:
                r = (x0, y0, x1, y1 - f0 * (y1 - y0))
            self._floors.append((r, z_bottom + (k + 1) * rise, mat, float(light), f"{name}[{k}]"))
        return self

    # walls and furniture ------------------------------------------------------
    def wall(
        self,
        start: Sequence[float],
        end: Sequence[float],
        *,
        thickness: float = 0.1,
        height: float = 2.5,
        z0: float = 0.0,
        doorways: Sequence[tuple[float, float]] = (),
        material: Material | str | None = None,
        light: float = 1.0,
        name: str = "wall",
    ) -> WorldBuilder:
        """A straight wall from ``start`` to ``end`` (its centre line), with doorway gaps.

        ``doorways`` are ``(at, width)`` pairs: the gap's centre at distance ``at`` (m)
        from ``start`` along the wall, and its width (m). Each gap is recorded as a
        :class:`Doorway` segment.
        """
        (ax, ay), (bx, by) = _point(start, "wall start"), _point(end, "wall end")
        L = math.hypot(bx - ax, by - ay)
        if L <= 0:
            raise ConfigError(f"wall {name!r}: start and end coincide at ({ax}, {ay})")
        ux, uy = (bx - ax) / L, (by - ay) / L
        yaw = math.atan2(uy, ux)
        mat = _material(material, "wall_rich")
        thickness = _num(thickness, f"wall {name!r}: thickness", positive=True)
        height = _num(height, f"wall {name!r}: height", positive=True)
        z0 = _num(z0, f"wall {name!r}: z0")
        light = _num(light, f"wall {name!r}: light", nonneg=True)
        if doorways is None:
            doorways = ()
        if isinstance(doorways, str) or not isinstance(doorways, Sequence):
            raise ConfigError(
                f"wall {name!r}: doorways: expected a list of (at, width) pairs, got {doorways!r}"
            )
        doors = []
        for i, d in enumerate(doorways):
            a, w = _point(d, f"wall {name!r}: doorways[{i}]")
            doors.append(
                (
                    _num(a, f"wall {name!r}: doorways[{i}].at", nonneg=True),
                    _num(w, f"wall {name!r}: doorways[{i}].width", positive=True),
                )
            )
        gaps = sorted((a - w / 2, a + w / 2) for a, w in doors)
        cuts: list[tuple[float, float]] = []
        pos = 0.0
        for g0, g1 in gaps:
            if g0 < pos - 1e-9 or g1 > L + 1e-9 or g1 <= g0:
                raise ConfigError(
                    f"wall {name!r}: doorway at {(g0 + g1) / 2:.4g} m, width {g1 - g0:.4g} m "
                    f"(from {g0:.4g} to {g1:.4g} m along the wall) does not fit in the wall "
                    f"(length {L:.3f} m) or overlaps another doorway"
                )
            cuts.append((pos, g0))
            self._doorways.append(
                Doorway(
                    ax + ux * g0, ay + uy * g0, ax + ux * g1, ay + uy * g1, name=f"{name} doorway"
                )
            )
            pos = g1
        cuts.append((pos, L))
        for i, (s0, s1) in enumerate(cuts):
            if s1 - s0 <= 1e-6:
                continue
            m = (s0 + s1) / 2
            self._prims.append(
                Box(
                    ax + ux * m,
                    ay + uy * m,
                    s1 - s0,
                    float(thickness),
                    float(z0),
                    float(z0) + float(height),
                    yaw=yaw,
                    material=mat,
                    light=float(light),
                    name=f"{name}[{i}]",
                )
            )
        return self

    def box(
        self,
        x: float,
        y: float,
        *,
        size: Sequence[float],
        z0: float = 0.0,
        height: float,
        yaw: float = 0.0,
        material: Material | str | None = None,
        light: float = 1.0,
        kind: Kind = "obstacle",
        name: str = "box",
    ) -> WorldBuilder:
        """A solid box with footprint ``size = (lx, ly)`` from ``z0`` to ``z0 + height``."""
        lx, ly = _point(size, f"box {name!r}: size")
        if not (lx > 0 and ly > 0):
            raise ConfigError(f"box {name!r}: size: expected positive sizes, got {tuple(size)!r}")
        kinds = ("obstacle", "floor", "person")
        if kind not in kinds:
            raise ConfigError(
                f"box {name!r}: kind: expected one of {', '.join(kinds)}, got {kind!r}"
                f"{did_you_mean(str(kind), kinds)}"
            )
        x, y = _num(x, f"box {name!r}: x"), _num(y, f"box {name!r}: y")
        z0 = _num(z0, f"box {name!r}: z0")
        height = _num(height, f"box {name!r}: height", positive=True)
        yaw = _num(yaw, f"box {name!r}: yaw")
        light = _num(light, f"box {name!r}: light", nonneg=True)
        self._prims.append(
            Box(
                float(x),
                float(y),
                lx,
                ly,
                float(z0),
                float(z0) + float(height),
                yaw=float(yaw),
                material=_material(material, "wall_rich"),
                light=float(light),
                kind=kind,
                name=name,
            )
        )
        return self

    def slab(
        self,
        x: float,
        y: float,
        *,
        size: Sequence[float],
        z: float,
        thickness: float = 0.04,
        yaw: float = 0.0,
        material: Material | str | None = None,
        light: float = 1.0,
        name: str = "slab",
    ) -> WorldBuilder:
        """A horizontal slab (seat, table top) whose top is at ``z`` (m)."""
        z = _num(z, f"slab {name!r}: z")
        thickness = _num(thickness, f"slab {name!r}: thickness", positive=True)
        return self.box(
            x,
            y,
            size=size,
            z0=float(z) - float(thickness),
            height=thickness,
            yaw=yaw,
            material=material,
            light=light,
            name=name,
        )

    def cylinder(
        self,
        x: float,
        y: float,
        *,
        radius: float,
        height: float,
        z0: float = 0.0,
        material: Material | str | None = None,
        light: float = 1.0,
        name: str = "cylinder",
    ) -> WorldBuilder:
        """A vertical cylinder (pillar, leg) from ``z0`` to ``z0 + height``."""
        x, y = _num(x, f"cylinder {name!r}: x"), _num(y, f"cylinder {name!r}: y")
        radius = _num(radius, f"cylinder {name!r}: radius", positive=True)
        height = _num(height, f"cylinder {name!r}: height", positive=True)
        z0 = _num(z0, f"cylinder {name!r}: z0")
        light = _num(light, f"cylinder {name!r}: light", nonneg=True)
        self._prims.append(
            Cylinder(
                float(x),
                float(y),
                float(radius),
                float(z0),
                float(z0) + float(height),
                material=_material(material, "concrete"),
                light=float(light),
                name=name,
            )
        )
        return self

    def bush(
        self,
        x: float,
        y: float,
        *,
        radius: float = 0.5,
        height: float = 0.9,
        light: float = 1.0,
        name: str = "bush",
    ) -> WorldBuilder:
        """A bush: a cylinder with the bush texture."""
        return self.cylinder(
            x, y, radius=radius, height=height, material="bush", light=light, name=name
        )

    def table(
        self,
        x: float,
        y: float,
        *,
        size: Sequence[float] = (1.2, 0.6),
        height: float = 0.72,
        yaw: float = 0.0,
        leg_radius: float = 0.025,
        material: Material | str | None = None,
        light: float = 1.0,
        name: str = "table",
    ) -> WorldBuilder:
        """A table: a 4 cm top at ``height`` on four legs inset 5 cm from the corners."""
        lx, ly = _point(size, f"table {name!r}: size")
        if not (lx > 0 and ly > 0):
            raise ConfigError(f"table {name!r}: size: expected positive sizes, got {tuple(size)!r}")
        height = _num(height, f"table {name!r}: height", positive=True)
        if height <= 0.04:
            raise ConfigError(
                f"table {name!r}: height: expected more than the 0.04 m of its top, got {height}"
            )
        yaw = _num(yaw, f"table {name!r}: yaw")
        leg_radius = _num(leg_radius, f"table {name!r}: leg_radius", positive=True)
        self.slab(
            x,
            y,
            size=(lx, ly),
            z=height,
            yaw=yaw,
            material=material,
            light=light,
            name=f"{name} top",
        )
        self._legs(
            x,
            y,
            yaw,
            (lx / 2 - 0.05, ly / 2 - 0.05),
            leg_radius,
            height - 0.04,
            material,
            light,
            name,
        )
        return self

    def _legs(
        self,
        x: float,
        y: float,
        yaw: float,
        offset: tuple[float, float],
        radius: float,
        height: float,
        material: Material | str | None,
        light: float,
        name: str,
    ) -> None:
        """Four legs at ``(+-offset[0], +-offset[1])`` in the frame of a piece at ``yaw``."""
        c, s = math.cos(yaw), math.sin(yaw)
        for i, (u, v) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
            du, dv = u * offset[0], v * offset[1]
            self.cylinder(
                x + c * du - s * dv,
                y + s * du + c * dv,
                radius=radius,
                height=height,
                material=material or "wall_rich",
                light=light,
                name=f"{name} leg{i}",
            )

    def chair(
        self,
        x: float,
        y: float,
        *,
        yaw: float = 0.0,
        size: float = 0.45,
        seat_height: float = 0.45,
        back_height: float = 0.85,
        material: Material | str | None = None,
        light: float = 1.0,
        name: str = "chair",
    ) -> WorldBuilder:
        """A chair facing ``yaw``: seat slab, four legs and a backrest behind."""
        yaw = _num(yaw, f"chair {name!r}: yaw")
        size = _num(size, f"chair {name!r}: size", positive=True)
        seat_height = _num(seat_height, f"chair {name!r}: seat_height", positive=True)
        back_height = _num(back_height, f"chair {name!r}: back_height", positive=True)
        if seat_height <= 0.04:
            raise ConfigError(
                f"chair {name!r}: seat_height: expected more than the 0.04 m of the seat, got "
                f"{seat_height}"
            )
        if back_height <= seat_height:
            raise ConfigError(
                f"chair {name!r}: back_height: expected more than seat_height ({seat_height}), "
                f"got {back_height}"
            )
        self.slab(
            x,
            y,
            size=(size, size),
            z=seat_height,
            yaw=yaw,
            material=material,
            light=light,
            name=f"{name} seat",
        )
        self._legs(
            x,
            y,
            yaw,
            (size / 2 - 0.03, size / 2 - 0.03),
            0.015,
            seat_height - 0.04,
            material,
            light,
            name,
        )
        c, s = math.cos(yaw), math.sin(yaw)
        bu = -size / 2 + 0.02
        self.box(
            x + c * bu,
            y + s * bu,
            size=(0.04, size),
            z0=seat_height,
            height=back_height - seat_height,
            yaw=yaw,
            material=material,
            light=light,
            name=f"{name} back",
        )
        return self

    # people ------------------------------------------------------------------
    def person(self, spec: PersonSpec) -> WorldBuilder:
        """A moving person (see :class:`PersonSpec`; validated when it is made)."""
        if not isinstance(spec, PersonSpec):
            raise ConfigError(f"person: expected a PersonSpec, got {type(spec).__name__}")
        self._people.append(spec)
        return self

    def crowd(self, spec: CrowdSpec) -> WorldBuilder:
        """``count`` people placed at random by the episode rng (see :class:`CrowdSpec`)."""
        if not isinstance(spec, CrowdSpec):
            raise ConfigError(f"crowd: expected a CrowdSpec, got {type(spec).__name__}")
        self._crowds.append(spec)
        return self

    def ring(self, spec: RingSpec) -> WorldBuilder:
        """Children who encircle the robot holding hands (see :class:`RingSpec`)."""
        if not isinstance(spec, RingSpec):
            raise ConfigError(f"ring: expected a RingSpec, got {type(spec).__name__}")
        self._rings.append(spec)
        return self

    def light(self, rect: Sequence[float], level: float) -> WorldBuilder:
        """Multiply the light of every primitive whose footprint centre lies in ``rect``."""
        self._lights.append((_rect(rect, "light rect"), _num(level, "light: level", nonneg=True)))
        return self

    def start(self, x: float, y: float, yaw: float = 0.0) -> WorldBuilder:
        """The robot's start pose (m, m, rad)."""
        self._start = _pose((x, y, yaw), "start")
        return self

    def build(self) -> World:
        """The :class:`World`; raises :class:`ConfigError` if it is inconsistent."""
        prims: list[Primitive] = []
        if self._floors:
            base = min(z for _, z, _, _, _ in self._floors) - 0.2
            for (x0, y0, x1, y1), z, mat, light, name in self._floors:
                prims.append(
                    Box(
                        (x0 + x1) / 2,
                        (y0 + y1) / 2,
                        x1 - x0,
                        y1 - y0,
                        base,
                        z,
                        material=mat,
                        light=light,
                        kind="floor",
                        name=name or "floor",
                    )
                )
        prims.extend(self._prims)
        if self._lights:
            lit = []
            for p in prims:
                level = 1.0
                for (x0, y0, x1, y1), lv in self._lights:
                    if x0 <= p.x <= x1 and y0 <= p.y <= y1:
                        level *= lv
                lit.append(replace(p, light=p.light * level) if level != 1.0 else p)
            prims = lit
        return World(
            primitives=tuple(prims),
            bounds=self._bounds,
            illuminance=self._illuminance,
            sky=self._sky,
            start=self._start,
            people=tuple(self._people),
            crowds=tuple(self._crowds),
            rings=tuple(self._rings),
            doorways=tuple(self._doorways),
            name=self._name,
        )


def _finite_seq(r: Any, n: int) -> tuple[float, ...]:
    """``r`` as ``n`` finite floats, or ValueError."""
    if isinstance(r, str | bytes | Mapping | set) or not isinstance(r, Sequence | Iterable):
        raise ValueError  # a dict iterates its keys and a set has no order: neither is a vector
    vals = list(r)
    if len(vals) != n or any(not (is_real(v) and math.isfinite(float(v))) for v in vals):
        raise ValueError
    return tuple(float(v) for v in vals)


def _pose(p: Any, what: str) -> tuple[float, float, float]:
    try:
        x, y, yaw = _finite_seq(p, 3)
    except ValueError:
        raise ConfigError(f"{what}: expected (x, y, yaw) of finite numbers, got {p!r}") from None
    return (x, y, yaw)


def _rect(r: Sequence[float], what: str) -> Rect:
    try:
        x0, y0, x1, y1 = _finite_seq(r, 4)
    except ValueError:
        raise ConfigError(
            f"{what}: expected (x0, y0, x1, y1) of finite numbers, got {r!r}"
        ) from None
    if not (x0 < x1 and y0 < y1):
        raise ConfigError(f"{what}: expected x0 < x1 and y0 < y1, got {tuple(r)!r}")
    return (x0, y0, x1, y1)


def _point(p: Sequence[float], what: str) -> tuple[float, float]:
    try:
        a, b = _finite_seq(p, 2)
    except ValueError:
        raise ConfigError(f"{what}: expected a pair of finite numbers, got {p!r}") from None
    return (a, b)


# ------------------------------------------------------------------------ TOML dict
class _TableError(ConfigError):
    """A ConfigError that already names the file and key path."""


class _Table:
    """A TOML table being read: typed getters, key paths in errors, unknown-key check."""

    def __init__(self, data: Any, path: str, source: str) -> None:
        self.source = source
        self.path = path
        if not isinstance(data, Mapping):
            self.fail("", f"expected a table, got {type(data).__name__}")
        self.data: Mapping[str, Any] = data
        self.seen: set[str] = set()

    def missing(self, key: str, what: str) -> None:
        """Fail for a required ``key``, pointing at a present key that looks like a typo of it."""
        typo = difflib.get_close_matches(
            key, [k for k in self.data if k not in self.seen], n=1, cutoff=0.6
        )
        if typo:
            self.fail(typo[0], f"unknown key; did you mean {key!r}?")
        self.fail(key, f"missing ({what} is required)")

    def where(self, key: str) -> str:
        p = f"{self.path}.{key}" if self.path and key else (self.path or key)
        return f"{self.source}: {p}" if self.source else p

    def fail(self, key: str, msg: str) -> None:
        raise _TableError(f"{self.where(key)}: {msg}")

    @contextmanager
    def context(self) -> Iterator[None]:
        """Re-raise builder errors with this table's file and key path."""
        try:
            yield
        except _TableError:
            raise
        except ConfigError as exc:
            raise _TableError(f"{self.where('')}: {exc}") from None

    def has(self, key: str) -> bool:
        self.seen.add(key)
        return key in self.data

    def raw(self, key: str, default: Any = None) -> Any:
        self.seen.add(key)
        return self.data.get(key, default)

    def num(
        self,
        key: str,
        default: float | None = None,
        *,
        positive: bool = False,
        nonneg: bool = False,
    ) -> float:
        self.seen.add(key)
        if key not in self.data:
            if default is None:
                self.missing(key, "a number")
            return float(default)  # type: ignore[arg-type]
        v = self.data[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            self.fail(key, f"expected a finite number, got {v!r}")
        if positive and v <= 0:
            self.fail(key, f"expected a positive number, got {v!r}")
        if nonneg and v < 0:
            self.fail(key, f"expected a number >= 0, got {v!r}")
        return float(v)

    def integer(
        self,
        key: str,
        default: int | None = None,
        *,
        minimum: int = 0,
        maximum: int | None = None,
    ) -> int:
        self.seen.add(key)
        if key not in self.data:
            if default is None:
                self.missing(key, "an integer")
            return int(default)  # type: ignore[arg-type]
        v = self.data[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
            self.fail(key, f"expected an integer >= {minimum}, got {v!r}")
        if maximum is not None and v > maximum:
            self.fail(key, f"{v} is more than the limit of {maximum}")
        return int(v)

    def text(
        self, key: str, default: str | None = None, *, choices: Sequence[str] | None = None
    ) -> str:
        self.seen.add(key)
        if key not in self.data:
            if default is None:
                self.missing(key, "a string")
            return str(default)
        v = self.data[key]
        if not isinstance(v, str):
            self.fail(key, f"expected a string, got {v!r}")
        if choices is not None and v not in choices:
            self.fail(
                key,
                f"expected one of {', '.join(map(repr, choices))}, "
                f"got {v!r}{did_you_mean(v, choices)}",
            )
        return str(v)

    def boolean(self, key: str, default: bool) -> bool:
        self.seen.add(key)
        v = self.data.get(key, default)
        if not isinstance(v, bool):
            self.fail(key, f"expected true or false, got {v!r}")
        return bool(v)

    def vec(self, key: str, n: int, default: Sequence[float] | None = None) -> tuple[float, ...]:
        self.seen.add(key)
        if key not in self.data:
            if default is None:
                self.missing(key, f"a list of {n} numbers")
            return tuple(float(x) for x in default)  # type: ignore[union-attr]
        v = self.data[key]
        if (
            not isinstance(v, list)
            or len(v) != n
            or any(
                isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x)
                for x in v
            )
        ):
            self.fail(key, f"expected a list of {n} finite numbers, got {v!r}")
        return tuple(float(x) for x in v)

    def sizes(self, key: str, default: Sequence[float] | None = None) -> tuple[float, float]:
        v = self.vec(key, 2, default)
        if not (v[0] > 0 and v[1] > 0):
            self.fail(key, f"expected [lx, ly] of positive sizes, got {list(v)!r}")
        return (v[0], v[1])

    def rect(self, key: str, default: Rect | None = None) -> Rect:
        r = self.vec(key, 4, default)
        if not (r[0] < r[2] and r[1] < r[3]):
            self.fail(key, f"expected [x0, y0, x1, y1] with x0 < x1 and y0 < y1, got {list(r)!r}")
        return (r[0], r[1], r[2], r[3])

    def tables(self, key: str) -> list[_Table]:
        self.seen.add(key)
        v = self.data.get(key, [])
        if not isinstance(v, list):
            self.fail(key, f"expected an array of tables ([[{key}]]), got {type(v).__name__}")
        return [
            _Table(item, f"{self.path}.{key}[{i}]" if self.path else f"{key}[{i}]", self.source)
            for i, item in enumerate(v)
        ]

    def material(self, key: str, default: str) -> Material:
        self.seen.add(key)
        v = self.data.get(key, default)
        if isinstance(v, str):
            if v not in TEXTURES:
                self.fail(key, f"unknown texture {v!r}{did_you_mean(v, TEXTURES)}")
            return Material(v)
        t = _Table(v, f"{self.path}.{key}", self.source)
        m = Material(
            texture=t.text("texture", default, choices=TEXTURES),
            albedo=t.num("albedo", 0.5, positive=True),
            contrast=t.num("contrast", 1.0, nonneg=True),
            scale=t.num("scale", 1.0, positive=True),
        )
        t.done()
        if m.albedo > 1:
            t.fail("albedo", f"expected a reflectance in (0, 1], got {m.albedo}")
        return m

    def done(self) -> None:
        for k in self.data:
            if k not in self.seen:
                self.fail(k, f"unknown key{did_you_mean(k, sorted(self.seen))}")


_OBSTACLE_TYPES = ("box", "slab", "cylinder", "bush", "table", "chair")


def world_from_dict(data: Mapping[str, Any], *, source: str = "", path: str = "world") -> World:
    """Build a :class:`World` from a parsed TOML table.

    Parameters
    ----------
    data : mapping
        The world table. Keys: ``bounds`` ``[x0, y0, x1, y1]``, ``illuminance``, ``sky``,
        ``start`` ``[x, y, yaw_deg]``, and arrays of tables ``floors``, ``stairs``,
        ``walls``, ``obstacles``, ``people``, ``crowds``, ``rings``, ``lights`` (see the
        README section "Simulator" for each item's keys).
    source : str
        The file name, for error messages.
    path : str
        The table's key path, for error messages.

    Raises
    ------
    ConfigError
        Naming ``source``, the key path (e.g. ``world.obstacles[3].radius``) and, for an
        unknown key, the closest known key.
    """
    t = _Table(data, path, source)
    sx, sy, syaw = t.vec("start", 3, (0.0, 0.0, 0.0))
    bounds = t.rect("bounds")
    b = WorldBuilder(
        bounds=bounds,
        illuminance=t.num("illuminance", 1.0, positive=True),
        sky=t.num("sky", 0.6, nonneg=True),
        start=(sx, sy, math.radians(syaw)),
        name=t.text("name", ""),
    )
    for f in t.tables("floors"):
        b.floor(
            f.rect("rect"),
            z=f.num("z", 0.0),
            material=f.material("material", "carpet"),
            light=f.num("light", 1.0, nonneg=True),
            name=f.text("name", ""),
        )
        f.done()
    for s in t.tables("stairs"):
        with s.context():
            b.stairs(
                s.rect("rect"),
                z_bottom=s.num("z_bottom"),
                z_top=s.num("z_top"),
                steps=s.integer("steps", minimum=1, maximum=MAX_STAIR_STEPS),
                up=s.text("up", "+x", choices=("+x", "-x", "+y", "-y")),
                material=s.material("material", "concrete"),
                light=s.num("light", 1.0, nonneg=True),
                name=s.text("name", "stairs"),
            )
        s.done()
    for w in t.tables("walls"):
        doors = []
        for d in w.tables("doorways"):
            doors.append((d.num("at", nonneg=True), d.num("width", positive=True)))
            d.done()
        with w.context():
            b.wall(
                w.vec("from", 2),
                w.vec("to", 2),
                thickness=w.num("thickness", 0.1, positive=True),
                height=w.num("height", 2.5, positive=True),
                z0=w.num("z0", 0.0),
                doorways=doors,
                material=w.material("material", "wall_rich"),
                light=w.num("light", 1.0, nonneg=True),
                name=w.text("name", w.path),
            )
        w.done()
    for o in t.tables("obstacles"):
        kind = o.text("type", choices=_OBSTACLE_TYPES)
        # a disabled obstacle is checked as an enabled one (a typo in it must not pass, and
        # `--set world.obstacles[i].enabled=true` must give a valid world), then left out
        ob = b if o.boolean("enabled", True) else WorldBuilder(bounds=bounds)
        name = o.text("name", o.path)
        light = o.num("light", 1.0, nonneg=True)
        x, y = o.num("x"), o.num("y")
        yaw = math.radians(o.num("yaw_deg", 0.0))
        with o.context():
            if kind == "box":
                ob.box(
                    x,
                    y,
                    size=o.sizes("size"),
                    z0=o.num("z0", 0.0),
                    height=o.num("height", positive=True),
                    yaw=yaw,
                    material=o.material("material", "wall_rich"),
                    light=light,
                    name=name,
                )
            elif kind == "slab":
                ob.slab(
                    x,
                    y,
                    size=o.sizes("size"),
                    z=o.num("z", positive=True),
                    thickness=o.num("thickness", 0.04, positive=True),
                    yaw=yaw,
                    material=o.material("material", "wall_rich"),
                    light=light,
                    name=name,
                )
            elif kind == "cylinder":
                ob.cylinder(
                    x,
                    y,
                    radius=o.num("radius", positive=True),
                    height=o.num("height", positive=True),
                    z0=o.num("z0", 0.0),
                    material=o.material("material", "concrete"),
                    light=light,
                    name=name,
                )
            elif kind == "bush":
                ob.bush(
                    x,
                    y,
                    radius=o.num("radius", 0.5, positive=True),
                    height=o.num("height", 0.9, positive=True),
                    light=light,
                    name=name,
                )
            elif kind == "table":
                ob.table(
                    x,
                    y,
                    size=o.sizes("size", (1.2, 0.6)),
                    height=o.num("height", 0.72, positive=True),
                    yaw=yaw,
                    leg_radius=o.num("leg_radius", 0.025, positive=True),
                    material=o.material("material", "wall_rich"),
                    light=light,
                    name=name,
                )
            else:
                ob.chair(
                    x,
                    y,
                    yaw=yaw,
                    size=o.num("size", 0.45, positive=True),
                    seat_height=o.num("seat_height", 0.45, positive=True),
                    back_height=o.num("back_height", 0.85, positive=True),
                    material=o.material("material", "wall_rich"),
                    light=light,
                    name=name,
                )
        o.done()
    for p in t.tables("people"):
        area = p.rect("area") if p.has("area") else None
        goal = p.vec("goal", 2) if p.has("goal") else None
        person: dict[str, Any] = dict(
            x=p.num("x"),
            y=p.num("y"),
            behaviour=p.text("behaviour", "random_walk", choices=BEHAVIOURS),
            speed_m_s=p.num("speed", 0.8, nonneg=True),
            radius_m=p.num("radius", 0.22, positive=True),
            height_m=p.num("height", 1.7, positive=True),
            area=area,
            goal=(goal[0], goal[1]) if goal else None,
            stop_gap_m=p.num("stop_gap", 0.3, nonneg=True),
            pause_s=p.num("pause", 2.0, nonneg=True),
            start_s=p.num("start", 0.0, nonneg=True),
            material=p.material("material", "cloth"),
            name=p.text("name", p.path),
        )
        with p.context():
            b.person(PersonSpec(**person))
        p.done()
    for c in t.tables("crowds"):
        mix_t = _Table(c.raw("mix", {"random_walk": 1.0}), f"{c.path}.mix", source)
        mix = []
        for k in mix_t.data:
            if k not in BEHAVIOURS:
                mix_t.fail(k, f"unknown behaviour{did_you_mean(k, BEHAVIOURS)}")
            mix.append((k, mix_t.num(k, nonneg=True)))
        if not mix or sum(w for _, w in mix) <= 0:
            mix_t.fail("", "expected positive weights for at least one behaviour")
        goal = c.vec("goal", 2) if c.has("goal") else None
        lo, hi = c.vec("speed", 2, (0.5, 1.1))
        if not 0 <= lo <= hi:
            c.fail("speed", f"expected [min, max] with 0 <= min <= max, got {[lo, hi]!r}")
        crowd: dict[str, Any] = dict(
            count=c.integer("count", minimum=0, maximum=MAX_CROWD),
            area=c.rect("area"),
            mix=tuple(mix),
            speed_m_s=(lo, hi),
            goal=(goal[0], goal[1]) if goal else None,
            start_s=c.num("start", 0.0, nonneg=True),
        )
        with c.context():
            b.crowd(CrowdSpec(**crowd))
        c.done()
    for r in t.tables("rings"):
        ring: dict[str, Any] = dict(
            children=r.integer("children", 8, minimum=3, maximum=MAX_RING_CHILDREN),
            radius_m=r.num("radius", 1.0, positive=True),
            child_radius_m=r.num("child_radius", 0.15, positive=True),
            height_m=r.num("height", 1.15, positive=True),
            hand_height_m=r.num("hand_height", 0.7, positive=True),
            angular_speed_rad_s=r.num("angular_speed", 0.25),
            follow_m_s=r.num("follow_speed", 0.1, nonneg=True),
            approach_m=r.num("approach", 1.5, nonneg=True),
            start_s=r.num("start", 0.0, nonneg=True),
            material=r.material("material", "cloth"),
        )
        chord = 2 * ring["radius_m"] * math.sin(math.pi / ring["children"])
        if chord <= 2 * ring["child_radius_m"]:
            r.fail(
                "radius",
                f"children (radius {ring['child_radius_m']} m) overlap on a ring of "
                f"radius {ring['radius_m']} m",
            )
        with r.context():
            b.ring(RingSpec(**ring))
        r.done()
    for lt in t.tables("lights"):
        b.light(lt.rect("rect"), lt.num("level", nonneg=True))
        lt.done()
    t.done()
    with t.context():
        return b.build()
    raise AssertionError("unreachable")  # pragma: no cover
