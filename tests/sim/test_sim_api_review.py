"""Bad input to the simulator's Python API, found by a review of its public functions."""

from __future__ import annotations

import dataclasses as dc
import math
from pathlib import Path

import numpy as np
import pytest

from focusnav import ConfigError, InputError, Rig
from focusnav.sim import RingSpec, load_scenario, simulate, write_report
from focusnav.sim.primitives import Box, Cylinder, Material, Scene
from focusnav.sim.render import Renderer
from focusnav.sim.scenarios._yaml import read_yaml

LO = {"rig.width_px": 160, "rig.height_px": 120}


@pytest.fixture(scope="module")
def doorway():  # type: ignore[no-untyped-def]
    return load_scenario("doorway", overrides=LO)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"controller": {"corridor": [True] * 5}}, r"controller: .*does not fit grid \(5, 8\)"),
        ({"controller": {"period_s": 1.0}}, r"controller\.period_s: .*robot\.cycle_s"),
        (
            {"controller": {"ster": "hold"}},
            r"controller\.ster: .*no option 'ster'; did you mean 'steer'",
        ),
        ({"duration_s": -1}, r"duration_s: expected a positive number of seconds"),
        ({"duration_s": math.nan}, r"duration_s: expected a positive number of seconds"),
        ({"duration_s": "1"}, r"duration_s: expected a positive number of seconds"),
        ({"sensor": {"bogus": 1}}, r"sensor: .*'bogus'"),
        (
            {"sensor": {"read_nois": 1}},
            r"sensor: no parameter 'read_nois'; did you mean 'read_noise_dn'",
        ),
        ({"safety": {"v_max": 1}}, r"safety: unknown safety setting 'v_max'"),
        ({"world": "x"}, r"world: expected a World, got 'x'"),
        ({"robot": {}}, r"robot: expected a Nomad150"),
        (
            {"rig": Rig(width_px=16, height_px=120)},
            r"rig\.width_px: 16 px in 8 grid columns leaves regions 2 px wide",
        ),
    ],
)
def test_a_scenario_built_in_python_is_checked_as_a_file_is(doorway, change, match) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ConfigError, match=r"scenario 'doorway': " + match):
        simulate(dc.replace(doorway, **change), duration_s=0.5)


