"""People: behaviours, the keep-gap rule, rings, seeding."""

from __future__ import annotations

import math

import numpy as np
import pytest

from focusnav._util import ConfigError
from focusnav.sim.people import KEEP_GAP_M, Crowd
from focusnav.sim.world import CrowdSpec, PersonSpec, RingSpec, WorldBuilder

R = 0.2413


def _world(**people):
    b = WorldBuilder(bounds=(-10, -10, 10, 10)).floor((-10, -10, 10, 10))
    for p in people.get("people", []):
        b.person(p)
    for c in people.get("crowds", []):
        b.crowd(c)
    for r in people.get("rings", []):
        b.ring(r)
    return b.build()


def _run(crowd, seconds, robot=(0.0, 0.0, 0.0), dt=0.05):
    t = 0.0
    for _ in range(int(seconds / dt)):
        t += dt
        crowd.step(t, dt, *robot, R)


def test_crowd_placement_and_walks_depend_only_on_the_seed() -> None:
    w = _world(
        crowds=[
            CrowdSpec(count=12, area=(-8, -8, 8, 8), mix=(("random_walk", 1.0), ("approach", 1.0)))
        ]
    )
    pos = []
    for seed in (3, 3, 4):
        c = Crowd(w, rng=np.random.default_rng(seed))
        _run(c, 5.0)
        pos.append([(p.x, p.y) for p in c.people])
    assert pos[0] == pos[1]
    assert pos[0] != pos[2]


def test_approacher_stops_short_of_the_robot() -> None:
    w = _world(
        people=[
            PersonSpec(
                x=5.0, y=0.0, behaviour="approach", speed_m_s=1.0, stop_gap_m=0.3, pause_s=3.0
            )
        ]
    )
    c = Crowd(w, rng=np.random.default_rng(0))
    _run(c, 6.0)
    p = c.people[0]
    gap = math.hypot(p.x, p.y) - R - p.spec.radius_m
    assert 0.25 < gap < 0.36


def test_an_approacher_stays_in_its_area() -> None:
    """A robot outside the approacher's area is watched from the area's nearest point: the
    person walks there, not out of the area (the lounge student had left the building)."""
    area = (2.0, -1.0, 6.0, 1.0)
    spec = PersonSpec(
        x=5.0, y=0.0, behaviour="approach", speed_m_s=1.0, stop_gap_m=0.3, pause_s=1.0, area=area
    )
    c = Crowd(_world(people=[spec]), rng=np.random.default_rng(0))
    xs, ys = [], []
    t, dt = 0.0, 0.05
    for _ in range(int(60.0 / dt)):
        t += dt
        c.step(t, dt, 0.0, 0.0, 0.0, R)  # the robot at the origin, 2 m outside the area
        xs.append(c.people[0].x)
        ys.append(c.people[0].y)
    assert min(xs) >= area[0] - 1e-9 and max(xs) <= area[2] + 1e-9
    assert min(ys) >= area[1] - 1e-9 and max(ys) <= area[3] + 1e-9
    assert min(xs) < area[0] + 0.15  # it did come to the edge nearest the robot
    assert max(xs) - min(xs) > 0.5  # and walked on from there (a waypoint, then back)
    # a robot inside the area is approached as before, to stop_gap_m short
    c = Crowd(_world(people=[spec]), rng=np.random.default_rng(0))
    t = 0.0
    while c.people[0].phase == "go" and t < 8.0:
        t += dt
        c.step(t, dt, 3.0, 0.0, 0.0, R)
    p = c.people[0]
    assert p.phase == "away"  # it got there and paused
    assert 0.25 < math.hypot(p.x - 3.0, p.y) - R - p.spec.radius_m < 0.36


@pytest.mark.parametrize("stop_gap", [0.0, 0.02])
def test_an_approacher_with_a_stop_gap_under_the_keep_gap_still_pauses(stop_gap: float) -> None:
    """People keep KEEP_GAP_M from the robot, so a smaller stop gap is never reached: the
    approach ends at the keep gap (it had pressed against the robot for ever)."""
    spec = PersonSpec(x=3.0, y=0.0, behaviour="approach", speed_m_s=1.0, stop_gap_m=stop_gap,
                      pause_s=2.0)  # fmt: skip
    c = Crowd(_world(people=[spec]), rng=np.random.default_rng(0))
    t, dt, phases = 0.0, 0.05, set()
    for _ in range(int(10.0 / dt)):
        t += dt
        c.step(t, dt, 0.0, 0.0, 0.0, R)
        phases.add(c.people[0].phase)
    assert "away" in phases


