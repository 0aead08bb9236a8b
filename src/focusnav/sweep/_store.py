"""The result store: one Parquet part file per finished episode, written atomically.

Layout: ``DIR/results.parquet/`` is a Parquet *dataset directory* holding one file
``part-<key>.parquet`` per episode (``<key>`` = :func:`~focusnav.sweep.episode_key`).
Each part is written to a hidden temporary name (``.tmp-...``, which Parquet readers
ignore), flushed with ``fsync``, then renamed into place and the directory entry synced,
so a part file either exists complete or not at all: a sweep killed with ``kill -9`` at
any instant loses at most the episodes that were still running, and never leaves a
truncated row. A rerun lists the part names to know which keys are done; writing the
same key again replaces its part, so there are never duplicates.

Columns of a part (one row):

- ``key``, ``fn``, ``label``, ``scenario``, ``seed``, ``duration_s``, ``params_json``;
- ``frames_model`` (episodes of the simulator's episode function): the
  :data:`focusnav.sim.FRAMES_MODEL` of the simulator that ran it (missing in parts written
  before it was recorded: model 1);
- ``param.<name>`` for each parameter (tuples stored as JSON text);
- ``status`` (``"ok"`` or ``"error"``), ``error``, ``traceback`` (text, empty when ok);
- ``wall_time_s``, ``worker``, ``finished_at`` (UTC ISO 8601);
- each scalar metric under its own name; ``metrics_json`` holds the whole metrics
  dict (including lists and nested values) as JSON.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from focusnav._util import FocusnavError, InputError, check_out_dir
from focusnav.sim import FRAMES_MODEL, stored_frames_model
from focusnav.sweep._spec import DEFAULT_EPISODE_FN, Episode

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

__all__ = ["RESULTS_NAME", "ResultStore", "check_out_dir", "load_results", "require"]

RESULTS_NAME = "results.parquet"
_PART_RE = re.compile(r"^part-([0-9a-f]{16})\.parquet$")
_RESERVED = {
    "key",
    "fn",
    "label",
    "scenario",
    "seed",
    "duration_s",
    "params_json",
    "status",
    "error",
    "traceback",
    "wall_time_s",
    "worker",
    "finished_at",
    "metrics_json",
    "scenario_sha256",
    "frames_model",
}


def require(module: str) -> Any:
    """Import an optional dependency of the sweep extra, or say what to install."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise FocusnavError(
            f"focusnav sweeps need the optional package {module.split('.')[0]!r} "
            f'({exc}); install it with: pip install "focusnav[sweep]"'
        ) from None


class CorruptPartError(InputError):
    """A part file of a result store cannot be read (truncated or not Parquet)."""


def _corrupt_message(bad: Mapping[Path, str]) -> str:
    first = "; ".join(f"{str(f)!r} ({why})" for f, why in list(bad.items())[:3])
    more = f" and {len(bad) - 3} more" if len(bad) > 3 else ""
    return (
        f"result store: {len(bad)} part file(s) cannot be read (corrupt or truncated): "
        f"{first}{more}; run the same sweep again to re-run those episodes (the rerun "
        "replaces the file), or delete the file(s)"
    )


def _read_part(pq: Any, path: Path, columns: list[str] | None = None) -> Any:
    """One part file as a pyarrow Table, or :class:`CorruptPartError` naming it."""
    try:
        return pq.read_table(path, columns=columns)
    except Exception as exc:  # pyarrow.ArrowInvalid, an unreadable file, ...
        raise CorruptPartError(_corrupt_message({path: f"{type(exc).__name__}: {exc}"})) from None


def _json_default(o: Any) -> Any:
    # numpy scalars and arrays, and anything else with .tolist() / .item().
    if hasattr(o, "tolist"):
        return o.tolist()
    if hasattr(o, "item"):
        return o.item()
    if isinstance(o, set | frozenset):
        return sorted(o)
    return str(o)


def _to_json(value: Any) -> str:
    return json.dumps(value, default=_json_default, allow_nan=True, sort_keys=True)


