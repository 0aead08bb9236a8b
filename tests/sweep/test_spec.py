"""Sweep specifications: the parameter product, parsing, keys, sweep files."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from focusnav._util import ConfigError, InputError
from focusnav.sweep import (
    Episode,
    SweepSpec,
    episode_key,
    load_sweep_file,
    parse_param_values,
    parse_seeds,
    parse_set,
)


def test_product_is_complete_and_unique() -> None:
    spec = SweepSpec(
        ["doorway", "lecture-room"],
        [0, 1, 2],
        60.0,
        {"rig.height_m": [0.7, 0.82], "rig.f_number": [1.4, 2.0, 2.8]},
    )
    eps = list(spec.episodes())
    assert len(eps) == len(spec) == 2 * 3 * 2 * 3
    combos = {
        (e.scenario, e.seed, e.overrides["rig.height_m"], e.overrides["rig.f_number"]) for e in eps
    }
    expected = set(
        itertools.product(["doorway", "lecture-room"], [0, 1, 2], [0.7, 0.82], [1.4, 2.0, 2.8])
    )
    assert combos == expected
    assert len({e.key for e in eps}) == len(eps)
    # params are sorted by name, whatever order they came in
    assert [k for k, _ in eps[0].params] == ["rig.f_number", "rig.height_m"]


def test_no_params_gives_scenario_x_seed() -> None:
    spec = SweepSpec("a,b", range(4), 10)
    assert [(e.scenario, e.seed) for e in spec.episodes()] == [
        (s, i) for s in ("a", "b") for i in range(4)
    ]


def test_key_ignores_spelling_but_not_content() -> None:
    a = Episode("doorway", 3, 600.0, (("rig.height_m", 0.7), ("x", 1)))
    b = Episode("doorway", 3, 600, (("x", 1.0), ("rig.height_m", 0.70)))
    assert episode_key(a) == episode_key(b)
    assert len(a.key) == 16 and int(a.key, 16) >= 0
    for other in (
        Episode("doorway", 4, 600.0, a.params),
        Episode("lecture-room", 3, 600.0, a.params),
        Episode("doorway", 3, 300.0, a.params),
        Episode("doorway", 3, 600.0, (("rig.height_m", 0.71), ("x", 1))),
        Episode("doorway", 3, 600.0, a.params, fn="m:f"),
    ):
        assert other.key != a.key


@given(st.lists(st.integers(0, 500), min_size=1, max_size=20, unique=True))
def test_parse_seeds_roundtrip(seeds: list[int]) -> None:
    text = ",".join(str(s) for s in seeds)
    assert parse_seeds(text) == seeds


def test_parse_seeds_ranges_and_errors() -> None:
    assert parse_seeds("0-9") == list(range(10))
    assert parse_seeds("0,3,5-7") == [0, 3, 5, 6, 7]
    assert parse_seeds(4) == [4]
    for bad in ("", "a", "3-1", "1-", "-1"):
        with pytest.raises(ConfigError, match="seeds"):
            parse_seeds(bad)


def test_parse_set_values() -> None:
    got = parse_set(
        [
            "rig.height_m=0.70,0.82",
            "world.floor=carpet,paint",
            "flag=true",
            "rig.focus_m=[0.4,1,2],[0.5,1,2]",
            "n=3",
        ]
    )
    assert got == {
        "rig.height_m": [0.7, 0.82],
        "world.floor": ["carpet", "paint"],
        "flag": [True],
        "rig.focus_m": [(0.4, 1, 2), (0.5, 1, 2)],
        "n": [3],
    }
    assert isinstance(got["n"][0], int)
    assert parse_param_values("1e-3") == [0.001]


@pytest.mark.parametrize(
    ("items", "match"),
    [
        (["rig.height_m"], "KEY=V1"),
        (["=3"], "KEY=V1"),
        (["9x=1"], "dotted name"),
        (["a=1", "a=2"], "given twice"),
        (["a=1,,2"], "empty value"),
        (["a=[1,2"], "unbalanced"),
        (["a=nan"], "finite"),
    ],
)
def test_parse_set_errors(items: list[str], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_set(items)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"scenarios": []}, "scenarios"),
        ({"scenarios": ["a", "a"]}, "no repeats"),
        ({"seeds": []}, "at least one seed"),
        ({"seeds": [-1]}, "seeds"),
        ({"seeds": [1, 1]}, "no repeats"),
        ({"duration_s": 0}, "duration_s"),
        ({"duration_s": "x"}, "duration_s"),
        ({"duration_s": 2e6}, r"sweep duration_s: 2e\+06 s is longer than the 1e\+06 s limit"),
        ({"params": {"a": []}}, "at least one value"),
        ({"params": {"a": [1, 1.0]}}, "repeated"),
        ({"params": {"a": [None]}}, "expected numbers"),
        ({"params": {"bad name": [1]}}, "dotted name"),
    ],
)
def test_spec_errors(kwargs: dict, match: str) -> None:
    base = {"scenarios": ["a"], "seeds": [0], "duration_s": 1.0, "params": None}
    base.update(kwargs)
    with pytest.raises(ConfigError, match=match):
        SweepSpec(base["scenarios"], base["seeds"], base["duration_s"], base["params"])


def test_sweep_file(tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    f.write_text(
        'scenarios = ["doorway", "empty-floor"]\nseeds = "0-4"\nduration_s = 30\n'
        'out = "o"\nworkers = 2\n[set]\n"rig.height_m" = [0.7, 0.82]\n"rig.f_number" = 2.8\n'
    )
    spec, extra = load_sweep_file(f)
    assert spec.scenarios == ("doorway", "empty-floor")
    assert spec.seeds == (0, 1, 2, 3, 4)
    assert spec.duration_s == 30.0
    assert dict(spec.params) == {"rig.f_number": (2.8,), "rig.height_m": (0.7, 0.82)}
    assert extra == {"out": "o", "workers": 2}
    assert len(spec) == 2 * 5 * 2


def test_sweep_file_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such file"):
        load_sweep_file(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("scenarios = [\n")
    with pytest.raises(InputError, match="not valid TOML"):
        load_sweep_file(bad)
    typo = tmp_path / "typo.toml"
    typo.write_text('scenarios = ["a"]\nseeds = "0"\nduration_s = 1\nsedes = 3\n')
    with pytest.raises(ConfigError, match=r"typo.toml.*'sedes'.*did you mean 'seeds'"):
        load_sweep_file(typo)
    missing = tmp_path / "missing_key.toml"
    missing.write_text('scenarios = ["a"]\nseeds = "0"\n')
    with pytest.raises(ConfigError, match="missing required key 'duration_s'"):
        load_sweep_file(missing)


def test_two_spellings_of_one_field_are_one_parameter() -> None:
    a = SweepSpec(["doorway"], [0], 1.0, {"rig.focus": [[0.4, 1, 2]], "rig.height": [0.7]})
    b = SweepSpec(["doorway"], [0], 1.0, {"rig.focus_m": [[0.4, 1, 2]], "rig.height_m": [0.7]})
    assert a.params == b.params == (("rig.focus_m", ((0.4, 1, 2),)), ("rig.height_m", (0.7,)))
    assert [e.key for e in a.episodes()] == [e.key for e in b.episodes()]
    with pytest.raises(ConfigError, match=r"'rig\.focus' and 'rig\.focus_m' are the same field"):
        SweepSpec(["doorway"], [0], 1.0, {"rig.focus": [[0.4, 1, 2]], "rig.focus_m": [[0.4, 1, 2]]})


def test_a_single_value_is_one_override_not_its_letters() -> None:
    s = SweepSpec(["doorway"], [0], 1.0, {"rig.height_m": 0.7, "world.floors[0].material": "tiles"})
    assert s.params == (("rig.height_m", (0.7,)), ("world.floors[0].material", ("tiles",)))
