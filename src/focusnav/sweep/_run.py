"""Running a sweep on Dask distributed, writing each episode as soon as it finishes.

The client submits one task per episode not yet in the store, iterates
``distributed.as_completed`` over the futures and writes each record in the client
process the moment it arrives (see :mod:`focusnav.sweep._store`), so an interrupted
sweep loses only the episodes still running. The longest simulated episodes are given the
highest priority, so they run first. Episodes run inside :func:`execute_episode`,
which turns any exception of the episode function into an ``"error"`` record with its
traceback; a worker that dies (segfault, out of memory) is recorded the same way.
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import multiprocessing
import os
import signal
import socket
import sys
import threading
import time
import traceback as tb
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import CancelledError
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from focusnav._util import ConfigError, FocusnavError, InputError, did_you_mean
from focusnav.sweep._spec import DEFAULT_EPISODE_FN, Episode, SweepSpec
from focusnav.sweep._store import RESULTS_NAME, ResultStore, check_out_dir, record_for, require

__all__ = [
    "EpisodeFn",
    "SweepSummary",
    "check_simulator_inputs",
    "cluster",
    "dask_setup",
    "execute_episode",
    "resolve_episode_fn",
    "run_sweep",
]

#: An episode function: ``episode_fn(episode) -> metrics dict``.
EpisodeFn = Callable[[Episode], Mapping[str, Any]]


@dataclass(frozen=True)
class SweepSummary:
    """What a call to :func:`run_sweep` did.

    Attributes
    ----------
    total : int
        Episodes in the sweep.
    skipped : int
        Episodes already in the store (not run again).
    ran : int
        Episodes run by this call (``ok + failed``).
    ok, failed : int
        Of those run, how many succeeded / failed.
    wall_time_s : float, s
        Wall time of this call, cluster start-up included.
    out : Path
        The sweep's output directory.
    """

    total: int
    skipped: int
    ran: int
    ok: int
    failed: int
    wall_time_s: float
    out: Path

    def as_dict(self) -> dict[str, Any]:
        return {
            "total": self.total,
            "skipped": self.skipped,
            "ran": self.ran,
            "ok": self.ok,
            "failed": self.failed,
            "wall_time_s": self.wall_time_s,
            "out": str(self.out),
        }


def resolve_episode_fn(name: str) -> EpisodeFn:
    """Import ``module:function`` and return the function.

    Raises
    ------
    ConfigError
        Malformed name, missing module or missing function.
    """
    mod_name, sep, fn_name = name.partition(":")
    if not sep or not mod_name or not fn_name:
        raise ConfigError(f"episode function: expected 'module:function', got {name!r}")
    try:
        mod = importlib.import_module(mod_name)
    except ImportError as exc:
        raise ConfigError(
            f"episode function {name!r}: cannot import {mod_name!r} ({exc})"
        ) from None
    fn = getattr(mod, fn_name, None)
    if not callable(fn):
        names = [k for k, v in vars(mod).items() if callable(v) and not k.startswith("_")]
        raise ConfigError(
            f"episode function {name!r}: {mod_name!r} has no function {fn_name!r}"
            f"{did_you_mean(fn_name, names)}"
        )
    return fn


def execute_episode(episode: Episode, label: str = "") -> dict[str, Any]:
    """Run one episode and return its record; never raises for the episode's own errors.

    This is the task each Dask worker runs. The episode function is looked up by name in
    the worker (``episode.fn``), so only the small :class:`Episode` travels.
    """
    t0 = time.perf_counter()
    worker = f"{socket.gethostname()}:{os.getpid()}"
    try:
        fn = resolve_episode_fn(episode.fn)
        metrics = fn(episode)
        if not isinstance(metrics, Mapping):
            raise TypeError(
                f"episode function {episode.fn!r} returned {type(metrics).__name__}, "
                f"expected a dict of metrics"
            )
        status, error, trace = "ok", "", ""
    except Exception as exc:
        metrics = {}
        status = "error"
        error = f"{type(exc).__name__}: {exc}"
        trace = tb.format_exc()
    return record_for(
        episode,
        label=label,
        status=status,
        metrics=metrics,
        error=error,
        traceback=trace,
        wall_time_s=time.perf_counter() - t0,
        worker=worker,
        finished_at=datetime.now(UTC).isoformat(timespec="seconds"),
    )


@contextlib.contextmanager
def cluster(workers: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """A Dask ``Client``: on a new ``LocalCluster`` of ``workers`` processes (1 thread each;
    default one per core), or connected to the scheduler at ``scheduler``; closed on exit.
    """
    _refuse_in_spawned_worker()
    _check_workers(workers)
    if scheduler is not None and workers is not None:
        raise ConfigError("give either --workers (a LocalCluster) or --scheduler, not both")
    distributed = require("distributed")
    if scheduler is not None:
        if not isinstance(scheduler, str) or not scheduler.startswith(
            ("tcp://", "tls://", "inproc://", "ucx://", "ws://")
        ):
            raise ConfigError(
                f"--scheduler: expected an address like tcp://HOST:8786, got {scheduler!r}"
            )
        try:
            client = distributed.Client(scheduler, timeout="20s")
        except OSError as exc:
            raise ConfigError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        with client:
            yield client
        return
    dask = require("dask")
    n = workers if workers is not None else (os.cpu_count() or 1)
    # Saturation 1.0: a worker holds exactly the task it runs, none queued behind it, so
    # a worker that dies takes only its own episode down (and an interrupted sweep has
    # no half-assigned backlog).
    # allowed-failures 1: an episode that kills its worker (a segfault in a kernel) is
    # retried once, then recorded as failed, instead of taking down three more workers.
    # Worker environment: distributed's default sets MALLOC_TRIM_THRESHOLD_=65536, which
    # also turns off glibc's adaptive mmap threshold, so every frame-sized array is a fresh
    # mmap and page-faults again: a third of an episode's CPU time went to the kernel
    # (measured: 8 s of empty-floor, 12.8 s system time with it, 1.8 s without). Keep the
    # thread caps (one core per worker), drop the malloc override.
    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", default={}) or {})
    environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    # Ctrl-C goes to the whole process group: the workers must not take it (each would
    # print a KeyboardInterrupt traceback); the client gets it and closes the cluster.
    # Dask's worker preload (`dask_setup` below) ignores it in each worker, also in one
    # the nanny restarts. A Ctrl-C while the cluster starts is held back and reaches the
    # client once the cluster is up (which then closes it): ignoring it there, as before,
    # lost it and the sweep ran on. A worker still importing Dask when it comes (the
    # first second or two of its start) is stopped by it, with a traceback of its own.
    preload = list(dask.config.get("distributed.worker.preload", default=[]) or [])
    if __name__ not in preload:
        preload.append(__name__)
    with contextlib.ExitStack() as stack:
        with (
            dask.config.set(
                {
                    "distributed.scheduler.worker-saturation": 1.0,
                    "distributed.scheduler.allowed-failures": 1,
                    "distributed.nanny.pre-spawn-environ": environ,
                    "distributed.worker.preload": preload,
                }
            ),
            _sigint_held(),
        ):
            cluster = stack.enter_context(_local_cluster(distributed, n))
            client = stack.enter_context(distributed.Client(cluster))
        yield client


def _local_cluster(distributed: Any, n: int) -> Any:
    """A new ``LocalCluster`` of ``n`` one-thread worker processes (the sweep's settings)."""
    try:
        cluster = distributed.LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            # ":0", not None: with None the scheduler still binds its HTTP routes to 8787
            # and warns (an error under our warning filters) when another cluster holds it.
            dashboard_address=":0",
            # CRITICAL: a worker that dies, or cannot start, is reported by the sweep
            # (its episode's error column, the summary) and by the error below; Dask's
            # own ERROR lines beside that only repeated it as log lines and tracebacks.
            silence_logs=logging.CRITICAL,
            memory_limit=0,  # episodes are CPU-bound; no spilling or memory-based pausing
        )
    except RuntimeError as exc:  # distributed: "Nanny failed to start."
        raise FocusnavError(
            f"could not start the sweep's {n} Dask worker process(es) ({exc}); {_MAIN_GUARD_HINT}"
        ) from None
    return cluster


