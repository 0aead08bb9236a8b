"""Moving people and their behaviours, seeded by the episode's rng.

People are kinematic: each cycle they move towards a target chosen by their behaviour at
their walking speed, and never step closer than :data:`KEEP_GAP_M` to the robot's body,
so every contact in a run is one the robot drove into. A step that would come closer is
taken around the robot instead (sideways, towards the target), or not at all; a walking
person the robot has driven to within :data:`KEEP_GAP_M` steps back, away from it (people
get out of the way; without it a herder and a robot that cannot see it pressed against
each other for the rest of the run). ``static`` people stand their ground.

People do not walk through the world either (:class:`Footing`): a step that would put
their body inside a wall, a piece of furniture or a plant, or onto a floor more than
:data:`MAX_STEP_M` above or below theirs (a dropoff, not a stair), is turned 45 or 90
degrees aside (sliding along a wall), or not taken; a walker with no step left drops its
waypoint and draws another, and an approacher turns away. They do not plan paths: a
waypoint behind a wall is walked towards until the wall stops them. Waypoints and crowd
members are drawn where a person can stand. A ring forms only where its children and
their joined hands are clear of the world, and where closing in, turning or following the
robot would put either in an obstacle it does less (follows without closing, or without
turning) or holds still.

Behaviours (:data:`focusnav.sim.world.BEHAVIOURS`):

``static``       stands still.
``random_walk``  walks to random waypoints in its area, pausing 0..``pause_s`` at each.
``approach``     walks at the robot, stops ``stop_gap_m`` short, waits ``pause_s``, walks
                 to a random waypoint, and comes back; it stays in its area (a robot
                 outside it is approached to the area's nearest point).
``herd``         walks alongside the robot, 0.9 m ahead and 0.5 m to one side (in view of
                 the cameras; crowd members draw their own spot, 0.6-1.8 m ahead and
                 0.5-1.3 m aside), on the side away from ``goal`` so that the robot turns
                 towards the goal; without a goal the side alternates every ~20 s.
Rings            children holding hands close a circle around the robot and walk around
                 it while the circle's centre follows the robot (ring around the roses).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from focusnav._util import ConfigError
from focusnav.sim.primitives import Box, Cylinder, Primitive
from focusnav.sim.world import PersonSpec, Rect, RingSpec, World

__all__ = ["KEEP_GAP_M", "MAX_STEP_M", "Crowd", "Footing", "Person", "Ring"]

#: People stop rather than come closer than this to the robot's body (m).
KEEP_GAP_M = 0.05
#: People step up or down at most this much from one place to the next (m): a stair's
#: riser, not a dropoff or a raised platform.
MAX_STEP_M = 0.25
#: An obstacle whose top is at most this far above a person's floor is stepped over (m).
_LIP_M = 0.05
#: Turns (rad) tried, in this order, when the straight step is blocked by the world.
_DEFLECTIONS = (math.pi / 4, -math.pi / 4, math.pi / 2, -math.pi / 2)


def _turned(ux: float, uy: float, turn: float) -> tuple[float, float]:
    """The vector ``(ux, uy)`` turned by ``turn`` rad (counter-clockwise)."""
    c, si = math.cos(turn), math.sin(turn)
    return c * ux - si * uy, si * ux + c * uy


class Footing:
    """Where a person can stand in ``world``: on a floor, clear of every static obstacle.

    A body of ``radius`` and ``height`` stands at ``(x, y)`` when the floor there is within
    :data:`MAX_STEP_M` of ``from_z`` and no obstacle (a primitive that is not a floor) whose
    heights overlap the body's, above a :data:`_LIP_M` lip, comes within ``radius`` of the
    point. A NumPy pass over the obstacles' bounding circles leaves the exact footprint test
    to the few near ones.
    """

    def __init__(self, world: World) -> None:
        self.world = world
        self._obstacles = world.obstacles
        self._cx = np.array([o.x for o in self._obstacles], dtype=np.float64)
        self._cy = np.array([o.y for o in self._obstacles], dtype=np.float64)
        self._reach = np.array(
            [
                math.hypot(o.lx, o.ly) / 2 if isinstance(o, Box) else o.radius
                for o in self._obstacles
            ],
            dtype=np.float64,
        )

    def blocker(
        self, x: float, y: float, radius: float, height: float, z: float
    ) -> Primitive | None:
        """The first obstacle a body on floor level ``z`` at ``(x, y)`` overlaps, or None."""
        return self.first_blocker([x], [y], radius, height, z)

    def first_blocker(
        self, xs: Sequence[float], ys: Sequence[float], radius: float, height: float, z: float
    ) -> Primitive | None:
        """The first obstacle a body on level ``z`` at any of the points overlaps, or None."""
        if not self._obstacles or not xs:
            return None
        px, py = np.asarray(xs, dtype=np.float64), np.asarray(ys, dtype=np.float64)
        d = np.hypot(self._cx[None, :] - px[:, None], self._cy[None, :] - py[:, None])
        for i, j in zip(*np.nonzero(d < self._reach[None, :] + radius), strict=True):
            o = self._obstacles[j]
            if o.z1 > z + _LIP_M and o.z0 < z + height and o.distance_xy(xs[i], ys[i]) < radius:
                return o
        return None

    def can_stand(self, x: float, y: float, radius: float, height: float, from_z: float) -> bool:
        """Whether the body can stand at ``(x, y)`` coming from floor level ``from_z``."""
        z = self.world.floor_height(x, y)
        if not abs(z - from_z) <= MAX_STEP_M:  # no floor there (-inf), or a drop or a climb
            return False
        return self.blocker(x, y, radius, height, z) is None


@dataclass
class Person:
    """A walking person (state of one :class:`~focusnav.sim.world.PersonSpec`)."""

    spec: PersonSpec
    x: float
    y: float
    area: Rect
    target: tuple[float, float] | None = None
    wait_s: float = 0.0
    phase: str = "go"
    side: float = 1.0
    side_timer_s: float = 20.0
    ahead_m: float = 0.9
    lateral_m: float = 0.5

    def primitive(self, floor_z: float) -> Cylinder:
        s = self.spec
        return Cylinder(
            self.x,
            self.y,
            s.radius_m,
            floor_z,
            floor_z + s.height_m,
            material=s.material,
            kind="person",
            name=s.name,
        )

    def _waypoint(
        self, rng: np.random.Generator, footing: Footing | None = None
    ) -> tuple[float, float]:
        """A random point of the area; with ``footing``, one where the person can stand
        on their own level (up to 20 draws; the last one otherwise)."""
        x0, y0, x1, y1 = self.area
        z = self._floor_z(footing)
        for _ in range(20):
            w = (float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1)))
            if footing is None or self._stands(footing, w[0], w[1], z):
                break
        return w

    def _floor_z(self, footing: Footing | None) -> float:
        """Floor level under the person (0 without a world)."""
        if footing is None:
            return 0.0
        return footing.world.floor_height(self.x, self.y)

    def _stands(self, footing: Footing, x: float, y: float, from_z: float) -> bool:
        return footing.can_stand(x, y, self.spec.radius_m, self.spec.height_m, from_z)

    def _target(
        self,
        t: float,
        dt: float,
        rx: float,
        ry: float,
        ryaw: float,
        rr: float,
        rng: np.random.Generator,
        footing: Footing | None,
    ) -> tuple[float, float] | None:
        s = self.spec
        b = s.behaviour
        if b == "static" or t < s.start_s:
            return None
        if self.wait_s > 0:
            self.wait_s -= dt
            return None
        if b == "random_walk" or (b == "approach" and self.phase == "away"):
            if self.target is None:
                self.target = self._waypoint(rng, footing)
            if math.hypot(self.target[0] - self.x, self.target[1] - self.y) < 0.1:
                self.target = None
                self.wait_s = float(rng.uniform(0.0, s.pause_s))
                if b == "approach":
                    self.phase = "go"
                return None
            return self.target
        if b == "approach":
            gap = math.hypot(rx - self.x, ry - self.y) - rr - s.radius_m
            # towards the robot, but not out of its area: a robot outside it is watched
            # from the nearest point of the area, then the walk goes on
            x0, y0, x1, y1 = self.area
            tx, ty = min(max(rx, x0), x1), min(max(ry, y0), y1)
            at_edge = (tx, ty) != (rx, ry) and math.hypot(tx - self.x, ty - self.y) < 0.1
            # (people keep KEEP_GAP_M from the robot: a smaller stop gap is never reached)
            if gap <= max(s.stop_gap_m, KEEP_GAP_M) + 0.02 or at_edge:
                self.phase, self.wait_s, self.target = "away", s.pause_s, None
                return None
            return (tx, ty)
        # herd: walk alongside, slightly ahead, on the side away from the goal
        self.side_timer_s -= dt
        if s.goal is not None:
            gx, gy = s.goal[0] - rx, s.goal[1] - ry
            left = -math.sin(ryaw) * gx + math.cos(ryaw) * gy  # goal's lateral offset
            self.side = -1.0 if left > 0 else 1.0
        elif self.side_timer_s <= 0:
            self.side = -self.side
            self.side_timer_s = float(rng.uniform(15.0, 25.0))
        ahead, lateral = self.ahead_m, self.side * self.lateral_m
        c, si = math.cos(ryaw), math.sin(ryaw)
        return (rx + c * ahead - si * lateral, ry + si * ahead + c * lateral)

    def step(
        self,
        t: float,
        dt: float,
        rx: float,
        ry: float,
        ryaw: float,
        rr: float,
        rng: np.random.Generator,
        footing: Footing | None = None,
    ) -> None:
        """Move for ``dt`` seconds; ``(rx, ry, ryaw)`` the robot's pose, ``rr`` its radius;
        ``footing`` keeps the person out of the world's obstacles and off its dropoffs
        (None: an open floor)."""
        s = self.spec
        walking = s.behaviour != "static" and t >= s.start_s
        ox, oy = self.x - rx, self.y - ry
        dist = math.hypot(ox, oy)
        z = self._floor_z(footing)

        def free(x: float, y: float) -> bool:
            return footing is None or self._stands(footing, x, y, z)

        if walking and dist - rr - s.radius_m < KEEP_GAP_M and dist > 1e-9:
            # the robot drove up to (or into) them: step back, straight away from it
            # (or aside, along a wall behind them; hemmed in, they stay where they are)
            back = s.speed_m_s * dt
            for turn in (0.0, *_DEFLECTIONS):
                bx, by = _turned(ox, oy, turn)
                nx, ny = self.x + bx / dist * back, self.y + by / dist * back
                if free(nx, ny):
                    self.x, self.y = nx, ny
                    return
            return
        target = self._target(t, dt, rx, ry, ryaw, rr, rng, footing)
        if target is None:
            return
        dx, dy = target[0] - self.x, target[1] - self.y
        d = math.hypot(dx, dy)
        if d < 1e-9:
            return
        speed = s.speed_m_s
        if s.behaviour == "herd":
            speed = min(1.5 * speed, d / dt)  # catch up, then settle on the spot
        step = min(speed * dt, d)
        ux, uy = dx / d, dy / d
        nx, ny = self.x + ux * step, self.y + uy * step
        if not self._clear(nx, ny, rx, ry, rr):
            # the straight step would touch the robot: go round it, on the side of the target
            if dist < 1e-9:
                return
            tx, ty = -oy / dist, ox / dist
            if tx * dx + ty * dy < 0:
                tx, ty = -tx, -ty
            nx, ny = self.x + tx * step, self.y + ty * step
            if self._clear(nx, ny, rx, ry, rr) and free(nx, ny):
                self.x, self.y = nx, ny
            return
        if free(nx, ny):
            self.x, self.y = nx, ny
            return
        # the world is in the way: turn aside (along a wall, round a pillar), or give up
        for turn in _DEFLECTIONS:
            tx, ty = _turned(ux, uy, turn)
            nx, ny = self.x + tx * step, self.y + ty * step
            if self._clear(nx, ny, rx, ry, rr) and free(nx, ny):
                self.x, self.y = nx, ny
                return
        if s.behaviour == "random_walk" or (s.behaviour == "approach" and self.phase == "away"):
            self.target = None  # a waypoint it cannot reach: draw another
        elif s.behaviour == "approach":
            self.phase, self.wait_s, self.target = "away", s.pause_s, None

    def _clear(self, x: float, y: float, rx: float, ry: float, rr: float) -> bool:
        """Whether standing at ``(x, y)`` keeps :data:`KEEP_GAP_M` from the robot's body."""
        return math.hypot(x - rx, y - ry) - rr - self.spec.radius_m >= KEEP_GAP_M


