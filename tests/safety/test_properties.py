"""Hypothesis property tests of the safety-relevant invariants of perception, control and the
final clamp (DESIGN §8)."""

from __future__ import annotations

import math

import numpy as np
from _safety_synth import FLOOR
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from focusnav import (
    GainNormalisation,
    PaperController,
    Rig,
    SafetyConfig,
    SafetyMonitor,
    depth_map,
)
from focusnav.safety import clamp_command

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
V_MAX, OMEGA_MAX = 0.3048, 0.5236


@st.composite
def stacks(draw, *, dtype=None, n=None):
    """A random valid stack and grid: textured noise blurred differently per camera."""
    n = draw(st.integers(2, 4)) if n is None else n
    rows, cols = draw(st.integers(1, 5)), draw(st.integers(1, 8))
    h = draw(st.integers(3 * rows, 3 * rows + 30))
    w = draw(st.integers(3 * cols, 3 * cols + 30))
    dtype = (
        draw(st.sampled_from([np.uint8, np.uint16, np.float32, np.float64]))
        if dtype is None
        else dtype
    )
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    base = rng.uniform(0, 1, (h, w))
    imgs = []
    for _ in range(n):
        k = rng.integers(0, 3)
        im = base.copy()
        for _ in range(int(k)):  # a cheap box blur, k times
            im = (im + np.roll(im, 1, 0) + np.roll(im, 1, 1)) / 3
        imgs.append(im)
    full = 65535.0 if dtype == np.uint16 else 255.0
    stack = np.stack(imgs) * full * draw(st.floats(0.05, 1.0))
    if np.dtype(dtype).kind == "u":
        stack = np.rint(stack).astype(dtype)
    else:
        stack = stack.astype(dtype)
    return stack, (rows, cols)


@SETTINGS
@given(stacks())
def test_depth_map_total_on_valid_input(case) -> None:
    """Every valid stack (the strategy builds only valid ones) yields a well-formed map: no
    error, labels of the grid's shape in {-2, -1, 0..n-1}, one sharpness plane per camera."""
    stack, grid = case
    d = depth_map(stack, grid=grid)
    n = stack.shape[0]
    assert d.labels.shape == grid and d.labels.dtype == np.int8
    assert set(np.unique(d.labels)) <= {-2, -1, *range(n)}
    assert d.sharpness.shape == (n, *grid)


@SETTINGS
@given(
    stacks(dtype=np.float64, n=3),
    st.lists(st.floats(0.7, 1.2), min_size=3, max_size=3),
    st.lists(st.floats(-10.0, 10.0), min_size=3, max_size=3),
)
def test_affine_per_camera_invariance_with_normalisation(case, a, b) -> None:
    stack, grid = case
    # keep raw pixels clear of the clipping levels (judged on raw pixels, by design)
    stack = 40.0 + 160.0 * stack / max(float(stack.max()), 1e-9)
    a_, b_ = np.asarray(a)[:, None, None], np.asarray(b)[:, None, None]
    ref = depth_map(stack, grid=grid, normalisation=GainNormalisation.identity(3))
    moved = a_ * stack + b_
    norm = GainNormalisation(gain=1.0 / np.asarray(a), offset=-np.asarray(b) / np.asarray(a))
    got = depth_map(moved, grid=grid, normalisation=norm)
    # cells within rounding of the margin threshold may go either way; all others agree
    close_call = np.abs(ref.margin - 1.03) < 1e-6
    assert ((got.labels == ref.labels) | close_call).all()


@SETTINGS
@given(stacks(dtype=np.float64, n=3))
def test_swapping_nearest_and_farthest_swaps_close_and_far(case) -> None:
    stack, grid = case
    ref = depth_map(stack, grid=grid)
    sw = depth_map(stack[[2, 1, 0]], grid=grid)
    valid = ref.labels >= 0
    # exact ties between two cameras go to the nearer focus: skip them
    s = ref.sharpness
    tie = (s[0] == s[2]) | (s[0] == s[1]) | (s[1] == s[2])
    ok = valid & ~tie
    assert (sw.labels[ok] == 2 - ref.labels[ok]).all()
    assert ((sw.labels < 0) == (ref.labels < 0))[~tie].all()


