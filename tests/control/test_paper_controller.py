"""The paper's controller: hand-computed table, REP-103 sign, dropoff turn, options, input."""

from __future__ import annotations

import math

import numpy as np
import pytest

import focusnav
from focusnav import Command, ConfigError, InputError, PaperController
from focusnav.control import (
    HOLD_RELEASE_S,
    OMEGA_GAIN,
    OMEGA_GAIN_RAD_S,
    OMEGA_MAX,
    OMEGA_MAX_RAD_S,
    V_MAX_M_S,
    V_STEP_M_S,
)

IN = 0.0254  # m per inch
_CHARS = {"0": 0, "1": 1, "2": 2, "3": 3, "U": -1, "X": -2}


def grid(*rows: str) -> np.ndarray:
    """Label map from strings, row 0 = image top; 0 far, 1 medium, 2 close, U/X."""
    return np.array([[_CHARS[ch] for ch in row] for row in rows], dtype=np.int8)


FLOOR = ("00000000", "00000000", "00000000", "11111111", "11111111")


def on_floor(**cells: str) -> np.ndarray:
    """The paper's bare floor (FFF/MM) with cells replaced: ``r2c5="2"``."""
    g = grid(*FLOOR)
    for key, ch in cells.items():
        r, c = key[1:].split("c")
        g[int(r), int(c)] = _CHARS[ch]
    return g


def test_constants_are_the_papers_limits_in_si() -> None:
    assert V_MAX_M_S == pytest.approx(12 * IN, abs=1e-15)
    assert V_STEP_M_S == pytest.approx(3.5 * IN, abs=1e-15)
    assert OMEGA_GAIN_RAD_S == OMEGA_GAIN == pytest.approx(math.radians(5))
    assert OMEGA_MAX_RAD_S == OMEGA_MAX == pytest.approx(math.radians(30))
    assert round(OMEGA_GAIN, 4) == 0.0873 and round(OMEGA_MAX, 4) == 0.5236
    assert focusnav.PaperController is PaperController and "Command" in focusnav.__all__


# Hand-computed from section 4: bottom two rows medium->far, column sums s_c,
# m = max s_c, total = sum s_c; v = 12 - 3.5 m in/s in [0, 12]; |omega| = 5 total deg/s
# <= 30, turning right (negative) when the left four columns sum to more.
# (name, map, v in/s, omega deg/s, reason)
TABLE = [
    ("bare floor FFF/MM", on_floor(), 12.0, 0.0, "clear"),
    # s_0 = 2: m = 2, total = 2, left heavier.
    ("close bottom-left", on_floor(r4c0="2"), 5.0, -10.0, "avoid"),
    # s_7 = 2 from the top row: right heavier -> left turn.
    ("close top-right", on_floor(r0c7="2"), 5.0, 10.0, "avoid"),
    # s_3 = 1: m = 1 -> 8.5 in/s; no column above 1 -> no turn (gated default).
    ("one medium, top", on_floor(r0c3="1"), 8.5, 0.0, "clear"),
    # s_2 = 2 (two mediums): turn away, total 2.
    ("two mediums one column", on_floor(r1c2="1", r2c2="1"), 5.0, -10.0, "avoid"),
    # close at rows 2-4 of column 5: s_5 = 6 -> v = 12 - 21 -> 0; total 6 -> 30 deg/s.
    ("close column right", on_floor(r2c5="2", r3c5="2", r4c5="2"), 0.0, 30.0, "avoid"),
    # s_1 = 2, s_6 = 1 + 2 = 3: m = 3 -> 1.5 in/s; total 5 -> 25 deg/s; right 3 > left 2.
    (
        "mixed",
        on_floor(r0c1="1", r1c1="1", r0c6="1", r3c6="2"),
        1.5,
        25.0,
        "avoid",
    ),
    # medium wall in the top three rows: s_c = 3 for all, m = 3, total 24 -> clamp 30;
    # tie, nothing turned yet -> left (the "keep" rule's first side).
    (
        "medium wall",
        grid("11111111", "11111111", "11111111", "11111111", "11111111"),
        1.5,
        30.0,
        "avoid",
    ),
    # exactly four far cells in the bottom rows is not a dropoff: they read floor.
    ("four far bottom", on_floor(r4c0="0", r4c1="0", r3c6="0", r3c7="0"), 12.0, 0.0, "clear"),
    # five far cells: dropoff; four of them on the left -> turn right at the max rate.
    (
        "dropoff",
        on_floor(r4c0="0", r4c1="0", r4c2="0", r4c3="0", r4c4="0"),
        0.0,
        -30.0,
        "dropoff-turn",
    ),
    # all close: s_c = 10 -> v clamped to 0, omega clamped to 30, tie -> left.
    ("all close", grid(*["22222222"] * 5), 0.0, 30.0, "avoid"),
    # a close cell in the bottom row is not substituted (only medium is): s_4 = 2.
    ("close bottom right", on_floor(r3c4="2"), 5.0, 10.0, "avoid"),
]