_MAIN_GUARD_HINT = (
    "a script that runs a sweep on a LocalCluster must do so under "
    "`if __name__ == '__main__':` (each worker process starts by importing the script)"
)


def _refuse_in_spawned_worker() -> None:
    """Stop a worker process that is importing a script which starts a sweep at import.

    Dask starts its workers with multiprocessing's *spawn*, which first imports the
    parent's ``__main__`` script. A script that calls :func:`run_sweep` at module level
    would, in each worker, run the sweep again (its store checks included) and then fail
    deep in multiprocessing. Exit that worker quietly instead; the parent then reports the
    cause once, with the hint (:func:`cluster`).
    """
    if getattr(multiprocessing.current_process(), "_inheriting", False):
        raise SystemExit(1)  # quietly: the parent reports it once, with the hint


def dask_setup(worker: Any) -> None:
    """Dask worker preload hook (``distributed.worker.preload``): ignore SIGINT in the
    worker process, so that Ctrl-C on the terminal stops only the client."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def _sigint_held() -> Iterator[None]:
    """Hold a Ctrl-C back while the block runs, and deliver it when the block ends.

    A handler of its own records a SIGINT that arrives meanwhile; at the end the previous
    handler is restored and the SIGINT raised again, so the previous handler (Python's
    ``KeyboardInterrupt``) gets it then instead of it being lost, and replaces an error
    the block raised because of it (a worker process killed by it while starting).
    A no-op off the main thread, where Python cannot set signal handlers, and where SIGINT
    is ignored (a background job: nothing to hold, and the workers inherit the ignore).
    """
    if (
        threading.current_thread() is not threading.main_thread()
        or signal.getsignal(signal.SIGINT) is signal.SIG_IGN  # a background job: keep it so
    ):  # (ignored, the workers started in the block inherit the ignore, as before)
        yield
        return
    arrived: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: arrived.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if arrived:
            signal.raise_signal(signal.SIGINT)


def progress_bar(total: int, *, desc: str, unit: str, enabled: bool) -> Any:
    """The sweeps' tqdm bar on stderr (none when not ``enabled`` or nothing to do)."""
    from tqdm.auto import tqdm

    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        disable=not enabled or not total,
        file=sys.stderr,
        dynamic_ncols=True,
    )


