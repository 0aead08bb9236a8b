"""Regression tests for the tester's findings on sweep, reproduce and barn (adversarial run B)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pandas as pd
import pytest

from focusnav._util import ConfigError, InputError
from focusnav.cli import main
from focusnav.sweep import Episode, ResultStore, SweepSpec, load_results, run_sweep
from focusnav.sweep._experiments import INCONCLUSIVE, NOT_REPRODUCED, REPRODUCED, evaluate
from focusnav.sweep._run import check_simulator_inputs, execute_episode
from focusnav.sweep._store import record_for

SYNTH = "focusnav.sweep.episodes:synthetic_episode"
DATA = Path(__file__).resolve().parents[3] / "shared" / "data" / "barn"


# ------------------------------------------------------------ 1. Ctrl-C, no traceback
def _sigint_handler() -> object:
    return signal.getsignal(signal.SIGINT)


def test_local_workers_ignore_sigint_and_the_client_keeps_its_handler() -> None:
    from focusnav.sweep._run import cluster

    before = signal.getsignal(signal.SIGINT)
    with cluster(workers=1) as client:
        assert signal.getsignal(signal.SIGINT) is before
        assert list(client.run(_sigint_handler).values()) == [signal.SIG_IGN]
        # a worker the nanny restarts ignores it too (Dask's worker preload)
        client.restart()
        assert list(client.run(_sigint_handler).values()) == [signal.SIG_IGN]
    assert signal.getsignal(signal.SIGINT) is before


def test_ctrl_c_while_the_cluster_starts_is_not_lost(monkeypatch: pytest.MonkeyPatch) -> None:
    """A Ctrl-C pressed while the LocalCluster starts (seconds) used to be ignored, and the
    sweep ran on; it is held back and raised once the cluster is up, which is closed."""
    from focusnav.sweep import _run

    real = _run._local_cluster
    started = []

    def pressed_during_start(distributed, n):
        os.kill(os.getpid(), signal.SIGINT)
        started.append(real(distributed, n))
        return started[-1]

    monkeypatch.setattr(_run, "_local_cluster", pressed_during_start)
    before = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt), _run.cluster(workers=1):
            pytest.fail("the sweep ran on after Ctrl-C")
        after = signal.getsignal(signal.SIGINT)
    finally:
        signal.signal(signal.SIGINT, before)  # SIG_IGN in a run from a background job
    assert len(started) == 1 and started[0].status.name == "closed"
    assert after is signal.default_int_handler  # the handler of before the cluster, restored


def test_an_ignored_sigint_stays_ignored_while_the_cluster_starts() -> None:
    """In a background job (SIGINT ignored) there is nothing to hold, and the workers
    started meanwhile must inherit the ignore, so the handler is left alone."""
    from focusnav.sweep._run import _sigint_held

    before = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with _sigint_held():
            inside = signal.getsignal(signal.SIGINT)
        after = signal.getsignal(signal.SIGINT)
    finally:
        signal.signal(signal.SIGINT, before)
    assert inside is signal.SIG_IGN and after is signal.SIG_IGN


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _stop_a_sweep_midway(tmp_path: Path, stop: Callable[[subprocess.Popen[str]], None]) -> str:
    """Run a 20-episode sweep on a local worker, ``stop`` it once two episodes are stored;
    its stderr. The finished episodes must be kept, and it must say it was interrupted."""
    out = tmp_path / "s"
    args = ["sweep", "--scenarios", "doorway", "--seeds", "0-19", "--duration", "60",
            "--episode-fn", SYNTH, "--set", "synthetic.sleep_s=0.5", "--out", str(out),
            "--workers", "1", "--no-progress"]  # fmt: skip
    proc = subprocess.Popen(
        [sys.executable, "-m", "focusnav", *args],
        start_new_session=True,
        # as from a terminal: a test run in the background (``pytest &`` from a script)
        # inherits SIGINT ignored, and Python then installs no KeyboardInterrupt handler
        preexec_fn=_default_sigint,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    parts = out / "results.parquet"
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline:
            if parts.is_dir() and len(list(parts.glob("part-*.parquet"))) >= 2:
                break
            if proc.poll() is not None:
                pytest.fail(f"sweep ended early: {proc.communicate()[1]}")
            time.sleep(0.05)
        else:
            pytest.fail("sweep wrote no results within 120 s")
        stop(proc)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "focusnav: interrupted" in err, err
    assert 2 <= len(load_results(out)) < 20
    return err


def test_ctrl_c_on_a_dask_sweep_prints_no_traceback(tmp_path: Path) -> None:
    """SIGINT to the whole process group (what Ctrl-C does) mid-sweep."""
    err = _stop_a_sweep_midway(tmp_path, lambda proc: os.killpg(proc.pid, signal.SIGINT))
    assert "KeyboardInterrupt" not in err, err


def test_sigterm_on_a_dask_sweep_keeps_what_finished(tmp_path: Path) -> None:
    """SIGTERM to the client (``kill``, ``timeout``, Slurm) mid-sweep ends it as Ctrl-C does:
    the finished episodes kept, a word said, exit 130; it had died silently (-15)."""
    _stop_a_sweep_midway(tmp_path, lambda proc: proc.send_signal(signal.SIGTERM))


# ------------------------------------------------------------ 2. file scenario keys
SCENARIO = """name = "mine"
duration_s = 120.0
[world]
bounds = [-8.0, -8.0, 8.0, 8.0]
start = [3.0, 3.0, 90.0]
[[world.floors]]
rect = [-8.0, -8.0, 8.0, 8.0]
material = "carpet"
"""


def test_a_file_scenario_is_keyed_by_its_content_not_its_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    f = tmp_path / "mine.toml"
    f.write_text(SCENARIO)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()

    def key(path: str) -> str:
        return next(SweepSpec([path], [0], 1.0).episodes()).key

    k = key("mine.toml")
    assert key("./mine.toml") == k == key(str(f)) == key("sub/../mine.toml")
    f.write_text(SCENARIO.replace("start = [3.0, 3.0, 90.0]", "start = [2.0, 3.0, 90.0]"))
    assert key("mine.toml") != k
    # shipped names keep the keys of results stored before the change
    assert Episode("doorway", 0, 600.0).key == "a5d02654e6e1a2d8"
    crowd = Episode("memorial-court", 1, 600.0, (("world.crowds[0].count", 30),))
    assert crowd.key == "76ab7173df1000dd"
    assert next(SweepSpec(["doorway"], [0], 600.0).episodes()).key == "a5d02654e6e1a2d8"


def test_an_edited_scenario_file_is_run_again_not_reused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "mine.toml"
    f.write_text(SCENARIO)
    monkeypatch.chdir(tmp_path)
    args = ["sweep", "--scenarios", "mine.toml", "--seeds", "0", "--duration", "1",
            "--episode-fn", SYNTH, "--out", "sm", "--serial", "--no-progress",
            "--json"]  # fmt: skip
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out)["ran"] == 1
    f.write_text(SCENARIO.replace("start = [3.0, 3.0, 90.0]", "start = [2.0, 3.0, 90.0]"))
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out)["ran"] == 1  # new content, new episode
    assert main([*args[:2], "./mine.toml", *args[3:]]) == 0
    assert json.loads(capsys.readouterr().out)["ran"] == 0  # same file, other spelling
    df = load_results("sm")
    assert len(df) == 2 and df["scenario_sha256"].nunique() == 2


def test_a_scenario_file_changed_under_a_running_sweep_is_refused(tmp_path: Path) -> None:
    from focusnav.sweep.episodes import check_scenario_file

    f = tmp_path / "mine.toml"
    f.write_text(SCENARIO)
    ep = next(SweepSpec([str(f)], [0], 1.0).episodes())
    check_scenario_file(ep)
    f.write_text(SCENARIO + "\n# edited\n")
    with pytest.raises(ConfigError, match=r"mine\.toml' changed"):
        check_scenario_file(ep)


# ------------------------------------------------------------ 3. evidence for a verdict
def _row(label: str, seed: int = 0, duration_s: float = 600.0, **m: object) -> dict:
    base = {"simulated_time_s": duration_s, "distance_m": 0.2 * duration_s,
            "mean_speed_m_s": 0.2, "static_collisions": 0, "human_contacts": 0, "falls": 0,
            "false_dropoff_stops": 0, "doorway_passes": 0, "time_stuck_s": 0.0,
            "dropoff_approaches": 0, "dropoff_detections": 0}  # fmt: skip
    base.update(m)
    ep = Episode(label, seed, duration_s)
    return record_for(ep, label=label, status="ok", metrics=base)


def _verdicts(rows: list[dict]) -> dict[tuple[str, str], tuple[str, str]]:
    return {(v.experiment, v.claim): (v.verdict, v.ours) for v in evaluate(pd.DataFrame(rows))}


def test_seconds_of_data_are_inconclusive_not_reproduced() -> None:
    """The tester's 24 s run: 3 s episodes gave REPRODUCED verdicts."""
    rows = [_row(lab, seed=s, duration_s=3.0, distance_m=0.6, mean_speed_m_s=0.2)
            for lab, n in (("lecture-room", 1), ("doorway", 1), ("hallway-lounge", 1),
                           ("outdoor-arcade", 1), ("memorial-court", 3),
                           ("ring-around-the-roses", 1)) for s in range(n)]  # fmt: skip
    v = _verdicts(rows)
    for claim in (("lecture-room", "all obstacles detected"),
                  ("memorial-court", "one human contact in two hours"),
                  ("outdoor-arcade", "false step detections essentially none"),
                  ("ring-around-the-roses", "no contact with the ring"),
                  ("hallway-lounge", "average speed ~8 in/s"),
                  ("doorway", "passes a 33 in doorway easily"),
                  ("ring-around-the-roses", "encircled: spins in place")):  # fmt: skip
        verdict, ours = v[claim]
        assert verdict == INCONCLUSIVE, claim
        assert "too little data: 3 s simulated" in ours or "9 s simulated" in ours, ours
    # a failure counts however short the run
    hit = [_row("lecture-room", duration_s=3.0, static_collisions=1)]
    assert _verdicts(hit)[("lecture-room", "all obstacles detected")][0] == NOT_REPRODUCED
    # a speed from short episodes is the start-up ramp, however many
    ramp = [_row("hallway-lounge", seed=s, duration_s=10.0, distance_m=2.03) for s in range(40)]
    verdict, ours = _verdicts(ramp)[("hallway-lounge", "average speed ~8 in/s")]
    assert verdict == INCONCLUSIVE and "start-up ramp" in ours
    # one of one approaches detected is no evidence of "100 %"
    one = [_row("outdoor-arcade", dropoff_approaches=1, dropoff_detections=1,
                dropoff_approach_angles_deg=[10.0], dropoff_approach_detected=[True])]  # fmt: skip
    claim = ("outdoor-arcade", "steps detected 100 %, approaches up to 60 deg")
    verdict, ours = _verdicts(one)[claim]
    assert verdict == INCONCLUSIVE and "lower bound is under 80%" in ours
    # a wide contact-rate interval cannot support "one contact in two hours"
    short = [_row("memorial-court", seed=s) for s in range(2)]  # 0 contacts in 0.33 h
    verdict, ours = _verdicts(short)[("memorial-court", "one human contact in two hours")]
    assert verdict == INCONCLUSIVE and "upper bound is more than 2x" in ours


