"""Sweep specifications: scenarios x seeds x parameter values, and the episode key.

A sweep is the cartesian product of scenario names, seeds and, for every swept parameter,
a list of values. Each element of the product is an :class:`Episode`; its key is a hash of
everything that determines its result (episode function, scenario, seed, duration and
parameter values), so a rerun of the same sweep recognises what is already done.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
import tomllib
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from focusnav._util import ConfigError, InputError, did_you_mean

__all__ = [
    "DEFAULT_EPISODE_FN",
    "Episode",
    "ParamValue",
    "SweepSpec",
    "episode_key",
    "load_sweep_file",
    "parse_param_values",
    "parse_seeds",
    "parse_set",
    "scenario_digest",
]

#: Scalar or tuple value of one swept parameter (what ``--set key=value`` can carry).
ParamValue = bool | int | float | str | tuple[bool | int | float | str, ...]

#: ``module:function`` of the episode function a sweep runs unless told otherwise.
DEFAULT_EPISODE_FN = "focusnav.sweep.episodes:simulate_episode"

# dotted names, segments may be indexed: rig.height_m, world.floors[0].material
_KEY_RE = re.compile(r"^[A-Za-z_]\w*(\[\d+\])?(\.[A-Za-z_]\w*(\[\d+\])?)*$")
_FN_RE = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")


@dataclass(frozen=True)
class Episode:
    """One episode of a sweep: what the episode function receives.

    Parameters
    ----------
    scenario : str
        Scenario name (e.g. ``"lecture-room"``).
    seed : int
        Seed of the episode (>= 0); the simulator is deterministic per seed.
    duration_s : float, s
        Simulated duration.
    params : tuple of (str, value)
        Parameter overrides, sorted by name (e.g. ``(("rig.height_m", 0.7),)``).
    fn : str
        ``module:function`` of the episode function.
    scenario_sha256 : str
        For a scenario given as a file, the SHA-256 of its bytes (see
        :func:`scenario_digest`); the key hashes it instead of the path, so editing the
        file makes new episodes and another spelling of the same path does not. Empty for a
        shipped scenario name.
    """

    scenario: str
    seed: int
    duration_s: float
    params: tuple[tuple[str, ParamValue], ...] = ()
    fn: str = DEFAULT_EPISODE_FN
    scenario_sha256: str = ""

    @property
    def overrides(self) -> dict[str, ParamValue]:
        """The parameter overrides as a dict (name -> value)."""
        return dict(self.params)

    @property
    def key(self) -> str:
        """Stable 16-hex-digit key of the episode (see :func:`episode_key`)."""
        return episode_key(self)

    def describe(self) -> str:
        """Human-readable one-liner, e.g. ``lecture-room seed=3 rig.height_m=0.7``."""
        sets = " ".join(f"{k}={_fmt(v)}" for k, v in self.params)
        return f"{self.scenario} seed={self.seed}" + (f" {sets}" if sets else "")


def _fmt(v: ParamValue) -> str:
    if isinstance(v, tuple):
        return "[" + ",".join(_fmt(x) for x in v) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


def _canonical(v: ParamValue) -> Any:
    # ints and floats that are equal hash the same (0.7 vs 0.70 vs 7e-1; 1 vs 1.0) so that
    # spelling a value differently does not redo an episode.
    if isinstance(v, tuple):
        return [_canonical(x) for x in v]
    if isinstance(v, bool) or isinstance(v, str):
        return v
    f = float(v)
    return int(f) if f.is_integer() else repr(f)


def scenario_digest(scenario: str) -> str:
    """SHA-256 (hex) of a scenario file's bytes; ``""`` for a shipped scenario's name.

    A scenario is a file when it names one, as for the simulator (``focusnav.sim``'s
    ``load_scenario`` reads an existing path or anything ending in ``.toml`` as a file).

    Raises
    ------
    InputError
        The file exists but cannot be read.
    """
    p = Path(scenario)
    if not (p.suffix == ".toml" or p.exists()) or not p.is_file():
        return ""  # a shipped name, or a missing file the input check reports
    try:
        return hashlib.sha256(p.read_bytes()).hexdigest()
    except OSError as exc:
        raise InputError(f"scenario file {scenario!r}: cannot read it ({exc})") from None


def episode_key(episode: Episode) -> str:
    """Key of an episode: a hash of function, scenario, seed, duration and parameters.

    Parameters
    ----------
    episode : Episode

    Returns
    -------
    key : str
        16 lowercase hex digits; equal for episodes that must give equal results.
    """
    # a shipped scenario is hashed by name (the keys of stored results stay valid); a file
    # by its content, not by the spelling of its path
    scenario: Any = episode.scenario
    if episode.scenario_sha256:
        scenario = {"file_sha256": episode.scenario_sha256}
    payload = {
        "fn": episode.fn,
        "scenario": scenario,
        "seed": int(episode.seed),
        "duration_s": _canonical(episode.duration_s),
        "params": [[k, _canonical(v)] for k, v in sorted(episode.params)],
    }
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class SweepSpec:
    """A sweep: the cartesian product scenario x seed x parameter values.

    Parameters
    ----------
    scenarios : sequence of str
        Scenario names (at least one, no repeats).
    seeds : sequence of int
        Seeds (>= 0, at least one, no repeats).
    duration_s : float, s
        Simulated duration of every episode (> 0).
    params : mapping of str to sequence of values
        For each swept parameter (dotted name, e.g. ``"rig.height_m"``), its values.
        Parameters with one value are plain overrides.
    fn : str
        ``module:function`` of the episode function (default: the simulator).
    label : str
        Free-form label stored with each episode (``reproduce`` names the experiment).
    """

    scenarios: tuple[str, ...]
    seeds: tuple[int, ...]
    duration_s: float
    params: tuple[tuple[str, tuple[ParamValue, ...]], ...] = ()
    fn: str = DEFAULT_EPISODE_FN
    label: str = ""
    scenario_sha256: tuple[str, ...] = ()

    def __init__(
        self,
        scenarios: Sequence[str],
        seeds: Iterable[int],
        duration_s: float,
        params: Mapping[str, Sequence[ParamValue]] | None = None,
        *,
        fn: str = DEFAULT_EPISODE_FN,
        label: str = "",
    ) -> None:
        if isinstance(scenarios, str):
            scenarios = [s for s in scenarios.split(",") if s]
        if not isinstance(scenarios, Iterable) or isinstance(scenarios, bytes | Mapping):
            raise ConfigError(
                f"sweep scenarios: expected a list of scenario names, got {scenarios!r}"
            )
        scen = tuple(str(s).strip() for s in scenarios)
        if not scen or any(not s for s in scen):
            raise ConfigError(f"sweep scenarios: expected one or more names, got {scenarios!r}")
        if len(set(scen)) != len(scen):
            raise ConfigError(f"sweep scenarios: expected no repeats, got {list(scen)!r}")
        if isinstance(seeds, str):
            seeds = parse_seeds(seeds)  # "0-3", as on the command line
        if not isinstance(seeds, Iterable) or isinstance(seeds, bytes | Mapping):
            raise ConfigError(
                f"sweep seeds: expected a sequence of integers >= 0 such as range(4) or "
                f"'0-3', got {seeds!r}"
            )
        seed_list = []
        for s in seeds:
            if isinstance(s, np.integer):
                s = int(s)
            if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s <= MAX_SEED:
                raise ConfigError(f"sweep seeds: expected integers from 0 to 2**63 - 1, got {s!r}")
            seed_list.append(int(s))
            if len(seed_list) > MAX_SEEDS:
                raise ConfigError(
                    f"sweep seeds: more than {MAX_SEEDS:,}; a sweep takes at most that"
                )
        if not seed_list:
            raise ConfigError("sweep seeds: expected at least one seed, got none")
        if len(set(seed_list)) != len(seed_list):
            raise ConfigError(f"sweep seeds: expected no repeats, got {seed_list!r}")
        if isinstance(duration_s, bool | str | bytes):  # float() would take True and "60"
            raise ConfigError(f"sweep duration_s: expected seconds > 0, got {duration_s!r}")
        try:
            dur = float(duration_s)
        except (TypeError, ValueError):
            raise ConfigError(
                f"sweep duration_s: expected seconds > 0, got {duration_s!r}"
            ) from None
        if not math.isfinite(dur) or dur <= 0:
            raise ConfigError(f"sweep duration_s: expected seconds > 0, got {duration_s!r}")
        from focusnav.sim.scenarios import check_duration

        check_duration(dur, "sweep duration_s")  # the simulator's limit per episode
        if params is not None and not isinstance(params, Mapping):
            raise ConfigError(
                f"sweep params: expected a mapping of parameter names to values, such as "
                f"{{'rig.height_m': [0.7, 0.82]}}, got {params!r}"
            )
        if not isinstance(fn, str):
            raise ConfigError(f"sweep fn: expected 'module:function', got {fn!r}")
        plist: list[tuple[str, tuple[ParamValue, ...]]] = []
        for name, values in sorted((params or {}).items(), key=lambda kv: str(kv[0])):
            if not isinstance(name, str) or not _KEY_RE.match(name):
                raise ConfigError(
                    f"sweep parameter name: expected a dotted name like 'rig.height_m', "
                    f"got {name!r}"
                )
            if name == "duration_s":
                # the episode function is given the sweep's duration; a scenario's own
                # duration_s would be stored as a parameter and change nothing
                raise ConfigError(
                    "sweep parameter 'duration_s': the episode length is the sweep's "
                    "duration; use --duration (duration_s at the top of a sweep file), "
                    "not --set / [set]"
                )
            one = isinstance(values, str | bytes | Mapping) or not isinstance(values, Iterable)
            given: Iterable[Any] = (values,) if one else values  # one value: a plain override
            vals = tuple(_check_value(name, v) for v in given)
            if not vals:
                raise ConfigError(f"sweep parameter {name!r}: expected at least one value")
            if len({json.dumps(_canonical(v)) for v in vals}) != len(vals):
                raise ConfigError(f"sweep parameter {name!r}: repeated values {list(vals)!r}")
            plist.append((name, vals))
        # one field, one parameter: rig.focus and rig.focus_m are the same episodes
        from focusnav.sim.scenarios import canonical_key

        named: dict[str, str] = {}
        for i, (name, vals) in enumerate(plist):
            full = canonical_key(name)
            if full in named:
                raise ConfigError(
                    f"sweep parameters {named[full]!r} and {name!r} are the same field "
                    f"({full!r}); give it once"
                )
            named[full] = name
            plist[i] = (full, vals)
        plist.sort(key=lambda kv: kv[0])
        if not _FN_RE.match(fn):
            raise ConfigError(f"sweep episode function: expected 'module:function', got {fn!r}")
        object.__setattr__(self, "scenarios", scen)
        object.__setattr__(self, "seeds", tuple(seed_list))
        object.__setattr__(self, "duration_s", dur)
        object.__setattr__(self, "params", tuple(plist))
        object.__setattr__(self, "fn", fn)
        object.__setattr__(self, "label", str(label))
        object.__setattr__(self, "scenario_sha256", tuple(scenario_digest(s) for s in scen))

    def __len__(self) -> int:
        n = len(self.scenarios) * len(self.seeds)
        for _, vals in self.params:
            n *= len(vals)
        return n

    def episodes(self) -> Iterator[Episode]:
        """The episodes of the product, scenario-major, then seed, then parameters."""
        names = [k for k, _ in self.params]
        combos = list(itertools.product(*[vals for _, vals in self.params]))
        for scenario, digest in zip(self.scenarios, self.scenario_sha256, strict=True):
            for seed in self.seeds:
                for combo in combos:
                    yield Episode(
                        scenario=scenario,
                        seed=seed,
                        duration_s=self.duration_s,
                        params=tuple(zip(names, combo, strict=True)),
                        fn=self.fn,
                        scenario_sha256=digest,
                    )


def _check_value(name: str, v: Any) -> ParamValue:
    if isinstance(v, list | tuple):
        return tuple(_check_scalar(name, x) for x in v)
    return _check_scalar(name, v)


def _check_scalar(name: str, v: Any) -> bool | int | float | str:
    if isinstance(v, np.generic) and not isinstance(v, np.str_ | np.bytes_):
        v = v.item()  # NumPy numbers and booleans as Python ones
    if isinstance(v, bool | int | str):
        return v
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ConfigError(f"sweep parameter {name!r}: expected a finite value, got {v!r}")
        return v
    raise ConfigError(f"sweep parameter {name!r}: expected numbers, booleans or strings, got {v!r}")


#: Largest seed a sweep takes: its store keeps seeds as 64-bit integers.
MAX_SEED = 2**63 - 1
#: Most seeds a sweep takes (a sweep of a million episodes is beyond any machine's week;
#: a range with a typo in it should fail at once, not fill the memory).
MAX_SEEDS = 1_000_000


# ------------------------------------------------------------------ parsing
def parse_seeds(text: str | int | Sequence[int]) -> list[int]:
    """Parse seeds: ``"0-9"`` (inclusive), ``"0,3,5-7"``, an int, or a list of ints.

    Examples
    --------
    >>> parse_seeds("0-2,7")
    [0, 1, 2, 7]
    """
    if isinstance(text, bool):
        raise ConfigError(f"seeds: expected e.g. '0-9' or '0,3,5-7', got {text!r}")
    if isinstance(text, int):
        return [text]
    if not isinstance(text, str):
        if not isinstance(text, Iterable) or isinstance(text, bytes | Mapping):
            raise ConfigError(f"seeds: expected e.g. '0-9' or '0,3,5-7', got {text!r}")
        return list(text)  # SweepSpec checks each one
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)(?:\s*-\s*(\d+))?", part)
        if not m:
            raise ConfigError(f"seeds: expected e.g. '0-9' or '0,3,5-7', got {text!r}")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) is not None else lo
        if hi < lo:
            raise ConfigError(f"seeds: range {part!r} ends before it starts (in {text!r})")
        if hi > MAX_SEED:
            raise ConfigError(f"seeds: expected seeds up to 2**63 - 1, got {hi} (in {text!r})")
        if len(out) + (hi - lo + 1) > MAX_SEEDS:
            raise ConfigError(
                f"seeds: {text!r} gives more than {MAX_SEEDS:,} seeds; a sweep takes at most that"
            )
        out.extend(range(lo, hi + 1))
    return out


def _parse_scalar(text: str) -> bool | int | float | str:
    t = text.strip()
    if t.lower() in ("true", "false"):
        return t.lower() == "true"
    try:
        return int(t)
    except ValueError:
        pass
    try:
        f = float(t)
    except ValueError:
        return t
    if not math.isfinite(f):
        raise ConfigError(f"--set: expected a finite number, got {text!r}")
    return f


def parse_param_values(text: str) -> list[ParamValue]:
    """Parse ``v1,v2,...`` where a value is a number, ``true``/``false``, a word, or a
    bracketed tuple ``[0.4,1,2]``.

    Examples
    --------
    >>> parse_param_values("0.7,0.82")
    [0.7, 0.82]
    >>> parse_param_values("[0.4,1,2],[0.5,1,2]")
    [(0.4, 1, 2), (0.5, 1, 2)]
    """
    items: list[str] = []
    depth = 0
    cur: list[str] = []
    for ch in text:
        if ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
            if depth < 0:
                raise ConfigError(f"--set: unbalanced ']' in {text!r}")
        if ch == "," and depth == 0:
            items.append("".join(cur))
            cur = []
        else:
            cur.append(ch)
    if depth != 0:
        raise ConfigError(f"--set: unbalanced '[' in {text!r}")
    items.append("".join(cur))
    out: list[ParamValue] = []
    for item in items:
        s = item.strip()
        if not s:
            raise ConfigError(f"--set: empty value in {text!r}")
        if s.startswith("[") and s.endswith("]"):
            inner = [x for x in s[1:-1].split(",") if x.strip()]
            out.append(tuple(_parse_scalar(x) for x in inner))
        else:
            out.append(_parse_scalar(s))
    return out


def parse_set(items: Iterable[str]) -> dict[str, list[ParamValue]]:
    """Parse ``--set key=v1,v2`` arguments into ``{key: [v1, v2]}``.

    Raises
    ------
    ConfigError
        Missing ``=``, a bad name, or a parameter given twice.
    """
    out: dict[str, list[ParamValue]] = {}
    for item in items:
        key, eq, values = item.partition("=")
        key = key.strip()
        if not eq or not key:
            raise ConfigError(f"--set: expected KEY=V1[,V2...], got {item!r}")
        if not _KEY_RE.match(key):
            raise ConfigError(f"--set: expected a dotted name like 'rig.height_m', got {key!r}")
        if key in out:
            raise ConfigError(f"--set: parameter {key!r} given twice")
        try:
            out[key] = parse_param_values(values)
        except ConfigError as exc:
            raise ConfigError(f"{exc} (in --set {item})") from None
    return out


_FILE_KEYS = ("scenarios", "seeds", "duration_s", "set", "episode_fn", "label", "out", "workers")


def load_sweep_file(path: str | Path) -> tuple[SweepSpec, dict[str, Any]]:
    """Read a TOML sweep file.

    The file holds the same content as the command line::

        scenarios = ["lecture-room", "doorway"]   # or "lecture-room,doorway"
        seeds = "0-9"                              # or [0, 1, 2]
        duration_s = 600
        episode_fn = "focusnav.sweep.episodes:simulate_episode"   # optional
        out = "sweep-out"                          # optional, --out wins
        workers = 2                                # optional, --workers wins

        [set]
        "rig.height_m" = [0.70, 0.82]
        "rig.f_number" = 2.8                      # one value: a plain override

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    spec : SweepSpec
    extra : dict
        The optional ``out`` and ``workers`` entries found in the file.

    Raises
    ------
    InputError
        The file is missing or not valid TOML.
    ConfigError
        An unknown key (with a did-you-mean) or a bad value; the message names the file.
    """
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"sweep file {str(p)!r}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"sweep file {str(p)!r}: cannot read it ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"sweep file {str(p)!r}: not valid TOML ({exc})") from None
    for k in data:
        if k not in _FILE_KEYS:
            raise ConfigError(
                f"sweep file {str(p)!r}: unknown key {k!r}{did_you_mean(k, _FILE_KEYS)}"
            )
    for k in ("scenarios", "seeds", "duration_s"):
        if k not in data:
            raise ConfigError(f"sweep file {str(p)!r}: missing required key {k!r}")
    _check_file_types(p, data)
    sets = data.get("set", {})
    if not isinstance(sets, dict):
        raise ConfigError(f"sweep file {str(p)!r}: 'set' must be a table of name = values")
    params: dict[str, list[ParamValue]] = {}
    for name, values in sets.items():
        vals = values if isinstance(values, list) else [values]
        params[name] = vals
    try:
        seeds = parse_seeds(data["seeds"])
        spec = SweepSpec(
            data["scenarios"],
            seeds,
            data["duration_s"],
            params,
            fn=data.get("episode_fn", DEFAULT_EPISODE_FN),
            label=data.get("label", ""),
        )
    except ConfigError as exc:
        raise ConfigError(f"sweep file {str(p)!r}: {exc}") from None
    extra: dict[str, Any] = {k: data[k] for k in ("out", "workers") if k in data}
    return spec, extra


def _check_file_types(p: Path, data: Mapping[str, Any]) -> None:
    """The optional entries of a sweep file have the types the command line gives them."""
    for k in ("out", "episode_fn", "label"):
        if k in data and (not isinstance(data[k], str) or not data[k]):
            raise ConfigError(
                f"sweep file {str(p)!r}: {k}: expected a non-empty string, got {data[k]!r}"
            )
    w = data.get("workers")
    if "workers" in data and (isinstance(w, bool) or not isinstance(w, int) or w < 1):
        raise ConfigError(f"sweep file {str(p)!r}: workers: expected an integer >= 1, got {w!r}")
