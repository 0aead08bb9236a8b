"""benchmarks/baselines_table.py takes cells from finished runs instead of running them again."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from types import ModuleType

import pytest

from focusnav.sweep import SweepSpec, load_results, run_sweep

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "baselines_table.py"


def _script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("baselines_table", SCRIPT)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sweep")
    # one plain episode (reusable) and one with an override (must not be reused)
    run_sweep(SweepSpec(["empty-floor"], [0], 0.5), out=out, serial=True, progress=False)
    run_sweep(
        SweepSpec(["empty-floor"], [1], 0.5, {"rig.f_number": [2.8]}),
        out=out,
        serial=True,
        progress=False,
    )
    return out


def test_cells_come_from_a_sweep_and_the_rest_are_run(
    sweep_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mod = _script()
    out = tmp_path / "t.json"
    argv = ["--duration", "0.5", "--sensors", "dff,ideal", "--scenarios", "empty-floor"]
    assert mod.main([*argv, "--reuse", str(sweep_dir), "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert set(data["reused_from"]["empty-floor"]) == {"dff"}  # ideal was run
    assert str(sweep_dir) in data["reused_from"]["empty-floor"]["dff"]
    stored = json.loads(str(load_results(sweep_dir).query("seed == 0").iloc[0]["metrics_json"]))
    assert data["results"]["empty-floor"]["dff"]["frames_sha256"] == stored["frames_sha256"]
    assert data["results"]["empty-floor"]["ideal"]["sensor"] == "ideal"
    assert "| empty-floor |" in capsys.readouterr().out

    # seed 1 exists only with an override: without it, it is run, not reused ...
    out1 = tmp_path / "t1.json"
    argv1 = ["--duration", "0.5", "--sensors", "dff", "--scenarios", "empty-floor", "--seed", "1"]
    argv1 += ["--reuse", str(sweep_dir), "--json", str(out1)]
    assert mod.main(argv1) == 0
    assert json.loads(out1.read_text())["reused_from"] == {}
    # ... and with the same --set it is taken from the sweep
    assert mod.main([*argv1, "--set", "rig.f_number=2.8"]) == 0
    assert str(sweep_dir) in json.loads(out1.read_text())["reused_from"]["empty-floor"]["dff"]


def _fake_metrics(**changes: object) -> dict[str, object]:
    """The metrics of a 7 s sonar run on the empty floor (as ``focusnav sim --json``)."""
    from focusnav.sim import FRAMES_MODEL

    return {
        "frames_model": FRAMES_MODEL,
        "scenario": "empty-floor",
        "seed": 0,
        "sensor": "sonar",
        "simulated_time_s": 7.0,
        "render_size_px": [640, 480],
        "static_collisions": 3,
        "falls": 1,
        "human_contacts_per_h": 0.0,
        "mean_speed_m_s": 0.123,
        **changes,
    }


def test_a_metrics_json_is_reused_and_bad_paths_are_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mod = _script()
    fake = _fake_metrics()
    src = tmp_path / "metrics.json"
    src.write_text(json.dumps(fake))
    argv = ["--duration", "7", "--sensors", "sonar", "--scenarios", "empty-floor"]
    assert mod.main([*argv, "--reuse", str(src)]) == 0
    assert "| empty-floor | 3 / 1 / 0 / 0.123 |" in capsys.readouterr().out
    assert mod.main([*argv, "--reuse", str(tmp_path / "missing")]) == 2
    assert "missing: no such file or directory" in capsys.readouterr().err
    assert mod.main([*argv, "--reuse", str(src), "--set", "rig.f_number=2.8"]) == 2
    assert "does not record --set" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert mod.main([*argv, "--reuse", str(bad)]) == 2
    assert "bad.json: not a readable metrics JSON" in capsys.readouterr().err


def test_a_run_of_an_earlier_frames_model_is_not_reused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A cell made by another simulator (no ``frames_model``: model 1, whatever the sensor,
    for the robot and the people changed too) is run again, not mixed into today's table;
    today's model is taken."""
    mod = _script()
    for sensor in ("dff", "sonar"):
        fake = _fake_metrics(sensor=sensor, simulated_time_s=0.5, render_size_px=[160, 120])
        del fake["frames_model"]
        src = tmp_path / f"{sensor}.json"
        src.write_text(json.dumps(fake))
        assert mod._reused([str(src)], {}) == {}
        err = capsys.readouterr().err
        assert "1 run(s) of frames model 1 not reused (today's is" in err
        src.write_text(json.dumps(_fake_metrics(sensor=sensor, simulated_time_s=0.5,
                                                render_size_px=[160, 120])))  # fmt: skip
        (cell,) = mod._reused([str(src)], {})
        assert cell == ("empty-floor", 0, sensor, 0.5, (160, 120))