def test_the_readme_full_run_keeps_its_verdicts() -> None:
    """The README's table (2.33 h, 14 episodes of 600 s), rebuilt from its stored figures."""

    def det(k: int, n: int) -> dict:
        return {"dropoff_approaches": n, "dropoff_detections": k,
                "dropoff_approach_angles_deg": [20.0] * n,
                "dropoff_approach_detected": [True] * k + [False] * (n - k)}  # fmt: skip

    rows = [
        _row("lecture-room", static_collisions=1, distance_m=0.074 * 600, time_stuck_s=403.0),
        _row("doorway", doorway_passes=1, distance_m=0.214 * 600),
        _row("hallway-lounge", 0, static_collisions=1, distance_m=0.024 * 600, time_stuck_s=517),
        _row("hallway-lounge", 1, distance_m=0.034 * 600, time_stuck_s=498.0),
        _row("outdoor-arcade", 0, distance_m=0.046 * 600, **det(6, 10)),
        _row("outdoor-arcade", 1, distance_m=0.04 * 600, **det(6, 8)),
        _row("outdoor-arcade", 2, distance_m=0.04 * 600, **det(6, 8)),
        *[_row("memorial-court", s, distance_m=0.075 * 600, **det(6, 6)) for s in range(4)],
        _row("memorial-court", 4, distance_m=0.075 * 600, **det(5, 6)),
        _row("memorial-court", 5, distance_m=0.075 * 600, static_collisions=1, **det(5, 6)),
        _row("ring-around-the-roses", distance_m=0.016 * 600, time_stuck_s=576.0),
    ]
    v = {k: verdict for k, (verdict, _) in _verdicts(rows).items()}
    readme = {
        ("lecture-room", "all obstacles detected"): NOT_REPRODUCED,
        ("lecture-room", "moves at 10 in/s reliably"): NOT_REPRODUCED,
        ("doorway", "passes a 33 in doorway easily"): REPRODUCED,
        ("hallway-lounge", "perfect collision avoidance"): NOT_REPRODUCED,
        ("hallway-lounge", "never falls down the open stairs"): INCONCLUSIVE,
        ("hallway-lounge", "average speed ~8 in/s"): NOT_REPRODUCED,
        ("outdoor-arcade", "steps detected 100 %, approaches up to 60 deg"): NOT_REPRODUCED,
        ("outdoor-arcade", "stops safely at steps"): INCONCLUSIVE,
        ("outdoor-arcade", "false step detections essentially none"): REPRODUCED,
        ("memorial-court", "> 25 approaches to dropoff/stairs, 100 % detected"): NOT_REPRODUCED,
        ("memorial-court", "no static contacts"): NOT_REPRODUCED,
        ("memorial-court", "one human contact in two hours"): REPRODUCED,
        ("memorial-court", "moves at 10 in/s"): NOT_REPRODUCED,
        ("ring-around-the-roses", "encircled: spins in place"): REPRODUCED,
        ("ring-around-the-roses", "no contact with the ring"): REPRODUCED,
    }
    assert v == readme


