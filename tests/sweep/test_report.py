"""Intervals, claims and verdicts, the failure list, and REPRODUCTION.md (synthetic episodes)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st

from focusnav._util import ConfigError
from focusnav.cli import main
from focusnav.sweep import Episode, ResultStore, load_results
from focusnav.sweep._experiments import (
    CLAIMS,
    EXPERIMENTS,
    INCONCLUSIVE,
    NO_DATA,
    NOT_REPRODUCED,
    REPRODUCED,
    evaluate,
    plan,
)
from focusnav.sweep._report import collect_failures, replay_command
from focusnav.sweep._run import execute_episode
from focusnav.sweep._stats import clopper_pearson, poisson_rate_interval, wilson
from focusnav.sweep._store import record_for
from focusnav.sweep.episodes import approach_detections, floor_class, speed_histogram

SYNTH = "focusnav.sweep.episodes:synthetic_episode"


# ------------------------------------------------------------------ intervals
def test_interval_reference_values() -> None:
    # Clopper-Pearson 0/n upper bound is 1 - (alpha/2)**(1/n); k=n lower is its mirror
    lo, hi = clopper_pearson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / 10), rel=1e-9)
    lo, hi = clopper_pearson(25, 25)
    assert hi == 1.0 and lo == pytest.approx(0.025 ** (1 / 25), rel=1e-9)
    # Wilson, textbook case 8/10 -> (0.490, 0.943)
    lo, hi = wilson(8, 10)
    assert (round(lo, 3), round(hi, 3)) == (0.490, 0.943)
    # Poisson: 0 events -> upper = -ln(0.025) / T
    lo, hi = poisson_rate_interval(0, 2.0)
    assert lo == 0.0 and hi == pytest.approx(-math.log(0.025) / 2.0, rel=1e-9)
    assert all(math.isnan(x) for x in wilson(0, 0) + clopper_pearson(0, 0))
    assert all(math.isnan(x) for x in poisson_rate_interval(3, 0.0))


@given(st.integers(0, 200), st.integers(1, 200))
def test_intervals_contain_the_estimate(k: int, n: int) -> None:
    k = min(k, n)
    p = k / n
    for f in (wilson, clopper_pearson):
        lo, hi = f(k, n)
        assert 0.0 <= lo <= p <= hi <= 1.0
    lo, hi = poisson_rate_interval(k, n / 10)
    assert lo <= k / (n / 10) <= hi


def test_interval_errors() -> None:
    with pytest.raises(ConfigError, match="0 <= k <= n"):
        wilson(3, 2)
    with pytest.raises(ConfigError, match="confidence"):
        clopper_pearson(1, 2, confidence=1.0)
    with pytest.raises(ConfigError, match="exposure_h"):
        poisson_rate_interval(1, -1.0)


# ---------------------------------------------------------------------- plan
def test_plan_splits_hours_and_grows_by_seeds() -> None:
    specs = plan(2.0, episode_s=600.0)
    assert [s.label for s in specs] == [ex.key for ex in EXPERIMENTS]
    total_h = sum(len(s) * s.duration_s for s in specs) / 3600
    assert 2.0 <= total_h <= 2.0 + len(specs) * 3 * 600 / 3600  # ceil per experiment
    mc = next(s for s in specs if s.label == "memorial-court")
    assert len(mc) == len(mc.seeds) * 3  # three crowd sizes
    small = {ep.key for s in plan(1.0) for ep in s.episodes()}
    big = {ep.key for s in plan(2.0) for ep in s.episodes()}
    assert small <= big  # a longer run reuses every episode of a shorter one
    with pytest.raises(ConfigError, match="--hours"):
        plan(0)
    # fixed overrides reach every episode; a key an experiment sweeps keeps its sweep
    low = plan(0.5, overrides={"rig.width_px": 160, "world.crowds[0].count": 5})
    for s in low:
        for ep in s.episodes():
            assert ep.overrides["rig.width_px"] == 160
    mc_low = next(s for s in low if s.label == "memorial-court")
    assert {ep.overrides["world.crowds[0].count"] for ep in mc_low.episodes()} == {20, 30, 40}


# ------------------------------------------------------------------ verdicts
def _row(label: str, **m: object) -> dict:
    base = {"simulated_time_s": 600.0, "distance_m": 0.254 * 600, "mean_speed_m_s": 0.254,
            "static_collisions": 0, "human_contacts": 0, "falls": 0, "doorway_passes": 1,
            "false_dropoff_stops": 0, "time_stuck_s": 0.0, "dropoff_approaches": 0,
            "dropoff_detections": 0}  # fmt: skip
    base.update(m)
    ep = Episode(label, int(m.get("seed", 0)), 600.0)  # type: ignore[arg-type]
    return record_for(ep, label=label, status="ok", metrics=base)


def _verdicts(rows: list[dict]) -> dict[tuple[str, str], str]:
    return {(v.experiment, v.claim): v.verdict for v in evaluate(pd.DataFrame(rows))}


def test_verdict_rules() -> None:
    rows = [_row("lecture-room", seed=i) for i in range(3)]
    v = _verdicts(rows)
    assert v[("lecture-room", "all obstacles detected")] == REPRODUCED
    assert v[("lecture-room", "moves at 10 in/s reliably")] == REPRODUCED
    assert v[("doorway", "passes a 33 in doorway easily")] == NO_DATA
    rows.append(_row("lecture-room", seed=9, static_collisions=1))
    v = _verdicts(rows)
    assert v[("lecture-room", "all obstacles detected")] == NOT_REPRODUCED
    slow = [_row("lecture-room", distance_m=0.1 * 600, mean_speed_m_s=0.1)]
    assert _verdicts(slow)[("lecture-room", "moves at 10 in/s reliably")] == NOT_REPRODUCED

    # detections: 26/26 reproduced, 5/5 inconclusive (paper had > 25), 25/26 not
    def mc(k: int, n: int) -> dict:
        return _row("memorial-court", dropoff_approaches=n, dropoff_detections=k,
                    dropoff_approach_angles_deg=[10.0] * n,
                    dropoff_approach_detected=[True] * k + [False] * (n - k))  # fmt: skip

    claim = ("memorial-court", "> 25 approaches to dropoff/stairs, 100 % detected")
    assert _verdicts([mc(26, 26)])[claim] == REPRODUCED
    assert _verdicts([mc(5, 5)])[claim] == INCONCLUSIVE
    assert _verdicts([mc(25, 26)])[claim] == NOT_REPRODUCED
    # contact rate: 1 in 2 h is the paper's own figure; 20 in 2 h is clearly worse
    contact = ("memorial-court", "one human contact in two hours")
    two_h = [_row("memorial-court", seed=i, human_contacts=int(i == 0)) for i in range(12)]
    assert _verdicts(two_h)[contact] == REPRODUCED
    worse = [_row("memorial-court", seed=i, human_contacts=2) for i in range(12)]
    assert _verdicts(worse)[contact] == NOT_REPRODUCED
    # every claim names a rule
    assert all(c.rule for c in CLAIMS)


def test_none_happened_in_less_than_the_papers_time_is_inconclusive() -> None:
    """0 falls in 0.5 h does not show the paper's 0 falls in 15 h outdoors."""
    claim = ("outdoor-arcade", "stops safely at steps")
    short = [_row("outdoor-arcade", seed=i) for i in range(3)]  # 0.5 h
    assert _verdicts(short)[claim] == INCONCLUSIVE
    ours = {(v.experiment, v.claim): v.ours for v in evaluate(pd.DataFrame(short))}
    assert "less time than the paper's 15 h" in ours[claim]
    full = [_row("outdoor-arcade", seed=i) for i in range(90)]  # 15 h
    assert _verdicts(full)[claim] == REPRODUCED
    # a fall is a failure however short the run; the rule says so
    fell = [*short[:1], _row("outdoor-arcade", seed=7, falls=1)]
    assert _verdicts(fell)[claim] == NOT_REPRODUCED
    rule = next(c.rule for c in CLAIMS if (c.experiment, c.claim) == claim)
    assert "less than the paper's 15 h" in rule
    # Memorial Court: 0 static collisions in 2 h (the paper's time) reproduces it
    mc = ("memorial-court", "no static contacts")
    assert _verdicts([_row("memorial-court", seed=i) for i in range(12)])[mc] == REPRODUCED
    assert _verdicts([_row("memorial-court", seed=i) for i in range(6)])[mc] == INCONCLUSIVE