def _result(client: Any, fut: Any, *, poll_s: float = 5.0, grace_s: float = 120.0) -> Any:
    """``fut.result()``, but raise instead of waiting forever once the cluster has had no
    worker for ``grace_s`` seconds (every nanny gave up restarting its worker)."""
    lost_since: float | None = None
    while True:
        try:
            return fut.result(timeout=poll_s)
        except TimeoutError:
            if client.scheduler_info(n_workers=-1).get("workers"):
                lost_since = None
                continue
            now = time.monotonic()
            lost_since = now if lost_since is None else lost_since
            if now - lost_since > grace_s:
                raise FocusnavError(
                    "sweep: the Dask cluster has no workers left; finished episodes are "
                    "saved, run the same sweep again to resume"
                ) from None


def check_simulator_inputs(spec: SweepSpec) -> None:
    """Build each scenario of a simulator sweep with each combination of parameter values,
    once, before any episode runs, as the simulator would (scenario: rig, robot, sensor,
    world; then the fault injector, the renderer's sensor model and the pipeline with its
    safety monitor): a misspelt scenario or key, or a bad value (or a bad pair of values),
    is then one clear error, with its did-you-mean, instead of a failed episode per
    combination. Only for the default episode function (others read their parameters their
    own way).

    Raises
    ------
    ConfigError
        Naming the scenario, the parameters and the values.
    """
    if spec.fn != DEFAULT_EPISODE_FN:
        return
    import itertools

    import numpy as np

    from focusnav.sim import run as simrun
    from focusnav.sim.scenarios import load_scenario
    from focusnav.sweep.episodes import override_value

    names = [k for k, _ in spec.params]
    for scenario in spec.scenarios:
        for combo in itertools.product(*[values for _, values in spec.params]):
            overrides = {k: override_value(v) for k, v in zip(names, combo, strict=True)}
            try:
                scen = load_scenario(scenario, overrides=overrides, what="sweep parameter")
                # what simulate() builds before its first cycle (the simulator's own checks)
                simrun._build_faults(scen, None, np.random.default_rng(0))
                simrun._build_renderer(scen)
                simrun._build_pipeline(scen, None)
            except FocusnavError as exc:
                sets = "".join(f", {k}={v!r}" for k, v in zip(names, combo, strict=True))
                raise ConfigError(f"sweep: scenario {scenario!r}{sets}: {exc}") from None


