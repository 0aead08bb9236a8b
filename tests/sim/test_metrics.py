"""Metrics: events are counted once, approaches and detections, doorways, stuck time."""

from __future__ import annotations

import math

import pytest

from focusnav.sim.metrics import APPROACH_M, MetricsRecorder
from focusnav.sim.primitives import Box, Cylinder
from focusnav.sim.robot import Nomad150, RobotState
from focusnav.sim.world import WorldBuilder

ROBOT = Nomad150()
R = ROBOT.radius_m


def _cliff():
    return (
        WorldBuilder(bounds=(-1, -3, 9, 3))
        .floor((-1, -3, 4, 3))
        .floor((4, -3, 9, 3), z=-0.5)
        .wall((1, -3), (1, -1), doorways=[(1.0, 0.838)])
        .build()
    )


def _feed(rec, xs, *, y=0.0, yaw=0.0, v=0.3, t0=0.0, dt=0.05, statics=(), people=(), reason=None):
    t = t0
    prev = (xs[0], y)
    for x in xs:
        t += dt
        s = RobotState(x, y, yaw, v=v)
        rec.substep(t, dt, prev, s, list(statics), list(people), False)
        rec.cycle(t, s, got_frame=True, got_depth=True, reason=reason, pipeline_state="ok")
        prev = (x, y)
    return t


def _drive(
    rec: MetricsRecorder,
    pts: list[tuple[float, float]],
    yaw: float,
    *,
    base_z: float = 0.0,
    v: float = 0.3,
    dt: float = 0.05,
) -> None:
    """Feed sub-steps and cycles along the points ``pts`` at one heading and level."""
    t, prev = 0.0, pts[0]
    for x, y in pts:
        t += dt
        s = RobotState(x, y, yaw, base_z=base_z, v=v)
        rec.substep(t, dt, prev, s, [], [], False)
        rec.cycle(t, s, got_frame=True, got_depth=True, reason="clear", pipeline_state="ok")
        prev = (x, y)


def test_distance_speed_and_frame_rate() -> None:
    rec = MetricsRecorder(_cliff(), ROBOT)
    xs = [0.01 * i for i in range(101)]
    _feed(rec, xs, y=2.0, dt=0.25)
    m = rec.result(wall_time_s=1.0)
    assert m["distance_m"] == pytest.approx(1.0)
    assert m["simulated_time_s"] == pytest.approx(101 * 0.25)
    assert m["mean_speed_m_s"] == pytest.approx(1.0 / (101 * 0.25))
    assert m["vision_frame_rate_hz"] == pytest.approx(4.0)


def test_head_on_approach_detected_before_the_edge() -> None:
    rec = MetricsRecorder(_cliff(), ROBOT)
    xs = [1.5 + 0.015 * i for i in range(100)]  # drives to x = 2.985
    t = _feed(rec, xs)
    _feed(rec, [2.985] * 4, t0=t, reason="dropoff-turn", v=0.0)
    m = rec.result(wall_time_s=1.0)
    assert m["dropoff_approaches"] == 1
    assert m["dropoff_detections"] == 1
    assert m["dropoff_approach_angles_deg"] == [0.0]
    assert m["false_dropoff_stops"] == 0
    starts = [e for e in rec.events if e.kind == "dropoff_approach"]
    assert 4.0 - starts[0].x - R == pytest.approx(APPROACH_M, abs=0.02)


def test_oblique_approach_angle_and_missed_detection() -> None:
    rec = MetricsRecorder(_cliff(), ROBOT)
    a = math.radians(60)
    pts = [(2.0 + 0.01 * i * math.cos(a), -2.0 + 0.01 * i * math.sin(a)) for i in range(330)]
    t, prev = 0.0, pts[0]
    for x, y in pts:
        t += 0.05
        s = RobotState(x, y, a, v=0.3)
        rec.substep(t, 0.05, prev, s, [], [], False)
        rec.cycle(t, s, got_frame=True, got_depth=True, reason="clear", pipeline_state="ok")
        prev = (x, y)
    m = rec.result(wall_time_s=1.0)
    assert m["dropoff_approaches"] == 1 and m["dropoff_detections"] == 0
    assert m["dropoff_approach_angles_deg"] == [pytest.approx(60.0, abs=0.1)]