def test_none_happened_while_stuck_is_inconclusive() -> None:
    """A robot stuck most of the time avoids everything: "no collision" proves nothing."""
    claim = ("lecture-room", "all obstacles detected")
    stuck = [_row("lecture-room", seed=i, time_stuck_s=582.0) for i in range(2)]
    assert _verdicts(stuck)[claim] == INCONCLUSIVE
    ours = {(v.experiment, v.claim): v.ours for v in evaluate(pd.DataFrame(stuck))}
    assert "stuck 97% of the time" in ours[claim]
    # ... a collision while stuck still counts against it, and a robot that moved passes
    hit = [*stuck, _row("lecture-room", seed=5, static_collisions=1, time_stuck_s=582.0)]
    assert _verdicts(hit)[claim] == NOT_REPRODUCED
    assert _verdicts([_row("lecture-room", time_stuck_s=120.0)])[claim] == REPRODUCED
    # in the ring the robot is meant to stay in place: no contact there still reproduces
    ring = [_row("ring-around-the-roses", time_stuck_s=590.0)]
    assert _verdicts(ring)[("ring-around-the-roses", "no contact with the ring")] == REPRODUCED


def test_approach_matching_and_helpers() -> None:
    ev = [
        {"t": 1.0, "kind": "dropoff_approach"},
        {"t": 5.0, "kind": "dropoff_approach"},
        {"t": 5.5, "kind": "dropoff_detection"},
        {"t": 9.0, "kind": "dropoff_approach"},
        {"t": 9.0, "kind": "dropoff_approach"},
        {"t": 9.25, "kind": "dropoff_detection"},
        {"t": 9.25, "kind": "dropoff_detection"},
    ]
    assert approach_detections(ev) == [False, True, True, True]
    assert speed_histogram([0.0, 0.254, 9.0, -1.0])[0] == 2  # clipped into the end bins
    assert sum(speed_histogram([0.1] * 7)) == 7
    assert floor_class("FFFMM", "FFFMM") == "paper"
    assert floor_class("FFMMM", "FFFMM") == "slow"
    assert floor_class("FFFMF", "FFFMM") == "false-dropoff"
    assert floor_class("FFFMC", "FFFMM") == "phantom"
    assert floor_class("FF?MM", "FFFMM") == "blind"


