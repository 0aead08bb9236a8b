"""Input checks of the simulator's commands, scenario files, overrides and Python API.

Each test names the input in the expected message (the tester's findings of session A).
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from focusnav import Rig
from focusnav._util import ConfigError
from focusnav.cli import main
from focusnav.control import Command
from focusnav.sim import load_scenario, simulate
from focusnav.sim.report import REPORT_FILES, prepare_out_dir
from focusnav.sim.scenarios import MAX_DURATION_S, parse_value
from focusnav.sim.sensor import SensorModel
from focusnav.sim.world import CrowdSpec, PersonSpec, RingSpec, WorldBuilder

SMALL = ["--set", "rig.width_px=160", "--set", "rig.height_px=120"]
SMALL_OV = {"rig.width_px": 160, "rig.height_px": 120}

WORLD = """\
name = "mine"
duration_s = 5
[world]
bounds = [-4, -4, 4, 4]
start = [0, 0, 0]
[[world.floors]]
rect = [-4, -4, 4, 4]
"""


def _err(capsys: pytest.CaptureFixture[str]) -> str:
    return capsys.readouterr().err


# ------------------------------------------------------------------ 1. --out checked first
@pytest.mark.parametrize("kind", ["file", "missing-parent", "metrics-is-dir"])
def test_sim_bad_out_fails_before_the_run(
    kind: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: Any
) -> None:
    import focusnav.sim.run as run_mod

    def no_run(*a: Any, **k: Any) -> Any:
        raise AssertionError("the run started although --out is unusable")

    monkeypatch.setattr(run_mod, "simulate", no_run)
    if kind == "file":
        out = tmp_path / "afile"
        out.write_text("x")
        want = "exists and is not a folder"
    elif kind == "missing-parent":
        (tmp_path / "f").write_text("x")
        out = tmp_path / "f" / "sub"  # a parent that is a file
        want = "cannot create the folder"
    else:
        out = tmp_path / "s2"
        (out / "metrics.json").mkdir(parents=True)
        want = "metrics.json is a folder"
    assert main(["sim", "--duration", "0.5", "--out", str(out), "--json", *SMALL]) == 2
    err = _err(capsys)
    assert f"focusnav: error: --out {str(out)!r}" in err and want in err


def test_sim_write_failure_at_the_end_keeps_the_metrics(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: Any
) -> None:
    import focusnav.sim.report as report

    def fail(*a: Any, **k: Any) -> Any:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(report, "write_report", fail)
    out = tmp_path / "r"
    assert main(["sim", "--duration", "0.5", "--out", str(out), "--json", "--quiet", *SMALL]) == 2
    cap = capsys.readouterr()
    assert json.loads(cap.out)["scenario"] == "empty-floor"
    assert "could not write the report (No space left on device)" in cap.err
    assert f"--out {str(out)!r}" in cap.err


@pytest.mark.parametrize("kind", ["file", "camera-dir"])
def test_render_bad_out_fails_before_rendering(
    kind: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "o"
    if kind == "file":
        out.write_text("x")
        want = "exists and is not a folder"
    else:
        (out / "camera_1.png").mkdir(parents=True)
        want = "camera_1.png is a folder"
    assert main(["render", "empty-floor", "--out", str(out), *SMALL]) == 2
    err = _err(capsys)
    assert f"--out {str(out)!r}" in err and want in err and "Traceback" not in err


def test_prepare_out_dir_creates_and_probes(tmp_path: Path) -> None:
    d = prepare_out_dir(tmp_path / "a" / "b", REPORT_FILES)
    assert d.is_dir() and list(d.iterdir()) == []  # the probe file is gone


# ----------------------------------------------------------- 7. stale files of a report
def test_report_without_movie_removes_a_previous_gif(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "r"
    out.mkdir()
    (out / "run.gif").write_bytes(b"GIF89a old")
    (out / "notes.txt").write_text("mine")
    assert (
        main(["sim", "--duration", "0.5", "--out", str(out), "--no-movie", "--quiet", *SMALL]) == 0
    )
    capsys.readouterr()
    assert not (out / "run.gif").exists()
    assert (out / "notes.txt").read_text() == "mine"  # never anything else
    assert (out / "metrics.json").is_file()


def test_a_report_without_moments_lists_no_strip_and_removes_a_previous_one(
    tmp_path: Path,
) -> None:
    # what an interrupted run that captured no moment yet gives write_report
    from focusnav import simulate
    from focusnav.sim.report import write_report

    out = tmp_path / "r"
    out.mkdir()
    (out / "strip.png").write_bytes(b"old")
    import dataclasses

    result = simulate("doorway", duration_s=0.5, overrides=SMALL_OV)
    files = write_report(dataclasses.replace(result, snapshots=[]), out, movie=False)
    assert "strip" not in files and not (out / "strip.png").exists()
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "topdown.png"]


def test_render_removes_stale_camera_files_only(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "r"
    out.mkdir()
    (out / "camera_3.png").write_bytes(b"old")
    (out / "camera_x.png").write_bytes(b"keep")
    assert main(["render", "empty-floor", "--out", str(out), *SMALL]) == 0
    capsys.readouterr()
    assert sorted(p.name for p in out.iterdir()) == [
        "camera_0.png",
        "camera_1.png",
        "camera_2.png",
        "camera_x.png",
    ]


# --------------------------------------------------------------- 2. rig fields are typed
@pytest.mark.parametrize(
    ("kw", "msg"),
    [
        ({"height_m": "0.7"}, "Rig.height_m: expected a positive number, got '0.7'"),
        ({"pitch_deg": "30"}, "Rig.pitch_deg: expected a finite number, got '30'"),
        ({"forward_m": "x"}, "Rig.forward_m: expected a finite number, got 'x'"),
        ({"height_m": True}, "Rig.height_m: expected a positive number, got True"),
        ({"f_number": True}, "Rig.f_number: expected a positive number, got True"),
        ({"grid": (True, 8)}, "Rig.grid: expected (rows, cols) of positive integers"),
        ({"forward_m": math.nan}, "Rig.forward_m: expected a finite number, got nan"),
        ({"forward_m": -100}, "Rig.forward_m: expected an offset within"),
        ({"focus_m": (0.4, "1", 2)}, "Rig.focus_m: expected a list of focus distances"),
        ({"focus_m": "0.4,1,2"}, "Rig.focus_m: expected a list of focus distances"),
    ],
)
def test_rig_rejects_wrong_types(kw: dict[str, Any], msg: str) -> None:
    with pytest.raises(ConfigError) as exc:
        Rig(**kw)
    assert msg in str(exc.value)


def test_rig_accepts_numpy_numbers() -> None:
    """NumPy numbers are taken as their values (none of them the defaults): the focus
    distances and grid as Python floats and ints."""
    r = Rig(
        height_m=np.float32(0.7),
        focus_m=np.array([0.3, 1, 2.5]),
        grid=(np.int64(4), 6),
        width_px=np.int64(320),
    )
    assert r.height_m == pytest.approx(0.7) and r.height_m != Rig().height_m
    assert type(r.height_m) is float and type(r.width_px) is int and r.width_px == 320
    assert r.grid == (4, 6) and all(type(g) is int for g in r.grid)
    assert r.focus_m == (0.3, 1.0, 2.5) and all(type(f) is float for f in r.focus_m)


@pytest.mark.parametrize(
    ("setting", "msg"),
    [
        ('rig.height="0.7"', "Rig.height_m: expected a positive number, got '0.7'"),
        ("rig.height=true", "Rig.height_m: expected a positive number, got True"),
        ("rig.grid=[true,8]", "Rig.grid"),
        ("rig.width_px=16", "rig.width_px: 16 px in 8 grid columns leaves regions 2 px wide"),
        ("rig.height_px=10", "rig.height_px: 10 px in 5 grid rows leaves regions 2 px tall"),
        ("rig.focus_m=[0.4,1]", "the closed loop needs >= 3 cameras"),
        ('sensor.interlace="false"', "SensorModel.interlace: expected true or false"),
        ('sensor.exposure_s="0.1"', "SensorModel.exposure_s: expected a number, got '0.1'"),
        ("sensor.gains=true", "SensorModel.gains: expected a number, got True"),
    ],
)
def test_overrides_are_validated_when_the_scenario_is_loaded(setting: str, msg: str) -> None:
    key, _, value = setting.partition("=")
    with pytest.raises(ConfigError) as exc:
        load_scenario("empty-floor", overrides={key: parse_value(value)}, what="--set")
    text = str(exc.value)
    assert msg in text
    assert text.startswith(f"--set {setting} (on empty-floor.toml): ")  # 10: blames the --set
    # from Python, no --set was typed: the error names the override
    with pytest.raises(ConfigError, match=r"^overrides "):
        load_scenario("empty-floor", overrides={key: parse_value(value)})


def test_world_file_rig_string_is_an_error(tmp_path: Path) -> None:
    f = tmp_path / "w.toml"
    f.write_text(WORLD.replace("[world]", '[rig]\nheight = "0.7"\n[world]'))
    with pytest.raises(ConfigError, match=r"w\.toml: rig: Rig\.height_m: expected a positive"):
        load_scenario(f)


def test_sim_cli_rejects_a_two_camera_rig(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "--duration", "0.5", "--set", "rig.focus_m=[0.4,1]"]) == 2
    assert "rig.focus_m: the closed loop needs >= 3 cameras" in _err(capsys)


# --------------------------------------------------------- 3. sensor aliases and motion
def test_ambiguous_short_alias_lists_the_candidates() -> None:
    with pytest.raises(ConfigError) as exc:
        load_scenario("empty-floor", overrides={"sensor.exposure": 3})
    text = str(exc.value)
    assert "ambiguous short name 'exposure'" in text
    assert "sensor.exposure_s" in text and "sensor.exposure_dn" in text


def test_short_aliases_that_name_one_field() -> None:
    sc = load_scenario("empty-floor", overrides={"sensor.read_noise": 1.5, "rig.height": 0.7})
    assert sc.sensor == {"read_noise_dn": 1.5} and sc.rig.height_m == 0.7


def test_unknown_sensor_key_hides_private_fields() -> None:
    with pytest.raises(ConfigError) as exc:
        load_scenario("empty-floor", overrides={"sensor.foo": 1})
    assert "exposure_dn" in str(exc.value) and "_vig_cache" not in str(exc.value)


class _Spy:
    """A renderer that records the keyword arguments of each render."""

    def __init__(self, inner: Any) -> None:
        self.inner, self.sensor, self.calls = inner, inner.sensor, []

    def render(self, *a: Any, **kw: Any) -> Any:
        self.calls.append(kw)
        return self.inner.render(*a, **kw)


def test_interlace_and_motion_blur_get_the_velocity() -> None:
    from focusnav.sim.run import _build_renderer

    # full size: at 160x120 the floor self-test refuses to drive, and nothing moves
    plain = load_scenario("empty-floor")
    moving = load_scenario(
        "empty-floor", overrides={"sensor.interlace": True, "sensor.exposure_s": 0.05}
    )
    spy0, spy1 = _Spy(_build_renderer(plain)), _Spy(_build_renderer(moving))
    a = simulate(plain, duration_s=1.5, renderer=spy0, movie_frames=0)
    b = simulate(moving, duration_s=1.5, renderer=spy1, movie_frames=0)
    assert all("velocity" not in kw for kw in spy0.calls)  # the default run is as before
    assert all("velocity" in kw for kw in spy1.calls)
    assert any(kw["velocity"] != (0.0, 0.0) for kw in spy1.calls)
    assert a.frames_sha256 != b.frames_sha256


def test_sensor_model_rejects_non_boolean_interlace() -> None:
    with pytest.raises(ConfigError, match=r"SensorModel\.interlace: expected true or false"):
        SensorModel(interlace="false")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"SensorModel\.read_noise_dn: expected a number"):
        SensorModel(read_noise_dn="1")  # type: ignore[arg-type]


# ---------------------------------------------------------------------- 4. huge duration
@pytest.mark.parametrize("value", ["1e10", "1e300"])
def test_huge_duration_is_refused(value: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "--duration", value]) == 2
    err = _err(capsys)
    assert "--duration" in err and f"{MAX_DURATION_S:g} s limit" in err and "memory" in err


@pytest.mark.parametrize("value", ["1", True, 1e7])
def test_simulate_duration_type_and_limit(value: Any) -> None:
    with pytest.raises(ConfigError, match="simulate: duration_s"):
        simulate("empty-floor", duration_s=value)


# -------------------------------------------------------------- 5. start inside a solid
@pytest.mark.parametrize(
    ("extra", "what"),
    [
        ('[[world.obstacles]]\ntype="cylinder"\nx=0\ny=0\nradius=0.5\nheight=1\n', "obstacles[0]"),
        ("[[world.walls]]\nfrom=[-2,0.1]\nto=[2,0.1]\n", "walls[0]"),
        ('[[world.people]]\nx=0.3\ny=0\nbehaviour="static"\n', "people[0]"),
    ],
)
def test_start_inside_an_obstacle_is_rejected(tmp_path: Path, extra: str, what: str) -> None:
    f = tmp_path / "start.toml"
    f.write_text(WORLD + extra)
    with pytest.raises(ConfigError) as exc:
        load_scenario(f)
    text = str(exc.value)
    assert text.startswith(f"{f}: world.start: the robot's body") and what in text


@pytest.mark.parametrize(("gap_mm", "refused"), [(3.0, True), (10.0, False)])
def test_start_touching_an_obstacle_is_rejected(
    tmp_path: Path, gap_mm: float, refused: bool
) -> None:
    # a gap under metrics.CONTACT_M (5 mm) counts as a collision at the first cycle
    x = 0.4826 / 2 + 0.1 + gap_mm / 1000
    f = tmp_path / "touch.toml"
    f.write_text(
        WORLD + f'[[world.obstacles]]\ntype="cylinder"\nx={x}\ny=0\nradius=0.1\nheight=1\n'
    )
    if refused:
        with pytest.raises(ConfigError, match=r"world\.start: .* touches .*under 5 mm"):
            load_scenario(f)
    else:
        load_scenario(f)


def test_start_on_a_walking_person_is_rejected(tmp_path: Path) -> None:
    """A walking person the start overlaps is refused as a static one is: the metrics
    would count a contact at the first sub-step of a robot that never moved."""
    f = tmp_path / "on.toml"
    f.write_text(WORLD + '[[world.people]]\nx=0.3\ny=0\nbehaviour="random_walk"\n')
    with pytest.raises(ConfigError, match=r"world\.start: .* overlaps 'world\.people\[0\]'"):
        load_scenario(f)


def test_a_walking_person_beside_the_start_is_no_contact(tmp_path: Path) -> None:
    """A walking person 2 cm clear of the body loads where the file puts them and steps out
    of the way of a robot that stands still (at 160x120 the floor self-test keeps it from
    driving): no contact."""
    f = tmp_path / "ok.toml"
    x = 0.4826 / 2 + 0.22 + 0.02  # body radius + the default person radius + 2 cm
    f.write_text(WORLD + f'[[world.people]]\nx={x}\ny=0\nbehaviour="random_walk"\n')
    sc = load_scenario(f, overrides=SMALL_OV)
    (person,) = sc.world.people
    assert (person.x, person.y, person.behaviour) == (x, 0.0, "random_walk")
    assert person.name == "world.people[0]"
    r = simulate(sc, duration_s=1.0, movie_frames=0)
    assert r.metrics["distance_m"] == 0.0  # the robot did not move
    assert r.metrics["human_contacts"] == 0


# ----------------------------------------------------------- 6. min_clearance is exact
class _Arc:
    """A pipeline that always commands the same arc (0.3 m/s, 0.4 rad/s): a 0.75 m circle."""

    def step(self, t: float, images: Any, *, stamps: Any = None) -> Any:
        cmd = Command(0.3, 0.4, "clear")
        return SimpleNamespace(t=t, depth=None, raw=cmd, command=cmd, state="ok", events=())


class _Blank:
    """A renderer of blank frames (the scripted pipeline does not look at them)."""

    def render(self, scene: Any, pose: Any, *, rng: Any, base_z: float = 0.0, **kw: Any) -> Any:
        return SimpleNamespace(images=np.zeros((3, 12, 16), np.uint8))


def test_min_clearance_is_the_true_minimum_far_from_everything() -> None:
    """A robot circling in the middle of the 16 m room, every wall over 6 m away (only the
    floor is within reach of a cycle, so the nearest walls are added for the clearance): the
    metric is the brute-force minimum over the poses it samples.

    The metrics sample the pose at the end of every physics sub-step; with one sub-step per
    cycle those are exactly the path's poses after the first, and the final pose. The
    closest pose is in the middle of the run (the far side of the circle), not at its ends.
    """
    sc = load_scenario("empty-floor", overrides={**SMALL_OV, "robot.substeps": 1})
    r = simulate(sc, duration_s=12.0, pipeline=_Arc(), renderer=_Blank(), movie_frames=0)
    got = r.metrics["min_clearance_m"]
    assert got is not None
    assert r.metrics["distance_m"] > 3.0  # it moved: most of a 4.7 m circle
    lo, hi = sc.robot.step_tolerance_m, sc.robot.body_height_m
    body = [p for p in sc.world.primitives if p.z1 > lo and p.z0 < hi]
    assert body  # the four walls

    def clearance(x: float, y: float) -> float:
        return min(p.distance_xy(x, y) - sc.robot.radius_m for p in body)

    poses = [(float(x), float(y)) for x, y in r.path[1:, 1:3]] + [r.final_pose[:2]]
    gaps = [clearance(x, y) for x, y in poses]
    assert min(gaps) > 6.0  # far from everything
    assert min(gaps) < min(gaps[0], gaps[-1]) - 0.5  # the minimum is mid-run
    assert got == pytest.approx(min(gaps), abs=1e-6)  # metrics.json rounds to 1 um


# ------------------------------------------------------------- 8. no frames, no hash
def test_baseline_sensor_has_no_frames_hash() -> None:
    r = simulate("empty-floor", duration_s=0.5, sensor="ideal", overrides=SMALL_OV)
    assert r.frames_sha256 is None and r.metrics["frames_sha256"] is None


# --------------------------------------------------------------- 9. the Python builder
@pytest.mark.parametrize(
    ("make", "msg"),
    [
        (lambda: WorldBuilder(bounds=(-1, -1, 1, 1), illuminance=math.nan), "illuminance"),
        (lambda: WorldBuilder(bounds=(-1, -1, 1, 1), illuminance=-1), "illuminance"),
        (lambda: WorldBuilder(bounds=(-1, -1, 1, 1), sky=math.nan), "sky"),
        (lambda: PersonSpec(x=math.nan, y=0), "person: x: expected a finite number"),
        (lambda: RingSpec(children=1), "ring: children: expected an integer >= 3"),
        (lambda: CrowdSpec(count=-5, area=(0, 0, 1, 1)), "crowd: count"),
        (lambda: CrowdSpec(count=10**6, area=(0, 0, 1, 1)), "more than the limit"),
        (lambda: WorldBuilder(bounds=(-1, -1, 1, 1)).floor((-1, -1, 1, 1), light=-1), "light"),
        (lambda: WorldBuilder(bounds=(-1, -1, 1, 1)).wall((0, 0), (1, 0), thickness=-1), "thick"),
        (lambda: WorldBuilder(bounds=(-1, -1, 1, 1)).box(0, 0, size=(-1, 1), height=1), "size"),
        (lambda: WorldBuilder(bounds=(-1, -1, 1, 1)).cylinder(0, 0, radius=-1, height=1), "radius"),
        (
            lambda: WorldBuilder(bounds=(-1, -1, 1, 1)).stairs(
                (0, 0, 1, 1), z_bottom=0, z_top=1, steps=100000
            ),
            "steps: 100000 is more than the limit",
        ),
    ],
)
def test_builder_validates_at_construction(make: Any, msg: str) -> None:
    with pytest.raises(ConfigError) as exc:
        make()
    assert msg in str(exc.value)


def test_simulate_checks_a_python_scenario_start() -> None:
    from dataclasses import replace

    sc = load_scenario("empty-floor")
    w = (
        WorldBuilder(bounds=(-2, -2, 2, 2))
        .floor((-2, -2, 2, 2))
        .cylinder(0, 0, radius=0.3, height=1)
    )
    with pytest.raises(ConfigError, match=r"world\.start: the robot's body"):
        simulate(replace(sc, world=w.build()), duration_s=0.25)


# ---------------------------------------------------------------------- 10. small ones
def test_comma_list_value_is_a_list() -> None:
    assert parse_value("0.4,1,2") == [0.4, 1, 2]
    sc = load_scenario("empty-floor", overrides={"rig.focus": parse_value("0.5,1,2.5")})
    assert sc.rig.focus_m == (0.5, 1.0, 2.5)


def test_scenario_path_that_is_a_directory(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(ConfigError, match=r"is a directory; expected a \.toml or \.yaml file"):
        load_scenario(tmp_path)
    # a report folder named after a shipped scenario does not hide the scenario
    shipped = load_scenario("doorway")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "doorway").mkdir()
    (tmp_path / "mine").mkdir()
    assert repr(load_scenario("doorway")) == repr(shipped)
    with pytest.raises(ConfigError, match=r"'mine' is a directory"):
        load_scenario("mine")


def test_bom_empty_and_yaml_files(tmp_path: Path) -> None:
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + WORLD.encode())
    assert load_scenario(bom).name == "mine"
    empty = tmp_path / "empty.toml"
    empty.write_text("\n")
    with pytest.raises(ConfigError, match=r"empty\.toml: the file is empty"):
        load_scenario(empty)
    with pytest.raises(ConfigError, match=r"scenario file '.*w\.yaml' does not exist"):
        load_scenario(tmp_path / "w.yaml")  # YAML is read (tests/sim/test_yaml_worlds.py)


def test_short_run_prints_a_decimal(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["sim", "--duration", "0.5", "--quiet", "--out", str(tmp_path), *SMALL]) == 0
    assert "0.5 s simulated" in capsys.readouterr().out


def test_render_pose_and_t_bounds(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["render", "empty-floor", "--pose", "0,0,1e300", "--out", str(tmp_path)]) == 2
    assert "--pose" in _err(capsys)
    assert main(["render", "lecture-room", "--t", "1e9", "--out", str(tmp_path)]) == 2
    assert "--t: 1e+09 s is beyond" in _err(capsys)


def test_goal_outside_the_world(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "--goal", "100,100"]) == 2
    assert "--goal 100,100: (100, 100) is not over any floor of empty-floor" in _err(capsys)


def test_huge_counts_in_a_file(tmp_path: Path) -> None:
    f = tmp_path / "c.toml"
    f.write_text(WORLD + "[[world.crowds]]\ncount=1000000\narea=[-3,-3,3,3]\n")
    with pytest.raises(ConfigError, match=r"world\.crowds\[0\]\.count: 1000000 is more than"):
        load_scenario(f)


def test_builder_pieces_are_checked_when_made() -> None:
    from focusnav.sim import CrowdSpec, Material, PersonSpec, WorldBuilder

    b = WorldBuilder(bounds=(-5, -5, 5, 5))
    with pytest.raises(ConfigError, match="unknown texture 'carpt'; did you mean 'carpet'"):
        b.floor((-5, -5, 5, 5), material="carpt")
    with pytest.raises(ConfigError, match=r"albedo: expected a reflectance in \(0, 1\]"):
        b.floor((-5, -5, 5, 5), material=Material("carpet", albedo=2.0))
    with pytest.raises(ConfigError, match="unknown texture 'clth'"):
        PersonSpec(x=1, y=1, material=Material("clth"))
    # a mix as a mapping, as a world file writes it
    c = CrowdSpec(count=2, area=(0, 0, 1, 1), mix={"herd": 0.5, "random_walk": 0.5})
    assert c.mix == (("herd", 0.5), ("random_walk", 0.5))


def test_simulate_takes_one_fault_spec_as_a_string() -> None:
    one = simulate("empty-floor", duration_s=1.0, overrides=SMALL_OV, movie_frames=0,
                   faults="black:camera=1:at=0.5")  # fmt: skip
    many = simulate("empty-floor", duration_s=1.0, overrides=SMALL_OV, movie_frames=0,
                    faults=["black:camera=1:at=0.5"])  # fmt: skip
    assert one.frames_sha256 == many.frames_sha256 and one.metrics["faults"]
    with pytest.raises(ConfigError, match="simulate: faults: expected fault specs"):
        simulate("empty-floor", duration_s=1.0, overrides=SMALL_OV, faults=5)


@pytest.mark.parametrize(
    ("setting", "msg"),
    [
        ("world.obstacles[9].heigth=0.9", "world.obstacles[9].heigth: unknown key; did you mean"),
        ("world.obstacles[9].height=-5", "world.obstacles[9].height: expected a positive number"),
    ],
)
def test_a_disabled_obstacle_is_checked_too(setting: str, msg: str) -> None:
    # hallway-lounge's obstacle 9 is disabled: a sweep over it would change nothing
    from focusnav.sim.scenarios import load_scenario

    names = [o.name for o in load_scenario("hallway-lounge").world.obstacles]
    assert not any(n.startswith("high table") for n in names)
    key, value = setting.split("=")
    with pytest.raises(ConfigError, match=re.escape(msg)):
        load_scenario("hallway-lounge", overrides={key: float(value)})
