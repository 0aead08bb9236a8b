"""World model: builder, TOML loader errors, floor heights, dropoff edges, doorways."""

from __future__ import annotations

import math
import tomllib

import pytest

from focusnav import ConfigError
from focusnav.sim.primitives import Box, Cylinder
from focusnav.sim.world import WorldBuilder, world_from_dict


def _room() -> WorldBuilder:
    return WorldBuilder(bounds=(-1, -3, 9, 3)).floor((-1, -3, 9, 3), z=0.0)


def test_floor_height_is_the_highest_floor_top() -> None:
    w = _room().floor((2, -1, 3, 1), z=0.178).build()
    assert w.floor_height(0.0, 0.0) == 0.0
    assert w.floor_height(2.5, 0.0) == pytest.approx(0.178)
    assert w.floor_height(20.0, 0.0) == -math.inf


def test_floor_boxes_reach_below_the_lowest_floor() -> None:
    w = (
        WorldBuilder(bounds=(-1, -3, 9, 3))
        .floor((-1, -3, 4, 3), z=0.0)
        .floor((4, -3, 9, 3), z=-0.5)
        .build()
    )
    for f in w.floors:
        assert f.kind == "floor"
        assert f.z0 == pytest.approx(-0.7)


def test_dropoff_edges_are_found_with_their_normal_and_drop() -> None:
    w = (
        WorldBuilder(bounds=(-1, -3, 9, 3))
        .floor((-1, -3, 4, 3), z=0.0)
        .floor((4, -3, 9, 3), z=-0.178)
        .build()
    )
    edges = w.dropoff_edges()
    assert len(edges) == 1
    e = edges[0]
    assert (e.x0, e.x1) == (pytest.approx(4.0), pytest.approx(4.0))
    assert sorted((e.y0, e.y1)) == [pytest.approx(-3.0), pytest.approx(3.0)]
    assert (e.nx, e.ny) == (pytest.approx(1.0), pytest.approx(0.0))
    assert e.drop_m == pytest.approx(0.178)
    assert e.signed_offset(3.0, 0.0) < 0 < e.signed_offset(5.0, 0.0)
    assert e.distance(3.0, 0.5) == pytest.approx(1.0)


def test_a_raised_step_has_dropoffs_on_all_four_sides_and_the_boundary_has_none() -> None:
    w = _room().floor((2, -1, 3, 1), z=0.178).build()
    edges = w.dropoff_edges()
    assert len(edges) == 4
    assert all(e.drop_m == pytest.approx(0.178) for e in edges)


def test_stairs_climb_in_equal_rises() -> None:
    w = (
        _room()
        .stairs((4, -1, 6, 1), z_bottom=0.0, z_top=0.6, steps=4, up="+x")
        .floor((6, -1, 8, 1), z=0.6)
        .build()
    )
    heights = [w.floor_height(x, 0.0) for x in (3.9, 4.25, 4.75, 5.25, 5.75, 6.5)]
    assert heights == pytest.approx([0.0, 0.15, 0.3, 0.45, 0.6, 0.6])


def test_wall_doorway_leaves_a_gap_of_the_given_width() -> None:
    w = _room().wall((4, -3), (4, 3), doorways=[(3.0, 0.838)]).build()
    walls = [p for p in w.primitives if p.kind == "obstacle"]
    assert len(walls) == 2
    assert sum(b.lx for b in walls if isinstance(b, Box)) == pytest.approx(6.0 - 0.838)
    (d,) = w.doorways
    assert d.width_m == pytest.approx(0.838)
    assert (d.x0, d.y0, d.x1, d.y1) == pytest.approx((4.0, -0.419, 4.0, 0.419))
    # nothing in the gap, wall either side
    assert all(p.distance_xy(4.0, 0.0) > 0.4 for p in walls)
    assert min(p.distance_xy(4.0, 1.0) for p in walls) == 0.0


def test_doorway_that_does_not_fit_is_rejected() -> None:
    with pytest.raises(ConfigError, match="does not fit"):
        _room().wall((4, -3), (4, 3), doorways=[(5.8, 0.838)])