def test_nobody_walks_into_the_robot() -> None:
    w = _world(
        crowds=[CrowdSpec(count=20, area=(-2, -2, 2, 2), mix=(("random_walk", 1.0), ("herd", 1.0)))]
    )
    c = Crowd(w, rng=np.random.default_rng(1))
    t = 0.0
    for _ in range(400):
        t += 0.05
        c.step(t, 0.05, 0.0, 0.0, 0.0, R)
        for prim in c.primitives():
            assert prim.distance_xy(0.0, 0.0) - R >= KEEP_GAP_M - 1e-9


def test_herder_walks_alongside_on_the_side_away_from_the_goal() -> None:
    # goal to the robot's left (+y): the herder stands on its right (-y), ahead
    w = _world(people=[PersonSpec(x=0.0, y=-3.0, behaviour="herd", speed_m_s=1.0, goal=(0.0, 8.0))])
    c = Crowd(w, rng=np.random.default_rng(0))
    _run(c, 8.0)
    p = c.people[0]
    assert p.x == pytest.approx(0.9, abs=0.05) and p.y == pytest.approx(-0.5, abs=0.05)


def test_herder_goes_round_a_robot_in_its_way() -> None:
    # from behind the robot, the straight line to its spot (ahead, on the right) crosses the
    # robot: the herder walks round it instead of waiting at its back for ever
    w = _world(people=[PersonSpec(x=-2.0, y=0.0, behaviour="herd", speed_m_s=1.0, goal=(0.0, 8.0))])
    c = Crowd(w, rng=np.random.default_rng(0))
    p = c.people[0]
    t = 0.0
    for _ in range(300):
        t += 0.05
        c.step(t, 0.05, 0.0, 0.0, 0.0, R)
        assert math.hypot(p.x, p.y) - R - p.spec.radius_m >= KEEP_GAP_M - 1e-9
    assert p.x == pytest.approx(0.9, abs=0.05) and p.y == pytest.approx(-0.5, abs=0.05)


@pytest.mark.parametrize("behaviour", ["herd", "random_walk", "approach"])
def test_a_walker_the_robot_drives_into_steps_back(behaviour: str) -> None:
    w = _world(people=[PersonSpec(x=1.0, y=0.0, behaviour=behaviour, speed_m_s=0.4)])
    c = Crowd(w, rng=np.random.default_rng(0))
    p = c.people[0]
    # the robot has driven up to 1 cm from the person (they never come that close)
    rx = p.x - (R + p.spec.radius_m + 0.01)
    before = (p.x, p.y)
    c.step(1.0, 0.25, rx, 0.0, 0.0, R)
    gap = math.hypot(p.x - rx, p.y) - R - p.spec.radius_m
    assert p.x > before[0] and p.y == pytest.approx(before[1])  # straight away from it
    assert gap == pytest.approx(0.01 + 0.4 * 0.25)


def test_a_static_person_stands_their_ground() -> None:
    w = _world(people=[PersonSpec(x=1.0, y=0.0, behaviour="static")])
    c = Crowd(w, rng=np.random.default_rng(0))
    p = c.people[0]
    c.step(1.0, 0.25, p.x - (R + p.spec.radius_m + 0.01), 0.0, 0.0, R)
    assert (p.x, p.y) == (1.0, 0.0)


def test_ring_closes_around_the_robot_and_holds_hands() -> None:
    w = _world(rings=[RingSpec(children=8, radius_m=1.0, approach_m=1.5)])
    c = Crowd(w, rng=np.random.default_rng(0))
    _run(c, 6.0, robot=(0.5, 0.0, 0.0))
    prims = c.primitives()
    kids = [p for p in prims if p.name.startswith("child")]
    hands = [p for p in prims if p.name.startswith("hands")]
    assert len(kids) == 8 and len(hands) == 8
    ring = c.rings[0]
    assert ring.radius == pytest.approx(1.0)
    for k in kids:
        assert math.hypot(k.x - ring.cx, k.y - ring.cy) == pytest.approx(1.0)
    # every direction out of the ring is closed at hand height (no gap wider than the robot)
    for a in np.linspace(0, 2 * math.pi, 72, endpoint=False):
        x, y = ring.cx + 1.0 * math.cos(a), ring.cy + 1.0 * math.sin(a)
        assert min(p.distance_xy(x, y) for p in prims) < R


# people and the world: no walking through walls, furniture or off a dropoff ---------------


def _inside(world, x, y, radius, height):
    """The obstacle a body at (x, y) overlaps above a 5 cm lip (the test's own geometry)."""
    z = world.floor_height(x, y)
    for o in world.obstacles:
        if o.z1 > z + 0.05 and o.z0 < z + height and o.distance_xy(x, y) < radius:
            return o
    return None


