"""BARN: loader, coordinate convention against the path files, world, score, protocol."""

from __future__ import annotations

import itertools
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from focusnav import ConfigError, InputError
from focusnav.cli import main
from focusnav.sim import barn
from focusnav.sim.robot import Nomad150, body_overlaps

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "barn"
needs_data = pytest.mark.skipif(not (DATA / "grid_files").is_dir(), reason="BARN data absent")


@pytest.fixture(scope="module")
def worlds() -> list[barn.BarnWorld]:
    if not (DATA / "grid_files").is_dir():
        pytest.skip("BARN data absent")
    return [barn.load_world(DATA, i) for i in barn.available_worlds(DATA)]


# ------------------------------------------------------------ pure functions
def test_score_formula_by_hand() -> None:
    # OT = 5 s: AT 7 s clips to 10 s -> 0.5; AT 20 s -> 0.25; AT 60 s clips to 40 -> 0.125.
    assert barn.challenge_score(True, 7.0, 5.0) == pytest.approx(0.5)
    assert barn.challenge_score(True, 20.0, 5.0) == pytest.approx(0.25)
    assert barn.challenge_score(True, 60.0, 5.0) == pytest.approx(0.125)
    assert barn.challenge_score(False, 20.0, 5.0) == 0.0
    with pytest.raises(InputError, match="optimal_time_s"):
        barn.challenge_score(True, 1.0, 0.0)


def test_time_limit_scaling() -> None:
    assert barn.time_limit_s(2.0) == pytest.approx(100.0)
    assert barn.time_limit_s(0.3048) == pytest.approx(100.0 * 2.0 / 0.3048)


def test_cell_mapping_is_the_challenges() -> None:
    # BARN's path_coord_to_gazebo_coord: x = 0.15 r - 0.075 - 4.5, y = 0.15 c + 0.075 + 5.
    x, y = barn.cell_to_world(0, 0)
    assert (float(x), float(y)) == pytest.approx((-4.575, 5.075))
    x, y = barn.cell_to_world(29, 29)
    assert (float(x), float(y)) == pytest.approx((-0.225, 9.425))
    r, c = barn.world_to_cell(*barn.cell_to_world(np.arange(30), np.arange(30)[::-1]))
    assert r.tolist() == list(range(30)) and c.tolist() == list(range(29, -1, -1))


def test_path_length_by_hand() -> None:
    # A straight path along row 15 (the start's x is row 15.5, 0.075 m to the side).
    row = (-2.25 - -4.575) / 0.15
    path = np.array([[15, c] for c in range(30)])
    xy = np.stack(barn.cell_to_world(path[:, 0], path[:, 1]), axis=1)
    dx = -4.575 + 15 * 0.15 - -2.25  # -0.075 lateral offset of row 15
    expected = math.hypot(dx, 5.075 - 3.0) + 29 * 0.15 + math.hypot(dx, 13.0 - 9.425)
    assert row == pytest.approx(15.5)
    assert barn.path_length_m(xy) == pytest.approx(expected)


def test_parse_worlds() -> None:
    assert barn.parse_worlds("0-3") == [0, 1, 2, 3]
    assert barn.parse_worlds("7,0,3,3") == [0, 3, 7]
    assert barn.parse_worlds("0-2, 10") == [0, 1, 2, 10]
    for bad in ("", "a", "3-1", "1,,2", "-1"):
        with pytest.raises(InputError, match="--worlds"):
            barn.parse_worlds(bad)


def test_loader_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such directory"):
        barn.load_world(tmp_path / "nope", 0)
    (tmp_path / "grid_files").mkdir()
    (tmp_path / "path_files").mkdir()
    with pytest.raises(InputError, match=r"grid_0\.npy"):
        barn.load_world(tmp_path, 0)
    np.save(tmp_path / "grid_files" / "grid_0.npy", np.zeros((30, 29), dtype=np.int64))
    with pytest.raises(InputError, match="30x30"):
        barn.load_world(tmp_path, 0)
    np.save(tmp_path / "grid_files" / "grid_0.npy", np.full((30, 30), 2, dtype=np.int64))
    with pytest.raises(InputError, match="only 0 and 1"):
        barn.load_world(tmp_path, 0)
    np.save(tmp_path / "grid_files" / "grid_0.npy", np.zeros((30, 30), dtype=np.int64))
    np.save(tmp_path / "path_files" / "path_0.npy", np.array([[0, 40]]))
    with pytest.raises(InputError, match="outside"):
        barn.load_world(tmp_path, 0)
    np.save(tmp_path / "path_files" / "path_0.npy", np.array([[15, 0], [15, 1]]))
    w = barn.load_world(tmp_path, 0)
    assert w.metrics is None and w.trial_times_s is None
    assert barn.available_worlds(tmp_path) == [0]


