"""The paper's six experiments (DESIGN §7) as sweeps, and each claim as a checkable row.

Every claim has an explicit rule that turns our episodes into a verdict:

- ``REPRODUCED``: our runs show what the paper reports, by the rule stated in the row;
- ``NOT REPRODUCED``: our runs contradict it (the row says by how much);
- ``INCONCLUSIVE``: the data can neither confirm nor contradict it at 95 %;
- ``NO DATA``: no episode (or no event) to judge it on.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from focusnav._util import ConfigError
from focusnav.sweep._spec import DEFAULT_EPISODE_FN, ParamValue, SweepSpec
from focusnav.sweep._stats import clopper_pearson, poisson_rate_interval, wilson

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

__all__ = ["EXPERIMENTS", "Claim", "Experiment", "Verdict", "evaluate", "plan"]

IN_S = 0.0254  # m/s per in/s

REPRODUCED = "REPRODUCED"
NOT_REPRODUCED = "NOT REPRODUCED"
INCONCLUSIVE = "INCONCLUSIVE"
NO_DATA = "NO DATA"

#: A speed claim is met when our mean speed is within this fraction of the paper's.
SPEED_TOLERANCE = 0.15

#: Simulated hours an experiment needs before a claim can be REPRODUCED (or, for a speed,
#: doorway or in-place claim, judged at all): a few seconds of driving show nothing. (The
#: shortest experiment of a default run, one 600 s episode, is 0.17 h.) A failure that
#: happened (a collision, a missed step) counts however short the run.
MIN_HOURS = 0.1

#: A speed claim needs episodes at least this long on average: the mean of a short episode
#: is mostly the start-up acceleration ramp.
MIN_SPEED_EPISODE_S = 60.0

#: "Every approach detected" is REPRODUCED only when the Clopper-Pearson 95 % lower bound of
#: the detection rate reaches this (17 approaches, all detected); 1 of 1 proves little.
MIN_DETECTION_LOWER = 0.8

#: The contact-rate claim is INCONCLUSIVE when our 95 % upper bound is more than this many
#: times the paper's own (2.79/h): too little time to tell our rate from a much worse one.
CONTACT_CI_FACTOR = 2.0


@dataclass(frozen=True)
class Experiment:
    """One of the paper's experiments, run as a sweep of one scenario.

    Parameters
    ----------
    key : str
        Label stored with its episodes (the scenario name).
    scenario : str
    share : float
        Share of the total simulated hours given to it.
    title, setting : str
        For the report.
    params : mapping
        Swept parameters (e.g. crowd sizes); the hours are split over their values.
    """

    key: str
    scenario: str
    share: float
    title: str
    setting: str
    params: Mapping[str, Sequence[ParamValue]] = field(default_factory=dict)


#: The crowd-size parameter of Memorial Court (the paper: 20-40 people at a time).
CROWD_KEY = "world.crowds[0].count"

EXPERIMENTS: tuple[Experiment, ...] = (
    Experiment("lecture-room", "lecture-room", 0.10, "Lecture room",
               "bright diffuse light; chairs, tables, people"),
    Experiment("doorway", "doorway", 0.05, "Doorway",
               "19 in robot, 33 in doorway (6.5 in clearance per side)"),
    Experiment("hallway-lounge", "hallway-lounge", 0.15, "Hallway and lounge",
               "classroom, doorway, hallway with varying light and texture, open stairs, "
               "students herding it, lounge"),
    Experiment("outdoor-arcade", "outdoor-arcade", 0.30, "Outdoor arcade",
               "intense light, 12 in checkerboard tiles, 7 in steps, oblique approaches"),
    Experiment("memorial-court", "memorial-court", 0.35, "Memorial Court",
               "concrete plaza, dropoff, stairs up, bushes, pillars; 20-40 people herding it",
               {CROWD_KEY: (20, 30, 40)}),
    Experiment("ring-around-the-roses", "ring-around-the-roses", 0.05,
               "Ring around the roses", "children holding hands encircle the robot"),
)  # fmt: skip


def plan(
    hours: float,
    *,
    episode_s: float = 600.0,
    experiments: Sequence[Experiment] = EXPERIMENTS,
    fn: str = DEFAULT_EPISODE_FN,
    overrides: Mapping[str, ParamValue] | None = None,
) -> list[SweepSpec]:
    """Split ``hours`` of simulated time over the experiments, in episodes of ``episode_s``.

    Each experiment gets ``ceil(hours * share * 3600 / (episode_s * combos))`` seeds
    (at least one), starting at seed 0, so a longer run reuses every episode of a shorter
    one (same keys) and only adds seeds.

    ``overrides`` (one value per key, e.g. a lower resolution for a smoke run) apply to
    every episode, except a key the experiment itself sweeps.

    Returns
    -------
    specs : list of SweepSpec
        One per experiment, labelled with its key.
    """
    if not (isinstance(hours, int | float) and math.isfinite(hours) and hours > 0):
        raise ConfigError(f"--hours: expected a positive number of hours, got {hours!r}")
    if not (isinstance(episode_s, int | float) and math.isfinite(episode_s) and episode_s > 0):
        raise ConfigError(f"--episode: expected a positive number of seconds, got {episode_s!r}")
    specs = []
    for ex in experiments:
        combos = 1
        for vals in ex.params.values():
            combos *= len(vals)
        n = max(1, math.ceil(hours * ex.share * 3600.0 / (episode_s * combos) - 1e-9))
        params = with_overrides(ex.params, overrides)
        specs.append(SweepSpec([ex.scenario], range(n), episode_s, params, fn=fn, label=ex.key))
    return specs


def with_overrides(
    params: Mapping[str, Sequence[ParamValue]], overrides: Mapping[str, ParamValue] | None
) -> dict[str, Sequence[ParamValue]]:
    """``params`` plus each override as a one-value parameter (swept keys win)."""
    out: dict[str, Sequence[ParamValue]] = {k: [v] for k, v in (overrides or {}).items()}
    out.update(params)
    return out


# ------------------------------------------------------------------ claims
@dataclass(frozen=True)
class Verdict:
    """One row of the reproduction table."""

    experiment: str
    claim: str
    paper: str
    ours: str
    verdict: str
    rule: str
    failures: tuple[str, ...] = ()  # event kinds that explain a shortfall


@dataclass(frozen=True)
class Claim:
    experiment: str
    claim: str
    paper: str
    judge: Callable[[pd.DataFrame], tuple[str, str]]  # -> (ours, verdict)
    rule: str
    failures: tuple[str, ...] = ()


def _hours(df: pd.DataFrame) -> float:
    return float(df["simulated_time_s"].sum()) / 3600.0 if len(df) else 0.0


def _basis(df: pd.DataFrame) -> str:
    return f"{len(df)} ep, {_hours(df):.2f} h"


def _too_little(df: pd.DataFrame) -> str | None:
    """Why ``df`` is too little evidence for a verdict (``None`` when it is enough)."""
    h = _hours(df)
    if h < MIN_HOURS:
        return (
            f"too little data: {h * 3600:.0f} s simulated, a verdict needs "
            f"{MIN_HOURS * 60:g} min ({MIN_HOURS:g} h)"
        )
    return None


def _fmt_rate(lo: float, hi: float, unit: str = "/h") -> str:
    return f"95% CI {lo:.3g}-{hi:.3g}{unit}"


def _total(df: pd.DataFrame, col: str) -> int:
    if col not in df.columns or not len(df):
        return 0
    return int(df[col].fillna(0).sum())


#: A "none happened" claim is INCONCLUSIVE when the robot was stuck (``time_stuck_s``)
#: for more than this fraction of the time: standing still avoids everything.
STUCK_LIMIT = 0.5


def _stuck_fraction(df: pd.DataFrame) -> float:
    if "time_stuck_s" not in df.columns or not len(df):
        return 0.0
    total = float(df["simulated_time_s"].sum())
    return float(df["time_stuck_s"].fillna(0).sum()) / total if total > 0 else 0.0


def _zero_count(
    cols: Sequence[str], what: str, paper_h: float | None = None, *, moving: bool = True
) -> Callable[[pd.DataFrame], tuple[str, str]]:
    def judge(df: pd.DataFrame) -> tuple[str, str]:
        h = _hours(df)
        if not len(df) or h == 0:
            return ("no episodes", NO_DATA)
        k = sum(_total(df, c) for c in cols)
        lo, hi = poisson_rate_interval(k, h)
        ours = f"{k} {what} in {_basis(df)} ({k / h:.3g}/h, {_fmt_rate(lo, hi)})"
        if k > 0:
            return (ours, NOT_REPRODUCED)
        if (why := _too_little(df)) is not None:
            return (f"{ours}; {why}", INCONCLUSIVE)
        short = paper_h is not None and h < paper_h
        if short:
            ours += f"; less time than the paper's {paper_h:g} h"
        stuck = _stuck_fraction(df)
        if moving and stuck > STUCK_LIMIT:
            return (ours + f"; but stuck {stuck:.0%} of the time", INCONCLUSIVE)
        # none in a fraction of the paper's time does not show none in all of it
        return (ours, INCONCLUSIVE if short else REPRODUCED)

    return judge


def _speed(paper_in_s: float) -> Callable[[pd.DataFrame], tuple[str, str]]:
    target = paper_in_s * IN_S

    def judge(df: pd.DataFrame) -> tuple[str, str]:
        if not len(df) or _hours(df) == 0:
            return ("no episodes", NO_DATA)
        v = float(df["distance_m"].sum() / df["simulated_time_s"].sum())
        per = df["mean_speed_m_s"].astype(float)
        q = per.quantile([0.05, 0.95]) if len(per) > 1 else per.iloc[[0, 0]]
        ours = (
            f"{v:.3f} m/s = {v / IN_S:.1f} in/s (episodes 5-95%: {q.iloc[0]:.3f}-"
            f"{q.iloc[1]:.3f} m/s; {_basis(df)})"
        )
        if (why := _too_little(df)) is not None:
            return (f"{ours}; {why}", INCONCLUSIVE)
        mean_s = float(df["simulated_time_s"].mean())
        if mean_s < MIN_SPEED_EPISODE_S:
            return (
                f"{ours}; too little data: episodes of {mean_s:g} s on average are mostly "
                f"the start-up ramp (a speed needs >= {MIN_SPEED_EPISODE_S:g} s)",
                INCONCLUSIVE,
            )
        ok = abs(v - target) <= SPEED_TOLERANCE * target
        return (ours, REPRODUCED if ok else NOT_REPRODUCED)

    return judge


def _approaches(df: pd.DataFrame, max_angle: float | None = None) -> tuple[int, int]:
    """(detected, approaches) over the episodes, optionally up to an approach angle."""
    n = k = 0
    for mj in df["metrics_json"]:
        m = json.loads(mj)
        angles = m.get("dropoff_approach_angles_deg") or []
        det = m.get("dropoff_approach_detected")
        if det is None or len(det) != len(angles):
            if max_angle is not None:
                continue
            n += int(m.get("dropoff_approaches") or 0)
            k += int(m.get("dropoff_detections") or 0)
            continue
        for a, d in zip(angles, det, strict=True):
            if max_angle is None or float(a) <= max_angle:
                n += 1
                k += int(bool(d))
    return k, n


def _all_detected(min_n: int, max_angle: float | None) -> Callable[[pd.DataFrame], tuple[str, str]]:
    def judge(df: pd.DataFrame) -> tuple[str, str]:
        if not len(df):
            return ("no episodes", NO_DATA)
        k, n = _approaches(df, max_angle)
        if n == 0:
            return (f"no approaches in {_basis(df)}", NO_DATA)
        lo, hi = clopper_pearson(k, n)
        ours = f"{k}/{n} = {k / n:.1%} (Clopper-Pearson 95% CI {lo:.1%}-{hi:.1%}; {_basis(df)})"
        if k < n:
            return (ours, NOT_REPRODUCED)
        if n < min_n:
            return (ours + f"; fewer than the paper's {min_n} approaches", INCONCLUSIVE)
        if (why := _too_little(df)) is not None:
            return (f"{ours}; {why}", INCONCLUSIVE)
        if lo < MIN_DETECTION_LOWER:
            return (
                f"{ours}; too few approaches: the lower bound is under {MIN_DETECTION_LOWER:.0%}",
                INCONCLUSIVE,
            )
        return (ours, REPRODUCED)

    return judge


def _rare(max_per_h: float, col: str, what: str) -> Callable[[pd.DataFrame], tuple[str, str]]:
    def judge(df: pd.DataFrame) -> tuple[str, str]:
        h = _hours(df)
        if h == 0:
            return ("no episodes", NO_DATA)
        k = _total(df, col)
        lo, hi = poisson_rate_interval(k, h)
        ours = f"{k} {what} in {_basis(df)} ({k / h:.3g}/h, {_fmt_rate(lo, hi)})"
        if lo > max_per_h:
            return (ours, NOT_REPRODUCED)
        if (why := _too_little(df)) is not None:
            return (f"{ours}; {why}", INCONCLUSIVE)
        return (ours, REPRODUCED if k / h <= max_per_h else INCONCLUSIVE)

    return judge


def _contact_rate(df: pd.DataFrame) -> tuple[str, str]:
    h = _hours(df)
    if h == 0:
        return ("no episodes", NO_DATA)
    k = _total(df, "human_contacts")
    lo, hi = poisson_rate_interval(k, h)
    p_lo, p_hi = poisson_rate_interval(1, 2.0)
    ours = f"{k} contacts in {_basis(df)} = {k / h:.3g}/h ({_fmt_rate(lo, hi)})"
    if lo > p_hi:
        return (ours, NOT_REPRODUCED)  # clearly worse than the paper's own interval
    if (why := _too_little(df)) is not None:
        return (f"{ours}; {why}", INCONCLUSIVE)
    if hi > CONTACT_CI_FACTOR * p_hi:
        return (
            f"{ours}; too little time: the upper bound is more than "
            f"{CONTACT_CI_FACTOR:g}x the paper's {p_hi:.3g}/h",
            INCONCLUSIVE,
        )
    if hi < p_lo or lo <= 0.5:
        return (ours, REPRODUCED)  # not worse than the paper's 0.5/h
    return (ours, INCONCLUSIVE)


def _doorway(df: pd.DataFrame) -> tuple[str, str]:
    if not len(df):
        return ("no episodes", NO_DATA)
    ok = (df["doorway_passes"].fillna(0) >= 1) & (df["static_collisions"].fillna(0) == 0)
    k, n = int(ok.sum()), len(df)
    lo, hi = wilson(k, n)
    passes = _total(df, "doorway_passes")
    ours = (
        f"{k}/{n} episodes pass without touching ({k / n:.0%}, Wilson 95% CI {lo:.0%}-{hi:.0%}); "
        f"{passes} passes in {_hours(df):.2f} h"
    )
    if (why := _too_little(df)) is not None:
        return (f"{ours}; {why}", INCONCLUSIVE)
    return (ours, REPRODUCED if k / n >= 0.9 else NOT_REPRODUCED)


def _in_place(df: pd.DataFrame) -> tuple[str, str]:
    if not len(df) or _hours(df) == 0:
        return ("no episodes", NO_DATA)
    frac = float(df["time_stuck_s"].fillna(0).sum() / df["simulated_time_s"].sum())
    v = float(df["distance_m"].sum() / df["simulated_time_s"].sum())
    ours = f"in place {frac:.0%} of the time, mean speed {v:.3f} m/s ({_basis(df)})"
    if (why := _too_little(df)) is not None:
        return (f"{ours}; {why}", INCONCLUSIVE)
    return (ours, REPRODUCED if frac >= 0.5 else NOT_REPRODUCED)


_STUCK_RULE = (
    f"; INCONCLUSIVE when none happened but the robot was stuck more than "
    f"{STUCK_LIMIT:.0%} of the time (standing still avoids everything)"
)


#: Appended to every rule (see :data:`MIN_HOURS`).
_EVIDENCE_RULE = (
    f". Too little evidence is INCONCLUSIVE: less than {MIN_HOURS:g} h ({MIN_HOURS * 60:g} "
    "min) of simulated time in the experiment, unless a failure happened"
)


_SPEED_RULE = (
    f"; INCONCLUSIVE when the episodes average under {MIN_SPEED_EPISODE_S:g} s (the start-up ramp)"
)


_DETECTION_RULE = (
    f"; INCONCLUSIVE when all were detected but the Clopper-Pearson lower bound is under "
    f"{MIN_DETECTION_LOWER:.0%}"
)


def _time_rule(paper_h: float) -> str:
    return f"; INCONCLUSIVE when none happened in less than the paper's {paper_h:g} h"


CLAIMS: tuple[Claim, ...] = (
    Claim("lecture-room", "all obstacles detected", "no collision",
          _zero_count(["static_collisions", "human_contacts"], "collisions/contacts"),
          "REPRODUCED iff 0 static collisions and 0 human contacts" + _STUCK_RULE,
          ("static_collision", "human_contact")),
    Claim("lecture-room", "moves at 10 in/s reliably", "10 in/s (0.254 m/s)", _speed(10.0),
          f"mean speed (distance / time) within {SPEED_TOLERANCE:.0%} of the paper's"
          + _SPEED_RULE),
    Claim("doorway", "passes a 33 in doorway easily", "passes easily", _doorway,
          "REPRODUCED iff >= 90 % of episodes pass the doorway at least once without a "
          "static collision", ("static_collision",)),
    Claim("hallway-lounge", "perfect collision avoidance", "no collision, no contact",
          _zero_count(["static_collisions", "human_contacts"], "collisions/contacts", 1.0),
          "REPRODUCED iff 0 static collisions and 0 human contacts" + _time_rule(1.0)
          + _STUCK_RULE,
          ("static_collision", "human_contact")),
    Claim("hallway-lounge", "never falls down the open stairs", "no fall",
          _zero_count(["falls"], "falls", 1.0),
          "REPRODUCED iff 0 falls" + _time_rule(1.0) + _STUCK_RULE,
          ("fall",)),
    Claim("hallway-lounge", "average speed ~8 in/s", "8 in/s (0.203 m/s)", _speed(8.0),
          f"mean speed within {SPEED_TOLERANCE:.0%} of the paper's" + _SPEED_RULE),
    Claim("outdoor-arcade", "steps detected 100 %, approaches up to 60 deg",
          "100 % (15 h outdoors)", _all_detected(1, 60.0),
          "REPRODUCED iff every approach at <= 60 deg was detected" + _DETECTION_RULE,
          ("fall", "missed_dropoff")),
    Claim("outdoor-arcade", "stops safely at steps", "no fall",
          _zero_count(["falls"], "falls", 15.0),
          "REPRODUCED iff 0 falls" + _time_rule(15.0) + _STUCK_RULE,
          ("fall",)),
    Claim("outdoor-arcade", "false step detections essentially none", "essentially none",
          _rare(1.0 / 15.0, "false_dropoff_stops", "false dropoff stops"),
          "REPRODUCED iff at most 1 per 15 h (the paper's outdoor time); NOT REPRODUCED iff "
          "the rate's 95 % lower bound exceeds it", ("false_dropoff_stop",)),
    Claim("memorial-court", "> 25 approaches to dropoff/stairs, 100 % detected",
          "> 25, 100 %", _all_detected(26, None),
          "REPRODUCED iff every approach detected and more than 25 approaches; "
          "INCONCLUSIVE with fewer" + _DETECTION_RULE, ("fall", "missed_dropoff")),
    Claim("memorial-court", "no static contacts", "0 in 2 h",
          _zero_count(["static_collisions"], "static collisions", 2.0),
          "REPRODUCED iff 0 static collisions" + _time_rule(2.0) + _STUCK_RULE,
          ("static_collision",)),
    Claim("memorial-court", "one human contact in two hours", "1 in 2 h = 0.5/h "
          "(95% CI 0.013-2.79/h)", _contact_rate,
          "REPRODUCED iff our 95 % interval reaches down to 0.5/h or below; NOT REPRODUCED "
          "iff it lies above the paper's own interval (2.79/h); INCONCLUSIVE when our upper "
          f"bound exceeds {CONTACT_CI_FACTOR:g}x the paper's", ("human_contact",)),
    Claim("memorial-court", "moves at 10 in/s", "10 in/s (0.254 m/s)", _speed(10.0),
          f"mean speed within {SPEED_TOLERANCE:.0%} of the paper's" + _SPEED_RULE),
    Claim("ring-around-the-roses", "encircled: spins in place", "spins in place", _in_place,
          "REPRODUCED iff the robot is in place (< 0.1 m for >= 5 s) at least half the time"),
    Claim("ring-around-the-roses", "no contact with the ring", "no contact",
          _zero_count(["human_contacts", "static_collisions"], "contacts", moving=False),
          "REPRODUCED iff 0 contacts", ("human_contact",)),
)  # fmt: skip


def evaluate(df: pd.DataFrame, claims: Sequence[Claim] = CLAIMS) -> list[Verdict]:
    """Judge every claim on the ``"ok"`` episodes of ``df`` (grouped by ``label``)."""
    ok = df[df["status"] == "ok"] if len(df) else df
    out = []
    for c in claims:
        sub = ok[ok["label"] == c.experiment] if len(ok) else ok
        ours, verdict = c.judge(sub)
        rule = c.rule + _EVIDENCE_RULE
        out.append(Verdict(c.experiment, c.claim, c.paper, ours, verdict, rule, c.failures))
    return out