@SETTINGS
@given(stacks(dtype=np.float32), st.data())
def test_nan_never_yields_a_valid_label_for_its_cell(case, data) -> None:
    stack, grid = case
    n, h, w = stack.shape
    cam, y, x = (
        data.draw(st.integers(0, n - 1)),
        data.draw(st.integers(0, h - 1)),
        data.draw(st.integers(0, w - 1)),
    )
    bad = data.draw(st.sampled_from([math.nan, math.inf, -math.inf]))
    stack = stack.copy()
    stack[cam, y, x] = bad
    d = depth_map(stack, grid=grid)
    rows, cols = grid
    r = next(i for i in range(rows) if i * h // rows <= y < (i + 1) * h // rows)
    c = next(j for j in range(cols) if j * w // cols <= x < (j + 1) * w // cols)
    assert d.labels[r, c] == -2


label_maps = arrays(np.int8, (5, 8), elements=st.integers(-2, 2))


def _cmd(labels):
    return PaperController().step(labels)


@SETTINGS
@given(label_maps)
def test_commands_finite_and_within_limits_for_any_label_map(labels) -> None:
    c = _cmd(labels)
    assert math.isfinite(c.v) and math.isfinite(c.omega)
    assert 0.0 <= c.v <= V_MAX and abs(c.omega) <= OMEGA_MAX + 1e-12
    # and through the monitor (clamp, corridor): still within limits
    m = SafetyMonitor(SafetyConfig(floor_self_test=False), rig=Rig())
    frames = np.random.default_rng(0).integers(20, 230, (3, 24, 32)).astype(np.uint8)
    m.check_frames(0.0, frames)
    m.check_depth(0.0, labels)
    out = m.command(0.0, c).command
    assert 0.0 <= out.v <= c.v and abs(out.omega) <= OMEGA_MAX


@SETTINGS
@given(label_maps, st.integers(0, 4), st.integers(2, 5))
def test_invalid_in_forward_corridor_gives_zero_speed(labels, r, c) -> None:
    labels = labels.copy()
    labels[r, c] = -2  # the controller's corridor: the middle half of the columns
    assert _cmd(labels).v == 0.0
    m = SafetyMonitor(SafetyConfig(floor_self_test=False), rig=Rig())
    lab = FLOOR.copy()
    lab[4, c + 2] = -2  # the monitor's corridor: the bottom rows, any column
    frames = np.random.default_rng(1).integers(20, 230, (3, 24, 32)).astype(np.uint8)
    m.check_frames(0.0, frames)
    m.check_depth(0.0, lab)
    assert m.command(0.0, _cmd(FLOOR)).command.v == 0.0


@SETTINGS
@given(
    label_maps,
    st.integers(0, 4),
    st.integers(0, 7),
    st.sampled_from(["closer", "unknown", "dropoff"]),
)
def test_a_change_toward_danger_never_increases_forward_speed(labels, r, c, change) -> None:
    lab = labels.copy()
    bottom = r >= 3
    old = int(lab[r, c])
    if change == "closer":
        # top rows: nearer than before; bottom rows (where medium is the floor): to close
        assume(old >= 0 and old < 2 and (not bottom or old == 1))
        lab[r, c] = 2 if bottom else old + 1
    elif change == "unknown":
        assume(old != -1)
        lab[r, c] = -1
    else:  # the dropoff sign: far instead of medium in the bottom two rows
        assume(bottom and old == 1)
        lab[r, c] = 0
    assert _cmd(lab).v <= _cmd(labels).v


@SETTINGS
@given(
    st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10, 10)),
    st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10, 10)),
)
def test_final_clamp_always_finite_within_limits(v, omega) -> None:
    cmd, finite = clamp_command(v, omega, v_min=0.0, v_max=V_MAX, omega_max=OMEGA_MAX, reason="x")
    assert 0.0 <= cmd.v <= V_MAX and abs(cmd.omega) <= OMEGA_MAX
    if not (math.isfinite(float(v)) and math.isfinite(float(omega))):
        assert not finite and (cmd.v, cmd.omega) == (0.0, 0.0)
