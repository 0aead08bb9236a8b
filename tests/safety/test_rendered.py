"""Safety cases that need a rendered scene (the simulator's renderer at small sizes)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from focusnav import SafetyConfig, SafetyMonitor
from focusnav.runtime import Pipeline

render = pytest.importorskip("focusnav.sim.render")
DT = 0.25


@pytest.fixture(scope="module")
def empty_floor():
    from focusnav.sim.scenarios import load_scenario
    from focusnav.sim.sensor import SensorModel

    sc = load_scenario("empty-floor")
    rig = sc.rig.with_updates(width_px=320, height_px=240)
    return rig, render.Renderer(rig, sensor=SensorModel()), sc.world.scene([]), sc.world.start


def test_noisy_static_rendered_scene_does_not_trip_frozen(empty_floor) -> None:
    rig, renderer, scene, pose = empty_floor
    small = rig.with_updates(width_px=160, height_px=120)
    r = render.Renderer(small, sensor=renderer.sensor)
    rng = np.random.default_rng(0)
    m = SafetyMonitor(SafetyConfig(floor_self_test=False), rig=small)
    stacks = [r.render(scene, pose=pose, rng=rng).images for _ in range(4)]
    assert not np.array_equal(stacks[0], stacks[1])  # the sensor model adds noise
    for k, s in enumerate(stacks):
        m.check_frames(k * DT, s)
        assert m.command(k * DT, None).state != "fault"
    assert not m.faults


@pytest.mark.slow
def test_focus_drift_rendered_caught_by_floor_self_test(empty_floor) -> None:
    rig, renderer, scene, pose = empty_floor
    rng = np.random.default_rng(1)
    cfg = SafetyConfig(self_test_frames=2)  # two stacks keep the test short
    ok = Pipeline(rig=rig, monitor=SafetyMonitor(cfg, rig=rig))
    drifted = Pipeline(rig=rig, monitor=SafetyMonitor(cfg, rig=rig))
    for k in range(2):
        good = renderer.render(scene, pose=pose, rng=rng).images
        bad = renderer.render(scene, pose=pose, rng=rng, focus_m=(0.4, 2.5, 2.0)).images
        a, b = ok.step(k * DT, good), drifted.step(k * DT, bad)
    assert a.state == "ok" and a.command.v > 0
    assert b.state == "fault" and b.events[0].startswith("floor_self_test")
    assert b.command.v == 0.0 and b.command.omega == 0.0


def test_scenario_file_faults_and_safety_tables(tmp_path: Path) -> None:
    from focusnav import ConfigError
    from focusnav.sim.scenarios import load_scenario

    text = (
        'name = "faulty"\n[safety]\nframe_timeout_s = 0.5\n'
        '[[faults]]\nkind = "black"\ncamera = 1\nat = 5\n'
        "[world]\nbounds = [-1.0, -1.0, 1.0, 1.0]\n"
        "[[world.floors]]\nrect = [-1.0, -1.0, 1.0, 1.0]\n"
    )
    p = tmp_path / "faulty.toml"
    p.write_text(text)
    sc = load_scenario(p)
    assert [str(f) for f in sc.faults] == ["black:camera=1:at=5"]
    assert sc.safety == {"frame_timeout_s": 0.5}
    p.write_text(text.replace('kind = "black"', 'kind = "blck"'))
    with pytest.raises(ConfigError, match="did you mean 'black'"):
        load_scenario(p)
    p.write_text(text.replace("frame_timeout_s = 0.5", "frame_timeout_s = 0"))
    with pytest.raises(ConfigError, match="a timeout cannot be disabled"):
        load_scenario(p)
