"""The Stack contract and timestamp pairing."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from focusnav import InputError
from focusnav.io import Stack, StampPairer


def test_stack_validates_shapes() -> None:
    with pytest.raises(InputError, match=r"expected an \(n, H, W\) array"):
        Stack(images=np.zeros((4, 4)), stamps=np.zeros(1), index=0)
    with pytest.raises(InputError, match=r"stamps: expected shape \(3,\), got \(2,\)"):
        Stack(images=np.zeros((3, 4, 4)), stamps=np.zeros(2), index=0)
    s = Stack(images=np.zeros((3, 4, 4)), stamps=[1.0, 2.0, 1.5], index=7)
    assert s.n == 3 and s.t == 2.0 and s.stamps.dtype == np.float64


def test_pairer_exact_sets_and_drops() -> None:
    p = StampPairer(3, slop=0.01, names=["near", "medium", "far"])
    assert p.push(0, 0.000, "a0") == []
    assert p.push(1, 0.004, "b0") == []
    sets = p.push(2, 0.009, "c0")
    assert sets == [((0.0, "a0"), (0.004, "b0"), (0.009, "c0"))]
    # near frame at 0.100 has no medium partner: medium jumps to 0.200
    assert p.push(0, 0.100, "a1") == []
    assert p.push(2, 0.201, "c1") == []
    assert p.push(1, 0.200, "b1") == []  # a1 dropped: cannot pair with b1 or c1
    assert p.dropped == [1, 0, 0]
    assert "near" in p.drop_notes[-1]
    assert p.push(0, 0.205, "a2") == [((0.205, "a2"), (0.2, "b1"), (0.201, "c1"))]
    assert p.pending() == 0


def test_pairer_rejects_bad_arguments() -> None:
    with pytest.raises(InputError, match="slop"):
        StampPairer(3, slop=-1.0)
    with pytest.raises(InputError, match="stream index"):
        StampPairer(2, slop=0.0).push(2, 0.0, None)


@given(
    st.lists(
        st.tuples(st.integers(0, 2), st.floats(0, 0.5, allow_nan=False)), min_size=0, max_size=60
    ),
    st.floats(0, 0.05),
)
def test_pairer_invariants(pushes: list[tuple[int, float]], slop: float) -> None:
    p = StampPairer(3, slop=slop, max_queue=1000)
    last = [-1.0, -1.0, -1.0]
    accepted = 0
    out = []
    for k, dt in pushes:
        stamp = last[k] + dt if last[k] >= 0 else dt
        last[k] = stamp
        accepted += 1
        out.extend(p.push(k, stamp, (k, stamp)))
    for group in out:
        stamps = [s for s, _ in group]
        assert max(stamps) - min(stamps) <= slop
        assert [item[0] for _, item in group] == [0, 1, 2]
    for k in range(3):  # each stream's emitted items are in time order
        seq = [group[k][0] for group in out]
        assert seq == sorted(seq)
    assert 3 * len(out) + sum(p.dropped) + p.pending() == accepted
