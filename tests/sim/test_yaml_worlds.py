"""Scenario files in YAML: the same scenarios as TOML, and errors that name file and line."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import pytest
import yaml

from focusnav import ConfigError, load_scenario
from focusnav.sim.scenarios import _scenario_dir, list_scenarios


def _yaml_copy(name: str, tmp_path: Path, suffix: str = ".yaml") -> Path:
    data = tomllib.loads((_scenario_dir() / f"{name}.toml").read_text())
    p = tmp_path / f"{name}{suffix}"
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


@pytest.mark.parametrize("name", [s["name"] for s in list_scenarios()])
def test_every_shipped_scenario_reads_the_same_from_yaml(name: str, tmp_path: Path) -> None:
    a = load_scenario(name)
    b = load_scenario(_yaml_copy(name, tmp_path, ".yml" if name == "doorway" else ".yaml"))
    assert dataclasses.replace(b, source=a.source) == a


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "w.yaml"
    p.write_text(text)
    return p


BASE = """name: mine
world:
  bounds: [-4, -3, 10, 3]
  start: [0.3, 0, 0]
  floors:
    - rect: [-4, -3, 10, 3]
      material: carpet
"""


def test_numbers_in_exponent_form_are_numbers(tmp_path: Path) -> None:
    text = BASE + "  obstacles:\n    - {type: cylinder, x: 3, y: 1, radius: 25e-2, height: 1}\n"
    s = load_scenario(_write(tmp_path, text))
    assert s.world.obstacles[0].radius == 0.25


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (
            BASE + "  illuminance: 1\n  illuminance: 0.5\n",
            r"key 'illuminance' given twice .*line 9",
        ),
        (BASE + "  obstacles: [1, 2\n", r"w\.yaml: .*\(at line \d+, column \d+\)"),
        (
            BASE + "  illuminence: 0.5\n",
            r"w\.yaml: world\.illuminence: .*did you mean 'illuminance'",
        ),
        (BASE + "  fl2: &f {x: 1}\n  fl3: *f\n", r"aliases \(\*name\) are not supported .*line 9"),
        ("- 1\n- 2\n", "expected a mapping of scenario tables"),
        ("# nothing\n", "the file is empty"),
        (BASE.replace("name: mine", "name: [mine]"), r"w\.yaml: name"),
    ],
)
def test_yaml_errors_name_the_file_and_where(tmp_path: Path, text: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        load_scenario(_write(tmp_path, text))


def test_numbers_read_as_toml_reads_them(tmp_path: Path) -> None:
    from focusnav.sim.scenarios._yaml import read_yaml

    got = read_yaml(tmp_path / "w.yaml", "a: -.5\nb: 010\nc: 1:30\nd: 0x10\ne: 1_000\nf: +2.5e3\n")
    # YAML 1.1 would give a string, octal 8, base-60 90
    assert got == {"a": -0.5, "b": 10, "c": "1:30", "d": 16, "e": 1000, "f": 2500.0}
