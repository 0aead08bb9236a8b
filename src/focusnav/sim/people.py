"""Moving people and their behaviours, seeded by the episode's rng.

People are kinematic: each cycle they move towards a target chosen by their behaviour at
their walking speed, and never step closer than :data:`KEEP_GAP_M` to the robot's body,
so every contact in a run is one the robot drove into. A step that would come closer is
taken around the robot instead (sideways, towards the target), or not at all; a walking
person the robot has driven to within :data:`KEEP_GAP_M` steps back, away from it (people
get out of the way; without it a herder and a robot that cannot see it pressed against
each other for the rest of the run). ``static`` people stand their ground. They walk
through furniture (the sim does not plan their paths); keep their areas clear of it.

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
from dataclasses import dataclass

import numpy as np

from focusnav.sim.primitives import Box, Cylinder, Primitive
from focusnav.sim.world import PersonSpec, Rect, RingSpec, World

__all__ = ["KEEP_GAP_M", "Crowd", "Person", "Ring"]

#: People stop rather than come closer than this to the robot's body (m).
KEEP_GAP_M = 0.05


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

    def _waypoint(self, rng: np.random.Generator) -> tuple[float, float]:
        x0, y0, x1, y1 = self.area
        return (float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1)))

    def _target(
        self,
        t: float,
        dt: float,
        rx: float,
        ry: float,
        ryaw: float,
        rr: float,
        rng: np.random.Generator,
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
                self.target = self._waypoint(rng)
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
    ) -> None:
        """Move for ``dt`` seconds; ``(rx, ry, ryaw)`` the robot's pose, ``rr`` its radius."""
        s = self.spec
        walking = s.behaviour != "static" and t >= s.start_s
        ox, oy = self.x - rx, self.y - ry
        dist = math.hypot(ox, oy)
        if walking and dist - rr - s.radius_m < KEEP_GAP_M and dist > 1e-9:
            # the robot drove up to (or into) them: step back, straight away from it
            back = s.speed_m_s * dt
            self.x, self.y = self.x + ox / dist * back, self.y + oy / dist * back
            return
        target = self._target(t, dt, rx, ry, ryaw, rr, rng)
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
        nx, ny = self.x + dx / d * step, self.y + dy / d * step
        if self._clear(nx, ny, rx, ry, rr):
            self.x, self.y = nx, ny
            return
        # the straight step would touch the robot: go round it, on the side of the target
        if dist < 1e-9:
            return
        tx, ty = -oy / dist, ox / dist
        if tx * dx + ty * dy < 0:
            tx, ty = -tx, -ty
        nx, ny = self.x + tx * step, self.y + ty * step
        if self._clear(nx, ny, rx, ry, rr):
            self.x, self.y = nx, ny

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

    def step(self, t: float, dt: float, rx: float, ry: float, rr: float) -> None:
        s = self.spec
        if t < s.start_s:
            return
        if not self.active:
            self.cx, self.cy, self.radius = rx, ry, s.radius_m + s.approach_m
        old = (self.cx, self.cy, self.radius, self.angle)
        if self.radius > s.radius_m:
            self.radius = max(s.radius_m, self.radius - 0.5 * dt)
        self.angle += s.angular_speed_rad_s * dt
        d = math.hypot(rx - self.cx, ry - self.cy)
        if d > 0.05:
            f = min(s.follow_m_s * dt, d) / d
            self.cx += (rx - self.cx) * f
            self.cy += (ry - self.cy) * f
        if any(p.distance_xy(rx, ry) - rr < KEEP_GAP_M for p in self.primitives(0.0)):
            self.cx, self.cy, self.radius, self.angle = old  # would touch the robot: hold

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
        self.people: list[Person] = []
        for spec in world.people:
            self.people.append(Person(spec, spec.x, spec.y, spec.area or world.bounds))
        sx, sy, _ = world.start
        for k, c in enumerate(world.crowds):
            names = [b for b, _ in c.mix]
            w = np.array([wt for _, wt in c.mix], dtype=np.float64)
            for i in range(c.count):
                for _ in range(100):  # not on the robot's start
                    x, y = (
                        float(rng.uniform(c.area[0], c.area[2])),
                        float(rng.uniform(c.area[1], c.area[3])),
                    )
                    if math.hypot(x - sx, y - sy) > 1.0:
                        break
                behaviour = names[int(rng.choice(len(names), p=w / w.sum()))]
                spec = PersonSpec(
                    x=x,
                    y=y,
                    behaviour=behaviour,
                    speed_m_s=float(rng.uniform(*c.speed_m_s)),
                    radius_m=float(rng.uniform(0.18, 0.25)),
                    height_m=float(rng.uniform(1.1, 1.9)),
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
            p.step(t, dt, rx, ry, ryaw, rr, self.rng)
        for r in self.rings:
            r.step(t, dt, rx, ry, rr)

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