def _scalar(value: Any) -> bool | int | float | str | None:
    """A metric value as a Parquet scalar, or ``None`` when it is not a scalar."""
    if hasattr(value, "item") and getattr(value, "ndim", 1) == 0:
        value = value.item()
    if isinstance(value, bool | int | float | str):
        return value
    return None


def record_for(
    episode: Episode,
    *,
    label: str,
    status: str,
    metrics: Mapping[str, Any] | None,
    error: str = "",
    traceback: str = "",
    wall_time_s: float = math.nan,
    worker: str = "",
    finished_at: str = "",
) -> dict[str, Any]:
    """The flat record of one finished episode (what a part file holds)."""
    rec: dict[str, Any] = {
        "key": episode.key,
        "fn": episode.fn,
        "label": label,
        "scenario": episode.scenario,
        "seed": int(episode.seed),
        "duration_s": float(episode.duration_s),
        "params_json": _to_json(episode.overrides),
    }
    if episode.fn == DEFAULT_EPISODE_FN:  # a simulator episode: which simulator made it
        rec["frames_model"] = FRAMES_MODEL
    if episode.scenario_sha256:  # a scenario file: which content ran
        rec["scenario_sha256"] = episode.scenario_sha256
    for name, value in episode.params:
        rec[f"param.{name}"] = _to_json(list(value)) if isinstance(value, tuple) else value
    rec.update(
        status=status,
        error=error,
        traceback=traceback,
        wall_time_s=float(wall_time_s),
        worker=worker,
        finished_at=finished_at,
        metrics_json=_to_json(dict(metrics or {})),
    )
    for name, value in (metrics or {}).items():
        if name in _RESERVED or name.startswith("param."):
            continue  # the metrics' own scenario/seed repeat ours; kept in metrics_json
        v = _scalar(value)
        if v is not None:
            rec[name] = v
    return rec