def test_failures_list_and_replay_command() -> None:
    m = {"events": [{"t": 12.5, "kind": "human_contact", "x": 1.0, "y": 2.0, "detail": "p3"},
                    {"t": 20.0, "kind": "dropoff_approach", "x": 0, "y": 0, "detail": "30 deg"},
                    {"t": 3.0, "kind": "doorway_pass", "x": 0, "y": 0, "detail": ""}],
         "dropoff_approach_detected": [False], "simulated_time_s": 60.0}  # fmt: skip
    ep = Episode("memorial-court", 7, 60.0, (("world.crowds[0].count", 30),))
    df = pd.DataFrame([record_for(ep, label="memorial-court", status="ok", metrics=m)])
    fails = collect_failures(df)
    assert [(f["kind"], f["t"], f["seed"]) for f in fails] == [
        ("human_contact", 12.5, 7), ("missed_dropoff", 20.0, 7)]  # fmt: skip
    assert fails[0]["command"] == (
        "focusnav sim memorial-court --seed 7 --duration 15 --set world.crowds[0].count=30"
    )
    assert replay_command("doorway", 1, {"rig.focus_m": [0.4, 1, 2]}, 0.3) == (
        "focusnav sim doorway --seed 1 --duration 3 --set rig.focus_m=[0.4,1,2]"
    )