def _inside_anything(world, p) -> bool:
    return _inside(world, p.x, p.y, p.spec.radius_m, p.spec.height_m) is not None


def test_random_walkers_never_stand_inside_a_wall_or_a_pillar() -> None:
    # their area spans a wall without a door and a pillar: waypoints on both sides
    b = WorldBuilder(bounds=(-10, -10, 10, 10)).floor((-10, -10, 10, 10))
    b.wall((0.0, -8.0), (0.0, 8.0), thickness=0.2)
    b.cylinder(-3.0, 3.0, radius=0.6, height=2.0, name="pillar")
    b.crowd(CrowdSpec(count=8, area=(-6, -6, 6, 6), mix=(("random_walk", 1.0),)))
    w = b.build()
    c = Crowd(w, rng=np.random.default_rng(2))
    start = [(p.x, p.y) for p in c.people]
    t = 0.0
    for _ in range(1200):  # 60 s
        t += 0.05
        c.step(t, 0.05, 8.0, 8.0, 0.0, R)
        for p in c.people:
            assert not _inside_anything(w, p), (t, p.spec.name, p.x, p.y)
            assert math.copysign(1, p.x) == math.copysign(1, start[c.people.index(p)][0])
    # and they still walk: a waypoint behind the wall is given up for another
    moved = [math.hypot(p.x - x, p.y - y) for p, (x, y) in zip(c.people, start, strict=True)]
    assert min(moved) > 0.5


def test_a_walker_slides_along_a_wall_towards_its_waypoint() -> None:
    # the waypoint is ahead and to the side of a wall in the way: the walker turns aside
    b = WorldBuilder(bounds=(-10, -10, 10, 10)).floor((-10, -10, 10, 10))
    b.wall((2.0, -1.0), (2.0, 3.0), thickness=0.2, name="wall")
    b.person(
        PersonSpec(x=0.0, y=0.0, behaviour="random_walk", speed_m_s=1.0, area=(4, 2, 4.1, 2.1))
    )
    w = b.build()
    c = Crowd(w, rng=np.random.default_rng(0))
    p = c.people[0]
    p.target = (4.0, 0.0)  # straight through the wall (its far end is at y = 3)
    xs = []
    for k in range(40):
        c.step(0.05 * (k + 1), 0.05, -8.0, -8.0, 0.0, R)
        assert not _inside_anything(w, p)
        xs.append(p.x)
    assert xs[-1] == pytest.approx(2.0 - 0.1 - p.spec.radius_m, abs=0.06)  # at the wall
    assert abs(p.y) > 0.3  # and moving along it


def test_people_do_not_walk_off_a_dropoff_but_do_climb_a_stair() -> None:
    b = WorldBuilder(bounds=(-10, -10, 10, 10))
    b.floor((-10, -10, 0, 10))  # upper level
    b.floor((0, -10, 10, 10), z=-1.0)  # a 1 m drop beyond x = 0
    b.floor((-10, 5, 0, 10), z=0.15)  # a 15 cm step up in the north-west
    b.person(PersonSpec(x=-1.0, y=0.0, behaviour="random_walk", speed_m_s=1.0, area=(-6, -3, 6, 3)))
    b.person(PersonSpec(x=-3.0, y=3.0, behaviour="random_walk", speed_m_s=1.0, area=(-6, 3, -1, 9)))
    b.start(-8.0, -8.0)
    w = b.build()
    c = Crowd(w, rng=np.random.default_rng(0))
    walker, climber = c.people
    levels = set()
    t = 0.0
    for _ in range(2400):  # 120 s
        t += 0.05
        c.step(t, 0.05, -8.0, -8.0, 0.0, R)
        assert w.floor_height(walker.x, walker.y) == 0.0, (t, walker.x)
        levels.add(w.floor_height(climber.x, climber.y))
    assert levels == {0.0, 0.15}


def test_a_herder_keeps_out_of_a_wall_beside_the_robot() -> None:
    # the robot drives along a wall 0.7 m to its right: the herder's spot (0.5 m to the
    # right) is inside the wall, so it walks as close as it can, on the robot's side
    b = WorldBuilder(bounds=(-10, -10, 10, 10)).floor((-10, -10, 10, 10))
    b.wall((-10.0, -0.75), (10.0, -0.75), thickness=0.1, name="wall")
    b.person(PersonSpec(x=-2.0, y=0.5, behaviour="herd", speed_m_s=1.0, goal=(0.0, 8.0)))
    w = b.build()
    c = Crowd(w, rng=np.random.default_rng(0))
    p = c.people[0]
    t, rx = 0.0, -3.0
    for _ in range(400):
        t += 0.05
        rx += 0.2 * 0.05
        c.step(t, 0.05, rx, 0.0, 0.0, R)
        assert not _inside_anything(w, p)
        assert p.y > -0.75  # never on the wall's far side
        assert math.hypot(p.x - rx, p.y) - R - p.spec.radius_m >= KEEP_GAP_M - 1e-9