@pytest.mark.parametrize("bad", [123, None, {"name": "x"}])
def test_simulate_names_a_scenario_of_the_wrong_type(bad: object) -> None:
    with pytest.raises(ConfigError, match="scenario: expected a scenario name"):
        simulate(bad)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="scenario: expected a scenario name"):
        load_scenario(bad)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"snapshots": "4"}, r"snapshots: expected an integer >= 0"),
        ({"snapshots": 2.5}, r"snapshots: expected an integer >= 0"),
        ({"movie_frames": "x"}, r"movie_frames: expected an integer >= 0"),
        ({"pipeline": "x"}, r"pipeline: expected an object with a step\(\) method"),
        ({"renderer": "x"}, r"renderer: expected an object with a render\(\) method"),
        ({"recorder": object()}, r"recorder: expected an object with a cycle\(\) method"),
        ({"on_cycle": 5}, r"on_cycle: expected a callable"),
    ],
)
def test_simulate_checks_its_arguments_before_the_first_frame(kwargs: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        simulate("doorway", duration_s=0.5, overrides=LO, **kwargs)


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ([("rig.height", 0.7)], r"overrides: expected a mapping of dotted keys"),
        ({1: 2}, r"overrides: expected dotted keys such as 'rig.height_m', got 1"),
        ({"rig.width_px": 10**400}, r"rig\.width_px: an integer of 401 digits is out of range"),
    ],
)
def test_bad_overrides_are_named(overrides: object, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        load_scenario("doorway", overrides=overrides)  # type: ignore[arg-type]


def test_a_tuple_sets_a_world_vector_as_a_list_does() -> None:
    sc = load_scenario("doorway", overrides={"world.start": (0.1, 0.0, 0.0)})
    assert sc.world.start == (0.1, 0.0, 0.0)


def test_huge_integers_in_a_file_are_named(tmp_path: Path) -> None:
    src = Path(__file__).resolve().parents[2] / "src/focusnav/sim/scenarios/doorway.toml"
    f = tmp_path / "big.toml"
    f.write_text(
        src.read_text().replace("[world]", "[rig]\nwidth_px = " + "9" * 400 + "\n[world]", 1)
    )
    with pytest.raises(ConfigError, match=r"big\.toml: rig\.width_px: an integer of 400 digits"):
        load_scenario(f)
    y = tmp_path / "big.yaml"
    y.write_text("name: x\nduration_s: " + "9" * 5000 + "\nworld:\n  bounds: [0, 0, 1, 1]\n")
    with pytest.raises(
        ConfigError, match=r"big\.yaml: an integer of 5000 digits is out of range \(at line 2"
    ):
        load_scenario(y)


def test_a_yaml_prefix_without_digits_is_text() -> None:
    assert read_yaml(Path("x.yaml"), "a: 0x_\nb: 0x1F\nc: 0b_1\n") == {"a": "0x_", "b": 31, "c": 1}


FLOOR = Box(x=0, y=0, lx=10, ly=10, z0=-0.1, z1=0.0, kind="floor", material=Material("carpet"))


@pytest.mark.parametrize(
    ("scene", "match"),
    [
        (Scene((FLOOR,), illuminance=math.nan), r"scene\.illuminance: expected a finite number"),
        (Scene((FLOOR,), illuminance=-1), r"scene\.illuminance: expected a finite number >= 0"),
        (Scene((FLOOR,), sky=math.inf), r"scene\.sky: expected a finite number"),
        (
            Scene((Cylinder(math.nan, 0, 0.2, 0, 1), FLOOR)),
            r"primitives\[0\] \(Cylinder\): expected finite",
        ),
        (
            Scene((Box(x=1, y=0, lx=1, ly=1, z0=0, z1=1, yaw=math.nan), FLOOR)),
            r"\(Box\): expected finite",
        ),
        (
            Scene((Box(x=1, y=0, lx=1, ly=1, z0=0, z1=1, light=math.nan), FLOOR)),
            r"light: expected a finite",
        ),
        (
            Scene((Cylinder(1, 0, 0.2, 0, 1, material="cloth"), FLOOR)),
            r"material: expected a focusnav\.sim\.Material",
        ),  # type: ignore[arg-type]
        (Scene((5, FLOOR)), r"primitives\[0\]: expected a Box or Cylinder, got int"),  # type: ignore[arg-type]
    ],
)
def test_the_renderer_refuses_scenes_it_cannot_draw(scene: Scene, match: str) -> None:
    r = Renderer(Rig(width_px=160, height_px=120))
    with pytest.raises(ConfigError, match=match):
        r.render(scene, (0, 0, 0), rng=np.random.default_rng(0))


def test_a_ring_takes_a_texture_name_and_refuses_other_things() -> None:
    assert RingSpec(material="cloth").material == Material("cloth")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="material: expected a texture name or a Material"):
        RingSpec(material=5)  # type: ignore[arg-type]


def test_write_report_checks_what_it_is_given(tmp_path: Path) -> None:
    r = simulate("doorway", duration_s=0.25, overrides=LO, snapshots=0, movie_frames=0)
    a_file = tmp_path / "f"
    a_file.write_text("x")
    for out, match in (
        (a_file, "exists and is not a folder"),
        (a_file / "x", "cannot create the folder"),
        (None, "out: expected a folder path, got None"),
    ):
        with pytest.raises(InputError, match=match):
            write_report(r, out)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="result: expected the SimResult"):
        write_report(r.metrics, tmp_path / "r")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("controller.dropoff_far_cells", 16, r"dropoff_far_cells: 16 of the 16 bottom-row cells"),
        ("controller.corridor", [[False, True], [True]], r"corridor: .*got ragged rows"),
    ],
)
def test_controller_options_that_cannot_work_are_refused(
    key: str, value: object, match: str
) -> None:
    """Controller options that cannot work on the grid are refused at load; the largest
    dropoff count that can work (15 of 16 cells) is taken as given."""
    with pytest.raises(ConfigError, match=match):
        load_scenario("lecture-room", overrides={key: value})
    assert load_scenario("lecture-room").controller == {}
    ok = load_scenario("lecture-room", overrides={"controller.dropoff_far_cells": 15})
    assert ok.controller == {"dropoff_far_cells": 15}