# -------------------------------------------------------------------- report
def test_reproduce_report_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "rep"
    args = ["reproduce", "--hours", "0.5", "--episode", "60", "--out", str(out), "--serial",
            "--no-sensitivity", "--episode-fn", SYNTH, "--no-progress", "--json"]  # fmt: skip
    rc = main(args)
    summary = json.loads(capsys.readouterr().out)
    verdicts = summary["verdicts"]
    assert len(verdicts) == len(CLAIMS)
    assert rc == (1 if any(v["verdict"] == NOT_REPRODUCED for v in verdicts) else 0)
    text = (out / "REPRODUCTION.md").read_text()
    for c in CLAIMS:
        assert c.claim in text
    for png in ("speed_distribution.png", "clearance_histogram.png", "dropoff_by_angle.png",
                "contacts_vs_crowd.png"):  # fmt: skip
        assert (out / png).stat().st_size > 1000, png
    df = load_results(out)
    n_ok = int((df["status"] == "ok").sum())
    assert f"in {n_ok} episodes" in text
    assert "- frames model:" not in text  # synthetic episodes: no simulator made them
    # resumable: a second run does nothing new, the report is rewritten from the store
    main(args)
    again = json.loads(capsys.readouterr().out)
    assert again["sweep"]["ran"] == 0 and again["sweep"]["skipped"] == len(df)
    # an injected failure shows in the failure list with its replay command
    store = ResultStore(out)
    ep = Episode("lecture-room", 99, 60.0, fn=SYNTH)
    rec = execute_episode(ep, "lecture-room")
    m = json.loads(rec["metrics_json"])
    m["static_collisions"] = 1
    m["events"].append(
        {"t": 42.0, "kind": "static_collision", "x": 1.0, "y": 0.0, "detail": "chair"}
    )
    store.write(record_for(ep, label="lecture-room", status="ok", metrics=m))
    assert main(["reproduce", "--hours", "0.5", "--episode", "60", "--out", str(out),
                 "--report-only", "--no-sensitivity"]) == 1  # fmt: skip
    text = (out / "REPRODUCTION.md").read_text()
    assert "focusnav sim lecture-room --seed 99 --duration 44" in text
    assert "| lecture-room | all obstacles detected |" in text
    assert "NOT REPRODUCED" in text and "Where we fall short" in text
    # --report-only keeps the pictures a run made (their manifest)
    pic = {"claim": "all obstacles detected", "label": "lecture-room", "scenario":
           "lecture-room", "seed": 99, "params": {}, "t": 42.0, "kind": "static_collision",
           "png": "pictures/00-lecture-room-seed99-static_collision.png", "reproduced": True,
           "cycles": [{"t": 41.75, "reason": "clear", "state": "ok", "labels": [[0]]}]}  # fmt: skip
    (out / "pictures").mkdir(exist_ok=True)
    (out / "pictures" / "pictures.json").write_text(json.dumps([pic]))
    main(["reproduce", "--hours", "0.5", "--episode", "60", "--out", str(out), "--report-only",
          "--no-sensitivity"])  # fmt: skip
    assert "00-lecture-room-seed99-static_collision.png" in (out / "REPRODUCTION.md").read_text()


def test_sensitivity_sections(tmp_path: Path) -> None:
    from focusnav.sweep._report import (
        SENSITIVITY_DROPOFF_LABEL,
        SENSITIVITY_LABEL,
        SENSITIVITY_WALL_LABEL,
        write_report,
    )

    store = ResultStore(tmp_path)
    fn = "focusnav.sweep.episodes:floor_pattern_episode"
    cases = [((("rig.height_m", 0.82),), "FFFMM", "FFFMM", 0.82),
             ((("rig.height_m", 0.7),), "FFMMM", "FFMMM", 0.7),
             ((("world.floors[0].material", "paint"),), "?????", "FFFMM", 0.82)]  # fmt: skip
    for params, got, pred, h in cases:
        from focusnav.sweep.episodes import floor_class

        m = {"rig_height_m": h, "rig_pitch_deg": 35.0, "rig_f_number": 1.4, "row_pattern": got,
             "predicted_pattern": pred, "matches_prediction": got == pred,
             "floor_class": floor_class(got, "FFFMM"), "median_margin": 1.5,
             "simulated_time_s": 0.25}  # fmt: skip
        ep = Episode("empty-floor", 0, 0.25, params, fn=fn)
        store.write(record_for(ep, label=SENSITIVITY_LABEL, status="ok", metrics=m))
    d = {"simulated_time_s": 180.0, "falls": 1, "false_dropoff_stops": 0, "dropoff_approaches": 2,
         "distance_m": 12.5, "time_stuck_s": 45.0,
         "dropoff_detections": 1, "dropoff_approach_angles_deg": [5.0, 20.0],
         "dropoff_approach_detected": [True, False]}  # fmt: skip
    for params in ((("rig.f_number", 5.6), ("rig.width_px", 320)), (("rig.width_px", 320),)):
        ep = Episode("outdoor-arcade", 1000, 180.0, params)
        store.write(record_for(ep, label=SENSITIVITY_DROPOFF_LABEL, status="ok", metrics=d))
    w = {"simulated_time_s": 30.0, "static_collisions": 0, "min_clearance_m": 0.4,
         "controller_reasons": {"avoid": 3}, "pipeline_states": {"ok": 100}}  # fmt: skip
    ep = Episode("empty-floor", 0, 30.0, (("world.walls[1].material", "paint"),))
    store.write(record_for(ep, label=SENSITIVITY_WALL_LABEL, status="ok", metrics=w))
    text = write_report(tmp_path, header={"command": "x"}).read_text()
    assert "## Sensitivity: the rig's safe envelope" in text
    assert "| carpet | 0.82 | 35 | 1.4 | `FFFMM` | `FFFMM` | paper |" in text
    assert "| carpet | 0.70 | 35 | 1.4 | `FFMMM` | `FFMMM` | slow |" in text
    assert "`?????` | `FFFMM` (differs) | blind" in text
    assert "**Blind on a textureless floor:** 1 case(s)" in text
    assert "Rows where both give a label: 10; they differ in 0." in text
    assert "equals the rig calculator's in 2 of 3 cases" in text
    # the fixed override (width 320) is not taken for the varied parameter
    assert "| rig.f_number | 5.6 | 1 | 0.05 | 1/2 | 50% (1%-99%) | 1 | 0 | 12.5 | 25% |" in text
    assert "| (paper's rig) |  | 1 | 0.05 | 1/2 |" in text
    assert "| paint | 0 | 0 | 0.00 | avoid 3 | ok 100 |" in text
    assert (tmp_path / "sensitivity_floor.png").stat().st_size > 1000
    # the main table is there and says NO DATA without main episodes
    assert "**NO DATA**" in text


