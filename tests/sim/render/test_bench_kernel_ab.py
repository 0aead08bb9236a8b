"""benchmarks/bench_kernel_ab.py: two builds of the C kernel, timed and compared in one process."""

from __future__ import annotations

import json
import math

import pytest
from _render_helpers import load_benchmark

from focusnav.sim.render import _fast


def _module():  # type: ignore[no-untyped-def]
    return load_benchmark("bench_kernel_ab")


@pytest.mark.skipif(not _fast.available(), reason="C kernel not built")
def test_a_build_against_itself_gives_the_same_output(capsys: pytest.CaptureFixture[str]) -> None:
    from focusnav.sim.render import _defocus

    assert _fast._ck is not None
    imported = (_fast._ck, _defocus._ck)
    so = str(_fast._ck.__file__)
    assert _module().main([so, so, "--rounds", "1"]) == 0
    assert (_fast._ck, _defocus._ck) == imported  # the renderer's own kernel is back
    out = json.loads(capsys.readouterr().out)
    assert out["same_output"] is True and out["what"] == "cast"
    assert math.isfinite(out["after_over_before"]) and out["after_over_before"] > 0


def test_a_missing_build_is_a_clear_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert _module().main(["/nonexistent/before.so", "/nonexistent/after.so"]) == 2
    assert "no such kernel build" in capsys.readouterr().err
