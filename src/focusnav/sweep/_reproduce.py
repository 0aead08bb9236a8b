"""``focusnav reproduce``: the paper's experiments, the sensitivity sweeps, the report."""

from __future__ import annotations

import contextlib
import json
import math
import os
import subprocess
import time
import zlib
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from focusnav._util import ConfigError, InputError
from focusnav.sim import stored_frames_model
from focusnav.sweep._experiments import EXPERIMENTS, Experiment, evaluate, plan, with_overrides
from focusnav.sweep._report import (
    SENSITIVITY_DROPOFF_LABEL,
    SENSITIVITY_LABEL,
    SENSITIVITY_WALL_LABEL,
    collect_failures,
    picture_requests,
    write_report,
)
from focusnav.sweep._run import SweepSummary, _check_workers, cluster, progress_bar, run_sweep
from focusnav.sweep._spec import DEFAULT_EPISODE_FN, ParamValue, SweepSpec, _canonical
from focusnav.sweep._store import RESULTS_NAME, check_out_dir, load_results

__all__ = ["ReproductionSummary", "reproduce", "select_episodes", "sensitivity_plan"]

FLOOR_FN = "focusnav.sweep.episodes:floor_pattern_episode"

#: The floor-pattern grid: camera height (m) x pitch (deg) x f-number.
FLOOR_GRID: dict[str, tuple[float, ...]] = {
    "rig.height_m": (0.6, 0.7, 0.82, 0.95, 1.1),
    "rig.pitch_deg": (25.0, 30.0, 35.0, 40.0, 45.0),
    "rig.f_number": (1.4, 2.8, 5.6),
}

#: One-at-a-time values around the paper's rig for the closed-loop dropoff sweep.
DROPOFF_VALUES: dict[str, tuple[float, ...]] = {
    "rig.height_m": (0.7, 0.95),
    "rig.pitch_deg": (30.0, 40.0),
    "rig.f_number": (2.8, 5.6),
}


def sensitivity_plan(
    *,
    dropoff_seeds: int = 2,
    dropoff_episode_s: float = 300.0,
    overrides: Mapping[str, ParamValue] | None = None,
) -> list[SweepSpec]:
    """The sensitivity sweeps.

    - floor pattern (one frame each) on ``empty-floor`` over :data:`FLOOR_GRID`, plus a
      textureless (painted) floor on the paper's rig;
    - closed-loop dropoff detection on ``outdoor-arcade``: the paper's rig and each value
      of :data:`DROPOFF_VALUES` changed alone, ``dropoff_seeds`` seeds of
      ``dropoff_episode_s`` each (seeds from 1000, apart from the main experiment's);
    - a plain painted wall against the default brick wall, 2.5 m ahead on ``empty-floor``
      (30 s each).

    ``overrides`` apply to every episode except where a spec sweeps the same key.
    """
    specs = [
        SweepSpec(["empty-floor"], [0], 0.25, FLOOR_GRID, fn=FLOOR_FN, label=SENSITIVITY_LABEL),
        SweepSpec(["empty-floor"], [0], 0.25, {"world.floors[0].material": ["paint"]},
                  fn=FLOOR_FN, label=SENSITIVITY_LABEL),
    ]  # fmt: skip
    seeds = range(1000, 1000 + dropoff_seeds)
    if dropoff_seeds > 0:
        specs.append(
            SweepSpec(["outdoor-arcade"], seeds, dropoff_episode_s, label=SENSITIVITY_DROPOFF_LABEL)
        )
        for name, values in DROPOFF_VALUES.items():
            specs.append(
                SweepSpec(
                    ["outdoor-arcade"],
                    seeds,
                    dropoff_episode_s,
                    {name: values},
                    label=SENSITIVITY_DROPOFF_LABEL,
                )
            )
    specs.append(
        SweepSpec(
            ["empty-floor"],
            [0],
            30.0,
            {"world.start": [(5.5, 0.0, 0.0)], "world.walls[1].material": ["paint", "wall_rich"]},
            label=SENSITIVITY_WALL_LABEL,
        )
    )
    return [
        SweepSpec(s.scenarios, s.seeds, s.duration_s, with_overrides(dict(s.params), overrides),
                  fn=s.fn, label=s.label)
        for s in specs
    ]  # fmt: skip