class ResultStore:
    """Append-safe store of episode records under ``out/results.parquet/``.

    Parameters
    ----------
    out : str or Path
        The sweep's output directory (created if missing).
    """

    def __init__(self, out: str | Path) -> None:
        if not isinstance(out, str | os.PathLike):
            raise InputError(f"ResultStore: expected the sweep's folder, got {out!r}")
        self.out = check_out_dir(out)
        self.path = self.out / RESULTS_NAME
        if self.path.exists() and not self.path.is_dir():
            raise InputError(
                f"result store {str(self.path)!r}: exists but is not a dataset directory "
                f"(this version writes one part file per episode under it)"
            )
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(
                f"result store {str(self.path)!r}: cannot create it ({exc.strerror or exc})"
            ) from None

    def part_path(self, key: str) -> Path:
        return self.path / f"part-{key}.parquet"

    def keys(self) -> set[str]:
        """Keys of every episode with a complete part file."""
        return {m.group(1) for p in self.path.iterdir() if (m := _PART_RE.match(p.name))}

    def statuses(self) -> dict[str, str]:
        """Key -> status (``"ok"`` / ``"error"``) of every stored episode; a part file that
        cannot be read (see :meth:`corrupt`) is left out, as if not stored."""
        pq = require("pyarrow.parquet")
        out = {}
        for key in self.keys():
            try:
                t = _read_part(pq, self.part_path(key), ["status"])
            except CorruptPartError:
                continue
            out[key] = str(t.column("status")[0].as_py())
        return out

    def frames_models(self, keys: set[str] | None = None) -> dict[str, int]:
        """Key -> :data:`focusnav.sim.FRAMES_MODEL` of the simulator that made each stored
        episode of the simulator's episode function (of ``keys``, default all; 1 for a
        part written before the models were recorded, or with none); episodes of other
        functions and unreadable parts are left out."""
        pq = require("pyarrow.parquet")
        out = {}
        for key in sorted(self.keys() if keys is None else self.keys() & keys):
            path = self.part_path(key)
            try:
                names = pq.read_schema(path).names
                cols = ["fn", *(["frames_model"] if "frames_model" in names else [])]
                row = _read_part(pq, path, cols).to_pylist()[0]
            except Exception:  # unreadable: corrupt() reports it
                continue
            if row.get("fn") != DEFAULT_EPISODE_FN:
                continue
            out[key] = stored_frames_model(row.get("frames_model"))
        return out

    def corrupt(self, keys: set[str] | None = None) -> dict[str, str]:
        """Key -> why, for each part file (of ``keys``, default all) that cannot be read:
        truncated by a full disk, a crash of the file system or a hand edit."""
        pq = require("pyarrow.parquet")
        out = {}
        for key in sorted(self.keys() if keys is None else self.keys() & keys):
            try:
                pq.read_metadata(self.part_path(key))
            except Exception as exc:  # pyarrow.ArrowInvalid, an unreadable file, ...
                out[key] = f"{type(exc).__name__}: {exc}"
        return out

    def write(self, record: Mapping[str, Any]) -> Path:
        """Write one record as its own part file, atomically and durably.

        Returns
        -------
        path : Path
            The part file written.
        """
        pa = require("pyarrow")
        pq = require("pyarrow.parquet")
        if not isinstance(record, Mapping) or "key" not in record:
            raise InputError(
                "ResultStore.write: expected a record (a mapping with the episode's 'key', as "
                f"focusnav.sweep.record_for makes), got {record!r}"
            )
        key = str(record["key"])
        if not re.fullmatch(r"[0-9a-f]{16}", key):
            raise InputError(f"ResultStore.write: bad episode key {key!r}")
        columns = {}
        for name, value in record.items():
            if value is None:
                columns[name] = pa.array([None], type=pa.string())
                continue
            try:
                columns[name] = pa.array([value])
            except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError) as exc:
                raise InputError(
                    f"ResultStore.write: column {name!r}: cannot store {value!r} ({exc})"
                ) from None
        table = pa.table(columns)
        final = self.part_path(key)
        tmp = self.path / f".tmp-{key}-{os.getpid()}.parquet"
        with open(tmp, "wb") as fh:
            pq.write_table(table, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, final)
        _fsync_dir(self.path)
        return final

    def load(self) -> pd.DataFrame:
        """All records as a DataFrame, one row per episode, sorted by label, scenario,
        seed and parameters."""
        return load_results(self.out)


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def load_results(out: str | Path, *, keys: set[str] | None = None) -> pd.DataFrame:
    """Read a sweep's results: one row per finished episode (ok or error).

    Parameters
    ----------
    out : str or Path
        The sweep's output directory, or its ``results.parquet`` directory.
    keys : set of str, optional
        Read only these episodes (those stored); default: all.

    Returns
    -------
    df : pandas.DataFrame
        Columns as described in :mod:`focusnav.sweep._store`; metrics missing from an
        episode (e.g. a failed one) are NaN.

    Raises
    ------
    InputError
        No result store at ``out``, or a part file that cannot be read (named, with what
        to do: rerun the sweep, which replaces it, or delete it).
    """
    if isinstance(keys, str):
        keys = {keys}  # one key, not its letters
    if keys is not None and not isinstance(keys, Iterable):
        raise InputError(f"load_results: keys: expected a set of episode keys, got {keys!r}")
    if not isinstance(out, str | os.PathLike):
        raise InputError(f"load_results: expected the sweep's folder, got {out!r}")
    pd = require("pandas")
    pq = require("pyarrow.parquet")
    p = Path(out)
    if p.name != RESULTS_NAME:
        p = p / RESULTS_NAME
    if not p.is_dir():
        raise InputError(f"load_results: no result store at {str(p)!r}")
    frames = []
    bad: dict[Path, str] = {}
    for f in sorted(p.iterdir()):
        m = _PART_RE.match(f.name)
        if m and (keys is None or m.group(1) in keys):
            try:
                frames.append(pq.read_table(f).to_pandas())
            except Exception as exc:  # pyarrow.ArrowInvalid, an unreadable file, ...
                bad[f] = f"{type(exc).__name__}: {exc}"
    if bad:
        raise CorruptPartError(_corrupt_message(bad))
    if not frames:
        return pd.DataFrame(columns=sorted(_RESERVED))
    df = pd.concat(frames, ignore_index=True, sort=False)
    order = [c for c in ("label", "scenario", "seed", "params_json") if c in df.columns]
    return df.sort_values(order, kind="stable").reset_index(drop=True)