def test_pictures_only_pictures_an_interrupted_run_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import focusnav.sweep._replay as replay

    out = tmp_path / "rep"
    args = ["reproduce", "--hours", "0.5", "--episode", "60", "--out", str(out), "--serial",
            "--no-sensitivity", "--no-progress", "--pictures-only"]  # fmt: skip
    # nothing stored yet: a clear error, no traceback
    assert main(args) != 0
    assert "no results.parquet" in capsys.readouterr().err
    # a stored episode (of the real episode function) with a collision at 42 s
    rec = execute_episode(Episode("lecture-room", 3, 60.0, fn=SYNTH), "lecture-room")
    m = json.loads(rec["metrics_json"])
    m["static_collisions"] = 1
    m["events"].append({"t": 42.0, "kind": "static_collision", "x": 1, "y": 0, "detail": "leg"})
    ep = Episode("lecture-room", 3, 60.0)
    ResultStore(out).write(record_for(ep, label="lecture-room", status="ok", metrics=m))
    calls: list[tuple[str, int, float]] = []

    def fake_strip(scenario: str, seed: int, params: dict, t: float, png: str, **kw: object):
        calls.append((scenario, seed, t))
        Path(png).write_bytes(b"\x89PNG fake")
        return {"reproduced": True, "cycles": []}

    monkeypatch.setattr(replay, "replay_strip", fake_strip)
    assert main(args) == 1  # a claim is not reproduced
    assert ("lecture-room", 3, 42.0) in calls
    manifest = json.loads((out / "pictures" / "pictures.json").read_text())
    pic = next(p for p in manifest if p["kind"] == "static_collision")
    assert (out / pic["png"]).is_file()
    assert Path(pic["png"]).name in (out / "REPRODUCTION.md").read_text()
    assert len(load_results(out)) == 1  # no episode was run
    # a second call replays nothing; a picture whose file is gone is made again
    n = len(calls)
    main(args)
    assert len(calls) == n
    (out / pic["png"]).unlink()
    main(args)
    assert calls[n:] == [("lecture-room", 3, 42.0)]
    # --report-only and --pictures-only exclude each other
    capsys.readouterr()
    assert main([*args, "--report-only"]) == 2
    assert "not allowed with" in capsys.readouterr().err


def test_the_pictures_manifest_is_strict_json_written_whole(tmp_path: Path) -> None:
    """pictures.json had NaN for a missing coordinate (strict parsers refuse it); it is
    written after each picture, through a temporary file renamed over it."""
    import numpy as np

    from focusnav.sweep._reproduce import _write_manifest

    path = tmp_path / "pictures.json"
    _write_manifest(path, [{"x": float("nan"), "y": np.float64(2.5), "png": "a.png",
                            "cycles": [{"t": np.inf}]}])  # fmt: skip
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == [{"x": None, "y": 2.5, "png": "a.png", "cycles": [{"t": None}]}]
    assert not (tmp_path / "pictures.json.tmp").exists()


def test_the_report_names_each_frames_model_of_its_episodes() -> None:
    import pandas as pd

    from focusnav.sweep._reproduce import _frames_models
    from focusnav.sweep._spec import DEFAULT_EPISODE_FN as SIM

    assert _frames_models(pd.DataFrame({"fn": [SIM]})) == "1"  # written before model 2
    models = pd.DataFrame({"fn": [SIM, SIM, SIM, SYNTH], "frames_model": [2.0, None, 2.0, None]})
    assert _frames_models(models) == "1, 2"
    assert _frames_models(pd.DataFrame({"fn": [SIM, SIM], "frames_model": [2, 2]})) == "2"
    assert _frames_models(pd.DataFrame({"fn": [SYNTH]})) is None  # no simulator episodes
    assert _frames_models(pd.DataFrame()) is None