class ReproductionSummary(dict[str, Any]):
    """What :func:`reproduce` did (a dict: ``report``, ``sweep``, ``verdicts``, ...)."""


def _commit() -> str | None:
    with contextlib.suppress(OSError, subprocess.SubprocessError):
        r = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5
        )
        if r.returncode == 0:
            return r.stdout.strip()
    return None


def reproduce(
    hours: float | None,
    *,
    out: str | Path,
    workers: int | None = None,
    scheduler: str | None = None,
    serial: bool = False,
    episode_s: float = 600.0,
    sensitivity: bool = True,
    dropoff_seeds: int = 2,
    dropoff_episode_s: float = 300.0,
    pictures: int = 1,
    fn: str = DEFAULT_EPISODE_FN,
    progress: bool = True,
    command: str = "",
    report_only: bool = False,
    pictures_only: bool = False,
    overrides: Mapping[str, ParamValue] | None = None,
) -> ReproductionSummary:
    """Run the paper's experiments (and the sensitivity sweeps) and write the report.

    The report uses exactly the stored episodes made with the requested settings (episode
    length, overrides, and for the sensitivity sweeps their size): episodes of another
    length or another ``--set`` in the same directory are left out, and the header
    describes the episodes used. Every stored matching seed counts (a longer earlier run's
    too).

    Parameters
    ----------
    hours : float, h, or None
        Total simulated hours of the six experiments, split by their shares. Needed to
        run episodes; ``None`` with ``report_only`` / ``pictures_only`` (they use the
        stored episodes).
    out : str or Path
        Output directory: ``results.parquet``, ``REPRODUCTION.md``, plots, pictures.
    workers, scheduler
        As for :func:`~focusnav.sweep.run_sweep`.
    serial : bool
        Run in this process, without Dask.
    episode_s : float, s
        Length of one episode of the main experiments.
    sensitivity : bool
        Also run the sensitivity sweeps (:func:`sensitivity_plan`).
    dropoff_seeds, dropoff_episode_s
        Size of the closed-loop dropoff sensitivity sweep.
    pictures : int
        For each claim not reproduced, replay this many of its earliest failures and save
        the camera strip before the event (0: none).
    fn : str
        Episode function of the main experiments (tests use the synthetic one).
    command : str
        The command line, shown in the report.
    report_only : bool
        Do not run anything: rewrite the report from the stored results.
    pictures_only : bool
        Run no episodes: replay and picture the stored results' failures (those not
        pictured yet), then rewrite the report. For a run that was interrupted before its
        picture stage.
    overrides : mapping, optional
        Simulator overrides for every episode (e.g. another rig); shown in the report.

    Returns
    -------
    ReproductionSummary

    Raises
    ------
    ConfigError
        A bad option (naming it), or ``hours`` missing for a run.
    InputError
        ``out`` cannot hold results, or (``report_only`` / ``pictures_only``) no stored
        episode matches the requested settings (the message lists what is stored).
    """
    t0 = time.perf_counter()
    started = datetime.now(UTC)
    if report_only and pictures_only:
        raise ConfigError("reproduce: give report_only or pictures_only, not both")
    running = not (report_only or pictures_only)
    if hours is None and running:
        raise ConfigError(
            "reproduce: missing --hours H (needed to run episodes; --report-only and "
            "--pictures-only work from the stored results)"
        )
    if serial and (workers is not None or scheduler is not None):
        raise ConfigError("reproduce: give --serial, --workers or --scheduler, not two")
    _check_workers(workers)
    _check_seconds(episode_s, "--episode")
    _check_seconds(dropoff_episode_s, "--dropoff-episode")
    overrides = dict(overrides or {})
    if "duration_s" in overrides:
        raise ConfigError("--set duration_s: the episode length is --episode SECONDS")
    specs = (
        plan(hours, episode_s=episode_s, fn=fn, overrides=overrides) if hours is not None else []
    )
    sens_specs: list[SweepSpec] = []
    if sensitivity:
        sens_specs = sensitivity_plan(
            dropoff_seeds=dropoff_seeds, dropoff_episode_s=dropoff_episode_s, overrides=overrides
        )
    outp = Path(out)
    if running:
        check_out_dir(outp, create=False)
    elif not (outp / RESULTS_NAME).is_dir():
        flag = "--report-only" if report_only else "--pictures-only"
        raise InputError(f"--out {out}: no {RESULTS_NAME} to read (run without {flag} first)")
    summary: SweepSummary | None = None
    manifest = outp / "pictures" / "pictures.json"
    # the pictures made so far, so a rewritten report keeps them and none is made twice
    pics: list[dict[str, Any]] = []
    with contextlib.suppress(OSError, ValueError):
        loaded = json.loads(manifest.read_text())
        if isinstance(loaded, list):
            pics = [p for p in loaded if isinstance(p, dict)]
    sens_keys = {ep.key for spec in sens_specs for ep in spec.episodes()}
    if report_only:
        df = select_episodes(load_results(outp), episode_s, overrides, sens_keys)
    else:
        ctx = cluster(workers, scheduler) if not serial else contextlib.nullcontext()
        with ctx as client:
            if running:
                summary = run_sweep(
                    specs + sens_specs,
                    out=outp,
                    client=client,
                    serial=client is None,
                    progress=progress,
                )
            df = select_episodes(load_results(outp), episode_s, overrides, sens_keys)
            if pictures > 0 and fn == DEFAULT_EPISODE_FN:
                pics = _make_pictures(
                    df,
                    outp,
                    client=client,
                    per_claim=pictures,
                    made=pics,
                    progress=progress,
                    manifest=manifest,
                )
    hours_cmd = f"--hours {hours:g} " if hours is not None else "--report-only "
    header: dict[str, Any] = {
        "command": command or f"focusnav reproduce {hours_cmd}--out {out}",
        "date": started.strftime("%Y-%m-%d %H:%M UTC"),
        "episode_s": f"{episode_s:g} s",
    }
    if running:
        header["wall_time_s"] = time.perf_counter() - t0
    if overrides:
        header["overrides"] = " ".join(f"{k}={v}" for k, v in sorted(overrides.items()))
    commit = _commit()
    if commit:
        header["commit"] = commit
    models = _frames_models(df)
    if models is not None:  # (episodes of another function are not the simulator's)
        header["frames_model"] = models
    if serial:
        header["workers"] = "serial"
    elif workers is not None:
        header["workers"] = workers
    elif scheduler is not None:
        header["workers"] = f"cluster at {scheduler}"
    path = write_report(outp, header=header, pictures=pics, df=df)
    verdicts = evaluate(df[df["label"].isin(_MAIN_LABELS)])
    return ReproductionSummary(
        report=str(path),
        sweep=None if summary is None else summary.as_dict(),
        verdicts=[v.__dict__ for v in verdicts],
        wall_time_s=time.perf_counter() - t0,
    )