# ------------------------------------------------------------ against the data
@needs_data
def test_fifty_worlds_present() -> None:
    assert barn.available_worlds(DATA) == list(range(50))


def test_walls_are_rows_0_and_29(worlds: list[barn.BarnWorld]) -> None:
    for w in worlds:
        assert w.grid[0].all() and w.grid[29].all(), w.index


def test_paths_follow_the_convention(worlds: list[barn.BarnWorld]) -> None:
    sx, sy, _ = barn.START
    gx, gy = barn.GOAL
    for w in worlds:
        p = w.path
        # Every path cell is free; steps are 8-neighbour moves (or repeats).
        assert (w.grid[p[:, 0], p[:, 1]] == 0).all(), w.index
        assert (np.abs(np.diff(p, axis=0)) <= 1).all(), w.index
        # The path crosses the field along the columns (the direction of travel, +y) ...
        assert p[0, 1] == 0 and p[-1, 1] == 29, w.index
        xy = w.path_world()
        # ... so it begins just past the start and ends just before the goal, between walls.
        assert sy < xy[0, 1] < xy[-1, 1] < gy
        x_wall0, _ = barn.cell_to_world(0, 0)
        x_wall29, _ = barn.cell_to_world(29, 0)
        assert x_wall0 < sx < x_wall29 and x_wall0 < xy[:, 0].min() and xy[:, 0].max() < x_wall29
        # The start and goal lie in free space outside the field (nothing within 1 m).
        obs = w.obstacle_centres()
        for px, py in ((sx, sy), (gx, gy)):
            assert np.hypot(obs[:, 0] - px, obs[:, 1] - py).min() > 1.0
        # BARN's reference traversal times are consistent with the path length (< 2 m/s).
        assert w.trial_times_s is not None and (w.trial_times_s > w.optimal_time_s).all()


def test_path_transposed_would_cross_obstacles(worlds: list[barn.BarnWorld]) -> None:
    # The (row, col) order matters: read as (col, row), paths run through obstacles.
    crossings = sum(int(w.grid[w.path[:, 1], w.path[:, 0]].sum()) for w in worlds)
    assert crossings > 0


def test_world_build(worlds: list[barn.BarnWorld]) -> None:
    w = worlds[0]
    world = barn.build_world(w)
    cyl = [p for p in world.primitives if p.kind != "floor"]
    assert len(cyl) == int(w.grid.sum())
    assert all(p.radius == 0.075 and p.z1 - p.z0 == 1.0 for p in cyl)  # type: ignore[union-attr]
    assert all(p.material.texture != "paint" for p in world.primitives)  # textured
    r, c = np.nonzero(w.grid)
    x, y = barn.cell_to_world(r[0], c[0])
    assert (cyl[0].x, cyl[0].y) == pytest.approx((float(x), float(y)))
    assert world.start == barn.START
    assert world.floor_height(*barn.GOAL) == 0.0
    # BARN's ground has no edge: 20 m out of the open end behind the start is still floor
    assert world.floor_height(barn.START[0], barn.START[1] - 20.0) == 0.0
    assert world.floor_height(barn.START[0] + 20.0, barn.START[1]) == 0.0
    robot = Nomad150()
    assert not any(
        body_overlaps(p, barn.START[0], barn.START[1], 0.0, robot) for p in world.primitives
    )


def test_path_length_of_world_0(worlds: list[barn.BarnWorld]) -> None:
    w = worlds[0]
    pts = [(-2.25, 3.0)]
    pts += [(r * 0.15 - 4.575, c * 0.15 + 5.075) for r, c in w.path.tolist()]
    pts += [(-2.25, 13.0)]
    by_hand = sum(math.dist(a, b) for a, b in itertools.pairwise(pts))
    assert w.path_length_m == pytest.approx(by_hand)
    assert w.optimal_time_s == pytest.approx(by_hand / 2.0)


# ------------------------------------------------------------ protocol runs (CI-sized)
def test_run_world_short_and_deterministic(worlds: list[barn.BarnWorld]) -> None:
    w = worlds[0]
    a = barn.run_world(w, sensor="ideal", seed=3, time_limit=15.0, record=True)
    b = barn.run_world(w, sensor="ideal", seed=3, time_limit=15.0, record=True)
    assert a == b
    # the run is deterministic: seed 3 drives without touching anything until the limit
    assert a["status"] == "timeout" and a["success"] is False
    assert a["time_s"] == 15.0 and a["time_limit_s"] == 15.0
    assert a["distance_m"] > 1.0  # it drove towards the field
    ys = [p[2] for p in a["trajectory"]]
    assert ys[-1] > ys[0] + 1.0  # ... along +y
    assert a["score"] == 0.0