@pytest.mark.parametrize(
    ("name", "labels", "v_in_s", "omega_deg_s", "reason"), TABLE, ids=[t[0] for t in TABLE]
)
def test_paper_table(
    name: str, labels: np.ndarray, v_in_s: float, omega_deg_s: float, reason: str
) -> None:
    cmd = PaperController().step(labels)
    # paper units
    assert cmd.v / IN == pytest.approx(v_in_s, abs=1e-9)
    assert math.degrees(cmd.omega) == pytest.approx(omega_deg_s, abs=1e-9)
    # SI
    assert cmd.v == pytest.approx(v_in_s * IN, abs=1e-12)
    assert cmd.omega == pytest.approx(math.radians(omega_deg_s), abs=1e-12)
    assert cmd.reason == reason


def test_rep103_sign_obstacle_left_turns_right() -> None:
    left = PaperController().step(on_floor(r2c1="2"))
    right = PaperController().step(on_floor(r2c6="2"))
    assert left.omega < 0 < right.omega
    assert left.omega == -right.omega


def test_literal_rotation_turns_on_a_single_medium() -> None:
    cmd = PaperController(rotation="literal").step(on_floor(r0c3="1"))
    assert cmd.v / IN == pytest.approx(8.5)
    assert math.degrees(cmd.omega) == pytest.approx(-5.0)  # left half heavier
    assert cmd.reason == "clear"
    assert PaperController(rotation="literal").step(on_floor()).omega == 0.0


DROPOFF = on_floor(r3c0="0", r3c1="0", r3c2="0", r4c0="0", r4c1="0")


@pytest.mark.parametrize(("period_s", "cycles"), [(0.25, 24), (0.5, 12), (0.35, 18), (1.0, 6)])
def test_dropoff_turn_lasts_180_degrees(period_s: float, cycles: int) -> None:
    ctrl = PaperController(period_s=period_s)
    close = grid(*["22222222"] * 5)
    cmds = [ctrl.step(DROPOFF)]
    while ctrl.turning:
        cmds.append(ctrl.step(close if len(cmds) % 2 else on_floor()))  # vision ignored
        assert len(cmds) <= 100
    assert len(cmds) == cycles
    assert all(c.reason == "dropoff-turn" and c.v == 0.0 for c in cmds)
    assert all(c.omega < 0 for c in cmds)  # far cells on the left: turn right
    assert all(abs(c.omega) <= OMEGA_MAX_RAD_S for c in cmds)
    assert abs(cmds[0].omega) == pytest.approx(OMEGA_MAX_RAD_S)
    assert sum(abs(c.omega) * period_s for c in cmds) == pytest.approx(math.pi, abs=1e-12)
    # then it resumes with the normal law
    after = ctrl.step(on_floor())
    assert after.reason == "clear" and after.v == pytest.approx(V_MAX_M_S)
    assert ctrl.turn_remaining_rad == 0.0


def test_turn_state_is_visible_and_reset_clears_it() -> None:
    ctrl = PaperController()
    assert not ctrl.turning and ctrl.turn_remaining_rad == 0.0 and ctrl.grid is None
    ctrl.step(DROPOFF)
    assert ctrl.turning
    assert ctrl.turn_remaining_rad == pytest.approx(math.pi - OMEGA_MAX_RAD_S * 0.25)
    assert ctrl.grid == (5, 8)
    ctrl.reset()
    assert not ctrl.turning and ctrl.grid is None and ctrl.last_turn_sign == 0
    assert ctrl.step(on_floor()).reason == "clear"