#: A local cluster takes at most this many worker processes per core: each episode is
#: CPU-bound on one thread, so more only share the cores (and 1000 on two cores hung).
MAX_WORKERS_PER_CORE = 4


def _check_workers(workers: int | None) -> None:
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise ConfigError(f"--workers: expected an integer >= 1, got {workers!r}")
    cores = os.cpu_count() or 1
    if workers is not None and workers > MAX_WORKERS_PER_CORE * cores:
        raise ConfigError(
            f"--workers: {workers} worker processes on this machine's {cores} core(s); a local "
            f"cluster takes at most {MAX_WORKERS_PER_CORE} per core "
            f"({MAX_WORKERS_PER_CORE * cores}); for more, start a Dask cluster and give "
            f"--scheduler"
        )


def _refuse_other_frames(store: ResultStore, keys: set[str]) -> None:
    """Refuse to resume a store whose simulator episodes of this sweep (``keys``) another
    version of the simulator made: the table would mix two simulators' episodes."""
    from focusnav.sim import FRAMES_MODEL

    other = {k: m for k, m in store.frames_models(keys).items() if m != FRAMES_MODEL}
    if not other:
        return
    models = sorted(set(other.values()))
    raise InputError(
        f"{str(store.out)!r}: {len(other)} of this sweep's stored episodes were made by "
        f"another version of the simulator (frames model {', '.join(map(str, models))}; "
        f"today's is {FRAMES_MODEL}: see focusnav.sim.FRAMES_MODEL), and a resume would mix "
        "them with today's. Give a new --out (the stored results stay readable: "
        "load_results, reproduce --report-only)"
    )