def test_a_fault_table_value_must_be_a_number(tmp_path: Path) -> None:
    from focusnav.sim.faults import parse_faults

    with pytest.raises(ConfigError, match=r"faults\[0\]\.at: expected a number, got '5'"):
        parse_faults([{"kind": "black", "camera": 1, "at": "5"}])
    assert parse_faults(["black:camera=1:at=5"])[0].at_s == 5.0  # text is for --fault


def test_builder_wall_without_doorways_and_a_crowd_mix_of_names() -> None:
    from focusnav.sim import CrowdSpec, WorldBuilder

    WorldBuilder(bounds=(-5, -5, 5, 5)).wall((0, 0), (1, 0), doorways=None)
    with pytest.raises(ConfigError, match="crowd: mix: expected behaviours and their weights"):
        CrowdSpec(2, (-1, -1, 1, 1), mix=["herd"])  # type: ignore[arg-type]


def test_builder_furniture_heights_and_box_kinds_are_named() -> None:
    from focusnav.sim import WorldBuilder

    b = WorldBuilder(bounds=(-5, -5, 5, 5))
    with pytest.raises(ConfigError, match=r"table 'table': height: expected more than the 0\.04 m"):
        b.table(1, 1, height=0.03)
    with pytest.raises(ConfigError, match=r"chair 'chair': seat_height: expected more than"):
        b.chair(1, 1, seat_height=0.03)
    with pytest.raises(ConfigError, match=r"back_height: expected more than seat_height \(0\.45\)"):
        b.chair(1, 1, back_height=0.4)
    with pytest.raises(ConfigError, match=r"kind: expected one of obstacle, floor, person"):
        b.box(1, 1, size=(1, 1), height=1, kind="wall")  # type: ignore[arg-type]


def test_a_safety_setting_that_does_not_fit_the_grid_is_blamed_on_its_override() -> None:
    with pytest.raises(
        ConfigError,
        match=r"^--set safety\.unknown_stop_cells=100 \(on empty-floor\.toml\): .*more than the 16",
    ):
        load_scenario("empty-floor", overrides={"safety.unknown_stop_cells": 100}, what="--set")
    with pytest.raises(ConfigError, match=r"^overrides controller\.steer=\"wobble\""):
        load_scenario("empty-floor", overrides={"controller.steer": "wobble"})


def test_did_you_mean_ignores_case() -> None:
    from focusnav._util import did_you_mean

    assert did_you_mean("HOLD", ["hold", "each-cycle"]) == "; did you mean 'hold'?"
    assert did_you_mean("SAD", ["sad", "tenengrad"]) == "; did you mean 'sad'?"


def test_a_misspelt_required_option_gets_its_suggestion(capsys: pytest.CaptureFixture[str]) -> None:
    from focusnav.cli import main

    assert main(["render", "lecture-room", "--ot", "cams"]) == 2
    err = capsys.readouterr().err
    assert "required: --out (--ot: did you mean --out?)" in err


def test_builder_vectors_are_sequences_not_mappings() -> None:
    from focusnav.sim import WorldBuilder

    with pytest.raises(ConfigError, match=r"expected \(x0, y0, x1, y1\) of finite numbers"):
        WorldBuilder(bounds={0: 1, 1: 2, 2: 3, 3: 4})  # type: ignore[arg-type]