def test_cli_barn_json(capsys: pytest.CaptureFixture[str], worlds: list[barn.BarnWorld]) -> None:
    rc = main(
        [
            "barn",
            "--dataset",
            str(DATA),
            "--worlds",
            "0,1",
            "--sensor",
            "sonar",
            "--time-limit",
            "8",
            "--json",
        ]
    )
    out = json.loads(capsys.readouterr().out)
    assert rc == (1 if out["collision_rate"] > 0 or out["fall_rate"] > 0 else 0)  # harm is 1
    for key in ("success_rate", "collision_rate", "timeout_rate", "mean_score", "worlds"):
        assert key in out
    assert [r["world"] for r in out["worlds"]] == [0, 1]
    assert out["success_rate"] + out["collision_rate"] + out["timeout_rate"] + out[
        "fall_rate"
    ] == pytest.approx(1.0)


def test_cli_barn_bad_input(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["barn", "--dataset", str(tmp_path / "none")]) == 2
    assert "no grid_files" in capsys.readouterr().err
    if (DATA / "grid_files").is_dir():
        assert main(["barn", "--dataset", str(DATA), "--worlds", "400"]) == 2
        assert "BARN's worlds are 0-299" in capsys.readouterr().err
        if not (DATA / "grid_files" / "grid_250.npy").exists():  # one of BARN's, not shared
            assert main(["barn", "--dataset", str(DATA), "--worlds", "250"]) == 2
            assert "grid_250" in capsys.readouterr().err
        assert main(["barn", "--dataset", str(DATA), "--sensor", "lidar"]) == 2


def test_cli_barn_out_saves_each_world_and_resumes(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, worlds: list[barn.BarnWorld]
) -> None:
    out = tmp_path / "barn"
    argv = ["barn", "--dataset", str(DATA), "--worlds", "0,1", "--sensor", "ideal"]
    argv += ["--time-limit", "4", "--json", "--out", str(out)]
    assert main(argv) == 0
    first = json.loads(capsys.readouterr().out)
    saved = sorted(p.name for p in (out / "worlds").iterdir())
    assert saved == ["world_0.json", "world_1.json"]
    assert json.loads((out / "results.json").read_text()) == first

    # a run cut short after world 0: world 1 is run again, world 0 is taken as it was
    (out / "worlds" / "world_1.json").unlink()
    stored0 = json.loads((out / "worlds" / "world_0.json").read_text())
    stored0["result"]["distance_m"] = -1.0  # a marker: proves world 0 was not rerun
    (out / "worlds" / "world_0.json").write_text(json.dumps(stored0))
    assert main(argv) == 0
    cap = capsys.readouterr()
    assert "1 of 2 worlds already finished" in cap.err
    again = json.loads(cap.out)
    assert again["worlds"][0]["distance_m"] == -1.0
    assert again["worlds"][1] == first["worlds"][1]  # deterministic

    # other settings: nothing is reused
    assert main([*argv[:-2], "--seed", "5", "--out", str(out)]) == 0
    cap = capsys.readouterr()
    assert "already finished" not in cap.err
    assert json.loads(cap.out)["worlds"][0]["distance_m"] > 0

    # another dataset's world 0 (one cell changed): not taken for this one's
    import shutil

    other = tmp_path / "other"
    shutil.copytree(DATA, other)
    grid = np.load(other / "grid_files" / "grid_0.npy")
    grid[tuple(np.argwhere(grid == 1)[0])] = 0  # one obstacle fewer: the path stays free
    np.save(other / "grid_files" / "grid_0.npy", grid)
    again_argv = [*argv[:-2], "--seed", "5", "--out", str(out)]
    again_argv[again_argv.index(str(DATA))] = str(other)
    assert main(again_argv) == 0
    cap = capsys.readouterr()
    assert "1 of 2 worlds already finished" in cap.err  # world 1 is the same; world 0 is not


