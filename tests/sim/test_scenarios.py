"""Shipped scenarios: each loads, carries the paper's figures, and overrides work."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from focusnav import ConfigError
from focusnav.sim.scenarios import apply_overrides, list_scenarios, load_scenario, parse_value

NAMES = [
    "doorway",
    "empty-floor",
    "hallway-lounge",
    "lecture-room",
    "memorial-court",
    "outdoor-arcade",
    "ring-around-the-roses",
]


def test_the_paper_experiments_are_all_shipped() -> None:
    items = list_scenarios()
    assert [i["name"] for i in items] == NAMES
    assert all(i["description"] and "\n" not in i["description"] for i in items)


@pytest.mark.parametrize("name", NAMES)
def test_each_scenario_loads_with_the_robot_on_a_floor(name: str) -> None:
    sc = load_scenario(name)
    x, y, _ = sc.world.start
    assert math.isfinite(sc.world.floor_height(x, y))
    assert sc.duration_s > 0 and sc.rig.n_cameras == 3
    # the robot does not start inside anything
    assert all(p.distance_xy(x, y) > sc.robot.radius_m for p in sc.world.obstacles)


def test_doorway_is_33_inches() -> None:
    (d,) = load_scenario("doorway").world.doorways
    assert d.width_m == pytest.approx(0.838)


def test_outdoor_arcade_has_7_inch_steps_bright_light_and_nd_filter() -> None:
    sc = load_scenario("outdoor-arcade")
    edges = sc.world.dropoff_edges()
    assert edges and all(e.drop_m == pytest.approx(0.178) for e in edges)
    assert sc.world.illuminance >= 10 and sc.sensor[
        "exposure_dn"
    ] * sc.world.illuminance == pytest.approx(200)
    assert any(f.material.texture == "tiles" for f in sc.world.floors)


def test_memorial_court_dropoff_stairs_up_and_a_crowd() -> None:
    w = load_scenario("memorial-court").world
    drops = [e for e in w.dropoff_edges() if e.z_m == 0.0]
    assert len(drops) == 1 and drops[0].drop_m == pytest.approx(1.0)
    assert w.floor_height(10, 17) == pytest.approx(0.9)  # the terrace up the stairs
    assert sum(c.count for c in w.crowds) >= 20
    assert any(c.goal is not None for c in w.crowds)


def test_ring_and_hallway_people() -> None:
    assert load_scenario("ring-around-the-roses").world.rings
    w = load_scenario("hallway-lounge").world
    assert any(p.behaviour == "herd" for p in w.people)
    assert len(w.doorways) == 1
    assert {round(e.z_m, 3) for e in w.dropoff_edges()} >= {0.0}


def test_overrides_with_aliases_and_lists() -> None:
    sc = load_scenario(
        "doorway",
        overrides={
            "rig.height": 0.70,
            "rig.f_number": 2.8,
            "rig.focus": [0.5, 1.0, 2.0],
            "robot.max_speed_m_s": 0.2,
            "world.illuminance": 0.5,
        },
    )
    assert sc.rig.height_m == 0.70 and sc.rig.f_number == 2.8 and sc.rig.focus_m == (0.5, 1.0, 2.0)
    assert sc.robot.max_speed_m_s == 0.2 and sc.world.illuminance == 0.5


def test_indexed_override_reaches_into_arrays() -> None:
    base = load_scenario("hallway-lounge")
    on = load_scenario("hallway-lounge", overrides={"world.obstacles[9].enabled": True})
    assert len(on.world.primitives) == len(base.world.primitives) + 5  # top and four legs


@pytest.mark.parametrize(
    ("key", "message"),
    [
        ("rig.heigth", r"rig has no parameter 'heigth'; did you mean 'height_m'"),
        ("robot.max_sped", r"did you mean 'max_speed_m_s'"),
        ("rgi.height_m", r"unknown section 'rgi'; did you mean 'rig'"),
        ("world.illuminence", r"world\.illuminence: unknown key; did you mean 'illuminance'"),
        ("world.walls[99].height", r"world\.walls\[99\]: index out of range"),
    ],
)
def test_bad_overrides_are_named(key: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        load_scenario("doorway", overrides={key: 1.0})


def test_bad_values_name_the_file_and_key(tmp_path: Path) -> None:
    src = (
        Path(__file__).resolve().parents[2]
        / "src"
        / "focusnav"
        / "sim"
        / "scenarios"
        / "doorway.toml"
    )
    text = src.read_text().replace("thickness = 0.12", "thickness = -0.12")
    f = tmp_path / "mine.toml"
    f.write_text(text)
    with pytest.raises(
        ConfigError, match=r"mine\.toml: world\.walls\[0\]\.thickness: expected a positive"
    ):
        load_scenario(f)
    f.write_text("name = 'x'\n[world\n")
    with pytest.raises(ConfigError, match=r"mine\.toml: .*line 2"):
        load_scenario(f)


def test_parse_value() -> None:
    assert parse_value("0.7") == 0.7 and parse_value("true") is True
    assert parse_value("[0.4, 1, 2]") == [0.4, 1, 2] and parse_value("carpet") == "carpet"


def test_apply_overrides_does_not_touch_its_input() -> None:
    data = {"name": "x", "world": {"bounds": [0, 0, 1, 1]}}
    out = apply_overrides(data, {"world.illuminance": 2.0})
    assert "illuminance" not in data["world"] and out["world"]["illuminance"] == 2.0


# ------------------------------------------------------------ the [controller] table
def test_controller_options_reach_the_simulators_controller() -> None:
    from focusnav.sim.run import _build_pipeline
    from focusnav.sim.sensors import SimHooks

    default = load_scenario("lecture-room")
    assert default.controller == {}
    sc = load_scenario(
        "lecture-room",
        overrides={"controller.steer": "each-cycle", "controller.corridor": "all"},
    )
    assert sc.controller == {"steer": "each-cycle", "corridor": "all"}
    opts = _build_pipeline(sc, None).controller.options
    assert (opts["steer"], opts["corridor"]) == ("each-cycle", "all")
    assert opts["period_s"] == sc.robot.cycle_s and opts["n_labels"] == 3
    assert _build_pipeline(default, None).controller.options["steer"] == "hold"
    # the baselines' and the goal controller's PaperController too
    setup = SimHooks(sc, sensor="ideal", rng=np.random.default_rng(0), pose=lambda: (0, 0, 0))
    assert setup.controller.options["steer"] == "each-cycle"


def test_controller_table_in_a_scenario_file(tmp_path: Path) -> None:
    f = tmp_path / "mine.toml"
    f.write_text(
        "name = 'mine'\n[controller]\nsteer = 'each-cycle'\ndropoff_far_cells = 6\n"
        "[world]\nbounds = [-2, -2, 2, 2]\n[[world.floors]]\nrect = [-2, -2, 2, 2]\n"
    )
    assert load_scenario(f).controller == {"steer": "each-cycle", "dropoff_far_cells": 6}


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        (
            "controller.stear",
            "hold",
            r"controller\.stear: .*no option 'stear'; did you mean 'steer'",
        ),
        ("controller.steer", "wobble", r"controller: PaperController steer: expected one of"),
        ("controller.period_s", 0.5, r"controller\.period_s: .*takes it from robot\.cycle_s"),
        ("controller.n_labels", 4, r"controller\.n_labels: .*camera count"),
        ("controller.corridor", [True, False], r"mask of shape \(2,\) does not fit grid \(5, 8\)"),
        ("controller.steer.x", 1, r"expected controller\.NAME"),
        ("controllr.steer", "hold", r"unknown section 'controllr'; did you mean 'controller'"),
    ],
)
def test_bad_controller_options_are_named(key: str, value: object, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        load_scenario("lecture-room", overrides={key: value})


# ------------------------------------------------------------ the [render] table
def test_render_options_reach_the_simulators_renderer(tmp_path: Path) -> None:
    from focusnav.sim.run import _build_renderer

    default = load_scenario("lecture-room")
    assert default.render == {}
    assert _build_renderer(default).fill_occlusion == "summed"
    sc = load_scenario(
        "lecture-room", overrides={"render.fill_occlusion": "over", "render.step_px": 0.75}
    )
    assert sc.render == {"fill_occlusion": "over", "step_px": 0.75}
    r = _build_renderer(sc)
    assert (r.fill_occlusion, r.step_px) == ("over", 0.75)
    f = tmp_path / "mine.toml"
    f.write_text(
        "name = 'mine'\n[render]\nfill = false\n"
        "[world]\nbounds = [-2, -2, 2, 2]\n[[world.floors]]\nrect = [-2, -2, 2, 2]\n"
    )
    assert _build_renderer(load_scenario(f)).fill is False


def test_the_render_option_changes_the_frames() -> None:
    from focusnav.sim import simulate

    a = simulate("lecture-room", duration_s=0.5, seed=0, movie_frames=0)
    b = simulate(
        "lecture-room",
        duration_s=0.5,
        seed=0,
        overrides={"render.fill": False},
        movie_frames=0,
    )
    assert a.frames_sha256 != b.frames_sha256


def test_a_sweep_sweeps_the_render_options(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``--set render.fill_occlusion=over,summed`` on a sweep: one episode per value, each
    rendered with its own fill, and the store says which."""
    import json

    from focusnav.sim import run as simrun
    from focusnav.sweep import SweepSpec, load_results, run_sweep

    used: list[str] = []
    real = simrun._build_renderer

    def build(scenario):  # type: ignore[no-untyped-def]
        r = real(scenario)
        used.append(r.fill_occlusion)
        return r

    monkeypatch.setattr(simrun, "_build_renderer", build)
    params = {"render.fill_occlusion": ["over", "summed"], "rig.width_px": [160],
              "rig.height_px": [120]}  # fmt: skip
    spec = SweepSpec(["empty-floor"], [0], 0.25, params)
    assert run_sweep(spec, out=tmp_path, serial=True, progress=False).ok == 2
    # each built twice: by the sweep's check of its inputs, then by the episode
    assert sorted(used) == ["over", "over", "summed", "summed"]
    df = load_results(tmp_path)
    stored = sorted(json.loads(t)["render.fill_occlusion"] for t in df["params_json"])
    assert stored == ["over", "summed"]


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("render.fill_oclusion", "over", r"render\.fill_oclusion: .*did you mean 'fill_occlusion'"),
        ("render.fill_occlusion", "under", r"render\.fill_occlusion: expected one of"),
        ("render.fill_occlusion", 1, r"render\.fill_occlusion: expected a string, got 1"),
        ("render.fill", "yes", r"render\.fill: expected true or false, got 'yes'"),
        ("render.margin_px", True, r"render\.margin_px: expected a whole number, got True"),
        ("render.step_px", -1, r"render\.step_px: expected a positive number"),
        ("render.sensor", 1, r"render\.sensor: the sensor model is the scenario's \[sensor\]"),
        ("render.step_px", "1", r"render\.step_px: expected a number, got '1'"),
        ("render.threads", 2, r"render\.threads: 'threads' does not change the images"),
        ("render.fill.x", 1, r"expected render\.NAME"),
        ("rendr.fill", True, r"unknown section 'rendr'; did you mean 'render'"),
    ],
)
def test_bad_render_options_are_named(key: str, value: object, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        load_scenario("lecture-room", overrides={key: value})