def test_resume_when_clear_ends_the_turn_early() -> None:
    ctrl = PaperController(during_turn="resume-when-clear")
    ctrl.step(DROPOFF)
    assert ctrl.step(on_floor(r2c2="2")).reason == "dropoff-turn"  # not clear: keep turning
    assert ctrl.step(DROPOFF).reason == "dropoff-turn"  # a dropoff does not restart it
    assert ctrl.turn_remaining_rad == pytest.approx(math.pi - 3 * OMEGA_MAX_RAD_S * 0.25)
    cmd = ctrl.step(on_floor())
    assert cmd.reason == "clear" and cmd.v == pytest.approx(V_MAX_M_S)
    assert not ctrl.turning


def test_tie_keep_follows_the_last_turn() -> None:
    centred = on_floor(r2c3="2", r2c4="2")  # s_3 = s_4 = 2: tie
    ctrl = PaperController()
    assert ctrl.step(centred).omega > 0  # nothing turned yet: left
    assert ctrl.step(on_floor(r2c1="2")).omega < 0  # turn right
    assert ctrl.last_turn_sign == -1
    assert ctrl.step(centred).omega < 0  # keeps turning right
    assert PaperController(tie="right").step(centred).omega < 0
    fixed = PaperController(tie="left")
    fixed.step(on_floor(r2c1="2"))
    assert fixed.step(centred).omega > 0


# A corner: the left wall fills the left columns (v = 0, turn right); a few degrees later
# the other wall fills the right columns (v = 0, turn left); then the left wall again.
LEFT_WALL = grid("11110000", "11200000", "12000000", "11111111", "11111111")
RIGHT_WALL = grid("00002111", "00000211", "00000021", "11111111", "11111111")


def test_steer_hold_keeps_turning_in_place_out_of_a_corner() -> None:
    held = PaperController()  # steer="hold"
    first = held.step(LEFT_WALL)
    assert first.v == 0.0 and first.omega < 0 and first.reason == "avoid"
    for labels in (RIGHT_WALL, LEFT_WALL, RIGHT_WALL):
        cmd = held.step(labels)
        each = PaperController(steer="each-cycle").step(labels)
        # same speeds and turn rate as the literal rule; only the direction is kept
        assert cmd.v == each.v == 0.0 and abs(cmd.omega) == abs(each.omega)
        assert cmd.omega < 0
    assert held.step(on_floor()).reason == "clear"  # one clear map: still held
    assert held.step(RIGHT_WALL).omega < 0
    for _ in range(round(HOLD_RELEASE_S / 0.25)):  # 1 s of clear maps lets go
        assert held.step(on_floor()).reason == "clear"
    assert held.step(RIGHT_WALL).omega > 0  # the next in-place turn chooses afresh


def test_steer_each_cycle_rocks_in_a_corner() -> None:
    ctrl = PaperController(steer="each-cycle")
    signs = [math.copysign(1, ctrl.step(m).omega) for m in (LEFT_WALL, RIGHT_WALL) * 2]
    assert signs == [-1, 1, -1, 1]


def test_steer_hold_does_not_apply_while_moving() -> None:
    # an obstacle at the left (v > 0): turn right; then at the right: turn left, as the paper
    ctrl = PaperController()
    assert ctrl.step(on_floor(r2c1="2")).omega < 0
    cmd = ctrl.step(on_floor(r2c6="2"))
    assert cmd.v > 0 and cmd.omega > 0


def test_steer_hold_is_released_by_a_dropoff_turn() -> None:
    ctrl = PaperController()
    assert ctrl.step(LEFT_WALL).omega < 0
    dropoff = grid("00000000", "00000000", "00000000", "11000000", "00000000")
    turn = ctrl.step(dropoff)
    assert turn.reason == "dropoff-turn"
    while ctrl.turning:
        ctrl.step(dropoff)
    assert ctrl.step(RIGHT_WALL).omega > 0


def test_unknown_counts_as_close() -> None:
    cmd = PaperController().step(on_floor(r0c0="U"))
    assert cmd.reason == "avoid"
    assert cmd.v / IN == pytest.approx(5.0) and math.degrees(cmd.omega) == pytest.approx(-10.0)
    # in a bottom row too (it is not substituted like medium)
    assert PaperController().step(on_floor(r4c7="U")).v / IN == pytest.approx(5.0)


