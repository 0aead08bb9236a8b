"""Inputs too large to be meant: each refused at once with an error that names it (found by
an adversarial run on 2026-12-21: each had filled the memory, hung, overflowed or printed a
traceback)."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from focusnav import SafetyConfig
from focusnav._util import ConfigError, InputError
from focusnav.cli import main
from focusnav.sim import barn
from focusnav.sweep import SweepSpec
from focusnav.sweep._run import MAX_WORKERS_PER_CORE, _check_workers
from focusnav.sweep._spec import MAX_SEED, MAX_SEEDS, parse_seeds

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "barn"


def test_a_seed_range_too_long_is_refused_before_it_is_built() -> None:
    with pytest.raises(ConfigError, match="more than 1,000,000 seeds"):
        parse_seeds("0-99999999999")
    with pytest.raises(ConfigError, match="more than"):
        parse_seeds(f"0-{MAX_SEEDS // 2},{MAX_SEEDS}-{2 * MAX_SEEDS}")
    assert len(parse_seeds(f"0-{MAX_SEEDS - 1}")) == MAX_SEEDS
    with pytest.raises(ConfigError, match="seeds: "):
        SweepSpec(["doorway"], range(10**12), 1.0)


def test_a_seed_the_store_cannot_keep_is_refused() -> None:
    assert parse_seeds(str(MAX_SEED)) == [MAX_SEED]
    with pytest.raises(ConfigError, match="2\\*\\*63 - 1"):
        parse_seeds(str(MAX_SEED + 1))
    with pytest.raises(ConfigError, match="2\\*\\*63 - 1"):
        SweepSpec(["doorway"], [MAX_SEED + 1], 1.0)


def test_sweep_cli_refuses_a_seed_above_int64(tmp_path: Path, capsys) -> None:
    out = str(tmp_path / "s")
    code = main(["sweep", "--scenarios", "doorway", "--seeds", "9223372036854775808",
                 "--duration", "5", "--serial", "--no-progress", "--out", out])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "seeds" in err and "Traceback" not in err
    assert not (tmp_path / "s" / "results.parquet").exists()


def test_a_local_cluster_of_too_many_workers_is_refused() -> None:
    import os

    most = MAX_WORKERS_PER_CORE * (os.cpu_count() or 1)
    _check_workers(most)
    with pytest.raises(ConfigError, match=r"--workers: .*--scheduler"):
        _check_workers(most + 1)


def test_a_world_range_past_barns_300_is_refused() -> None:
    assert barn.parse_worlds("298-299") == [298, 299]
    for bad in ("0-99999999999", "300", "5,299-300"):
        with pytest.raises(InputError, match="BARN's worlds are 0-299"):
            barn.parse_worlds(bad)


@pytest.mark.skipif(not DATA.is_dir(), reason="BARN worlds not in ../shared/data/barn")
@pytest.mark.parametrize(
    ("content", "says"), [(b"", "is an empty file"), (b'name = "x"\n', "is not a NumPy .npy file")]
)
def test_a_grid_file_that_is_no_npy_file_is_named(
    tmp_path: Path, content: bytes, says: str
) -> None:
    for sub in ("grid_files", "path_files"):
        (tmp_path / sub).mkdir()
    shutil.copy(DATA / "path_files" / "path_0.npy", tmp_path / "path_files" / "path_0.npy")
    (tmp_path / "grid_files" / "grid_0.npy").write_bytes(content)
    with pytest.raises(InputError, match=f"BARN grid: .*grid_0.npy' {says}"):
        barn.load_world(tmp_path, 0)


def test_a_huge_speed_limit_fails_the_stopping_check_without_overflow() -> None:
    cfg = SafetyConfig(v_max_m_s=1e200)
    assert math.isinf(cfg.stopping_budget().braking_m)
    with pytest.raises(ConfigError, match="stopping distance inf m"):
        cfg.check_stopping()


def test_the_stopping_error_names_the_robot_speed_it_came_from(tmp_path: Path, capsys) -> None:
    for value in ("10", "1e200"):
        out = str(tmp_path / value)
        code = main(["sim", "--duration", "1", "--no-movie", "--quiet",
                     "--set", f"robot.max_speed_m_s={value}", "--out", out])  # fmt: skip
        err = capsys.readouterr().err
        assert code == 2 and "Traceback" not in err
        assert f"v_max_m_s is robot.max_speed_m_s = {float(value):g}" in err, err


def test_a_rig_on_a_tower_is_refused(capsys) -> None:
    assert main(["rig", "--height", "1e308"]) == 2
    assert "height_m: expected a mount height up to 100 m" in capsys.readouterr().err


def test_an_image_too_large_to_render_is_refused(tmp_path: Path, capsys) -> None:
    from focusnav import Rig
    from focusnav.sim.render import MAX_IMAGE_SIDE_PX, Renderer

    Renderer(Rig(width_px=MAX_IMAGE_SIDE_PX, height_px=2, grid=(1, 1)))
    with pytest.raises(ConfigError, match=f"rig.height_px: .* at most {MAX_IMAGE_SIDE_PX} px"):
        Renderer(Rig(width_px=8, height_px=MAX_IMAGE_SIDE_PX + 1, grid=(1, 1)))
    out = tmp_path / "sim"
    code = main(["sim", "--set", "rig.width_px=100000", "--duration", "1", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert "rig.width_px: the renderer draws images of at most 4096 px on a side, got 100000" in err
    assert not (out / "metrics.json").exists()


def test_calibrate_names_a_missing_video(tmp_path: Path, capsys) -> None:
    code = main(["calibrate", str(tmp_path / "nonexist.avi"), "--out", str(tmp_path / "c.toml")])
    assert code == 2 and "no such video file" in capsys.readouterr().err


def test_render_refuses_a_pose_inside_a_wall(tmp_path: Path, capsys) -> None:
    code = main(["render", "empty-floor", "--pose=7.9,0,0", "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 2 and "--pose: the robot's body" in err and "overlaps" in err
    assert not (tmp_path / "r" / "camera_0.png").exists()


def test_numpy_seeds_still_work() -> None:
    spec = SweepSpec(["doorway"], np.arange(3), 1.0)
    assert [e.seed for e in spec.episodes()] == [0, 1, 2]
