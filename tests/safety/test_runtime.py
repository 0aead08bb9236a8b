"""Pipeline: the shared runtime loop, end to end with the real perception and controller."""

from __future__ import annotations

import numpy as np
import pytest
from _safety_synth import FLOOR, SynthStack

from focusnav import Command, ConfigError, InputError, PaperController, Rig, SafetyConfig
from focusnav.runtime import Pipeline, StepResult

DT = 0.25


def test_bare_floor_drives_after_self_test(rig, floor_source, rng) -> None:
    p = Pipeline(rig=rig)
    rs = [p.step(k * DT, floor_source.frame(rng)) for k in range(8)]
    assert all(isinstance(r, StepResult) for r in rs)
    assert [r.command.reason for r in rs[:3]] == ["self_test"] * 3
    assert [r.state for r in rs[3:]] == ["ok"] * 5
    assert rs[-1].command == Command(0.3048, 0.0, "clear")
    assert (rs[-1].depth.labels == FLOOR).all() and rs[-1].raw is not None
    assert rs[-1].latency_s > 0 and rs[-1].t == 7 * DT


def test_exception_inside_perception_is_a_latched_fault(rig, floor_source, rng) -> None:
    calls = []

    def flaky(images, **kw):
        calls.append(1)
        if len(calls) == 6:
            raise RuntimeError("sensor driver exploded")
        from focusnav import depth_map

        return depth_map(images, **kw)

    p = Pipeline(rig=rig, perception=flaky)
    rs = [p.step(k * DT, floor_source.frame(rng)) for k in range(10)]
    assert rs[4].state == "ok" and rs[4].command.v > 0
    assert rs[5].state == "fault" and rs[5].depth is None and rs[5].raw is None
    assert rs[5].events == ("perception_error: RuntimeError: sensor driver exploded",)
    assert all(
        r.state == "fault" and r.command == Command(0.0, 0.0, "fault:perception_error")
        for r in rs[5:]
    )
    p.reset()  # explicit reset re-runs the self-test, then drives again
    rs = [p.step((10 + k) * DT, floor_source.frame(rng)) for k in range(5)]
    assert rs[-1].state == "ok" and rs[-1].command.v > 0


def test_perception_input_error_is_caught(rig, rng) -> None:
    def strict(images, **kw):
        raise InputError("images: nope")

    p = Pipeline(rig=rig, perception=strict)
    r = p.step(0.0, SynthStack().frame(rng))
    assert r.state == "fault" and r.events == ("perception_error: InputError: images: nope",)


def test_exception_inside_controller_is_a_latched_fault(rig, floor_source, rng) -> None:
    class Broken:
        def step(self, labels):
            raise ZeroDivisionError("oops")

    cfg = SafetyConfig(floor_self_test=False)
    from focusnav import SafetyMonitor

    p = Pipeline(rig=rig, controller=Broken(), monitor=SafetyMonitor(cfg, rig=rig))
    r = p.step(0.0, floor_source.frame(rng))
    assert r.state == "fault" and r.events == ("controller_error: ZeroDivisionError: oops",)
    assert r.command == Command(0.0, 0.0, "fault:controller_error")


def test_bug_in_monitor_still_stops(rig, floor_source, rng, monkeypatch) -> None:
    p = Pipeline(rig=rig)

    def boom(*a, **k):
        raise KeyError("bug")

    monkeypatch.setattr(p.monitor, "check_depth", boom)
    r = p.step(0.0, floor_source.frame(rng))
    assert r.state == "fault" and r.command == Command(0.0, 0.0, "fault:monitor_error")
    monkeypatch.undo()
    assert p.step(DT, floor_source.frame(rng)).state == "fault"  # latched


def test_garbage_images_never_raise(rig, rng) -> None:
    p = Pipeline(rig=rig)
    for k, junk in enumerate(
        [
            "not an image",
            3.5,
            [None, None, None],
            np.zeros((2, 2)),
            np.zeros((3, 120, 160), dtype=bool),
            np.zeros((3, 120, 160), dtype=object),
        ]
    ):
        r = p.step(k * DT, junk)  # type: ignore[arg-type]
        assert r.state == "fault" and r.command.v == 0 and r.command.omega == 0