_MAIN_LABELS = {ex.key for ex in EXPERIMENTS}


def _check_seconds(value: Any, option: str) -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not math.isfinite(value)
        or value <= 0
    ):
        raise ConfigError(f"{option}: expected a positive number of seconds, got {value!r}")


def _canon(value: Any) -> str:
    """A parameter value as comparable text (0.7 == 0.70, a list == a tuple)."""
    if isinstance(value, list):
        value = tuple(value)
    return json.dumps(_canonical(value))


def _frames_models(df: Any) -> str | None:
    """The frames models (:data:`focusnav.sim.FRAMES_MODEL`) the simulator's episodes were
    made with, for the report's header: ``"2"``, or ``"1, 2"`` for a store of two
    simulators; None without simulator episodes."""
    if df is None or not len(df) or "fn" not in df:
        return None
    sim = df[df["fn"] == DEFAULT_EPISODE_FN]
    if not len(sim):
        return None
    if "frames_model" not in sim:
        return "1"
    models = {stored_frames_model(v) for v in sim["frames_model"]}
    return ", ".join(str(m) for m in sorted(models))


def _fixed_params(row_params: Mapping[str, Any], ex: Experiment) -> dict[str, Any]:
    return {k: v for k, v in row_params.items() if k not in ex.params}


def _matches(row: Any, ex: Experiment, episode_s: float, overrides: Mapping[str, Any]) -> bool:
    """Whether a stored main episode was made with the requested settings."""
    if row.scenario != ex.scenario or not math.isclose(float(row.duration_s), episode_s):
        return False
    params = json.loads(row.params_json)
    want = {k: v for k, v in overrides.items() if k not in ex.params}
    if set(params) != set(want) | set(ex.params):
        return False
    if any(_canon(params[k]) != _canon(v) for k, v in want.items()):
        return False
    return all(_canon(params[k]) in {_canon(x) for x in vals} for k, vals in ex.params.items())


