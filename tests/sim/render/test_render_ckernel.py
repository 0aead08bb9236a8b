"""The C kernel computes what the NumPy ray caster computes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from focusnav import Rig
from focusnav.sim.primitives import Box, Cylinder, Material, Scene
from focusnav.sim.render import Renderer, _fast

pytestmark = pytest.mark.skipif(not _fast.available(), reason="C kernel not built")


def test_c_and_numpy_backends_agree() -> None:
    rig = Rig(width_px=160, height_px=120)
    scene = Scene(
        (
            Box(x=0, y=0, lx=20, ly=20, z0=-0.1, z1=0.0, kind="floor", material=Material("tiles")),
            Box(
                x=1.2,
                y=0.3,
                lx=0.4,
                ly=0.3,
                z0=0.0,
                z1=0.6,
                yaw=0.5,
                material=Material("wall_rich"),
            ),
            Box(x=2.0, y=-0.5, lx=0.8, ly=0.5, z0=0.4, z1=0.45, material=Material("concrete")),
            Cylinder(x=1.0, y=-0.3, radius=0.15, z0=0.0, z1=1.7, kind="person"),
        )
    )
    pose = (0.1, -0.05, 0.15)
    a = Renderer(rig, backend="numpy").render(scene, pose, rng=np.random.default_rng(0))
    b = Renderer(rig, backend="c").render(scene, pose, rng=np.random.default_rng(0))
    np.testing.assert_array_equal(a.depth, b.depth)
    np.testing.assert_allclose(a.radiance, b.radiance, atol=1e-5)
    np.testing.assert_allclose(a.blurred, b.blurred, atol=1e-4)


@pytest.mark.parametrize(
    ("with_hidden", "occlusion"), [(False, "over"), (True, "over"), (True, "summed")]
)
def test_c_and_numpy_layer_loops_agree(
    monkeypatch: pytest.MonkeyPatch, with_hidden: bool, occlusion: str
) -> None:
    """The banded compositor's per-pixel loops (layer weights, coverage, nearer-layer
    coverage, "over") give the same image in C and in NumPy."""
    from focusnav.sim.render import DefocusOptics, _defocus, defocus

    optics = DefocusOptics(slope_px=8.0, focus_dioptre=1.0)
    rng = np.random.default_rng(5)
    h, w = 90, 120
    rad = rng.random((h, w), dtype=np.float32)
    # a ramp (a floor: every layer a band) with near blocks in front of it
    dio = np.linspace(0.3, 2.0, h)[:, None] * np.ones((1, w))
    dio[20:50, 30:60] = 2.6
    dio[60:80, 80:110] = 0.0
    hidden = None
    if with_hidden:
        dio2 = np.full((h, w), np.nan)
        dio2[20:50, 30:60] = np.linspace(0.3, 2.0, h)[20:50, None]
        hidden = (rng.random((h, w), dtype=np.float32), dio2)
    a = defocus(rad, dio, optics, hidden=hidden, fill_occlusion=occlusion)
    monkeypatch.setattr(_defocus, "_ck", None)
    b = defocus(rad, dio, optics, hidden=hidden, fill_occlusion=occlusion)
    np.testing.assert_array_equal(a, b)


@settings(max_examples=200, deadline=None)
@given(
    layers=st.lists(st.sampled_from([0.0, 0.25, 0.5, 1.0, 1.5, 2.5]), min_size=1, max_size=7),
    values=st.lists(
        st.sampled_from([np.nan, np.inf, -1.0, 0.0, 0.1, 0.25, 0.5, 0.7, 1.0, 1.5, 2.5, 4.0]),
        min_size=1,
        max_size=60,
    ),
    width=st.integers(1, 12),
)
def test_c_layer_weights_equal_numpys(layers: list[float], values: list[float], width: int) -> None:
    """Each pixel's lower layer and weight, and their extremes per row and column, are the
    NumPy twin's: neighbours reusing each other's layer (the C kernel's shortcut) included,
    with NaN, infinite, repeated and out-of-range depths and repeated layers."""
    from focusnav.sim.render import _defocus

    lay = np.sort(np.asarray(layers, dtype=np.float64))
    rows = -(-len(values) // width)
    dio = np.resize(np.asarray(values, dtype=np.float64), (rows, width))
    rad = np.zeros(dio.shape, dtype=np.float32)
    c = _defocus._Bands(dio, lay, rad)
    ck = _defocus._ck
    try:
        _defocus._ck = None
        p = _defocus._Bands(dio, lay, rad)
    finally:
        _defocus._ck = ck
    np.testing.assert_array_equal(c.j, p.j)
    np.testing.assert_array_equal(c.w32.view(np.uint32), p.w32.view(np.uint32))
    for name in ("rmin", "rmax", "cmin", "cmax"):
        np.testing.assert_array_equal(getattr(c, name), getattr(p, name))
    # each layer's window: the first and last rows and columns whose range of lower
    # layers reaches k - 1 or k
    for k in range(lay.size):
        rows = [r for r in range(dio.shape[0]) if c.rmin[r] <= k and c.rmax[r] >= k - 1]
        cols = [q for q in range(dio.shape[1]) if c.cmin[q] <= k and c.cmax[q] >= k - 1]
        want = (rows[0], rows[-1] + 1, cols[0], cols[-1] + 1) if rows and cols else None
        assert c.box(k) == want, k
        assert p.box(k) == want


@settings(max_examples=100, deadline=None)
@given(
    boxes=st.lists(
        st.tuples(st.integers(0, 20), st.integers(1, 12), st.integers(0, 30), st.integers(1, 12)),
        min_size=1,
        max_size=8,
    ),
    seed=st.integers(0, 2**16),
)
def test_c_piece_sum_and_composite_equal_numpys(
    boxes: list[tuple[int, int, int, int]], seed: int
) -> None:
    """A layer's pieces summed into the frame-sized scratch and composited on the union of
    their (overlapping) boxes give the NumPy twin's accumulators bit for bit, and leave the
    scratch zero."""
    from focusnav.sim.render import _defocus

    h, w = 32, 40
    rng = np.random.default_rng(seed)
    wins = [(r, min(r + dr, h), c, min(c + dc, w)) for r, dr, c, dc in boxes]
    pieces = [rng.random((b[1] - b[0] + 3, b[3] - b[2] + 2, 2), dtype=np.float32) for b in wins]
    acc0 = rng.random((2, h, w), dtype=np.float32)
    out = []
    ck = _defocus._ck
    for backend in (ck, None):
        _defocus._ck = backend
        try:
            acc_c, acc_a = acc0[0].copy(), acc0[1].copy()
            scratch = np.zeros((h, w, 2), dtype=np.float32)
            for b, p in zip(wins, pieces, strict=True):
                _defocus._add_window(scratch, b, p, (2, 1))
            _defocus._over_boxes(acc_c, acc_a, scratch, wins)
            assert not scratch.any()
            out.append((acc_c, acc_a))
        finally:
            _defocus._ck = ck
    for x, y in zip(*out, strict=True):
        np.testing.assert_array_equal(x.view(np.uint32), y.view(np.uint32))
    # and the composite changed the accumulators where the pieces were
    assert not np.array_equal(out[0][0], acc0[0])


@settings(max_examples=150, deadline=None)
@given(
    values=st.lists(st.floats(0.0, 4.0), min_size=1, max_size=80),
    repeat=st.integers(1, 30),
    step_px=st.sampled_from([0.25, 0.5, 1.0]),
)
def test_c_layer_plan_equals_numpys(values: list[float], repeat: int, step_px: float) -> None:
    """The layers planned from the C kernel's histogram of dioptres (which keeps a bin's
    extremes in registers while neighbouring pixels stay in it) are the NumPy twin's, for
    depths that jump about and for runs of repeated depths."""
    from focusnav.sim.render import DefocusOptics, _defocus

    optics = DefocusOptics(slope_px=8.0, focus_dioptre=1.0)
    dio = np.repeat(np.asarray(values, dtype=np.float64), repeat)[None, :]
    c = _defocus.plan_layers(dio, optics, step_px=step_px)
    ck = _defocus._ck
    try:
        _defocus._ck = None
        p = _defocus.plan_layers(dio, optics, step_px=step_px)
    finally:
        _defocus._ck = ck
    np.testing.assert_array_equal(c.view(np.uint64), p.view(np.uint64))
    assert c[0] == dio.min()
    if dio.max() - dio.min() > 1e-12:  # else the one layer of a flat field
        assert c[-1] == dio.max()


@settings(max_examples=150, deadline=None)
@given(
    src=st.tuples(st.integers(0, 10), st.integers(1, 12), st.integers(0, 10), st.integers(1, 12)),
    part=st.tuples(st.integers(0, 11), st.integers(0, 11), st.integers(0, 11), st.integers(0, 11)),
    dst=st.tuples(st.integers(0, 24), st.integers(1, 12), st.integers(0, 24), st.integers(1, 12)),
)
def test_c_two_channel_window_equals_numpys(
    src: tuple[int, int, int, int],
    part: tuple[int, int, int, int],
    dst: tuple[int, int, int, int],
) -> None:
    """A layer's colour and coverage laid out as one two-channel window for the filter: the
    C kernel's copy is the NumPy twin's, zero outside the part asked for, for windows that
    overlap the layer's partly, wholly or not at all."""
    from focusnav.sim.render import _defocus

    s = (src[0], src[0] + src[1], src[2], src[2] + src[3])
    r0, r1 = sorted((s[0] + part[0] % src[1], s[0] + part[1] % (src[1] + 1)))
    c0, c1 = sorted((s[2] + part[2] % src[3], s[2] + part[3] % (src[3] + 1)))
    p = (r0, r1, c0, c1)
    d = (dst[0], dst[0] + dst[1], dst[2], dst[2] + dst[3])
    rng = np.random.default_rng(sum(src) + 7 * sum(dst))
    c = rng.random((src[1], src[3]), dtype=np.float32) + 0.5
    a = rng.random((src[1], src[3]), dtype=np.float32) + 0.5
    got = _defocus._pair(c, a, s, d, part=p)
    ck = _defocus._ck
    try:
        _defocus._ck = None
        want = _defocus._pair(c, a, s, d, part=p)
    finally:
        _defocus._ck = ck
    np.testing.assert_array_equal(got, want)
    # the window holds exactly the part's pixels that fall inside it
    inside = max(0, min(r1, d[1]) - max(r0, d[0])) * max(0, min(c1, d[3]) - max(c0, d[2]))
    assert np.count_nonzero(got[..., 1]) == inside
