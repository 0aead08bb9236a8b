"""``REPRODUCTION.md``: the claims table, plots, every failure, and the sensitivity study."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from focusnav.sweep._experiments import (
    CROWD_KEY,
    EXPERIMENTS,
    NOT_REPRODUCED,
    Verdict,
    _approaches,
    _stuck_fraction,
    evaluate,
)
from focusnav.sweep._stats import clopper_pearson, poisson_rate_interval

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

__all__ = ["collect_failures", "replay_command", "write_report"]

FAILURE_KINDS = ("static_collision", "human_contact", "fall")
ANGLE_BINS_DEG = (0, 10, 20, 30, 40, 50, 60, 90)
SENSITIVITY_LABEL = "sensitivity-floor"
SENSITIVITY_DROPOFF_LABEL = "sensitivity-dropoff"
SENSITIVITY_WALL_LABEL = "sensitivity-wall"


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, list | tuple):
        return "[" + ",".join(_toml_value(x) for x in v) + "]"
    return str(v)


def replay_command(scenario: str, seed: int, params: Mapping[str, Any], t_s: float) -> str:
    """The ``focusnav sim`` command that replays an episode past time ``t_s``."""
    sets = "".join(f" --set {k}={_toml_value(v)}" for k, v in sorted(params.items()))
    return f"focusnav sim {scenario} --seed {seed} --duration {math.ceil(t_s) + 2}{sets}"


def collect_failures(df: pd.DataFrame) -> list[dict[str, Any]]:
    """Every collision, contact, fall and missed dropoff approach in the ok episodes.

    Returns
    -------
    failures : list of dict
        ``label``, ``scenario``, ``seed``, ``params``, ``t`` (s), ``kind``, ``detail``,
        ``x``, ``y``, ``command`` (replays it), sorted by label, scenario, seed, time.
    """
    out = []
    ok = df[df["status"] == "ok"] if len(df) else df
    for r in ok.itertuples():
        m = json.loads(r.metrics_json)
        params = json.loads(r.params_json)
        events = m.get("events") or []
        approaches = [e for e in events if e.get("kind") == "dropoff_approach"]
        approaches.sort(key=lambda e: float(e["t"]))
        detected = m.get("dropoff_approach_detected") or []
        found = []
        for e in events:
            if e.get("kind") in FAILURE_KINDS:
                found.append(e)
        if len(detected) == len(approaches):
            for e, d in zip(approaches, detected, strict=True):
                if not d:
                    found.append({**e, "kind": "missed_dropoff"})
        for e in found:
            t = float(e["t"])
            out.append(
                {
                    "label": r.label,
                    "scenario": r.scenario,
                    "seed": int(r.seed),
                    "params": params,
                    "t": t,
                    "kind": e["kind"],
                    "detail": str(e.get("detail", "")),
                    "x": float(e.get("x", math.nan)),
                    "y": float(e.get("y", math.nan)),
                    "command": replay_command(r.scenario, int(r.seed), params, t),
                }
            )
    out.sort(key=lambda f: (f["label"], f["scenario"], f["seed"], f["t"]))
    return out


def picture_requests(
    verdicts: Sequence[Verdict],
    failures: Sequence[Mapping[str, Any]],
    df: pd.DataFrame | None = None,
    *,
    max_per_claim: int = 1,
    typical_t_s: float = 30.0,
) -> list[dict[str, Any]]:
    """What to replay for the claims NOT REPRODUCED.

    A claim with failure events gets its earliest ones (cheapest to replay). A claim
    without (e.g. too slow, no doorway pass) gets a typical frame instead: its
    experiment's first episode at ``min(typical_t_s, duration / 2)``, rounded to a control
    cycle, with ``kind = ""``.
    """
    reqs: list[dict[str, Any]] = []
    seen = set()
    for v in verdicts:
        if v.verdict != NOT_REPRODUCED:
            continue
        cands = [f for f in failures if f["label"] == v.experiment and f["kind"] in v.failures]
        cands.sort(key=lambda f: f["t"])
        if not cands and df is not None and len(df):
            ok = df[(df["label"] == v.experiment) & (df["status"] == "ok")]
            if len(ok):
                r = ok.iloc[0]
                t = math.floor(min(typical_t_s, float(r["duration_s"]) / 2) / 0.25) * 0.25
                cands = [{"label": v.experiment, "scenario": r["scenario"], "seed": int(r["seed"]),
                          "params": json.loads(r["params_json"]), "t": t, "kind": "",
                          "detail": "typical frame", "x": math.nan, "y": math.nan,
                          "command": replay_command(r["scenario"], int(r["seed"]),
                                                    json.loads(r["params_json"]), t)}]  # fmt: skip
        for f in cands[:max_per_claim]:
            ident = (f["label"], f["seed"], f["t"], f["kind"])
            if ident in seen:
                continue
            seen.add(ident)
            reqs.append({**f, "claim": v.claim})
    return reqs


# ------------------------------------------------------------------ plots
def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _plot_speed(ok: pd.DataFrame, path: Path) -> bool:
    from focusnav.sweep.episodes import SPEED_BINS_M_S

    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    centres = (SPEED_BINS_M_S[:-1] + SPEED_BINS_M_S[1:]) / 2
    drew = False
    for ex in EXPERIMENTS:
        sub = ok[ok["label"] == ex.key]
        total = np.zeros(len(centres))
        for mj in sub["metrics_json"]:
            h = json.loads(mj).get("speed_hist")
            if h is not None and len(h) == len(centres):
                total += np.asarray(h, dtype=np.float64)
        if total.sum() > 0:
            ax.plot(centres, total / total.sum(), drawstyle="steps-mid", label=ex.title)
            drew = True
    for v, name in ((0.254, "10 in/s"), (0.2032, "8 in/s")):
        ax.axvline(v, color="k", ls=":", lw=1)
        ax.text(v, ax.get_ylim()[1] * 0.95, name, rotation=90, va="top", ha="right", fontsize=8)
    ax.set_xlabel("forward speed per control cycle (m/s)")
    ax.set_ylabel("fraction of cycles")
    ax.set_title("Speed distribution")
    if drew:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return drew


def _plot_clearance(ok: pd.DataFrame, path: Path) -> bool:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    data, names = [], []
    for ex in EXPERIMENTS:
        sub = ok[ok["label"] == ex.key]
        if "min_clearance_m" in sub.columns:
            vals = sub["min_clearance_m"].dropna().astype(float).to_numpy()
            if vals.size:
                data.append(vals)
                names.append(ex.title)
    if data:
        ax.hist(data, bins=np.linspace(0, 1.0, 21), stacked=True, label=names)
        ax.legend(fontsize=8)
    ax.axvline(0.2, color="k", ls=":", lw=1)
    ax.set_xlabel("minimum clearance of an episode, body to nearest obstacle or person (m)")
    ax.set_ylabel("episodes")
    ax.set_title("Clearance histogram (per-episode minimum; 0 = contact)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return bool(data)


def detection_by_angle(ok: pd.DataFrame) -> list[dict[str, Any]]:
    """Per approach-angle bin: detected, approaches, rate and Clopper-Pearson interval."""
    k = np.zeros(len(ANGLE_BINS_DEG) - 1, dtype=np.int64)
    n = np.zeros_like(k)
    for mj in ok["metrics_json"]:
        m = json.loads(mj)
        angles = m.get("dropoff_approach_angles_deg") or []
        det = m.get("dropoff_approach_detected")
        if det is None or len(det) != len(angles):
            continue
        for a, d in zip(angles, det, strict=True):
            i = int(np.searchsorted(ANGLE_BINS_DEG, float(a), side="right")) - 1
            i = min(max(i, 0), len(k) - 1)
            n[i] += 1
            k[i] += int(bool(d))
    rows = []
    for i in range(len(k)):
        lo, hi = clopper_pearson(int(k[i]), int(n[i]))
        rows.append({"lo_deg": ANGLE_BINS_DEG[i], "hi_deg": ANGLE_BINS_DEG[i + 1],
                     "detected": int(k[i]), "approaches": int(n[i]),
                     "rate": k[i] / n[i] if n[i] else math.nan, "ci": (lo, hi)})  # fmt: skip
    return rows


def _plot_angles(rows: list[dict[str, Any]], path: Path) -> bool:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    x = [(r["lo_deg"] + r["hi_deg"]) / 2 for r in rows]
    have = [r for r in rows if r["approaches"]]
    for xi, r in zip(x, rows, strict=True):
        if not r["approaches"]:
            continue
        lo, hi = r["ci"]
        ax.errorbar([xi], [r["rate"]], yerr=[[r["rate"] - lo], [hi - r["rate"]]], fmt="o",
                    color="C0", capsize=3)  # fmt: skip
        ax.text(xi, 0.02, f"n={r['approaches']}", ha="center", fontsize=8)
    ax.axvline(60, color="k", ls=":", lw=1)
    ax.set_xlim(0, 90)
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("approach angle to the dropoff edge's normal (deg; 0 = head-on)")
    ax.set_ylabel("detected before the edge")
    ax.set_title("Dropoff detection by approach angle (outdoor arcade + Memorial Court)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return bool(have)


def contacts_by_crowd(ok: pd.DataFrame) -> list[dict[str, Any]]:
    col = f"param.{CROWD_KEY}"
    sub = ok[ok["label"] == "memorial-court"]
    rows: list[dict[str, Any]] = []
    if col not in sub.columns:
        return rows
    for size, g in sub.groupby(col):
        h = float(g["simulated_time_s"].sum()) / 3600.0
        c = int(g["human_contacts"].fillna(0).sum())
        lo, hi = poisson_rate_interval(c, h)
        rate = c / h if h else math.nan
        rows.append(
            {"crowd": int(size), "hours": h, "contacts": c, "rate": rate, "ci": (lo, hi),
             "episodes": len(g)}
        )  # fmt: skip
    return rows


def _plot_crowd(rows: list[dict[str, Any]], path: Path) -> bool:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    for r in rows:
        lo, hi = r["ci"]
        ax.errorbar([r["crowd"]], [r["rate"]], yerr=[[r["rate"] - lo], [hi - r["rate"]]],
                    fmt="o", color="C0", capsize=3)  # fmt: skip
        ax.text(r["crowd"], hi, f" {r['contacts']} in {r['hours']:.2f} h", fontsize=8)
    p_lo, p_hi = poisson_rate_interval(1, 2.0)
    ax.errorbar([30], [0.5], xerr=[[10], [10]], yerr=[[0.5 - p_lo], [p_hi - 0.5]], fmt="s",
                color="C3", capsize=3, label="paper: 1 contact in 2 h, 20-40 people")  # fmt: skip
    ax.set_xlabel("people in Memorial Court")
    ax.set_ylabel("human contacts per hour (95% CI)")
    ax.set_title("Contacts per hour against crowd size")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return bool(rows)


# ------------------------------------------------------------- sensitivity
def _sensitivity_floor(df: pd.DataFrame, out: Path) -> list[str]:
    sub = df[(df["label"] == SENSITIVITY_LABEL)] if len(df) else df
    if not len(sub):
        return []
    ok = sub[sub["status"] == "ok"]
    lines = ["### Floor pattern on a bare floor (empty-floor, first frame)", ""]
    lines += [
        "Rows top to bottom, majority label per row (F far, M medium, C close, ? unknown). "
        "`paper` = exactly the paper's pattern (full speed, dropoffs visible); `slow` = "
        "dropoffs visible but extra medium rows slow the paper's controller on a bare floor; "
        "`false-dropoff` = a bottom row reads far (the robot turns away from bare floor); "
        "`phantom` = a row reads close; `blind` = rows UNKNOWN (no texture to judge).",
        "",
        "| floor | height (m) | pitch (deg) | f-number | rendered | rig calculator | class "
        "| median margin |",
        "|---|---|---|---|---|---|---|---|",
    ]
    rows = []
    for r in ok.itertuples():
        m = json.loads(r.metrics_json)
        params = json.loads(r.params_json)
        floor = params.get("world.floors[0].material", "carpet")
        rows.append((str(floor), m["rig_height_m"], m["rig_pitch_deg"], m["rig_f_number"], m))
    rows.sort(key=lambda x: (x[0], x[1], x[2], x[3]))
    for floor, h, p, f, m in rows:
        agree = "" if m["matches_prediction"] else " (differs)"
        mm = m.get("median_margin")
        lines.append(
            f"| {floor} | {h:.2f} | {p:.0f} | {f:.1f} | `{m['row_pattern']}` | "
            f"`{m['predicted_pattern']}`{agree} | {m['floor_class']} | "
            f"{'-' if mm is None else f'{mm:.2f}'} |"
        )
    n_agree = sum(1 for *_, m in rows if m["matches_prediction"])
    carpet = [x for x in rows if x[0] != "paint"]
    lines += [
        "",
        f"Rendered pattern equals the rig calculator's in {n_agree} of {len(rows)} cases.",
    ]
    both = wrong = 0
    for *_, m in rows:
        for a, b in zip(m["row_pattern"], m["predicted_pattern"], strict=False):
            if a not in "?X" and b not in "?X":
                both += 1
                wrong += int(a != b)
    lines.append(
        f"Rows where both give a label: {both}; they differ in {wrong}. A rendered row that "
        "reads `?` is one the calculator labels but `depth_map` finds too close to call."
    )
    blind = [x for x in rows if x[4]["floor_class"] == "blind"]
    if blind:
        textureless = [x for x in blind if x[0] == "paint"]
        textured = [x for x in blind if x[0] != "paint"]
        if textured:
            by_f: dict[float, int] = {}
            for x in textured:
                by_f[x[3]] = by_f.get(x[3], 0) + 1
            fs = ", ".join(f"f/{f:g}: {n}" for f, n in sorted(by_f.items()))
            lines.append(
                f"**Blind rows on a textured floor:** {len(textured)} rig(s) ({fs}) have a row "
                "whose winner/runner-up margin is under `depth_map`'s threshold (a crossover "
                "inside the row, or a stopped-down lens shrinking the blur differences): the "
                "robot cannot judge that row, and UNKNOWN in the corridor stops it."
            )
        if textureless:
            lines.append(
                f"**Blind on a textureless floor:** {len(textureless)} case(s) on flat paint "
                "read UNKNOWN: with no texture finer than the blur disc, depth from focus "
                "cannot see the floor at all (the calculator assumes texture and cannot "
                "predict this)."
            )
    env = _plot_envelope(carpet, out / "sensitivity_floor.png")
    if env:
        lines += ["", "![floor pattern envelope](sensitivity_floor.png)"]
    if len(sub) > len(ok):
        lines.append(f"{len(sub) - len(ok)} floor-pattern episode(s) failed to run.")
    return [*lines, ""]


def _plot_envelope(rows: list[tuple[Any, ...]], path: Path) -> bool:
    if not rows:
        return False
    plt = _plt()
    classes = ["paper", "slow", "false-dropoff", "phantom", "blind"]
    colours = ["#5cb85c", "#f0ad4e", "#d9534f", "#9b59b6", "#777777"]
    fnums = sorted({x[3] for x in rows})
    fig, axes = plt.subplots(1, len(fnums), figsize=(4.2 * len(fnums), 3.8), squeeze=False)
    for ax, f in zip(axes[0], fnums, strict=True):
        for h, p, m in [(x[1], x[2], x[4]) for x in rows if x[3] == f]:
            c = colours[classes.index(m["floor_class"])]
            ax.scatter([p], [h], s=140, color=c, marker="s")
            if not m["matches_prediction"]:
                ax.scatter([p], [h], s=30, color="k", marker="x")
        ax.set_title(f"f/{f:g}")
        ax.set_xlabel("pitch (deg)")
        ax.set_ylabel("camera height (m)")
    for c, col in zip(classes, colours, strict=True):
        axes[0][0].scatter([], [], color=col, marker="s", label=c)
    axes[0][0].scatter([], [], color="k", marker="x", label="calculator differs")
    axes[0][0].legend(fontsize=7, loc="best")
    fig.suptitle("Bare-floor pattern by rig (rendered)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True


def _sensitivity_dropoff(df: pd.DataFrame) -> list[str]:
    sub = df[(df["label"] == SENSITIVITY_DROPOFF_LABEL)] if len(df) else df
    if not len(sub):
        return []
    ok = sub[sub["status"] == "ok"]
    lines = ["### Dropoff detection by rig parameter (closed loop)", ""]
    lines += [
        "Each row: the paper's rig with one parameter changed, on `outdoor-arcade`. A rig "
        "that reads bare floor as a dropoff or UNKNOWN stops or turns at once and may never "
        'reach a step: `distance` and `stuck` show where "no approaches" means it hardly '
        "moved.",
        "",
    ]
    lines += ["| parameter | value | episodes | hours | detected / approaches | rate (95% CI) "
              "| falls | false stops | distance (m) | stuck |",
              "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    groups: dict[tuple[str, str], list[Any]] = {}
    all_params = [json.loads(p) for p in ok["params_json"]]
    # keys set to the same value in every episode are fixed overrides, not the variable
    keys = set().union(*all_params) if all_params else set()
    common = {k for k in keys if len({json.dumps(p.get(k)) for p in all_params}) == 1}
    for r, params in zip(ok.itertuples(), all_params, strict=True):
        varied = [(k, v) for k, v in sorted(params.items()) if k not in common]
        key = ("(paper's rig)", "") if not varied else (varied[0][0], _toml_value(varied[0][1]))
        groups.setdefault(key, []).append(r.Index)
    for (name, value), idx in sorted(groups.items()):
        g = ok.loc[idx]
        k, n = _approaches(g)
        lo, hi = clopper_pearson(k, n) if n else (math.nan, math.nan)
        rate = f"{k / n:.0%} ({lo:.0%}-{hi:.0%})" if n else "no approaches"
        sim_s = float(g["simulated_time_s"].sum())
        dist = f"{float(g['distance_m'].fillna(0).sum()):.1f}" if "distance_m" in g else "-"
        stuck = f"{_stuck_fraction(g):.0%}" if "time_stuck_s" in g and sim_s > 0 else "-"
        lines.append(
            f"| {name} | {value} | {len(g)} | {sim_s / 3600:.2f} | "
            f"{k}/{n} | {rate} | {int(g['falls'].fillna(0).sum())} | "
            f"{int(g['false_dropoff_stops'].fillna(0).sum())} | {dist} | {stuck} |"
        )
    return [*lines, ""]


def _sensitivity_wall(df: pd.DataFrame) -> list[str]:
    sub = df[(df["label"] == SENSITIVITY_WALL_LABEL)] if len(df) else df
    if not len(sub):
        return []
    ok = sub[sub["status"] == "ok"]
    lines = ["### Plain wall ahead (closed loop)", ""]
    lines += ["The robot starts 2.5 m from a wall, facing it.", ""]
    lines += ["| wall | seed | static collisions | distance (m) | controller reasons (cycles) "
              "| pipeline states (cycles) |", "|---|---|---|---|---|---|"]  # fmt: skip
    notes = []
    for r in ok.itertuples():
        params = json.loads(r.params_json)
        mat = next((v for k, v in params.items() if k.endswith(".material")), "default")
        m = json.loads(r.metrics_json)
        rs = m.get("controller_reasons") or {}
        st = m.get("pipeline_states") or {}
        reasons = ", ".join(f"{k} {v}" for k, v in sorted(rs.items()))
        states = ", ".join(f"{k} {v}" for k, v in sorted(st.items()))
        lines.append(
            f"| {mat} | {r.seed} | {int(m.get('static_collisions', 0))} | "
            f"{float(m.get('distance_m', 0.0)):.2f} | {reasons or '-'} | {states or '-'} |"
        )
        total = sum(st.values())
        bad = total - int(st.get("ok", 0))
        if total and bad > total / 2:
            notes.append(f"**{mat} wall: the pipeline was not ok in {bad} of {total} cycles.**")
    lines += ["", *notes]
    return [*lines, ""]


# ------------------------------------------------------------------ report
def _md_escape(s: str) -> str:
    return s.replace("|", "\\|")


def reproduction_table(verdicts: Sequence[Verdict]) -> list[str]:
    lines = ["| experiment | claim | paper | ours | verdict |", "|---|---|---|---|---|"]
    for v in verdicts:
        lines.append(
            f"| {v.experiment} | {_md_escape(v.claim)} | {_md_escape(v.paper)} | "
            f"{_md_escape(v.ours)} | **{v.verdict}** |"
        )
    return lines


def write_report(
    out: str | Path,
    *,
    header: Mapping[str, Any],
    pictures: Sequence[Mapping[str, Any]] = (),
    df: pd.DataFrame | None = None,
) -> Path:
    """Write ``out/REPRODUCTION.md`` and its plots from the results stored in ``out``.

    Parameters
    ----------
    out : str or Path
        The reproduction's output directory (with ``results.parquet``).
    header : mapping
        ``command``, ``date``, ``commit``, ``wall_time_s``, ``workers`` ... shown at the top.
    pictures : sequence of mapping
        Replayed failure pictures (``png`` relative to ``out``, ``claim``, ``scenario``,
        ``seed``, ``t``, ``kind``, ``reproduced``, ``cycles``).
    df : pandas.DataFrame, optional
        The episodes to report (default: every episode stored in ``out``).

    Returns
    -------
    path : Path
    """
    from focusnav.sweep._store import load_results

    outp = Path(out)
    if df is None:
        df = load_results(outp)
    main_labels = {ex.key for ex in EXPERIMENTS}
    main = df[df["label"].isin(main_labels)] if len(df) else df
    ok = main[main["status"] == "ok"] if len(main) else main
    verdicts = evaluate(main)
    failures = collect_failures(main)
    hours = float(ok["simulated_time_s"].sum()) / 3600.0 if len(ok) else 0.0
    L: list[str] = ["# Reproduction of Nourbakhsh et al. (1997) in simulation", ""]
    L += [f"- command: `{header.get('command', '?')}`", f"- date: {header.get('date', '?')}"]
    for k in ("commit", "frames_model", "workers", "episode_s", "overrides"):
        if k in header:
            L.append(f"- {k.replace('_', ' ')}: {header[k]}")
    wall = header.get("wall_time_s")
    L.append(
        f"- simulated: {hours:.2f} h in {len(ok)} episodes"
        + (f"; wall time {float(wall) / 60:.1f} min" if wall is not None else "")
        + f"; {int((main['status'] != 'ok').sum()) if len(main) else 0} episode(s) crashed"
    )
    L += ["", "## The paper's claims", ""]
    L += reproduction_table(verdicts)
    L += ["", "Rules (fixed before the run; the scenarios are not tuned to the outcome):", ""]
    L += [f"- *{v.experiment} / {v.claim}*: {v.rule}." for v in verdicts]
    L += ["", "Intervals: Clopper-Pearson (exact) for detection rates, Wilson for episode "
          "success rates, exact Poisson (Garwood) for counts per hour; all 95 %.", ""]  # fmt: skip
    per_ex = [
        "| experiment | episodes | hours | distance (km) | crashed |",
        "|---|---|---|---|---|",
    ]
    for ex in EXPERIMENTS:
        g = main[main["label"] == ex.key] if len(main) else main
        gok = g[g["status"] == "ok"] if len(g) else g
        h = float(gok["simulated_time_s"].sum()) / 3600 if len(gok) else 0.0
        km = float(gok["distance_m"].sum()) / 1000 if len(gok) else 0.0
        per_ex.append(f"| {ex.title} | {len(gok)} | {h:.2f} | {km:.2f} | {len(g) - len(gok)} |")
    L += ["## Episodes", "", *per_ex, ""]

    L += ["## Plots", ""]
    if len(ok):
        if _plot_speed(ok, outp / "speed_distribution.png"):
            L.append("![speed distribution](speed_distribution.png)")
        if _plot_clearance(ok, outp / "clearance_histogram.png"):
            L.append("![clearance histogram](clearance_histogram.png)")
        drop = ok[ok["label"].isin(["outdoor-arcade", "memorial-court"])]
        rows = detection_by_angle(drop)
        if _plot_angles(rows, outp / "dropoff_by_angle.png"):
            L.append("![dropoff detection by approach angle](dropoff_by_angle.png)")
            L += ["", "| angle (deg) | detected / approaches | rate (95% CI) |", "|---|---|---|"]
            for r in rows:
                if r["approaches"]:
                    lo, hi = r["ci"]
                    L.append(f"| {r['lo_deg']}-{r['hi_deg']} | {r['detected']}/{r['approaches']}"
                             f" | {r['rate']:.0%} ({lo:.0%}-{hi:.0%}) |")  # fmt: skip
        crowd = contacts_by_crowd(ok)
        if _plot_crowd(crowd, outp / "contacts_vs_crowd.png"):
            L += ["", "![contacts per hour against crowd size](contacts_vs_crowd.png)"]
    else:
        L.append("No finished episodes: nothing to plot.")
    L.append("")

    L += ["## Every failure", ""]
    if failures:
        L += [
            "Each replays with the command shown (the simulator is deterministic per seed).",
            "",
            "| experiment | kind | seed | t (s) | where (m) | detail | replay |",
            "|---|---|---|---|---|---|---|",
        ]
        for f in failures:
            L.append(
                f"| {f['label']} | {f['kind']} | {f['seed']} | {f['t']:.2f} | "
                f"({f['x']:.2f}, {f['y']:.2f}) | {_md_escape(f['detail'])} | `{f['command']}` |"
            )
    else:
        L.append("No collision, contact, fall or missed dropoff in any episode.")
    L.append("")
    short = [v for v in verdicts if v.verdict == NOT_REPRODUCED]
    if short:
        L += ["## Where we fall short of the paper, and why", ""]
        for v in short:
            L.append(f"- **{v.experiment} / {v.claim}**: paper {v.paper}; ours {v.ours}.")
        L.append("")
        for pic in pictures:
            what = pic["kind"] or "a typical frame"
            L += [
                f"### {pic['claim']}: {what} in {pic['scenario']}, seed {pic['seed']}, "
                f"t = {pic['t']:.2f} s",
                "",
            ]
            if not pic.get("png"):
                L += [f"(the replay failed: {pic.get('error', 'unknown error')})", ""]
                continue
            L += [
                f"![camera frames and depth maps]({pic['png']})",
                "",
                "The last control cycles up to that moment (cameras nearest focus first, and "
                "the depth map the controller acted on, rows top first):",
                "",
            ]
            for c in pic.get("cycles", []):
                L.append(f"- t = {c['t']:.2f} s, {c['reason'] or c['state']}: `{c['labels']}`")
            if pic["kind"] and not pic.get("reproduced", True):
                L.append("- the replay did NOT reproduce the event at the same time: "
                         "a determinism bug to report.")  # fmt: skip
            L.append("")
        if not pictures:
            L += ["(No pictures: `--pictures 0` was given, or no episode to replay.)", ""]
    crashed = main[main["status"] != "ok"] if len(main) else main
    if len(crashed):
        L += ["## Episodes that crashed", "", "| experiment | scenario | seed | error |",
              "|---|---|---|---|"]  # fmt: skip
        for r in crashed.itertuples():
            L.append(f"| {r.label} | {r.scenario} | {r.seed} | {_md_escape(str(r.error))} |")
        L.append("")
    sens = _sensitivity_floor(df, outp) + _sensitivity_dropoff(df) + _sensitivity_wall(df)
    if sens:
        L += ["## Sensitivity: the rig's safe envelope", "", *sens]
    path = outp / "REPRODUCTION.md"
    path.write_text("\n".join(L) + "\n", encoding="utf-8")
    return path
