"""benchmarks/bench_render_phases.py splits a render into phases without double counting."""

from __future__ import annotations

import sys

import pytest
from _render_helpers import load_benchmark


@pytest.fixture(scope="module")
def bench():
    yield load_benchmark("bench_render_phases")
    sys.modules.pop("bench_render_phases", None)


@pytest.mark.parametrize("uniform", [False, True])
def test_phases_are_positive_and_fit_inside_the_render(bench, uniform):
    out = bench.phases(frames=1, uniform_textures=uniform)
    named = [out[k] for k in ("cast_ms", "cast_hidden_ms", "defocus_ms", "sensor_ms")]
    assert all(v > 0 for v in named), out
    # the phases are disjoint calls inside render(): together no more than the whole
    assert out["other_ms"] >= -0.01 * out["total_ms"], out
    assert 0 < out["filter_ms"] < out["defocus_ms"], out
    assert out["uniform_textures"] is uniform


def test_bad_frames_is_refused(bench, capsys):
    with pytest.raises(SystemExit) as exc:
        bench.main(["--frames", "0"])
    assert exc.value.code == 2
    assert "--frames: expected a positive integer, got 0" in capsys.readouterr().err


def test_uniform_textures_keeps_the_scene_but_its_textures(bench):
    from focusnav.sim.render._bench import bench_scene

    scene = bench_scene()
    flat = bench._textureless(scene)
    assert {p.material.texture for p in flat.primitives} == {"paint"}
    assert len({p.material.texture for p in scene.primitives}) > 1
    for a, b in zip(scene.primitives, flat.primitives, strict=True):
        assert (a.material.albedo, a.material.contrast) == (b.material.albedo, b.material.contrast)
        assert (type(a), a.z0, a.z1) == (type(b), b.z0, b.z1)