def select_episodes(
    df: Any, episode_s: float, overrides: Mapping[str, Any], sensitivity_keys: set[str]
) -> Any:
    """The stored episodes a report on these settings may use.

    Main experiments: every stored episode of an experiment's scenario with episodes of
    ``episode_s`` and exactly ``overrides`` (plus the experiment's own swept values);
    sensitivity sweeps: the episodes of ``sensitivity_keys``.

    Raises
    ------
    InputError
        Main episodes are stored but none matches (the message lists the stored settings),
        or none is stored at all.
    """
    from focusnav.sim.scenarios import canonical_key

    overrides = {canonical_key(k): v for k, v in overrides.items()}  # as SweepSpec stores them
    by_label = {ex.key: ex for ex in EXPERIMENTS}
    keep = []
    for r in df.itertuples():
        ex = by_label.get(r.label)
        keep.append(
            r.key in sensitivity_keys
            if ex is None
            else _matches(r, ex, float(episode_s), overrides)
        )
    used = df[keep] if len(df) else df
    if not len(used) or not used["label"].isin(_MAIN_LABELS).any():
        want = f"{episode_s:g} s episodes with " + (
            " ".join(f"{k}={v}" for k, v in sorted(overrides.items())) or "no --set"
        )
        main = df[df["label"].isin(_MAIN_LABELS)] if len(df) else df
        raise InputError(
            f"reproduce: no stored episode of the paper's experiments matches the requested "
            f"settings ({want}); stored: {_stored_settings(main)}. Give the --episode and "
            "--set of the run that made them"
        )
    return used


def _stored_settings(main: Any) -> str:
    by_label = {ex.key: ex for ex in EXPERIMENTS}
    groups: dict[str, int] = {}
    for r in main.itertuples():
        fixed = _fixed_params(json.loads(r.params_json), by_label[r.label])
        sets = " ".join(f"{k}={_plain_value(v)}" for k, v in sorted(fixed.items()))
        what = f"{float(r.duration_s):g} s episodes with " + (sets or "no --set")
        groups[what] = groups.get(what, 0) + 1
    if not groups:
        return "none"
    return "; ".join(f"{n} x {what}" for what, n in sorted(groups.items()))


def _plain_value(v: Any) -> str:
    if isinstance(v, list | tuple):
        return "[" + ",".join(_plain_value(x) for x in v) + "]"
    return str(v).lower() if isinstance(v, bool) else str(v)


def _plain(obj: Any) -> Any:
    """JSON for NumPy scalars and arrays (``.item()`` / ``.tolist()``), else text."""
    for name in ("tolist", "item"):
        if hasattr(obj, name):
            return getattr(obj, name)()
    return str(obj)