# ------------------------------------------------------------ 4. one setting per report
def _reproduce(out: Path, *extra: str) -> list[str]:
    return ["reproduce", "--episode", "60", "--out", str(out), "--serial", "--no-sensitivity",
            "--episode-fn", SYNTH, "--no-progress", *extra]  # fmt: skip


def test_the_report_uses_only_episodes_of_the_requested_settings(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "rp"
    main(_reproduce(out, "--hours", "0.1"))
    n_default = len(load_results(out))
    main(_reproduce(out, "--hours", "0.1", "--set", "rig.width_px=160"))
    capsys.readouterr()
    assert len(load_results(out)) == 2 * n_default  # both settings are stored ...
    text = (out / "REPRODUCTION.md").read_text()
    assert "- overrides: rig.width_px=160" in text
    assert f"in {n_default} episodes" in text  # ... the report used one of them
    # report-only on settings no stored episode has: refused, naming what is stored
    rc = main(["reproduce", "--report-only", "--episode", "5", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert "no stored episode of the paper's experiments matches" in err
    assert "5 s episodes with no --set" in err
    assert f"{n_default} x 60 s episodes with rig.width_px=160" in err
    rc = main(["reproduce", "--report-only", "--episode", "60", "--out", str(out),
               "--set", "rig.width_px=320"])  # fmt: skip
    assert rc == 2 and "rig.width_px=320" in capsys.readouterr().err
    # report-only without --hours, on the default settings: the default episodes only
    main(["reproduce", "--report-only", "--episode", "60", "--out", str(out), "--json"])
    capsys.readouterr()
    text = (out / "REPRODUCTION.md").read_text()
    assert "overrides" not in text and f"in {n_default} episodes" in text
    assert "- episode s: 60 s" in text


# ------------------------------------------------------------ 5. --set duration_s
def test_duration_as_a_parameter_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["sweep", "--scenarios", "doorway", "--seeds", "0", "--duration", "1", "--serial",
            "--out", str(tmp_path / "o")]  # fmt: skip
    assert main([*base, "--set", "duration_s=5"]) == 2
    assert "use --duration" in capsys.readouterr().err
    f = tmp_path / "s.toml"
    f.write_text('scenarios = "doorway"\nseeds = 0\nduration_s = 1\n[set]\n"duration_s" = [1, 2]\n')
    assert main(["sweep", str(f), "--serial", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "s.toml" in err and "'duration_s'" in err and "use --duration" in err
    assert main(["reproduce", "--hours", "1", "--out", str(tmp_path / "r"),
                 "--set", "duration_s=5"]) == 2  # fmt: skip
    assert "--set duration_s: the episode length is --episode" in capsys.readouterr().err
    assert not (tmp_path / "o").exists() and not (tmp_path / "r").exists()


# ------------------------------------------------------------ 6. exit 2, not tracebacks
def test_out_that_cannot_be_a_directory(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    afile = tmp_path / "afile"
    afile.write_text("x")
    base = ["sweep", "--scenarios", "doorway", "--seeds", "0", "--duration", "1",
            "--episode-fn", SYNTH, "--serial"]  # fmt: skip
    assert main([*base, "--out", str(afile)]) == 2
    assert f"--out {str(afile)!r}: exists and is not a folder" in capsys.readouterr().err
    assert main([*base, "--out", str(afile / "sub")]) == 2
    assert "is not a folder" in capsys.readouterr().err
    assert main(["reproduce", "--hours", "0.01", "--out", str(afile), "--serial"]) == 2
    assert "exists and is not a folder" in capsys.readouterr().err
    with pytest.raises(InputError, match="not a folder"):
        ResultStore(afile)


@pytest.mark.parametrize(
    ("line", "match"),
    [
        ("out = 5", "out: expected a non-empty string, got 5"),
        ("workers = 0", "workers: expected an integer >= 1, got 0"),
        ("workers = true", "workers: expected an integer >= 1, got True"),
        ("episode_fn = 3", "episode_fn: expected a non-empty string, got 3"),
    ],
)
def test_sweep_file_entry_types(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], line: str, match: str
) -> None:
    f = tmp_path / "s.toml"
    f.write_text(f'scenarios = "doorway"\nseeds = 0\nduration_s = 1\n{line}\n')
    assert main(["sweep", str(f), "--serial", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "s.toml" in err and match in err


def test_a_bad_scenario_or_parameter_from_a_sweep_file_names_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "s.toml"
    f.write_text('scenarios = "lectur-room"\nseeds = 0\nduration_s = 1\n[set]\n"rig.heigth"=0.7\n')
    out = ["--serial", "--out", str(tmp_path / "o")]
    assert main(["sweep", str(f), *out]) == 2
    err = capsys.readouterr().err
    assert "did you mean 'lecture-room'" in err
    assert "(sweep file " in err and "s.toml' gave scenarios, rig.heigth)" in err
    # what the command line gives instead is not blamed on the file
    assert main(["sweep", str(f), "--scenarios", "doorway", *out]) == 2
    err = capsys.readouterr().err
    assert "did you mean 'height_m'" in err and "s.toml' gave rig.heigth)" in err
    assert main(["sweep", str(f), "--scenarios", "doorway", "--set", "rig.heigth=0.7", *out]) == 2
    err = capsys.readouterr().err
    assert "did you mean 'height_m'" in err and "s.toml" not in err
    assert not (tmp_path / "o").exists()


def test_a_corrupt_part_file_is_named_and_its_episode_run_again(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = SweepSpec(["doorway"], range(3), 60.0, fn=SYNTH)
    run_sweep(spec, out=tmp_path, serial=True, progress=False)
    eps = list(spec.episodes())
    part = ResultStore(tmp_path).part_path(eps[1].key)
    good = load_results(tmp_path)
    with open(part, "r+b") as fh:
        fh.truncate(100)
    with pytest.raises(InputError, match=rf"corrupt or truncated.*{part.name}.*run the same sweep"):
        load_results(tmp_path)
    assert len(load_results(tmp_path, keys={eps[0].key, eps[2].key})) == 2
    assert list(load_results(tmp_path, keys=eps[0].key)["key"]) == [eps[0].key]  # one key
    assert len(load_results(tmp_path, keys=eps[0].key[:3])) == 0  # not a substring match
    for retry in (True, False):
        with open(part, "r+b") as fh:
            fh.truncate(100)
        capsys.readouterr()
        summary = run_sweep(spec, out=tmp_path, serial=True, progress=False, retry_failed=retry)
        assert summary.ran == 1 and summary.skipped == 2
        err = capsys.readouterr().err
        assert f"warning: {str(part)!r} cannot be read" in err and "runs again" in err
        df = load_results(tmp_path)
        assert len(df) == 3 and (df["status"] == "ok").all()
    cols = ["key", "mean_speed_m_s"]
    assert (
        df[cols]
        .sort_values("key")
        .reset_index(drop=True)
        .equals(good[cols].sort_values("key").reset_index(drop=True))
    )


def test_barn_seed_and_dataset_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert main(["barn", "--dataset", str(afile), "--worlds", "0"]) == 2
    assert f"{str(afile)!r} is not a directory" in capsys.readouterr().err
    assert main(["barn", "--dataset", str(afile)]) == 2
    assert "is not a directory" in capsys.readouterr().err
    if (DATA / "grid_files").is_dir():
        assert main(["barn", "--dataset", str(DATA), "--worlds", "0", "--sensor", "ideal",
                     "--seed", "-1"]) == 2  # fmt: skip
        assert "--seed: expected an integer >= 0, got -1" in capsys.readouterr().err


# ------------------------------------------------------------ 7. the up-front input check
@pytest.mark.parametrize(
    ("params", "match"),
    [
        ({"safety.v_max_m_s": [0.6]}, r"safety.v_max_m_s=0.6: .*stopping distance"),
        ({"sensor.exposure_dn": [-5, 200]}, r"sensor.exposure_dn=-5: .*exposure_dn"),
        ({"rig.width_px": [16, 20]}, r"rig.width_px=16: .*width_px"),
        # each value alone is fine; the pair leaves 2 px regions
        ({"rig.width_px": [640, 24], "rig.grid": [(5, 8), (5, 10)]},
         r"rig.grid=\(5, 10\), rig.width_px=24: .*width_px"),
    ],
)  # fmt: skip
def test_the_input_check_builds_what_the_simulator_builds(params: dict, match: str) -> None:
    spec = SweepSpec(["doorway"], [0, 1], 1.0, params)
    with pytest.raises(ConfigError, match=match):
        check_simulator_inputs(spec)


def test_a_bad_safety_value_stops_the_sweep_before_any_episode(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sv"
    rc = main(["sweep", "--scenarios", "doorway", "--seeds", "0,1", "--duration", "1",
               "--set", "safety.v_max_m_s=0.6", "--out", str(out), "--serial"])  # fmt: skip
    assert rc == 2
    assert "safety.v_max_m_s=0.6" in capsys.readouterr().err
    assert not out.exists()


# ------------------------------------------------------------ 8. small ones
def test_reproduce_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r"
    assert main(["reproduce", "--out", str(out)]) == 2
    assert "missing --hours H (needed to run episodes" in capsys.readouterr().err
    assert main(["reproduce", "--hours", "0.01", "--out", str(out), "--workers", "0"]) == 2
    assert "--workers: expected an integer >= 1, got 0" in capsys.readouterr().err
    assert main(["reproduce", "--hours", "0.01", "--out", str(out),
                 "--dropoff-episode", "0"]) == 2  # fmt: skip
    assert "--dropoff-episode: expected a positive number of seconds" in capsys.readouterr().err
    assert main(["reproduce", "--report-only", "--out", str(out)]) == 2
    assert "no results.parquet to read" in capsys.readouterr().err
    assert not out.exists()
    # --report-only and --pictures-only need no --hours
    main(_reproduce(out, "--hours", "0.05"))
    capsys.readouterr()
    for flag in ("--report-only", "--pictures-only"):
        main(["reproduce", flag, "--episode", "60", "--out", str(out), "--serial",
              "--no-sensitivity", "--no-progress"])  # fmt: skip
        assert "report:" in capsys.readouterr().err
    help_text = subprocess.run(
        [sys.executable, "-m", "focusnav", "reproduce", "--help"],
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    assert "not with --report-only" in " ".join(help_text.split())


def test_execute_episode_of_a_file_scenario_records_its_digest(tmp_path: Path) -> None:
    f = tmp_path / "mine.toml"
    f.write_text(SCENARIO)
    ep = next(SweepSpec([str(f)], [0], 1.0, fn=SYNTH).episodes())
    rec = execute_episode(ep)
    assert rec["status"] == "ok" and len(rec["scenario_sha256"]) == 64


# ------------------------------------------------------------ no empty store left behind
def test_a_sweep_that_cannot_start_leaves_no_empty_result_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import contextlib

    import focusnav.sweep._run as run_mod

    @contextlib.contextmanager
    def no_cluster(*args: object, **kwargs: object):  # type: ignore[no-untyped-def]
        raise ConfigError("--scheduler tcp://127.0.0.1:1: cannot connect (test)")
        yield

    monkeypatch.setattr(run_mod, "cluster", no_cluster)
    spec = SweepSpec(["doorway"], [0, 1], 1.0, fn=SYNTH)
    out = tmp_path / "new"
    with pytest.raises(ConfigError, match="cannot connect"):
        run_sweep(spec, out=out, progress=False)
    assert not out.exists()
    # a store that holds results is kept as it is
    run_sweep(SweepSpec(["doorway"], [0], 1.0, fn=SYNTH), out=out, serial=True, progress=False)
    with pytest.raises(ConfigError, match="cannot connect"):
        run_sweep(spec, out=out, progress=False)
    assert len(load_results(out)) == 1


# ------------------------------------------------- a dead worker, a script without a guard
def test_a_dead_worker_is_reported_once_without_dask_log_lines(tmp_path: Path) -> None:
    # in a process of its own: under pytest, Dask's log lines go to pytest's log capture
    args = ["sweep", "--scenarios", "a", "--seeds", "0-3", "--duration", "1"]
    args += ["--set", "synthetic.crash_seed=2", "--episode-fn", SYNTH, "--workers", "2"]
    args += ["--out", str(tmp_path / "s"), "--no-progress"]
    proc = subprocess.run(
        [sys.executable, "-m", "focusnav", *args], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 1, proc.stderr
    err = proc.stderr
    assert "failed: a seed=2" in err and "KilledWorker: the worker process running" in err
    assert " - ERROR - " not in err and "Traceback" not in err  # Dask's log lines


def test_a_script_without_a_main_guard_gets_one_clear_error(tmp_path: Path) -> None:
    script = tmp_path / "unguarded.py"
    script.write_text(
        "from focusnav.sweep import SweepSpec, run_sweep\n"
        f"spec = SweepSpec(['a'], range(2), 1.0, fn={SYNTH!r})\n"
        f"run_sweep(spec, out={str(tmp_path / 'out')!r}, workers=1, progress=False)\n",
        encoding="utf-8",
    )
    proc = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode != 0
    assert "if __name__ == '__main__':" in proc.stderr
    # one line from the worker that refused to start, and the parent's FocusnavError;
    # not multiprocessing's bootstrapping RuntimeError, not the nanny's log tracebacks
    assert "FocusnavError: could not start the sweep's 1 Dask worker" in proc.stderr
    assert "bootstrapping phase" not in proc.stderr and "distributed.nanny" not in proc.stderr
    assert not (tmp_path / "out" / "results.parquet").exists()


# --------------------------------------------------- the sweep API's argument types
@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        ((["doorway"], [0], True), {}, r"duration_s: expected seconds > 0, got True"),
        ((["doorway"], [0], "60"), {}, r"duration_s: expected seconds > 0, got '60'"),
        ((["doorway"], 4, 60), {}, r"seeds: expected a sequence of integers .* got 4"),
        ((["doorway"], None, 60), {}, r"seeds: expected a sequence"),
        ((None, [0], 60), {}, r"scenarios: expected a list of scenario names"),
        (
            (["doorway"], [0], 60),
            {"params": [("rig.height_m", [0.7])]},
            r"params: expected a mapping",
        ),
        ((["doorway"], [0], 60), {"fn": 5}, r"fn: expected 'module:function'"),
    ],
)
def test_sweep_spec_argument_types(args: tuple, kwargs: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        SweepSpec(*args, **kwargs)


def test_sweep_spec_takes_numpy_and_a_seed_range_text() -> None:
    import numpy as np

    assert SweepSpec(["doorway"], "0-3", 60).seeds == (0, 1, 2, 3)
    spec = SweepSpec(["doorway"], np.arange(2), 60, {"rig.width_px": np.array([160, 320])})
    assert spec.seeds == (0, 1) and spec.params == (("rig.width_px", (160, 320)),)


def test_run_sweep_and_the_store_name_arguments_of_the_wrong_type(tmp_path: Path) -> None:
    spec = SweepSpec(["a"], [0], 1.0, fn=SYNTH)
    with pytest.raises(ConfigError, match="specs: expected a SweepSpec or a list of them"):
        run_sweep("doorway", out=tmp_path)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"specs\[1\]: expected a SweepSpec"):
        run_sweep([spec, "x"], out=tmp_path)  # type: ignore[list-item]
    with pytest.raises(ConfigError, match="out: expected a folder path, got None"):
        run_sweep(spec, out=None)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="--scheduler: expected an address"):
        run_sweep(spec, out=tmp_path, scheduler=8786)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="expected the sweep's folder, got None"):
        ResultStore(None)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="expected the sweep's folder, got None"):
        load_results(None)  # type: ignore[arg-type]
    store = ResultStore(tmp_path / "s")
    with pytest.raises(InputError, match="expected a record"):
        store.write({"status": "ok"})
    with pytest.raises(InputError, match="expected a record"):
        store.write([1, 2])  # type: ignore[arg-type]
    with pytest.raises(InputError, match=r"column 'x': cannot store"):
        store.write({"key": "0123456789abcdef", "x": object()})
    with pytest.raises(InputError, match="keys: expected a set of episode keys"):
        load_results(tmp_path / "s", keys=5)  # type: ignore[arg-type]
    assert not (tmp_path / "results.parquet").exists()


def test_a_misspelt_episode_function_gets_a_suggestion() -> None:
    from focusnav.sweep._run import resolve_episode_fn

    with pytest.raises(
        ConfigError, match="has no function 'synthetic_episod'; did you mean 'synthetic_episode'"
    ):
        resolve_episode_fn("focusnav.sweep.episodes:synthetic_episod")
