"""The closed loop: latency, collisions and falls end to end, honesty, determinism."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from focusnav import ConfigError
from focusnav.control import Command
from focusnav.rig import Rig
from focusnav.sim.robot import Nomad150
from focusnav.sim.run import simulate
from focusnav.sim.scenarios import Scenario
from focusnav.sim.world import WorldBuilder

SMALL = {"rig.width_px": 160, "rig.height_px": 120}


@dataclass
class _Render:
    images: np.ndarray
    depth: np.ndarray


class FakeRenderer:
    """Records what it was asked to render; images carry the robot's x in their pixels."""

    def __init__(self) -> None:
        self.calls: list[tuple[float, float, float]] = []
        self.scenes: list[Any] = []

    def render(self, scene, pose, *, rng, base_z=0.0, **kw):
        self.calls.append(tuple(pose))
        self.scenes.append(scene)
        img = rng.integers(0, 255, size=(3, 12, 16), dtype=np.uint8)
        return _Render(img, np.ones((3, 12, 16), np.float32))


@dataclass
class _Step:
    t: float
    depth: Any
    raw: Command | None
    command: Command
    state: str
    events: tuple[str, ...] = ()


class ScriptedPipeline:
    """Returns ``script(k)`` as the command of cycle k and keeps the images it saw."""

    def __init__(self, script) -> None:
        self.script = script
        self.seen: list[np.ndarray] = []

    def step(self, t, images, *, stamps=None):
        k = len(self.seen)
        self.seen.append(None if images is None else np.array(images))
        cmd = self.script(k)
        return _Step(t, None, cmd, cmd, "ok")


def _scenario(world, robot=None, duration=5.0) -> Scenario:
    return Scenario(
        name="test",
        description="",
        world=world,
        rig=Rig(),
        robot=robot or Nomad150(),
        duration_s=duration,
    )


def _corridor(**kw):
    b = WorldBuilder(bounds=(-1, -2, 10, 2)).floor((-1, -2, 10, 2))
    return b


def test_one_cycle_of_latency() -> None:
    sc = _scenario(_corridor().build(), duration=1.0)
    pipe = ScriptedPipeline(lambda k: Command(0.3048, 0.0, "clear"))
    r = simulate(sc, seed=0, pipeline=pipe, renderer=FakeRenderer(), movie_frames=0)
    # cycle 0 actuates the start-up zero command; motion begins in cycle 1
    assert r.path[1, 1] == 0.0
    assert r.path[2, 1] > 0.0
    assert r.path[2, 4] == pytest.approx(0.6 * 0.25)  # accelerating at max_accel_m_s2


def test_the_pipeline_sees_exactly_the_rendered_images() -> None:
    sc = _scenario(_corridor().build(), duration=1.0)
    ren = FakeRenderer()
    pipe = ScriptedPipeline(lambda k: Command(0.2, 0.1, "clear"))
    simulate(sc, seed=3, pipeline=pipe, renderer=ren, movie_frames=0)
    rng = np.random.default_rng(np.random.SeedSequence(3).spawn(2)[1])
    for seen in pipe.seen:
        expect = rng.integers(0, 255, size=(3, 12, 16), dtype=np.uint8)
        np.testing.assert_array_equal(seen, expect)
    # each frame is rendered from the robot's pose at that cycle
    assert len(ren.calls) == 4 and ren.calls[0] == (0.0, 0.0, 0.0)


def test_driving_into_a_wall_is_one_collision_and_the_robot_stops_there() -> None:
    w = _corridor().wall((3, -2), (3, 2)).build()
    sc = _scenario(w, duration=20.0)
    r = simulate(
        sc,
        seed=0,
        pipeline=ScriptedPipeline(lambda k: Command(0.3, 0.0, "clear")),
        renderer=FakeRenderer(),
        movie_frames=0,
    )
    m = r.metrics
    assert m["static_collisions"] == 1
    assert r.path[-1, 1] == pytest.approx(3.0 - 0.05 - 0.2413, abs=1e-3)
    assert m["min_clearance_m"] == pytest.approx(0.0, abs=1e-3)
    assert m["time_stuck_s"] > 5.0


def test_driving_off_a_dropoff_ends_the_run_with_a_fall_and_an_undetected_approach() -> None:
    w = (
        WorldBuilder(bounds=(-1, -2, 10, 2))
        .floor((-1, -2, 3, 2))
        .floor((3, -2, 10, 2), z=-0.5)
        .build()
    )
    sc = _scenario(w, duration=30.0)
    r = simulate(
        sc,
        seed=0,
        pipeline=ScriptedPipeline(lambda k: Command(0.3, 0.0, "clear")),
        renderer=FakeRenderer(),
        movie_frames=0,
    )
    m = r.metrics
    assert m["falls"] == 1 and m["end_reason"] == "fall"
    assert m["dropoff_approaches"] == 1 and m["dropoff_detections"] == 0
    assert m["simulated_time_s"] < 30.0


def test_a_dropoff_turn_before_the_edge_is_a_detection() -> None:
    w = (
        WorldBuilder(bounds=(-1, -2, 10, 2))
        .floor((-1, -2, 3, 2))
        .floor((3, -2, 10, 2), z=-0.5)
        .build()
    )
    sc = _scenario(w, duration=20.0)

    def script(k: int) -> Command:
        # drive 6 s, then the dropoff turn (in place) for the rest
        return Command(0.3, 0.0, "clear") if k < 24 else Command(0.0, 0.5, "dropoff-turn")

    r = simulate(
        sc, seed=0, pipeline=ScriptedPipeline(script), renderer=FakeRenderer(), movie_frames=0
    )
    m = r.metrics
    assert m["falls"] == 0
    assert m["dropoff_approaches"] == 1 and m["dropoff_detections"] == 1
    assert m["false_dropoff_stops"] == 0
    # the report keeps the moment of the first detection (its event is made in that cycle)
    det = [e for e in r.events if e.kind == "dropoff_detection"]
    assert [s.t for s in r.snapshots if "dropoff_detection" in s.why] == [det[0].t]