def test_a_walker_backed_against_a_wall_steps_aside() -> None:
    b = WorldBuilder(bounds=(-10, -10, 10, 10)).floor((-10, -10, 10, 10))
    b.wall((1.5, -5.0), (1.5, 5.0), thickness=0.1, name="wall")
    b.person(PersonSpec(x=1.2, y=0.0, behaviour="random_walk", speed_m_s=0.4))
    w = b.build()
    c = Crowd(w, rng=np.random.default_rng(0))
    p = c.people[0]
    rx = p.x - (R + p.spec.radius_m + 0.01)  # the robot drove up to it, the wall behind it
    c.step(1.0, 0.25, rx, 0.0, 0.0, R)
    assert not _inside_anything(w, p)
    assert abs(p.y) > 0.05  # aside, along the wall
    assert math.hypot(p.x - rx, p.y) > R + p.spec.radius_m + 0.01


def test_crowds_are_placed_clear_of_obstacles() -> None:
    b = WorldBuilder(bounds=(-10, -10, 10, 10)).floor((-10, -10, 10, 10))
    b.box(0.0, 0.0, size=(3.0, 3.0), height=1.0, name="block")  # most of the area
    b.crowd(CrowdSpec(count=30, area=(-2, -2, 2, 2), mix=(("static", 1.0),)))
    b.start(-8.0, -8.0)
    w = b.build()
    for seed in range(5):
        c = Crowd(w, rng=np.random.default_rng(seed))
        assert not any(_inside_anything(w, p) for p in c.people)
    b2 = WorldBuilder(bounds=(-10, -10, 10, 10)).floor((-10, -10, 10, 10))
    b2.box(0.0, 0.0, size=(5.0, 5.0), height=1.0, name="block")  # all of it
    b2.crowd(CrowdSpec(count=1, area=(-2, -2, 2, 2)))
    b2.start(-8.0, -8.0)
    with pytest.raises(ConfigError, match=r"world\.crowds\[0\]: found no place to stand"):
        Crowd(b2.build(), rng=np.random.default_rng(0))


@pytest.mark.parametrize("wall_y", [1.5, 2.2, 2.5])
def test_a_ring_holds_still_rather_than_put_a_child_in_a_wall(wall_y: float) -> None:
    b = WorldBuilder(bounds=(-10, -10, 10, 10)).floor((-10, -10, 10, 10))
    b.wall((-10.0, wall_y), (10.0, wall_y), thickness=0.1, name="wall")
    b.ring(RingSpec(children=8, radius_m=1.0, approach_m=1.5))
    w = b.build()
    c = Crowd(w, rng=np.random.default_rng(0))
    t, rx, ry = 0.0, 0.0, 0.0
    for k in range(1000):
        t += 0.05
        if k >= 200:  # the robot walks away from the wall: the ring forms or closes
            ry -= 0.05 * 0.05
        c.step(t, 0.05, rx, ry, 0.0, R)
        for prim in c.primitives():
            if prim.name.startswith("child"):
                assert _inside(w, prim.x, prim.y, prim.radius, prim.z1 - prim.z0) is None
                assert prim.y < wall_y  # no hands through the wall either
    assert c.rings[0].active and c.rings[0].radius == pytest.approx(1.0)


def test_a_person_placed_inside_furniture_is_refused_at_load(tmp_path) -> None:
    from focusnav.sim import load_scenario

    f = tmp_path / "w.toml"
    f.write_text(
        'name = "w"\n[world]\nbounds = [-5, -5, 5, 5]\nstart = [0, 0, 0]\n'
        "[[world.floors]]\nrect = [-5, -5, 5, 5]\n"
        '[[world.obstacles]]\ntype = "box"\nx = 3\ny = 0\nsize = [1, 1]\nheight = 0.7\n'
        'name = "desk"\n'
        '[[world.people]]\nx = 3.2\ny = 0\nbehaviour = "random_walk"\n'
    )
    with pytest.raises(ConfigError, match=r"world\.people\[0\]: .* stands inside 'desk'"):
        load_scenario(str(f))