def run_sweep(
    specs: SweepSpec | Sequence[SweepSpec],
    *,
    out: str | Path,
    workers: int | None = None,
    scheduler: str | None = None,
    serial: bool = False,
    retry_failed: bool = False,
    progress: bool = True,
    on_record: Callable[[Mapping[str, Any]], None] | None = None,
    client: Any = None,
) -> SweepSummary:
    """Run the episodes of one or more sweeps that are not yet in ``out``'s store.

    Parameters
    ----------
    specs : SweepSpec or sequence of SweepSpec
        The sweep(s); their episodes run on one cluster under one progress bar.
    out : str or Path
        Output directory; results go to ``out/results.parquet/``.
    workers : int, optional
        Worker processes of the ``LocalCluster`` (1 thread each); default: one per core.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://HOST:PORT``) to use instead of a
        ``LocalCluster``; its workers need focusnav installed.
    serial : bool
        Run in this process without Dask (debugging; results are identical).
    retry_failed : bool
        Run episodes stored as ``"error"`` again (by default every stored episode counts
        as done).
    progress : bool
        Show a tqdm progress bar on stderr (episodes done, failures, ETA).
    on_record : callable, optional
        Called in the client with each record after it is written.
    client : distributed.Client, optional
        Use this client (and its cluster) instead of making one; ``workers`` and
        ``scheduler`` must then be ``None``.

    Returns
    -------
    SweepSummary

    Raises
    ------
    ConfigError
        Bad ``workers``/``scheduler``, both given, an episode function that cannot be
        imported, or (for the simulator) a scenario or parameter value it cannot load
        (checked once here, before any episode runs: :func:`check_simulator_inputs`).
    """
    _refuse_in_spawned_worker()
    t0 = time.perf_counter()
    _check_workers(workers)
    if scheduler is not None and workers is not None:
        raise ConfigError("give either --workers (a LocalCluster) or --scheduler, not both")
    if isinstance(specs, SweepSpec):
        spec_list = [specs]
    elif isinstance(specs, str | bytes | Mapping) or not isinstance(specs, Sequence | Iterator):
        raise ConfigError(
            f"run_sweep: specs: expected a SweepSpec or a list of them, got {specs!r}"
        )
    else:
        spec_list = list(specs)
        for i, spec in enumerate(spec_list):
            if not isinstance(spec, SweepSpec):
                raise ConfigError(f"run_sweep: specs[{i}]: expected a SweepSpec, got {spec!r}")
    if not isinstance(out, str | os.PathLike):
        raise ConfigError(f"run_sweep: out: expected a folder path, got {out!r}")
    check_out_dir(out, create=False)
    for spec in spec_list:  # before anything is written
        resolve_episode_fn(spec.fn)
        check_simulator_inputs(spec)
    made = [d for d in (Path(out), Path(out) / RESULTS_NAME) if not d.exists()]
    store = ResultStore(out)
    todo: list[tuple[Episode, str]] = []
    seen: set[str] = set()
    for spec in spec_list:
        for ep in spec.episodes():
            if ep.key not in seen:  # two specs may share episodes
                seen.add(ep.key)
                todo.append((ep, spec.label))
    total = len(todo)
    if retry_failed:
        done = {k for k, s in store.statuses().items() if s == "ok"}
    else:
        done = store.keys()
    # a damaged part file (a full disk, a crash, a hand edit) does not count as done: its
    # episode runs again and the new part replaces it
    for key, why in store.corrupt(seen & store.keys()).items():
        print(
            f"focusnav: warning: {str(store.part_path(key))!r} cannot be read ({why}); "
            "its episode runs again",
            file=sys.stderr,
        )
        done.discard(key)
    _refuse_other_frames(store, {ep.key for ep, _ in todo if ep.fn == DEFAULT_EPISODE_FN} & done)
    todo = [(ep, label) for ep, label in todo if ep.key not in done]
    skipped = total - len(todo)

    counts = {"ok": 0, "failed": 0}
    bar = progress_bar(len(todo), desc="episodes", unit="ep", enabled=progress)

    def _handle(record: Mapping[str, Any]) -> None:
        store.write(record)
        counts["ok" if record["status"] == "ok" else "failed"] += 1
        bar.set_postfix(failed=counts["failed"], refresh=False)
        bar.update(1)
        if on_record is not None:
            on_record(record)

    try:
        if not todo:
            pass
        elif serial:
            for ep, label in todo:
                _handle(execute_episode(ep, label))
        else:
            distributed = require("distributed")
            if client is not None and (workers is not None or scheduler is not None):
                raise ConfigError("run_sweep: give client, or workers/scheduler, not both")
            ctx = (
                contextlib.nullcontext(client)
                if client is not None
                else cluster(workers, scheduler)
            )
            with ctx as client:
                by_key = {}
                futures = []
                # longest simulated duration first (stable), so that no long episode is
                # left to run alone on one worker at the end while the others idle
                for ep, label in sorted(todo, key=lambda t: -t[0].duration_s):
                    fut = client.submit(
                        execute_episode,
                        ep,
                        label,
                        key=f"episode-{ep.key}",
                        pure=False,
                        priority=round(ep.duration_s),
                    )
                    by_key[fut.key] = (ep, label)
                    futures.append(fut)
                for fut in distributed.as_completed(futures):
                    ep, label = by_key[fut.key]
                    try:
                        # Blocks if the result was lost with a dead worker after the
                        # task finished: the scheduler recomputes it (if any worker is
                        # left: _result gives up when the cluster has none).
                        record = _result(client, fut)
                    except CancelledError:
                        raise FocusnavError(
                            "sweep: lost the Dask cluster; finished episodes are saved, "
                            "run the same sweep again to resume"
                        ) from None
                    except Exception as exc:  # the worker died running it: record, go on
                        why = f"{type(exc).__name__}: {exc}"
                        if type(exc).__name__ == "KilledWorker":
                            why = (
                                "KilledWorker: the worker process running this episode died "
                                "(a crash in native code, the out-of-memory killer or a kill "
                                "signal), on each try Dask made; rerun it alone with --serial "
                                f"to see how. Dask: {exc}"
                            )
                        record = record_for(
                            ep,
                            label=label,
                            status="error",
                            metrics=None,
                            error=why,
                            traceback="".join(tb.format_exception(exc)),
                            worker="",
                            finished_at=datetime.now(UTC).isoformat(timespec="seconds"),
                        )
                    fut.release()
                    _handle(record)
    except BaseException:
        # nothing stored (no cluster to connect to, Ctrl-C before the first episode):
        # leave no empty result folder this run made
        if counts["ok"] + counts["failed"] == 0:
            for d in reversed(made):
                with contextlib.suppress(OSError):
                    d.rmdir()  # only if still empty
        raise
    finally:
        bar.close()
    return SweepSummary(
        total=total,
        skipped=skipped,
        ran=counts["ok"] + counts["failed"],
        ok=counts["ok"],
        failed=counts["failed"],
        wall_time_s=time.perf_counter() - t0,
        out=Path(out),
    )
