"""Input cases through the public API: ``focusnav.depth_map`` and ``Pipeline``.

Perception must reject what it cannot judge with an error naming the argument; the pipeline
must turn the same inputs into a latched fault (never an exception to the actuator loop).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _safety_synth import FLOOR, SMALL_RIG, SynthStack

from focusnav import (
    Command,
    GainNormalisation,
    InputError,
    SafetyConfig,
    SafetyMonitor,
    depth_map,
)
from focusnav.runtime import Pipeline

DT = 0.25


def pipeline(**cfg) -> Pipeline:
    cfg.setdefault("floor_self_test", False)
    return Pipeline(rig=SMALL_RIG, monitor=SafetyMonitor(SafetyConfig(**cfg), rig=SMALL_RIG))


def fault_of(p: Pipeline, images) -> list[str]:
    r = p.step(0.0, images)
    assert r.state == "fault" and r.command == Command(0.0, 0.0, r.command.reason)
    return [e.split(":", 1)[0] for e in r.events]


# ------------------------------------------------------------------- dtypes
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32, np.float64])
def test_every_accepted_dtype_gives_the_same_labels(dtype, floor_source) -> None:
    f = floor_source.frame(np.random.default_rng(3), dtype=dtype)
    assert (depth_map(f).labels == FLOOR).all()
    p = pipeline()
    r = p.step(0.0, f)
    assert r.state == "ok" and (r.depth.labels == FLOOR).all()


@pytest.mark.parametrize("dtype", [bool, np.complex64, object])
def test_rejected_dtypes_are_named(dtype, floor_source) -> None:
    f = floor_source.frame(np.random.default_rng(3)).astype(dtype)
    name = np.dtype(dtype).name
    with pytest.raises(InputError, match=name):
        depth_map(f)
    p = pipeline()
    r = p.step(0.0, f)
    assert r.state == "fault" and name in r.events[0] and r.events[0].startswith("dtype")


def test_floats_in_0_255_match_uint8(floor_source) -> None:
    u8 = floor_source.frame(np.random.default_rng(4))
    a, b = depth_map(u8), depth_map(u8.astype(np.float64))
    assert (a.labels == b.labels).all()
    np.testing.assert_allclose(a.sharpness, b.sharpness)


# -------------------------------------------------------------- bad shapes
def test_mismatched_sizes(floor_source) -> None:
    f = floor_source.frame(np.random.default_rng(0))
    frames = [f[0], f[1], f[2][:, :-2]]
    with pytest.raises(InputError, match="images"):
        depth_map(frames)
    assert fault_of(pipeline(), frames) == ["shape_mismatch"]


@pytest.mark.parametrize(
    "bad",
    [
        np.zeros((120, 160), np.uint8),  # wrong ndim (2-D)
        np.zeros((3, 120, 160, 1), np.uint8),  # wrong ndim (4-D)
        np.zeros((3, 0, 160), np.uint8),  # empty
        np.zeros((3, 10, 12), np.uint8),  # smaller than the 5x8 grid
    ],
    ids=["ndim2", "ndim4", "empty", "smaller-than-grid"],
)
def test_wrong_ndim_empty_smaller_than_grid(bad) -> None:
    with pytest.raises(InputError):
        depth_map(bad)
    assert fault_of(pipeline(), bad) == ["bad_input"]


# ------------------------------------------------------- non-finite pixels
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_nan_inf_cells_invalid_and_pipeline_faults(value, floor_source) -> None:
    f = floor_source.frame(np.random.default_rng(0), dtype=np.float32)
    f[2, 100, 150] = value  # row 4, column 7
    d = depth_map(f)
    assert d.labels[4, 7] == -2 and (np.delete(d.labels.ravel(), 39) >= 0).all()
    assert fault_of(pipeline(), f) == ["nonfinite"]


# ----------------------------------------------------------- memory layout
def test_non_contiguous_read_only_memmap_unchanged_and_never_written(
    floor_source, tmp_path: Path
) -> None:
    f = floor_source.frame(np.random.default_rng(5))
    ref = depth_map(f)
    # non-contiguous: every other column of a wider stack
    wide = np.zeros((3, 120, 320), np.uint8)
    wide[:, :, ::2] = f
    view = wide[:, :, ::2]
    assert not view.flags.c_contiguous
    ro = f.copy()
    ro.flags.writeable = False
    path = tmp_path / "stack.u8"
    f.tofile(path)
    mm = np.memmap(path, dtype=np.uint8, mode="r", shape=f.shape)
    for arr in (view, ro, mm, np.asfortranarray(f)):
        before = np.array(arr, copy=True)
        d = depth_map(arr)
        assert (d.labels == ref.labels).all()
        np.testing.assert_array_equal(d.sharpness, ref.sharpness)
        np.testing.assert_array_equal(arr, before)
        p = pipeline()
        r = p.step(0.0, arr)
        assert r.state == "ok" and (r.depth.labels == ref.labels).all()
        np.testing.assert_array_equal(arr, before)
    assert path.read_bytes() == f.tobytes()


# ---------------------------------------------------------- scene threats
def test_textureless_scene_unknown_forward_is_treated_as_obstacle() -> None:
    blank = SynthStack(np.full((5, 8), -1, np.int8))  # plain paint: only sensor noise
    rng = np.random.default_rng(0)
    f = blank.frame(rng)
    d = depth_map(f)
    assert (d.labels == -1).all()
    # the monitor: an obstacle stop (auto-resume), never driving forward
    p = pipeline()
    rs = [p.step(k * DT, blank.frame(rng)) for k in range(6)]
    assert all(r.state == "obstacle_stop" and r.command.v == 0.0 for r in rs)
    assert rs[0].events[0] == (
        "obstacle_stop: 16 UNKNOWN and 0 INVALID cells in the forward corridor"
    )
    # the controller alone also refuses to drive forward into UNKNOWN
    from focusnav import PaperController

    assert PaperController().step(d.labels).v == 0.0
    # a textured floor again: resumes after resume_cycles clean cycles
    floor = SynthStack(FLOOR)
    rs = [p.step((6 + k) * DT, floor.frame(rng)) for k in range(4)]
    assert [r.state for r in rs] == ["obstacle_stop", "obstacle_stop", "ok", "ok"]


def test_misordered_focus_stack_caught_by_floor_self_test(floor_source) -> None:
    rng = np.random.default_rng(1)
    flipped = depth_map(floor_source.frame(rng)[::-1]).labels  # farthest first
    assert (flipped[3:] == 1).all() and (flipped[:3] == 2).all()  # medium stays, far -> close
    p = Pipeline(rig=SMALL_RIG)
    rs = [p.step(k * DT, floor_source.frame(rng)[::-1]) for k in range(5)]
    assert [r.state for r in rs] == ["obstacle_stop"] * 3 + ["fault"] * 2
    assert rs[3].events[0].startswith("floor_self_test: 100% of the cells the rig predicts far")
    assert "nearest focus first" in rs[3].events[0]
    assert all(r.command.v == 0 for r in rs)
    # the same stack in the right order passes
    p = Pipeline(rig=SMALL_RIG)
    assert [p.step(k * DT, floor_source.frame(rng)).state for k in range(5)][-1] == "ok"


def _low_margin(gain1: float, rng) -> tuple[np.ndarray, SynthStack]:
    s = SynthStack(sigma_step=0.4, seed=7)
    f = s.clean.copy()
    f[1] *= gain1
    return np.clip(f + rng.normal(0, 0.3, f.shape), 0, 255), s


def test_gain_mismatch_without_and_with_calibration() -> None:
    rng = np.random.default_rng(2)
    f, _ = _low_margin(1.0, rng)
    assert (depth_map(f).labels == FLOOR).all()
    g, _ = _low_margin(0.9, rng)  # the medium camera 10 % darker
    flipped = depth_map(g).labels != FLOOR
    assert flipped.sum() >= 2  # without calibration cells flip
    # calibration clip: broad brightness variation seen through the same mismatched gains
    yy, xx = np.mgrid[0:120, 0:160]
    clip = []
    for k in range(4):
        scene = 40 + 150 * (0.5 + 0.5 * np.sin(xx / (20 + 7 * k) + yy / (31 - 3 * k) + k))
        clip.append(np.stack([scene, 0.9 * scene, scene]))
    norm = GainNormalisation.fit(clip)
    np.testing.assert_allclose(norm.gain[1] / norm.gain[0], 1 / 0.9, rtol=2e-3)
    assert (depth_map(g, normalisation=norm).labels == FLOOR).all()
    p = Pipeline(rig=SMALL_RIG, normalisation=norm)
    rs = [p.step(k * DT, _low_margin(0.9, rng)[0]) for k in range(5)]
    assert rs[-1].state == "ok" and (rs[-1].depth.labels == FLOOR).all()


def test_global_dimming_down_to_darkness(floor_source) -> None:
    rng = np.random.default_rng(3)
    p = Pipeline(rig=SMALL_RIG)
    states, labels = [], []
    for k in range(40):
        light = max(0.0, 1.0 - k / 30)  # dims to black over 7.5 s
        r = p.step(k * DT, floor_source.frame(rng, gain=light))
        states.append(r.state)
        if r.depth is not None:
            labels.append(r.depth.labels)
        # never drives forward on a floor it cannot see
        if r.depth is not None and (r.depth.labels[3:] != FLOOR[3:]).any():
            assert r.command.v == 0.0, (k, r)
    assert states[4] == "ok" and states[-1] == "fault"
    assert any(e.kind == "dark" for e in p.monitor.faults)


def test_one_lens_obstructed(floor_source) -> None:
    from focusnav.sim.faults import FaultInjector

    rng = np.random.default_rng(6)
    inj = FaultInjector(["obstruct:camera=2:at=1.5:fraction=0.7"], n_cameras=3, rng=rng)
    p = Pipeline(rig=SMALL_RIG)
    rs = []
    for k in range(10):
        frame, stamps = inj.apply(k * DT, floor_source.frame(rng))
        rs.append(p.step(k * DT, frame, stamps=stamps))
    # the blob hides the far camera's texture: far cells read medium (a false floor) ...
    assert [r.state for r in rs[3:7]] == ["ok"] * 4 and (rs[6].depth.labels[2] == 1).all()
    # ... and the second obstructed stack latches (suspect_cycles = 2): 0.25 s after onset
    assert all(r.state == "fault" and r.command.v == 0 for r in rs[7:])
    assert {(e.kind, e.camera) for e in p.monitor.faults} == {
        ("brightness_mismatch", 2),
        ("sharpness_collapse", 2),
    }