@dataclass
class Ring:
    """Children holding hands around the robot (state of one :class:`RingSpec`)."""

    spec: RingSpec
    cx: float = math.nan
    cy: float = math.nan
    radius: float = math.nan
    angle: float = 0.0

    def _positions(self) -> list[tuple[float, float]]:
        n = self.spec.children
        return [
            (
                self.cx + self.radius * math.cos(self.angle + 2 * math.pi * k / n),
                self.cy + self.radius * math.sin(self.angle + 2 * math.pi * k / n),
            )
            for k in range(n)
        ]

    @property
    def active(self) -> bool:
        return math.isfinite(self.cx)

    def step(
        self, t: float, dt: float, rx: float, ry: float, rr: float, footing: Footing | None = None
    ) -> None:
        """Close and turn the ring for ``dt`` seconds; it holds still where it would touch
        the robot or, with ``footing``, where a child could not stand."""
        s = self.spec
        if t < s.start_s:
            return
        if not self.active:
            self.cx, self.cy, self.radius = rx, ry, s.radius_m + s.approach_m
            if footing is not None and not self._stands(footing):
                self.cx = math.nan  # no room for the ring here: it forms later, elsewhere
                return
        old = (self.cx, self.cy, self.radius, self.angle)
        if self.radius > s.radius_m:
            self.radius = max(s.radius_m, self.radius - 0.5 * dt)
        self.angle += s.angular_speed_rad_s * dt
        d = math.hypot(rx - self.cx, ry - self.cy)
        if d > 0.05:
            f = min(s.follow_m_s * dt, d) / d
            self.cx += (rx - self.cx) * f
            self.cy += (ry - self.cy) * f
        if self._touches(rx, ry, rr):
            self.cx, self.cy, self.radius, self.angle = old  # would touch the robot: hold
            return
        if footing is None or self._stands(footing):
            return
        # a child would stand in a wall: follow the robot without closing in, or without
        # turning either, or hold still
        new_c = (self.cx, self.cy)
        for radius, angle in ((old[2], self.angle), (old[2], old[3])):
            self.cx, self.cy, self.radius, self.angle = *new_c, radius, angle
            if self._stands(footing) and not self._touches(rx, ry, rr):
                return
        self.cx, self.cy, self.radius, self.angle = old

    def _touches(self, rx: float, ry: float, rr: float) -> bool:
        """Whether a child or the hands come within :data:`KEEP_GAP_M` of the robot's body."""
        return any(p.distance_xy(rx, ry) - rr < KEEP_GAP_M for p in self.primitives(0.0))

    def _stands(self, footing: Footing) -> bool:
        """Whether every child can stand where the ring puts them (on the centre's level),
        and no joined hands pass through an obstacle (checked every ~0.1 m of each span)."""
        z = footing.world.floor_height(self.cx, self.cy)
        r, h = self.spec.child_radius_m, self.spec.height_m
        pos = self._positions()
        if not all(footing.can_stand(x, y, r, h, z) for x, y in pos):
            return False
        xs: list[float] = []
        ys: list[float] = []
        for (ax, ay), (bx, by) in zip(pos, pos[1:] + pos[:1], strict=True):
            n = max(2, math.ceil(math.hypot(bx - ax, by - ay) / 0.1))
            for k in range(1, n):
                xs.append(ax + (bx - ax) * k / n)
                ys.append(ay + (by - ay) * k / n)
        return footing.first_blocker(xs, ys, 0.03, h, z) is None

    def primitives(self, floor_z: float) -> list[Primitive]:
        if not self.active:
            return []
        s = self.spec
        pos = self._positions()
        out: list[Primitive] = [
            Cylinder(
                x,
                y,
                s.child_radius_m,
                floor_z,
                floor_z + s.height_m,
                material=s.material,
                kind="person",
                name=f"child{k}",
            )
            for k, (x, y) in enumerate(pos)
        ]
        n = len(pos)
        for k in range(n):
            (ax, ay), (bx, by) = pos[k], pos[(k + 1) % n]
            L = math.hypot(bx - ax, by - ay) - 2 * s.child_radius_m
            if L <= 0:
                continue
            out.append(
                Box(
                    (ax + bx) / 2,
                    (ay + by) / 2,
                    L + 0.02,
                    0.06,
                    floor_z + s.hand_height_m - 0.05,
                    floor_z + s.hand_height_m + 0.05,
                    yaw=math.atan2(by - ay, bx - ax),
                    material=s.material,
                    kind="person",
                    name=f"hands{k}",
                )
            )
        return out


