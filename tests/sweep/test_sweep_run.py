"""Running sweeps on a real Dask LocalCluster: product, failure isolation, resumability."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from focusnav._util import ConfigError
from focusnav.cli import main
from focusnav.sweep import SweepSpec, load_results, run_sweep

SYNTH = "focusnav.sweep.episodes:synthetic_episode"


def _spec(seeds: range, **params: list) -> SweepSpec:
    return SweepSpec(["doorway", "lecture-room"], seeds, 60.0, params, fn=SYNTH)


def _values(df):  # type: ignore[no-untyped-def]
    cols = ["key", "scenario", "seed", "params_json", "status", "mean_speed_m_s", "human_contacts"]
    return df[cols].sort_values("key").reset_index(drop=True)


def test_local_cluster_runs_product_and_isolates_failures(tmp_path: Path) -> None:
    spec = _spec(range(4), **{"synthetic.fail_seed": [1], "rig.height_m": [0.7, 0.82]})
    seen = []
    summary = run_sweep(
        spec, out=tmp_path / "dask", workers=2, progress=False, on_record=seen.append
    )
    assert (summary.total, summary.skipped, summary.ran) == (16, 0, 16)
    assert (summary.ok, summary.failed) == (12, 4)
    df = load_results(tmp_path / "dask")
    assert len(df) == 16 and df["key"].is_unique
    assert len(seen) == 16
    assert set(df[df["status"] == "error"]["seed"]) == {1}
    assert df[df["status"] == "error"]["traceback"].str.contains("synthetic failure").all()
    # both worker processes did work, and results equal a run without Dask
    assert df["worker"].nunique() == 2
    run_sweep(spec, out=tmp_path / "serial", serial=True, progress=False)
    ref = load_results(tmp_path / "serial")
    assert _values(df).equals(_values(ref))
    # a rerun does nothing
    again = run_sweep(spec, out=tmp_path / "dask", workers=2, progress=False)
    assert (again.skipped, again.ran) == (16, 0)


def test_longest_episodes_run_first(tmp_path: Path) -> None:
    """On one worker the episodes finish in order of simulated duration, longest first
    (so that a long one is not left alone at the end of a sweep), whatever the order of
    the specs."""
    specs = [SweepSpec(["a"], range(2), d, {}, fn=SYNTH) for d in (5.0, 60.0, 20.0)]
    seen: list = []
    run_sweep(specs, out=tmp_path, workers=1, progress=False, on_record=seen.append)
    durations = [r["duration_s"] for r in seen]
    assert durations == [60.0, 60.0, 20.0, 20.0, 5.0, 5.0]


def test_retry_failed_reruns_only_failures(tmp_path: Path) -> None:
    spec = _spec(range(3), **{"synthetic.fail_seed": [2]})
    run_sweep(spec, out=tmp_path, serial=True, progress=False)
    summary = run_sweep(spec, out=tmp_path, serial=True, retry_failed=True, progress=False)
    assert (summary.skipped, summary.ran, summary.failed) == (4, 2, 2)
    assert len(load_results(tmp_path)) == 6


def test_dead_worker_is_recorded_and_others_finish(tmp_path: Path) -> None:
    """An episode that kills its worker process (as a segfault would) is recorded as
    failed once Dask gives up on it (after its default retries); the rest finish."""
    spec = SweepSpec(["a"], range(4), 1.0, {"synthetic.crash_seed": [2]}, fn=SYNTH)
    summary = run_sweep(spec, out=tmp_path, workers=2, progress=False)
    assert (summary.ok, summary.failed) == (3, 1)
    df = load_results(tmp_path)
    err = df[df["status"] == "error"]
    assert list(err["seed"]) == [2]
    assert "KilledWorker" in err["error"].iloc[0]


def test_bad_arguments(tmp_path: Path) -> None:
    spec = _spec(range(1))
    with pytest.raises(ConfigError, match="--workers"):
        run_sweep(spec, out=tmp_path, workers=0)
    with pytest.raises(ConfigError, match="not both"):
        run_sweep(spec, out=tmp_path, workers=1, scheduler="tcp://127.0.0.1:1")
    with pytest.raises(ConfigError, match="--scheduler"):
        run_sweep(spec, out=tmp_path, scheduler="localhost:8786")
    bad = SweepSpec(["a"], [0], 1.0, fn="focusnav.sweep.episodes:nope")
    with pytest.raises(ConfigError, match="has no function 'nope'"):
        run_sweep(bad, out=tmp_path, serial=True)


def _cli(out: Path, *extra: str) -> list[str]:
    return [
        "sweep", "--scenarios", "doorway,lecture-room", "--seeds", "0-7", "--duration", "60",
        "--episode-fn", SYNTH, "--out", str(out), "--no-progress", *extra,
    ]  # fmt: skip


def test_kill_9_mid_sweep_then_resume(tmp_path: Path) -> None:
    """kill -9 the whole sweep (client and workers) after k episodes; the rerun runs only
    the rest, and the store ends with every episode exactly once."""
    out = tmp_path / "sweep"
    args = _cli(out, "--set", "synthetic.sleep_s=0.25", "--workers", "2")
    proc = subprocess.Popen(
        [sys.executable, "-m", "focusnav", *args],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    parts = out / "results.parquet"
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline:
            if parts.is_dir() and len(list(parts.glob("part-*.parquet"))) >= 4:
                break
            if proc.poll() is not None:
                pytest.fail(f"sweep ended early: {proc.stderr.read().decode()}")  # type: ignore[union-attr]
            time.sleep(0.05)
        else:
            pytest.fail("sweep wrote no results within 120 s")
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        proc.stderr.close()  # type: ignore[union-attr]
    k = len(list(parts.glob("part-*.parquet")))
    assert 4 <= k < 16, k
    assert len(load_results(out)) == k
    # resume (2 workers again), --json summary on stdout
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main([*_cli(out, "--set", "synthetic.sleep_s=0.25", "--workers", "2"), "--json"])
    assert rc == 0
    summary = json.loads(buf.getvalue())
    assert summary["total"] == 16 and summary["skipped"] == k and summary["ran"] == 16 - k
    df = load_results(out)
    assert len(df) == 16 and df["key"].is_unique and (df["status"] == "ok").all()
    # nothing lost or changed: identical to an uninterrupted run (in-process, same keys)
    ref_out = tmp_path / "ref"
    assert main([*_cli(ref_out, "--set", "synthetic.sleep_s=0.25", "--serial")]) == 0
    assert _values(df).equals(_values(load_results(ref_out)))


def test_cli_exit_codes_and_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "o"
    rc = main(_cli(out, "--serial", "--set", "synthetic.fail_seed=3", "--json"))
    assert rc == 1  # some episode failed
    summary = json.loads(capsys.readouterr().out)
    assert summary["ran"] == 16 and summary["failed"] == 2
    assert {f["seed"] for f in summary["failures_in_store"]} == {3}
    assert main(["sweep", "--scenarios", "a", "--out", str(out)]) == 2
    assert "missing --seeds, --duration" in capsys.readouterr().err
    assert main(["sweep", "--scenarios", "a", "--seeds", "0", "--duration", "1"]) == 2
    assert "missing --out" in capsys.readouterr().err
    f = tmp_path / "s.toml"
    f.write_text(
        f'scenarios = "a,b"\nseeds = "0-2"\nduration_s = 5\nepisode_fn = "{SYNTH}"\n'
        f'out = "{(tmp_path / "from-file").as_posix()}"\n[set]\n"rig.pitch_deg" = [30, 35]\n'
    )
    assert main(["sweep", str(f), "--serial", "--no-progress", "--seeds", "0-1"]) == 0
    df = load_results(tmp_path / "from-file")
    assert len(df) == 2 * 2 * 2  # --seeds overrode the file's 0-2
    assert sorted(df["param.rig.pitch_deg"].unique()) == [30, 35]


def _worker_env() -> dict[str, str | None]:
    keys = ("MALLOC_TRIM_THRESHOLD_", "OMP_NUM_THREADS")
    return {k: os.environ.get(k) for k in keys}


def test_local_workers_keep_thread_caps_but_not_the_malloc_override() -> None:
    # distributed's default MALLOC_TRIM_THRESHOLD_ turns off glibc's adaptive mmap
    # threshold: every frame-sized array page-faults again (a third of the CPU in the kernel).
    from focusnav.sweep._run import cluster

    if "MALLOC_TRIM_THRESHOLD_" in os.environ:
        pytest.skip("MALLOC_TRIM_THRESHOLD_ is set in this process; workers inherit it")
    with cluster(workers=1) as client:
        envs = list(client.run(_worker_env).values())
    assert envs == [{"MALLOC_TRIM_THRESHOLD_": None, "OMP_NUM_THREADS": "1"}]


@pytest.mark.parametrize(
    ("scenarios", "params", "match"),
    [
        (["doorway", "nosuch"], {}, r"scenario 'nosuch': unknown scenario 'nosuch'"),
        (["doorway"], {"rig.heigth": [1.0]}, r"rig.heigth=1.0: .*did you mean 'height_m'"),
        (["doorway"], {"rig.height_m": [0.7, "abc"]}, r"rig.height_m='abc': .*positive number"),
    ],
)
def test_a_simulator_sweep_with_bad_input_fails_before_any_episode(
    tmp_path: Path, scenarios: list[str], params: dict, match: str
) -> None:
    spec = SweepSpec(scenarios, range(3), 1.0, params)  # the simulator's episode function
    with pytest.raises(ConfigError, match=match):
        run_sweep(spec, out=tmp_path / "out", serial=True, progress=False)
    assert not (tmp_path / "out").exists()  # nothing written, nothing run


def test_other_episode_functions_read_their_parameters_their_own_way(tmp_path: Path) -> None:
    # keys the simulator does not know are the synthetic function's own: not checked
    spec = _spec(range(2), **{"synthetic.fail_seed": [5]})
    summary = run_sweep(spec, out=tmp_path, serial=True, progress=False)
    assert (summary.ok, summary.failed) == (4, 0)