def _picture_id(r: Mapping[str, Any]) -> tuple[Any, ...]:
    return (r.get("claim"), r.get("label"), r.get("seed"), r.get("t"), r.get("kind"),
            json.dumps(r.get("params") or {}, sort_keys=True, default=str))  # fmt: skip


def _make_pictures(
    df: Any,
    out: Path,
    *,
    client: Any,
    per_claim: int,
    made: Sequence[Mapping[str, Any]] = (),
    progress: bool = False,
    manifest: Path | None = None,
) -> list[dict[str, Any]]:
    """Replay and picture the failures :func:`picture_requests` asks for.

    A request already in ``made`` (the manifest of an earlier call) whose PNG is on disk
    is taken from there, not replayed again. ``progress``: a bar on stderr over the replays.
    ``manifest``: the file the pictures made so far are written to after each one (so that
    a run stopped among them keeps them for ``--pictures-only``).
    """
    from focusnav.sweep._experiments import EXPERIMENTS
    from focusnav.sweep._replay import replay_strip

    main = df[df["label"].isin({ex.key for ex in EXPERIMENTS})]
    reqs = picture_requests(evaluate(main), collect_failures(main), main, max_per_claim=per_claim)
    if not reqs:
        return []
    (out / "pictures").mkdir(exist_ok=True)
    done = {_picture_id(p): p for p in made if p.get("png") and (out / str(p["png"])).is_file()}
    pics: list[dict[str, Any] | None] = [None] * len(reqs)
    jobs = []
    for i, r in enumerate(reqs):
        ident = _picture_id(r)
        if ident in done:
            pics[i] = dict(done[ident])
            continue
        # a missed dropoff is replayed to the start of its approach
        kind = "dropoff_approach" if r["kind"] == "missed_dropoff" else r["kind"]
        params = r.get("params") or {}
        tag = f"-{zlib.crc32(ident[-1].encode()):08x}" if params else ""
        name = f"{r['label']}-seed{r['seed']}{tag}-{r['kind'] or 'typical'}-{float(r['t']):.2f}s"
        rel = f"pictures/{name}.png"
        kwargs: dict[str, Any] = {"kind": kind, "cycles": 3}
        jobs.append((i, r, rel, (r["scenario"], r["seed"], params, r["t"], str(out / rel)), kwargs))

    def record(job: tuple[Any, ...], res: Any) -> None:
        i, r, rel = job[:3]
        if isinstance(res, BaseException):
            pics[i] = {**r, "png": None, "error": f"{type(res).__name__}: {res}"}
        else:
            pics[i] = {**r, **res, "png": rel}
        if manifest is not None:
            _write_manifest(manifest, [p for p in pics if p is not None])

    with progress_bar(len(jobs), desc="pictures", unit="replay", enabled=progress) as bar:
        if client is None:
            for job in jobs:
                *_, args, kwargs = job
                try:
                    res: Any = replay_strip(*args, **kwargs)
                except Exception as exc:  # a picture must not sink the report
                    res = exc
                record(job, res)
                bar.update(1)
        else:
            futs = [client.submit(replay_strip, *a, **kw, pure=False) for *_, a, kw in jobs]
            for job, f in zip(jobs, futs, strict=True):
                try:
                    res = f.result()
                except Exception as exc:
                    res = exc
                record(job, res)
                bar.update(1)
    done_pics = [p for p in pics if p is not None]
    if manifest is not None and done_pics and not jobs:
        _write_manifest(manifest, done_pics)
    return done_pics


def _write_manifest(path: Path, pics: list[dict[str, Any]]) -> None:
    """``pictures.json``, written whole (a temporary file renamed over it); a coordinate
    that is not a number is null, not NaN (strict JSON)."""

    def finite(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: finite(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [finite(x) for x in v]
        return v

    plain = json.loads(json.dumps(pics, default=_plain))
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(finite(plain), indent=1, allow_nan=False) + "\n")
    os.replace(tmp, path)
