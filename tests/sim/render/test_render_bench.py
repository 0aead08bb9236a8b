"""``focusnav bench``'s render part reports the keys the issue and the README name."""

from __future__ import annotations

import json
import math

import pytest

from focusnav.sim.render import _fast, _malloc
from focusnav.sim.render._bench import render_bench


@pytest.mark.timeout(300)
def test_the_render_bench_reports_the_promised_keys() -> None:
    out = render_bench(quick=True)
    for key in (
        "render_ms",
        "reference_layered_render_ms",
        "render_wall_ms",
        "render_threaded_wall_ms",
        "step_ms",
    ):
        assert math.isfinite(out[key]) and out[key] > 0, key
    assert out["render_speedup"] == pytest.approx(
        out["reference_layered_render_ms"] / out["render_ms"], rel=0.01
    )
    assert out["step_scenario"] == "empty-floor" and out["step_cycles"] > 0
    assert out["render_backend"] in ("c", "numpy")
    assert out["render_kernel_isa"] == _fast.isa()
    assert out["render_malloc_tuned"] is _malloc.keep_freed_memory()
    assert (out["render_goal_ms"], out["step_goal_ms"]) == (40.0, 60.0)
    assert out["render_goal_met"] is (out["render_ms"] <= 40.0 and out["step_ms"] <= 60.0)
    # the fast renderer against the reference renderer at the near box's outline: the
    # README's bounds (RMS < 0.010 on [0, 1] radiance, crop sharpness within 3 %)
    assert 0 < out["render_error_rms"] < 0.010
    assert 0 <= out["render_error_sharpness"] < 0.03
    assert out["render_reference_samples"] == 128
    json.dumps(out)  # JSON-able