def test_cli_barn_render_options_reach_dff_and_key_the_resume(
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    tmp_path: Path,
    worlds: list[barn.BarnWorld],
) -> None:
    """``--set render.fill_occlusion=over`` reaches the renderer dff renders with; a stored
    world is reused only by a run with the same renderer options and frames model."""
    from focusnav.sim import FRAMES_MODEL, sensors

    used: list[str] = []
    real = sensors.DffSensor.observe

    def observe(self, *a, **k):  # type: ignore[no-untyped-def]
        used.append(self.renderer.fill_occlusion)
        return real(self, *a, **k)

    monkeypatch.setattr(sensors.DffSensor, "observe", observe)
    out = tmp_path / "barn"
    argv = ["barn", "--dataset", str(DATA), "--worlds", "0", "--resolution", "160x120"]
    argv += ["--time-limit", "0.5", "--json", "--out", str(out)]
    assert main([*argv, "--set", "render.fill_occlusion=over"]) in (0, 1)
    capsys.readouterr()
    assert used and set(used) == {"over"}
    stored = json.loads((out / "worlds" / "world_0.json").read_text())["settings"]
    assert stored["render"]["fill_occlusion"] == "over" and stored["frames_model"] == FRAMES_MODEL
    used.clear()
    assert main(argv) in (0, 1)  # the default renderer: world 0 runs again
    assert "already finished" not in capsys.readouterr().err
    assert used and set(used) == {"summed"}
    assert main([*argv, "--set", "render.step_px=0.5"]) in (0, 1)  # the default, spelt out
    assert "1 of 1 worlds already finished" in capsys.readouterr().err
    # a result stored before the frames model was recorded is run again
    path = out / "worlds" / "world_0.json"
    old = json.loads(path.read_text())
    del old["settings"]["frames_model"]
    path.write_text(json.dumps(old))
    assert main(argv) in (0, 1)
    assert "already finished" not in capsys.readouterr().err


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--set", "rig.height=0.7"], r"--set rig\.height: barn takes renderer options only"),
        (["--set", "render.fill_oclusion=over"], r"did you mean 'fill_occlusion'"),
        (["--set", "render.fill=1"], r"--set render\.fill: expected true or false"),
        (["--sensor", "ideal", "--set", "render.fill=false"], r"need --sensor dff"),
        (["--set", "render.fill"], r"--set 'render\.fill': expected render\.KEY=VALUE"),
    ],
)
def test_cli_barn_bad_render_options(
    capsys: pytest.CaptureFixture[str], extra: list[str], message: str
) -> None:
    argv = ["barn", "--dataset", str(DATA), "--worlds", "0", *extra]
    if not (DATA / "grid_files").is_dir():
        pytest.skip("needs ../shared/data/barn")
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert re.search(message, err), err
    assert "Traceback" not in err


def test_summary_merges_results_of_separate_runs() -> None:
    def row(status: str, score: float, t: float) -> dict[str, object]:
        return {"status": status, "score": score, "score_normalised": 2 * score, "time_s": t}

    half_a = [row("success", 0.2, 40.0), row("collision", 0.0, 10.0)]
    half_b = [row("success", 0.1, 60.0), row("timeout", 0.0, 650.0)]
    s = barn.summary(half_a + half_b)
    assert s["n_worlds"] == 4
    assert (s["success_rate"], s["collision_rate"], s["timeout_rate"], s["fall_rate"]) == (
        0.5,
        0.25,
        0.25,
        0.0,
    )
    assert s["mean_score"] == pytest.approx(0.075)
    assert s["mean_score_normalised"] == pytest.approx(0.15)
    assert s["mean_time_s"] == pytest.approx(190.0)
    assert barn.summary([])["n_worlds"] == 0
    # the saved worlds/world_<i>.json objects as they are
    saved = [{"settings": {"sensor": "ideal"}, "result": r} for r in half_a + half_b]
    assert barn.summary(saved) == s
    with pytest.raises(InputError, match=r"rows\[0\]: expected a world's result"):
        barn.summary([{"settings": {}}])


# ------------------------------------------------- argument types (API review)
def test_barn_function_arguments_are_checked() -> None:
    with pytest.raises(ConfigError, match="max_speed_m_s: expected a positive speed"):
        barn.time_limit_s("0.3")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="max_speed_m_s: expected a positive speed"):
        barn.time_limit_s(True)
    with pytest.raises(InputError, match="success: expected True or False, got 'no'"):
        barn.challenge_score("no", 1.0, 2.0)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="actual_time_s: expected a time"):
        barn.challenge_score(True, "1", 2.0)  # type: ignore[arg-type]
    with pytest.raises(InputError, match=r"lacks \['score'"):
        barn.summary([{"status": "success"}])
    with pytest.raises(ConfigError, match="worlds: expected a list of world indices"):
        barn.run_barn("x", 3)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="world: expected a BarnWorld"):
        barn.run_world("x")  # type: ignore[arg-type]


def test_run_world_options_are_checked() -> None:
    path = np.array([[r, 15] for r in range(30)])
    w = barn.BarnWorld(0, np.zeros((30, 30), np.int64), path, None, None)
    for kwargs, match in (
        ({"time_limit": "x"}, "time_limit: expected a positive number"),
        ({"time_limit": True}, "time_limit: expected a positive number"),
        ({"goal_options": {"bogus": 1}}, "goal_options: .*'bogus'"),
        ({"sensor": "ideal", "sensor_options": {"bogus": 1}}, "sensor_options: .*'bogus'"),
        ({"rig": "x"}, r"rig: expected a focusnav\.Rig"),
        ({"robot": {}}, r"robot: expected a focusnav\.sim\.Nomad150"),
    ):
        with pytest.raises(ConfigError, match=match):
            barn.run_world(w, **kwargs)
