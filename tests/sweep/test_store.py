"""The result store: one atomic Parquet part per episode."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest

from focusnav._util import InputError
from focusnav.sweep import Episode, ResultStore, execute_episode, load_results

SYNTH = "focusnav.sweep.episodes:synthetic_episode"


def _ep(seed: int, **params: object) -> Episode:
    return Episode("doorway", seed, 60.0, tuple(sorted(params.items())), fn=SYNTH)  # type: ignore[arg-type]


def test_record_roundtrip(tmp_path: Path) -> None:
    store = ResultStore(tmp_path)
    ep = _ep(3, **{"rig.height_m": 0.7, "rig.focus_m": (0.4, 1.0, 2.0)})
    rec = execute_episode(ep, "exp")
    path = store.write(rec)
    assert path == tmp_path / "results.parquet" / f"part-{ep.key}.parquet"
    assert store.keys() == {ep.key}
    t = pq.read_table(path)
    assert t.num_rows == 1
    row = t.to_pylist()[0]
    assert row["key"] == ep.key and row["label"] == "exp" and row["status"] == "ok"
    assert row["scenario"] == "doorway" and row["seed"] == 3 and row["duration_s"] == 60.0
    assert row["param.rig.height_m"] == 0.7
    assert json.loads(row["param.rig.focus_m"]) == [0.4, 1.0, 2.0]
    assert json.loads(row["params_json"]) == {"rig.height_m": 0.7, "rig.focus_m": [0.4, 1.0, 2.0]}
    metrics = json.loads(row["metrics_json"])
    assert row["mean_speed_m_s"] == metrics["mean_speed_m_s"]
    assert isinstance(metrics["events"], list)  # non-scalars live in metrics_json only
    assert "events" not in row
    assert row["error"] == "" and row["traceback"] == ""


def test_error_record_and_mixed_load(tmp_path: Path) -> None:
    store = ResultStore(tmp_path)
    for seed in range(4):
        store.write(execute_episode(_ep(seed, **{"synthetic.fail_seed": 2})))
    df = load_results(tmp_path)
    assert list(df["seed"]) == [0, 1, 2, 3]
    bad = df[df["status"] == "error"]
    assert list(bad["seed"]) == [2]
    assert "RuntimeError: synthetic failure at seed 2" in bad["error"].iloc[0]
    assert "Traceback" in bad["traceback"].iloc[0]
    assert math.isnan(bad["mean_speed_m_s"].iloc[0])
    assert df[df["status"] == "ok"]["mean_speed_m_s"].notna().all()
    assert store.statuses()[bad["key"].iloc[0]] == "error"
    # a plain Parquet reader sees the same dataset
    assert ds.dataset(tmp_path / "results.parquet", format="parquet").count_rows() == 4


def test_rewrite_replaces_not_duplicates(tmp_path: Path) -> None:
    store = ResultStore(tmp_path)
    ep = _ep(1)
    store.write(execute_episode(ep, "first"))
    store.write(execute_episode(ep, "second"))
    df = load_results(tmp_path)
    assert len(df) == 1 and df["label"].iloc[0] == "second"


def test_partial_writes_are_invisible(tmp_path: Path) -> None:
    """A writer killed mid-file leaves only a hidden temp file, which nothing reads."""
    store = ResultStore(tmp_path)
    store.write(execute_episode(_ep(0)))
    (store.path / ".tmp-0123456789abcdef-999.parquet").write_bytes(b"PAR1\x00truncated")
    (store.path / "notes.txt").write_text("not a part")
    assert len(store.keys()) == 1
    assert len(load_results(tmp_path)) == 1
    assert len(load_results(store.path)) == 1  # also accepts the dataset dir itself


def test_store_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no result store"):
        load_results(tmp_path / "nothing")
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "results.parquet").write_text("old single file")
    with pytest.raises(InputError, match="not a dataset directory"):
        ResultStore(tmp_path / "x")
    store = ResultStore(tmp_path / "y")
    with pytest.raises(InputError, match="bad episode key"):
        store.write({"key": "../../etc", "status": "ok"})
    assert len(load_results(tmp_path / "y")) == 0


def test_a_store_of_an_earlier_frames_model_is_not_resumed(tmp_path: Path) -> None:
    """Simulator episodes stored by another version of the simulator (an earlier default
    renderer, robot or people) are not mixed with today's: the resume is refused, naming
    the folder and the models, and nothing in the store changes; a new folder runs, and
    stamps today's model. A part with a null model counts as an old one; episodes of
    another episode function are not the simulator's and are resumed."""
    from focusnav.sim import FRAMES_MODEL
    from focusnav.sweep import SweepSpec, run_sweep

    small = {"rig.width_px": [160], "rig.height_px": [120]}
    spec = SweepSpec(["empty-floor"], [0, 1], 0.25, small)  # the simulator's episodes
    out = tmp_path / "old"
    run_sweep(spec, out=out, serial=True, progress=False)
    store = ResultStore(out)
    assert set(store.frames_models().values()) == {FRAMES_MODEL}
    first, second = sorted(store.keys())
    part = store.part_path(first)
    pq.write_table(pq.read_table(part).drop_columns(["frames_model"]), part)  # as before
    assert store.frames_models()[first] == 1
    before = {p.name: p.read_bytes() for p in store.path.iterdir()}
    want = (
        rf"old'.*1 of this sweep's stored episodes .*model 1; today's is {FRAMES_MODEL}.*new --out"
    )
    with pytest.raises(InputError, match=want):
        run_sweep(spec, out=out, serial=True, progress=False)
    assert {p.name: p.read_bytes() for p in store.path.iterdir()} == before
    assert len(load_results(out)) == 2  # still readable
    t = pq.read_table(store.part_path(second))
    nulls = t.set_column(t.schema.get_field_index("frames_model"), "frames_model",
                         pa.array([None], type=pa.int64()))  # fmt: skip
    pq.write_table(nulls, store.part_path(second))
    assert store.frames_models()[second] == 1
    assert run_sweep(SweepSpec(["empty-floor"], [0, 1], 0.25, small), out=tmp_path / "new",
                     serial=True, progress=False).ran == 2  # fmt: skip
    # a store of another episode function carries no model and is resumed as before
    synth = SweepSpec(["doorway"], [0, 1], 60.0, fn=SYNTH)
    run_sweep(synth, out=tmp_path / "synth", serial=True, progress=False)
    assert ResultStore(tmp_path / "synth").frames_models() == {}
    again = run_sweep(synth, out=tmp_path / "synth", serial=True, progress=False)
    assert (again.skipped, again.ran) == (2, 0)
