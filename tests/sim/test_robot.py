"""Nomad 150 kinematics: limits, acceleration, 3-D collisions, falls."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from focusnav import ConfigError
from focusnav.sim.primitives import Box, Cylinder
from focusnav.sim.robot import Nomad150, RobotState, body_overlaps, step_robot
from focusnav.sim.world import WorldBuilder

ROBOT = Nomad150()
R = ROBOT.radius_m


def _drive(state, v, w, seconds, *, solids=(), world=None, robot=ROBOT):
    fh = world.floor_height if world is not None else (lambda x, y: 0.0)
    dt = robot.cycle_s / robot.substeps
    hits, falls = [], 0
    for _ in range(round(seconds / dt)):
        b, fell = step_robot(state, v, w, dt, robot=robot, solids=list(solids), floor_height=fh)
        hits += b
        falls += fell
    return hits, falls


def test_paper_figures() -> None:
    assert ROBOT.diameter_m == pytest.approx(0.4826)
    assert ROBOT.max_speed_m_s == pytest.approx(0.3048)
    assert ROBOT.max_omega_rad_s == pytest.approx(math.radians(30), rel=1e-4)
    assert ROBOT.cycle_s == 0.25 and ROBOT.latency_cycles == 1


def test_acceleration_limit_then_speed_limit() -> None:
    s = RobotState(0.0, 0.0, 0.0)
    dt = 0.05
    step_robot(s, 10.0, 0.0, dt, robot=ROBOT, solids=[], floor_height=lambda x, y: 0.0)
    assert s.v == pytest.approx(ROBOT.max_accel_m_s2 * dt)
    _drive(s, 10.0, 0.0, 3.0)
    assert s.v == pytest.approx(ROBOT.max_speed_m_s)
    assert s.y == pytest.approx(0.0) and s.x > 0


@pytest.mark.parametrize("substeps", [1, 5, 50])
def test_stopping_and_starting_distances_are_the_ramp_formulas(substeps: int) -> None:
    """Under the acceleration limit a stop from v covers v^2 / 2a and a start from rest
    v^2 / 2a + v (T - v / a) by T, whatever the physics step (the area under the speed
    ramp; the speed at the end of each step times dt came out ~10 % short at 5 steps)."""
    robot = ROBOT.with_updates(substeps=substeps)
    v, a = ROBOT.max_speed_m_s, ROBOT.max_accel_m_s2
    s = RobotState(0.0, 0.0, 0.0, v=v)
    _drive(s, 0.0, 0.0, 1.0, robot=robot)
    assert s.v == 0.0 and s.x == pytest.approx(v * v / (2 * a), rel=1e-9)
    s = RobotState(0.0, 0.0, 0.0)
    _drive(s, 10.0, 0.0, 2.0, robot=robot)
    assert s.x == pytest.approx(v * v / (2 * a) + v * (2.0 - v / a), rel=1e-9)
    # the same for the heading: a stop from the top turn rate w turns w^2 / 2 alpha
    w, al = ROBOT.max_omega_rad_s, ROBOT.max_alpha_rad_s2
    s = RobotState(0.0, 0.0, 0.0, omega=w)
    _drive(s, 0.0, 0.0, 1.0, robot=robot)
    assert s.omega == 0.0 and s.yaw == pytest.approx(w * w / (2 * al), rel=1e-9)


def test_a_reversal_covers_the_area_under_its_ramp() -> None:
    """From +v commanded to -v: the speed ramps through zero for 2v/a s (covering nothing
    net), then backs at -v."""
    v, a = ROBOT.max_speed_m_s, ROBOT.max_accel_m_s2
    s = RobotState(0.0, 0.0, 0.0, v=v)
    _drive(s, -10.0, 0.0, 2.0)  # an over-limit command is clamped to -v
    assert s.v == pytest.approx(-v)
    assert s.x == pytest.approx(-v * (2.0 - 2 * v / a), rel=1e-9)


def test_turn_in_place_is_ccw_positive_and_limited() -> None:
    s = RobotState(1.0, 2.0, 0.0)
    _drive(s, 0.0, 5.0, 2.0)
    assert (s.x, s.y) == (1.0, 2.0)
    assert s.omega == pytest.approx(ROBOT.max_omega_rad_s)
    assert 0 < s.yaw < 2.0 * ROBOT.max_omega_rad_s


def test_wall_stops_the_robot_where_it_touches() -> None:
    wall = Box(2.0, 0.0, 0.1, 4.0, 0.0, 2.5)
    s = RobotState(0.0, 0.0, 0.0)
    hits, _ = _drive(s, 0.3, 0.0, 20.0, solids=[wall])
    assert hits
    assert s.x == pytest.approx(2.0 - 0.05 - R, abs=1e-3)
    assert s.v == 0.0


def test_table_top_above_the_view_but_below_the_body_top_is_a_collision() -> None:
    top = Box(2.0, 0.0, 1.0, 1.0, 0.68, 0.72)
    assert body_overlaps(top, 1.4, 0.0, 0.0, ROBOT)
    s = RobotState(0.0, 0.0, 0.0)
    hits, _ = _drive(s, 0.3, 0.0, 20.0, solids=[top])
    assert hits and s.x == pytest.approx(1.5 - R, abs=1e-3)


def test_obstacles_above_the_body_or_below_the_lip_do_not_collide() -> None:
    high = Box(2.0, 0.0, 1.0, 1.0, 0.9, 1.0)
    mat = Box(2.0, 0.0, 1.0, 1.0, 0.0, 0.01)
    s = RobotState(0.0, 0.0, 0.0)
    hits, _ = _drive(s, 0.3, 0.0, 15.0, solids=[high, mat])
    assert not hits and s.x > 3.0


def test_step_up_riser_is_a_collision() -> None:
    w = (
        WorldBuilder(bounds=(-1, -2, 6, 2))
        .floor((-1, -2, 6, 2))
        .floor((2, -2, 6, 2), z=0.178)
        .build()
    )
    s = RobotState(0.0, 0.0, 0.0)
    hits, falls = _drive(s, 0.3, 0.0, 20.0, solids=w.primitives, world=w)
    assert hits and not falls
    assert s.x == pytest.approx(2.0 - R, abs=1e-3)


def test_driving_off_a_dropoff_is_a_fall_at_the_centre() -> None:
    w = (
        WorldBuilder(bounds=(-1, -2, 6, 2))
        .floor((-1, -2, 2, 2), z=0.0)
        .floor((2, -2, 6, 2), z=-0.178)
        .build()
    )
    s = RobotState(0.0, 0.0, 0.0)
    hits, falls = _drive(s, 0.3, 0.0, 20.0, solids=w.primitives, world=w)
    assert not hits and falls == 1
    assert s.fallen and 2.0 < s.x < 2.0 + 0.3 * 0.05 + 1e-9
    assert s.base_z == pytest.approx(-0.178)


def test_small_drop_is_rolled_over() -> None:
    w = (
        WorldBuilder(bounds=(-1, -2, 6, 2))
        .floor((-1, -2, 2, 2), z=0.0)
        .floor((2, -2, 6, 2), z=-0.04)
        .build()
    )
    s = RobotState(0.0, 0.0, 0.0)
    _, falls = _drive(s, 0.3, 0.0, 15.0, solids=w.primitives, world=w)
    assert falls == 0 and s.x > 3 and s.base_z == pytest.approx(-0.04)


def test_overlapping_person_does_not_pin_the_robot() -> None:
    p = Cylinder(0.3, 0.0, 0.2, 0.0, 1.7, kind="person")
    s = RobotState(0.0, 0.0, math.pi)
    _drive(s, 0.3, 0.0, 2.0, solids=[p])
    assert s.x < -0.3


def test_bad_parameters_are_named() -> None:
    with pytest.raises(ConfigError, match=r"robot\.max_speed_m_s"):
        Nomad150(max_speed_m_s=-1.0)
    with pytest.raises(ConfigError, match="did you mean 'max_speed_m_s'"):
        ROBOT.with_updates(max_sped_m_s=0.2)


@settings(max_examples=60, deadline=None)
@given(
    st.floats(-2, 2),
    st.floats(-2, 2),
    st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1)), min_size=1, max_size=30),
)
def test_never_inside_an_obstacle_and_never_over_limits(ox: float, oy: float, cmds) -> None:
    pillar = Cylinder(ox, oy, 0.3, 0.0, 1.0)
    if pillar.distance_xy(0.0, 0.0) < R:
        return
    s = RobotState(0.0, 0.0, 0.0)
    for v, w in cmds:
        _drive(s, v, w, 0.25, solids=[pillar])
        assert not body_overlaps(pillar, s.x, s.y, 0.0, ROBOT)
        assert abs(s.v) <= ROBOT.max_speed_m_s + 1e-12
        assert abs(s.omega) <= ROBOT.max_omega_rad_s + 1e-12