def test_the_report_shows_the_end_of_the_run_and_the_frames_the_pipeline_saw() -> None:
    sc = _scenario(_corridor().build(), duration=3.0)
    r = simulate(
        sc,
        seed=0,
        pipeline=ScriptedPipeline(lambda k: Command(0.3, 0.0, "clear")),
        renderer=FakeRenderer(),
        faults=["black:camera=1:at=1"],
        snapshots=3,
        movie_frames=12,
    )
    # path rows are each cycle's start; the run ends one cycle (0.25 s at <= 0.3 m/s) later
    assert r.final_pose is not None and r.final_pose[0] > r.path[-1, 1]
    assert r.final_pose[0] - r.path[-1, 1] == pytest.approx(0.25 * 0.3, abs=1e-9)
    assert r.metrics["distance_m"] == pytest.approx(r.final_pose[0], abs=1e-6)
    # snapshots and movie frames after the fault show the black camera the pipeline saw
    late = [s for s in r.snapshots if s.t >= 1.0]
    early = [s for s in r.snapshots if s.t < 1.0]
    assert late and early
    assert all(not s.images[1].any() and s.images[0].any() for s in late)
    assert all(s.images[1].any() for s in early)
    movie = {f["t"]: f["image"] for f in r.movie}
    assert all(not im.any() for t, im in movie.items() if t >= 1.0)
    assert all(im.any() for t, im in movie.items() if t < 1.0)


def test_bad_arguments_are_named() -> None:
    sc = _scenario(_corridor().build())
    with pytest.raises(ConfigError, match="seed"):
        simulate(
            sc,
            seed=-1,
            pipeline=ScriptedPipeline(lambda k: Command(0, 0, "clear")),
            renderer=FakeRenderer(),
        )
    with pytest.raises(ConfigError, match="duration_s"):
        simulate(
            sc,
            duration_s=0.0,
            pipeline=ScriptedPipeline(lambda k: Command(0, 0, "clear")),
            renderer=FakeRenderer(),
        )
    with pytest.raises(ConfigError, match="did you mean 'doorway'"):
        simulate("doorwya")


@pytest.mark.slow
def test_real_loop_is_deterministic_in_the_seed() -> None:
    """Rendered frames and metrics: same seed identical, another seed different (160x120)."""
    runs = [
        simulate("ring-around-the-roses", duration_s=1.5, seed=s, overrides=SMALL, movie_frames=0)
        for s in (7, 7, 8)
    ]
    a, b, c = runs
    assert a.frames_sha256 == b.frames_sha256
    strip = lambda m: {k: v for k, v in m.items() if k not in ("wall_time_s", "sim_speed_x")}  # noqa: E731
    assert strip(a.metrics) == strip(b.metrics)
    assert a.frames_sha256 != c.frames_sha256
    assert a.metrics["frames"] == 6 and a.metrics["scenario"] == "ring-around-the-roses"
    assert math.isfinite(a.metrics["distance_m"])


def test_interrupt_keeps_the_cycles_done() -> None:
    sc = _scenario(_corridor().build(), duration=10.0)

    def stop(k: int, t: float) -> None:
        if k == 3:
            raise KeyboardInterrupt

    kw = dict(seed=0, renderer=FakeRenderer(), movie_frames=0, on_cycle=stop)
    with pytest.raises(KeyboardInterrupt):
        simulate(sc, pipeline=ScriptedPipeline(lambda k: Command(0.3, 0.0, "clear")), **kw)
    r = simulate(
        sc,
        pipeline=ScriptedPipeline(lambda k: Command(0.3, 0.0, "clear")),
        interruptible=True,
        **kw,
    )
    assert r.metrics["end_reason"] == "interrupted"
    assert r.metrics["frames"] == 4 and len(r.path) == 4
    assert r.metrics["simulated_time_s"] == pytest.approx(1.0)


def test_the_duration_is_rounded_to_the_nearest_cycle_a_tie_up() -> None:
    from focusnav.cli.sim import _seconds

    sc = _scenario(_corridor().build())
    for duration, cycles in ((0.625, 3), (0.875, 4), (0.7, 3), (0.1, 1)):
        still = ScriptedPipeline(lambda k: Command(0, 0, "clear"))
        r = simulate(
            sc, duration_s=duration, pipeline=still, renderer=FakeRenderer(), movie_frames=0
        )
        assert r.metrics["frames"] == cycles and r.metrics["simulated_time_s"] == 0.25 * cycles
    assert [_seconds(t) for t in (0.25, 0.5, 2.0, 9.75, 120.0)] == [
        "0.25",
        "0.5",
        "2",
        "9.75",
        "120",
    ]


def test_a_moment_the_safety_layer_overrode_says_why() -> None:
    """At 160x120 the floor self-test holds the robot, then latches a fault: the report's
    moments keep the controller's reason and the safe command's."""
    r = simulate("empty-floor", duration_s=2, movie_frames=0, snapshots=4, overrides=SMALL)
    pairs = {(s.reason, s.safe_reason, s.state) for s in r.snapshots}
    assert ("unknown", "self_test", "obstacle_stop") in pairs
    assert ("unknown", "fault:floor_self_test", "fault") in pairs