def test_controller_sees_the_labels(rig, rng) -> None:
    lab = FLOOR.copy()
    lab[4, 0] = 2  # something close at the bottom left: turn right, slow
    seen = []

    class Spy(PaperController):
        def step(self, labels):
            seen.append(np.array(labels))
            return super().step(labels)

    from focusnav import SafetyMonitor

    mon = SafetyMonitor(SafetyConfig(floor_self_test=False), rig=rig)
    p = Pipeline(rig=rig, controller=Spy(), monitor=mon)
    r = p.step(0.0, SynthStack(lab).frame(rng))
    assert (seen[0] == lab).all()
    assert r.command.omega < 0 and 0 < r.command.v < 0.3048  # REP-103: obstacle left -> right


def test_pipeline_validates_its_parts(rig) -> None:
    from focusnav import Rig, SafetyMonitor

    with pytest.raises(ConfigError, match="rig"):
        Pipeline(rig="paper")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="controller"):
        Pipeline(rig=rig, controller=object())
    with pytest.raises(ConfigError, match="monitor: built for"):
        Pipeline(rig=rig, monitor=SafetyMonitor(rig=Rig(grid=(4, 8))))


# ------------------------------------------------------- construction checks (API review)
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"measure": "tenengard"}, r"Pipeline: measure: .*did you mean 'tenengrad'"),
        ({"depth_options": {"noise_sgima": 1}}, r"unknown option 'noise_sgima'"),
        ({"depth_options": {"noise_sigma": -1}}, r"noise_sigma: expected >= 0"),
        ({"depth_options": {"measure": "tenengrad"}}, r"'measure' is an argument of Pipeline"),
        ({"depth_options": {"grid": (4, 6)}}, r"'grid' is an argument of Pipeline"),
        ({"depth_options": [("noise_sigma", 1)]}, r"depth_options: expected a mapping"),
        ({"normalisation": "gain.json"}, r"normalisation: expected a GainNormalisation"),
        ({"controller": PaperController}, r"got the class PaperController; pass an instance"),
        ({"controller": PaperController(grid=(4, 6))}, r"built for grid \(4, 6\)"),
        ({"controller": PaperController(n_labels=4)}, r"n_labels=4, but the rig's 3 cameras"),
        ({"grid": 5}, r"grid: expected \(rows, cols\)"),
        ({"perception": "depth_map"}, r"perception: expected a callable"),
    ],
)
def test_bad_pipeline_options_are_refused_when_it_is_built(kwargs: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        Pipeline(rig=Rig(), **kwargs)


def test_a_normalisation_for_other_cameras_is_refused_when_built() -> None:
    from focusnav import GainNormalisation

    with pytest.raises(ConfigError, match="normalisation is for 2 cameras"):
        Pipeline(rig=Rig(), normalisation=GainNormalisation.identity(2))


def test_default_controller_has_one_label_per_camera() -> None:
    rig = Rig(focus_m=(0.4, 0.7, 1.0, 2.0))
    assert Pipeline(rig=rig).controller.options["n_labels"] == 4


def test_step_time_of_a_numpy_scalar_is_kept() -> None:
    p = Pipeline(rig=Rig())
    stack = np.zeros((3, 480, 640), np.uint8)
    assert p.step(np.float32(0.5), stack).t == 0.5
    assert p.step(np.int64(1), stack).t == 1.0


def test_a_grid_less_controller_is_checked_on_the_pipelines_grid() -> None:
    with pytest.raises(ConfigError, match=r"controller: .*mask of shape \(2,\) does not fit"):
        Pipeline(rig=Rig(), controller=PaperController(corridor=[True, False]))
    with pytest.raises(ConfigError, match=r"controller: .*dropoff_far_cells: 100 of the 16"):
        Pipeline(rig=Rig(), controller=PaperController(dropoff_far_cells=100))


@pytest.mark.parametrize("stamps", [[True, True, True], [["0", "0", "0"]], [[0.0, 0.0, 0.0]]])
def test_stamps_that_are_not_one_number_per_camera_are_bad_input(stamps: object) -> None:
    p = Pipeline(rig=Rig())
    r = p.step(0.0, np.zeros((3, 480, 640), np.uint8), stamps=stamps)  # type: ignore[arg-type]
    assert r.state == "fault" and r.events[0].startswith("bad_input: stamps")