def test_table_is_a_slab_on_four_legs() -> None:
    w = _room().table(2.0, 0.0, size=(1.2, 0.6), height=0.72).build()
    top = [p for p in w.primitives if p.name == "table top"]
    legs = [p for p in w.primitives if "leg" in p.name]
    assert len(top) == 1 and top[0].z1 == pytest.approx(0.72) and top[0].z0 == pytest.approx(0.68)
    assert len(legs) == 4 and all(isinstance(p, Cylinder) for p in legs)


def test_light_regions_multiply_the_light_of_primitives_inside() -> None:
    w = (
        _room()
        .cylinder(2, 0, radius=0.2, height=1)
        .cylinder(6, 0, radius=0.2, height=1)
        .light((5, -3, 9, 3), 0.25)
        .build()
    )
    lights = {p.x: p.light for p in w.primitives if isinstance(p, Cylinder)}
    assert lights == {2.0: 1.0, 6.0: 0.25}


def test_start_must_be_over_a_floor() -> None:
    with pytest.raises(ConfigError, match="not over any floor"):
        _room().start(20.0, 0.0).build()


def test_scene_adds_dynamic_primitives() -> None:
    w = _room().build()
    c = Cylinder(1, 1, 0.2, 0, 1.7, kind="person")
    s = w.scene([c])
    assert s.primitives[-1] is c and len(s.primitives) == len(w.primitives) + 1


WORLD = """
bounds = [-1, -3, 9, 3]
start = [0, 0, 90]
[[floors]]
rect = [-1, -3, 9, 3]
[[walls]]
from = [4, -3]
to = [4, 3]
doorways = [{at = 3.0, width = 0.838}]
[[obstacles]]
type = "cylinder"
x = 2
y = 1
radius = 0.2
height = 1.0
[[obstacles]]
type = "chair"
x = 6
y = 1
[[obstacles]]
type = "table"
x = 7
y = -1
enabled = false
"""


def test_toml_world_loads() -> None:
    w = world_from_dict(tomllib.loads(WORLD), source="w.toml")
    assert w.start == pytest.approx((0.0, 0.0, math.pi / 2))
    assert len(w.doorways) == 1
    assert not any("table" in p.name for p in w.primitives)
    assert any(p.name.endswith("seat") for p in w.primitives)


@pytest.mark.parametrize(
    ("patch", "message"),
    [
        (
            ("obstacles", 0, "radius", -1),
            r"w\.toml: world\.obstacles\[0\]\.radius: expected a positive",
        ),
        (
            ("obstacles", 0, "raduis", 0.3),
            r"world\.obstacles\[0\]\.raduis: unknown key; did you mean 'radius'\?",
        ),
        (("obstacles", 1, "type", "chiar"), r"world\.obstacles\[1\]\.type: .*did you mean 'chair'"),
        (
            ("floors", 0, "material", "carpett"),
            r"world\.floors\[0\]\.material: unknown texture 'carpett'; did you mean 'carpet'",
        ),
        (
            ("walls", 0, "doorways", [{"at": 3.0, "widht": 0.8}]),
            r"world\.walls\[0\]\.doorways\[0\]\.widht: unknown key; did you mean 'width'",
        ),
        (
            ("walls", 0, "doorways", [{"at": 5.9, "width": 0.8}]),
            r"w\.toml: world\.walls\[0\]: .*does not fit",
        ),
    ],
)
def test_toml_errors_name_file_key_path_and_suggest(patch: tuple, message: str) -> None:
    data = tomllib.loads(WORLD)
    table, i, key, value = patch
    data[table][i][key] = value
    with pytest.raises(ConfigError, match=message):
        world_from_dict(data, source="w.toml")


def test_unknown_top_level_key_suggests() -> None:
    data = tomllib.loads(WORLD)
    data["illuminence"] = 2.0
    with pytest.raises(
        ConfigError, match=r"world\.illuminence: unknown key; did you mean 'illuminance'"
    ):
        world_from_dict(data, source="w.toml")


def test_crowd_mix_with_unknown_behaviour_suggests() -> None:
    data = tomllib.loads(WORLD)
    data["crowds"] = [{"count": 3, "area": [0, 0, 3, 3], "mix": {"herdd": 1.0}}]
    with pytest.raises(
        ConfigError, match=r"world\.crowds\[0\]\.mix\.herdd: unknown behaviour; did you mean 'herd'"
    ):
        world_from_dict(data, source="w.toml")