def test_driving_along_the_edge_is_not_an_approach_and_a_dropoff_turn_far_away_is_false() -> None:
    """Driving parallel to the cliff edge (x = 4) with the body ~0.3 m from it is no approach
    (the edge is beside the robot, not ahead); the same points facing the edge are one. A
    dropoff turn entered 4 m from any edge, facing away, is one false stop."""
    path = [(3.45, -2.5 + 0.05 * i) for i in range(100)]  # y from -2.5 to 2.45
    assert 4.0 - 3.45 - R == pytest.approx(0.3, abs=0.1)
    rec = MetricsRecorder(_cliff(), ROBOT)
    _drive(rec, path, math.pi / 2)
    _feed(rec, [0.0] * 3, y=2.5, yaw=math.pi, reason="dropoff-turn", t0=10)
    m = rec.result(wall_time_s=1.0)
    assert m["dropoff_approaches"] == 0
    assert m["false_dropoff_stops"] == 1  # entering the turn once, not per cycle
    # positive control: the same points, heading at the edge
    facing = MetricsRecorder(_cliff(), ROBOT)
    _drive(facing, path, 0.0)
    assert facing.result(wall_time_s=1.0)["dropoff_approaches"] == 1


def test_contact_is_one_event_while_it_lasts() -> None:
    rec = MetricsRecorder(_cliff(), ROBOT)
    wall = Box(1.0, 0.0, 0.1, 1.0, 0.0, 2.0, name="w")
    x_touch = 1.0 - 0.05 - R
    _feed(
        rec,
        [x_touch - 0.1, x_touch, x_touch, x_touch, x_touch - 0.2, x_touch],
        y=0.0,
        statics=[wall],
    )
    person = Cylinder(0.0, 2.0 + R + 0.22 + 0.1, 0.22, 0.0, 1.7, kind="person", name="p")
    m = rec.result(wall_time_s=0.0)
    assert m["static_collisions"] == 2
    assert m["min_clearance_m"] == pytest.approx(0.0, abs=1e-9)
    rec2 = MetricsRecorder(_cliff(), ROBOT)
    _feed(rec2, [0.0] * 10, y=2.0, people=[person])
    m2 = rec2.result(wall_time_s=0.0)
    assert m2["human_contacts"] == 0
    assert m2["time_in_danger_s"] == pytest.approx(0.5)
    assert m2["min_clearance_m"] == pytest.approx(0.1)


def test_doorway_pass_counts_crossings() -> None:
    rec = MetricsRecorder(_cliff(), ROBOT)
    # doorway gap on x = 1 between y = -2.419 and -1.581; cross it twice
    xs = [0.0 + 0.1 * i for i in range(21)] + [2.0 - 0.1 * i for i in range(21)]
    _feed(rec, xs, y=-2.0)
    assert rec.result(wall_time_s=0.0)["doorway_passes"] == 2


def test_stuck_time_counts_long_stays_only() -> None:
    rec = MetricsRecorder(_cliff(), ROBOT)
    t = _feed(rec, [0.0] * 40, y=2.0, dt=0.25, v=0.0)  # 10 s still
    t = _feed(rec, [0.5, 1.0, 1.5, 2.0], y=2.0, dt=0.25, t0=t)
    _feed(rec, [2.0] * 8, y=2.0, dt=0.25, t0=t, v=0.0)  # 2 s: too short
    m = rec.result(wall_time_s=0.0)
    assert m["time_stuck_s"] == pytest.approx(10.0, abs=0.26)


def test_an_edge_behind_a_wall_is_not_an_approach() -> None:
    w = (
        WorldBuilder(bounds=(-1, -3, 9, 3))
        .floor((-1, -3, 4, 3))
        .floor((4, -3, 9, 3), z=-0.5)
        .wall((3.8, -3), (3.8, 3))
        .build()
    )
    rec = MetricsRecorder(w, ROBOT)
    _feed(rec, [1.5 + 0.015 * i for i in range(120)], statics=list(w.obstacles))
    assert rec.result(wall_time_s=0.0)["dropoff_approaches"] == 0


def test_an_edge_of_another_level_is_not_an_approach() -> None:
    """An edge ahead whose high side is another level (a raised platform's edge seen from the
    floor below) is no approach; the same drive on the platform's level is one.

    Room floor at z = 0, a platform (2, -1)-(3, 1) at z = 0.178. From (2.8, -1.6) at 75
    degrees the heading ray meets the platform's x = 3 edge 0.77 m ahead, and the robot is
    on that edge's high side of its line, so only the level check tells the two apart.
    """
    w = (
        WorldBuilder(bounds=(-1, -3, 9, 3))
        .floor((-1, -3, 9, 3))
        .floor((2, -1, 3, 1), z=0.178)
        .build()
    )
    a = math.radians(75)
    path = [(2.8 + 0.002 * i * math.cos(a), -1.6 + 0.002 * i * math.sin(a)) for i in range(5)]
    below = MetricsRecorder(w, ROBOT)
    _drive(below, path, a, base_z=0.0)
    assert below.result(wall_time_s=0.0)["dropoff_approaches"] == 0
    level = MetricsRecorder(w, ROBOT)  # positive control: on the platform's level
    _drive(level, path, a, base_z=0.178)
    assert level.result(wall_time_s=0.0)["dropoff_approaches"] == 1