#: A crowd member's radius and height are drawn uniformly from these ranges (m).
_CROWD_RADIUS_M = (0.18, 0.25)
_CROWD_HEIGHT_M = (1.1, 1.9)


class Crowd:
    """All moving people of a world, created from its specs with the episode rng.

    Parameters
    ----------
    world : World
    rng : numpy.random.Generator
        Places the crowds' people, draws their behaviours, speeds and waypoints.
    """

    def __init__(self, world: World, *, rng: np.random.Generator) -> None:
        self.world = world
        self.rng = rng
        self.footing = Footing(world)
        self.people: list[Person] = []
        for spec in world.people:
            self.people.append(Person(spec, spec.x, spec.y, spec.area or world.bounds))
        sx, sy, _ = world.start
        for k, c in enumerate(world.crowds):
            names = [b for b, _ in c.mix]
            w = np.array([wt for _, wt in c.mix], dtype=np.float64)
            for i in range(c.count):
                for _ in range(100):  # not on the robot's start, not inside anything
                    x, y = (
                        float(rng.uniform(c.area[0], c.area[2])),
                        float(rng.uniform(c.area[1], c.area[3])),
                    )
                    # (checked for the widest and tallest body a crowd member can have)
                    z = world.floor_height(x, y)
                    if math.hypot(x - sx, y - sy) > 1.0 and self.footing.can_stand(
                        x, y, _CROWD_RADIUS_M[1], _CROWD_HEIGHT_M[1], z
                    ):
                        break
                else:
                    raise ConfigError(
                        f"world.crowds[{k}]: found no place to stand in its area {list(c.area)} "
                        "in 100 draws (clear of obstacles, on a floor, over 1 m from the "
                        "robot's start)"
                    )
                behaviour = names[int(rng.choice(len(names), p=w / w.sum()))]
                spec = PersonSpec(
                    x=x,
                    y=y,
                    behaviour=behaviour,
                    speed_m_s=float(rng.uniform(*c.speed_m_s)),
                    radius_m=float(rng.uniform(*_CROWD_RADIUS_M)),
                    height_m=float(rng.uniform(*_CROWD_HEIGHT_M)),
                    area=c.area,
                    goal=c.goal,
                    start_s=c.start_s,
                    name=f"crowd{k}[{i}]",
                )
                # each herder keeps its own spot beside the robot, so a crowd spreads out
                self.people.append(
                    Person(
                        spec,
                        x,
                        y,
                        c.area,
                        side=float(rng.choice([-1.0, 1.0])),
                        ahead_m=float(rng.uniform(0.6, 1.8)),
                        lateral_m=float(rng.uniform(0.5, 1.3)),
                    )
                )
        self.rings = [Ring(r) for r in world.rings]

    def step(self, t: float, dt: float, rx: float, ry: float, ryaw: float, rr: float) -> None:
        """Move everyone for ``dt`` seconds given the robot's pose and radius."""
        for p in self.people:
            p.step(t, dt, rx, ry, ryaw, rr, self.rng, self.footing)
        for r in self.rings:
            r.step(t, dt, rx, ry, rr, self.footing)

    def primitives(self) -> list[Primitive]:
        """The people as primitives standing on the floor under them."""
        out: list[Primitive] = []
        for p in self.people:
            z = self.world.floor_height(p.x, p.y)
            out.append(p.primitive(z if math.isfinite(z) else 0.0))
        for r in self.rings:
            if r.active:
                z = self.world.floor_height(r.cx, r.cy)
                out.extend(r.primitives(z if math.isfinite(z) else 0.0))
        return out
