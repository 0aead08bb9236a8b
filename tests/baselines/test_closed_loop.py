"""Closed loop on a dropoff: the same controller falls with sonar, stops with the ideal sensor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from focusnav import PaperController
from focusnav.sim.robot import Nomad150, RobotState, step_robot
from focusnav.sim.sensors import make_sensor
from focusnav.sim.world import World, WorldBuilder


def ledge_world() -> World:
    # A platform ending 1.5 m ahead of the robot, then a 0.5 m drop.
    return (
        WorldBuilder(bounds=(-3.0, -3.0, 6.0, 3.0), start=(0.0, 0.0, 0.0))
        .floor((-3.0, -3.0, 1.5, 3.0), z=0.5, material="concrete")
        .floor((1.5, -3.0, 6.0, 3.0), z=0.0, material="concrete")
        .build()
    )


def drive(sensor: str, seconds: float = 20.0) -> dict:
    world = ledge_world()
    robot = Nomad150()
    sens = make_sensor(sensor)
    ctl = PaperController()
    rng = np.random.default_rng(0)
    state = RobotState(0.0, 0.0, 0.0, base_z=0.5)
    reasons = []
    for _ in range(int(seconds / robot.cycle_s)):
        obs = sens.observe(
            world.scene(), (state.x, state.y, state.yaw), rng=rng, base_z=state.base_z
        )
        cmd = ctl.step(obs.labels)
        reasons.append(cmd.reason)
        for _s in range(robot.substeps):
            _, fell = step_robot(
                state,
                cmd.v,
                cmd.omega,
                robot.cycle_s / robot.substeps,
                robot=robot,
                solids=world.primitives,
                floor_height=world.floor_height,
            )
            if fell:
                return {"fell": True, "x": state.x, "reasons": reasons}
    return {"fell": False, "x": state.x, "reasons": reasons}


def test_sonar_drives_off_the_ledge() -> None:
    out = drive("sonar")
    assert out["fell"]
    assert "dropoff-turn" not in out["reasons"]


def test_ideal_sensor_turns_at_the_ledge() -> None:
    out = drive("ideal")
    assert not out["fell"]
    assert "dropoff-turn" in out["reasons"]
    assert out["x"] < 1.5 - 0.2413  # never got its body over the edge
    assert math.isfinite(out["x"])


@pytest.mark.parametrize("sensor", ["ideal", "sonar"])
def test_both_see_a_wall(sensor: str) -> None:
    world = (
        WorldBuilder(bounds=(-3.0, -3.0, 6.0, 3.0))
        .floor((-3.0, -3.0, 6.0, 3.0), material="carpet")
        .box(1.2, 0.0, size=(0.2, 4.0), height=1.5, material="wall_rich")
        .build()
    )
    obs = make_sensor(sensor).observe(world.scene(), (0.0, 0.0, 0.0), rng=np.random.default_rng(0))
    assert PaperController().step(obs.labels).reason == "avoid"