def test_unknown_stop_mode_stops_in_the_corridor_only() -> None:
    ctrl = PaperController(unknown="stop")
    inside = ctrl.step(on_floor(r1c3="U"))
    assert inside.v == 0.0 and inside.reason == "unknown"
    assert math.degrees(inside.omega) == pytest.approx(-10.0)  # still turns away
    outside = PaperController(unknown="stop").step(on_floor(r1c0="U"))  # column 0: outside
    assert outside.reason == "avoid" and outside.v / IN == pytest.approx(5.0)


def test_invalid_in_corridor_stops() -> None:
    cmd = PaperController().step(on_floor(r0c4="X"))
    assert (cmd.v, cmd.omega, cmd.reason) == (0.0, 0.0, "invalid")
    # outside the corridor (columns 2-5 of 8) it counts like UNKNOWN, i.e. close
    out = PaperController().step(on_floor(r0c7="X"))
    assert out.reason == "avoid" and out.v / IN == pytest.approx(5.0)
    assert PaperController(corridor="all").step(on_floor(r0c7="X")).reason == "invalid"
    # invalid="close": like UNKNOWN
    lax = PaperController(invalid="close").step(on_floor(r0c4="X"))
    assert lax.reason == "avoid" and lax.v / IN == pytest.approx(5.0)


def test_corridor_masks() -> None:
    cols = np.array([False] * 7 + [True])
    assert PaperController(corridor=cols).step(on_floor(r0c7="X")).reason == "invalid"
    assert PaperController(corridor=cols).step(on_floor(r0c4="X")).reason == "avoid"
    rc = np.zeros((5, 8), dtype=bool)
    rc[4, 0] = True
    assert PaperController(corridor=rc).step(on_floor(r4c0="X")).reason == "invalid"
    assert PaperController(corridor=rc).step(on_floor(r3c0="X")).reason == "avoid"
    with pytest.raises(InputError, match="labels: shape"):
        PaperController(corridor=rc).step(grid("000", "111"))


def test_dropoff_counts_true_far_cells_only_but_unknown_still_stops() -> None:
    four_far_one_unknown = on_floor(r4c0="0", r4c1="0", r4c2="0", r4c3="0", r4c4="U")
    ctrl = PaperController()
    cmd = ctrl.step(four_far_one_unknown)
    assert cmd.reason == "unknown" and cmd.v == 0.0 and not ctrl.turning
    assert cmd.omega > 0  # the UNKNOWN cell (column 4) is on the right: turn left
    # five far cells and an UNKNOWN one: a real dropoff
    ctrl.step(on_floor(r4c0="0", r4c1="0", r4c2="0", r4c3="0", r4c4="0", r4c5="U"))
    assert ctrl.turning


def test_odd_columns_middle_column_votes_for_neither_side() -> None:
    g = grid("0000000", "0000000", "0000000", "1111111", "1112111")  # s_3 = 2 (middle)
    cmd = PaperController(tie="right").step(g)
    assert cmd.omega == pytest.approx(-math.radians(10)) and cmd.v / IN == pytest.approx(5)
    assert PaperController(tie="left").step(g).omega > 0
    # a left column still wins over the middle one
    g2 = grid("0000000", "0000000", "2000000", "1111111", "1112111")
    assert PaperController(tie="left").step(g2).omega == pytest.approx(-math.radians(20))


def test_dropoff_threshold_scales_with_the_grid() -> None:
    # 3 x 6: bottom two rows have 12 cells -> more than 3 far cells is a dropoff.
    three = grid("000000", "100011", "111111")
    four = grid("000000", "000011", "111111")
    assert PaperController().step(three).reason == "clear"
    assert PaperController().step(four).reason == "dropoff-turn"
    assert PaperController(dropoff_far_cells=4).step(four).reason == "clear"
    # one-row grid: the bottom "two rows" is that row
    assert PaperController().step(grid("11001111")).reason == "clear"  # 2 far of 8
    assert PaperController().step(grid("11000111")).reason == "dropoff-turn"  # 3 > 8 // 4


