"""Invariants of the paper's controller, for any label map and any options (hypothesis)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from focusnav import PaperController
from focusnav.control import OMEGA_MAX_RAD_S, V_MAX_M_S

UNKNOWN, INVALID = -1, -2


@st.composite
def options(draw: st.DrawFn) -> dict[str, Any]:
    return {
        "period_s": draw(st.sampled_from([0.25, 0.1, 0.37, 1.0])),
        "n_labels": draw(st.integers(3, 5)),
        "rotation": draw(st.sampled_from(["gated", "literal"])),
        "tie": draw(st.sampled_from(["keep", "left", "right"])),
        "unknown": draw(st.sampled_from(["close", "stop"])),
        "invalid": draw(st.sampled_from(["stop", "close"])),
        "corridor": draw(st.sampled_from(["middle", "all"])),
        "during_turn": draw(st.sampled_from(["ignore", "resume-when-clear"])),
    }


@st.composite
def scenario(draw: st.DrawFn) -> tuple[dict[str, Any], list[np.ndarray]]:
    """Options, then a history of maps of one shape (the last one is the map under test)."""
    opts = draw(options())
    rows, cols = draw(st.integers(1, 6)), draw(st.integers(1, 9))
    n = opts["n_labels"]
    # Weighted towards the paper's floor so dropoffs and clear maps both occur.
    cell = st.sampled_from([0, 0, 1, 1, 1, *range(2, n), UNKNOWN, INVALID])
    maps = draw(
        st.lists(
            st.lists(st.lists(cell, min_size=cols, max_size=cols), min_size=rows, max_size=rows),
            min_size=1,
            max_size=6,
        )
    )
    return opts, [np.array(m, dtype=np.int8) for m in maps]


def danger_moves(value: int, *, bottom: bool, n: int) -> list[int]:
    """Values a cell may take that are 'toward danger' (see PaperController's docstring)."""
    if value == INVALID:
        return []
    out = [INVALID] if value == UNKNOWN else [UNKNOWN, INVALID]
    if value >= 0:
        if bottom and value == 0:
            pass  # far -> nearer is evidence against a dropoff, not toward danger
        else:
            out += list(range(value + 1, n))
        if bottom and value == 1:
            out.append(0)  # the floor reads far: dropoff evidence
    return out


def run(opts: dict[str, Any], maps: list[np.ndarray]) -> tuple[PaperController, list[Any]]:
    ctrl = PaperController(**opts)
    return ctrl, [ctrl.step(m) for m in maps]


@settings(max_examples=400, deadline=None)
@given(scenario())
def test_commands_are_finite_and_within_limits(sc: tuple[dict[str, Any], list[np.ndarray]]) -> None:
    opts, maps = sc
    # also drive a long sequence so turns start, continue and end
    ctrl = PaperController(**opts)
    for k in range(40):
        cmd = ctrl.step(maps[k % len(maps)])
        assert math.isfinite(cmd.v) and math.isfinite(cmd.omega)
        assert 0.0 <= cmd.v <= V_MAX_M_S
        assert abs(cmd.omega) <= OMEGA_MAX_RAD_S + 1e-15
        assert cmd.reason in {"clear", "avoid", "dropoff-turn", "unknown", "invalid"}
        if cmd.reason in {"dropoff-turn", "unknown", "invalid"}:
            assert cmd.v == 0.0


@settings(max_examples=400, deadline=None)
@given(scenario(), st.data())
def test_invalid_in_the_corridor_gives_zero_speed(
    sc: tuple[dict[str, Any], list[np.ndarray]], data: st.DataObject
) -> None:
    opts, maps = sc
    opts["invalid"] = "stop"
    last = maps[-1].copy()
    rows, cols = last.shape
    lo, hi = (0, cols) if opts["corridor"] == "all" else (cols // 4, cols - cols // 4)
    r = data.draw(st.integers(0, rows - 1))
    c = data.draw(st.integers(lo, hi - 1))
    last[r, c] = INVALID
    _, cmds = run(opts, [*maps[:-1], last])
    assert cmds[-1].v == 0.0


@settings(max_examples=1000, deadline=None)
@given(scenario(), st.data())
def test_a_change_toward_danger_never_increases_speed(
    sc: tuple[dict[str, Any], list[np.ndarray]], data: st.DataObject
) -> None:
    opts, maps = sc
    last = maps[-1]
    rows, cols = last.shape
    r = data.draw(st.integers(0, rows - 1))
    c = data.draw(st.integers(0, cols - 1))
    moves = danger_moves(int(last[r, c]), bottom=r >= rows - 2, n=opts["n_labels"])
    if not moves:
        return
    worse = last.copy()
    worse[r, c] = data.draw(st.sampled_from(moves))
    # the same history, then the map and its more dangerous variant
    _, base = run(opts, maps)
    _, changed = run(opts, [*maps[:-1], worse])
    assert changed[-1].v <= base[-1].v


def test_the_danger_order_covers_the_documented_moves() -> None:
    # guard the helper itself: it must not silently shrink to nothing
    assert danger_moves(1, bottom=True, n=3) == [UNKNOWN, INVALID, 2, 0]
    assert danger_moves(0, bottom=False, n=3) == [UNKNOWN, INVALID, 1, 2]
    assert danger_moves(0, bottom=True, n=3) == [UNKNOWN, INVALID]
    assert danger_moves(UNKNOWN, bottom=True, n=3) == [INVALID]


def test_literal_dropoff_rule_would_break_monotonicity_without_the_unknown_stop() -> None:
    # Why the "unknown" stop exists: five far cells stop the robot; turning one of them
    # UNKNOWN must not let it drive on.
    floor = np.array([[0] * 8] * 3 + [[1] * 8, [0] * 5 + [1] * 3], dtype=np.int8)
    assert PaperController().step(floor).v == 0.0
    floor[4, 2] = UNKNOWN
    cmd = PaperController().step(floor)
    assert cmd.v == 0.0 and cmd.reason == "unknown"