def test_more_labels_weigh_nearer_bands_more() -> None:
    g = on_floor(r0c6="3")
    cmd = PaperController(n_labels=4).step(g)
    assert cmd.v / IN == pytest.approx(12 - 3.5 * 3) and math.degrees(cmd.omega) == pytest.approx(
        15
    )
    # UNKNOWN counts as the nearest label, 3
    u = PaperController(n_labels=4).step(on_floor(r0c6="U"))
    assert u.v == pytest.approx(cmd.v) and u.omega == pytest.approx(cmd.omega)
    with pytest.raises(InputError, match=r"labels: expected values .* 0\.\.2, got 3"):
        PaperController().step(g)


class _DepthMapLike:
    def __init__(self, labels: np.ndarray) -> None:
        self.labels = labels


def test_accepts_a_depth_map_object_and_integer_arrays() -> None:
    assert PaperController().step(_DepthMapLike(on_floor())).reason == "clear"
    assert PaperController().step(on_floor().astype(np.int64)).reason == "clear"
    assert PaperController().step(on_floor().tolist()).reason == "clear"


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        (on_floor().astype(np.float32), "labels: expected an integer array"),
        (on_floor().astype(bool), "labels: expected an integer array"),
        (np.zeros((2, 5, 8), dtype=np.int8), r"labels: expected a non-empty 2-D .* \(2, 5, 8\)"),
        (np.zeros((0, 8), dtype=np.int8), "labels: expected a non-empty 2-D"),
        (on_floor(r0c0="0") - 3, "labels: expected values"),
        ("00000", "labels: expected an integer array"),
    ],
)
def test_bad_labels_raise_input_error(bad: object, match: str) -> None:
    with pytest.raises(InputError, match=match):
        PaperController().step(bad)  # type: ignore[arg-type]


def test_grid_is_fixed_until_reset() -> None:
    ctrl = PaperController()
    ctrl.step(on_floor())
    with pytest.raises(InputError, match=r"labels: expected shape \(5, 8\).*got \(4, 8\)"):
        ctrl.step(np.zeros((4, 8), dtype=np.int8))
    ctrl.reset()
    assert ctrl.step(grid("1111", "1111")).reason == "clear"
    with pytest.raises(InputError, match=r"expected shape \(3, 3\)"):
        PaperController(grid=(3, 3)).step(on_floor())


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"period_s": 0}, "period_s"),
        ({"period_s": float("nan")}, "period_s"),
        ({"period_s": "fast"}, "period_s"),
        ({"n_labels": 2}, "n_labels"),
        ({"rotation": "gate"}, "rotation.*did you mean 'gated'"),
        ({"tie": "up"}, "tie"),
        ({"unknown": "far"}, "unknown"),
        ({"invalid": "ignore"}, "invalid"),
        ({"during_turn": "abort"}, "during_turn"),
        ({"steer": "hld"}, "steer.*did you mean 'hold'"),
        ({"corridor": "middel"}, "corridor.*did you mean 'middle'"),
        ({"corridor": np.ones((2, 2, 2), dtype=bool)}, "corridor"),
        ({"corridor": [0, 1]}, "corridor"),
        (
            {"corridor": np.ones((4, 8), dtype=bool), "grid": (5, 8)},
            r"corridor: a mask of shape \(4, 8\) does not fit grid \(5, 8\)",
        ),
        ({"dropoff_far_cells": -1}, "dropoff_far_cells"),
        ({"grid": (5, 0)}, "grid"),
    ],
)
def test_bad_options_raise_config_error(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        PaperController(**kwargs)  # type: ignore[arg-type]


def test_options_are_reported() -> None:
    opts = PaperController(tie="right").options
    assert opts["tie"] == "right" and opts["period_s"] == 0.25 and opts["corridor"] == "middle"
    assert opts["steer"] == "hold"


def test_command_validation_and_dict() -> None:
    assert Command(0.1, -0.2, "avoid").to_dict() == {"v": 0.1, "omega": -0.2, "reason": "avoid"}
    assert isinstance(Command(np.float32(0.5), 0, "clear").v, float)
    with pytest.raises(ValueError, match=r"Command\.v"):
        Command(float("nan"), 0.0, "clear")
    with pytest.raises(TypeError, match=r"Command\.omega"):
        Command(0.0, "1", "clear")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"Command\.reason"):
        Command(0.0, 0.0, "")
