"""benchmarks/bench_defocus_ab.py: an earlier defocus module against today's, in one process."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from _render_helpers import load_benchmark

from focusnav.sim.render import _defocus, _fast, _renderer


def _module():  # type: ignore[no-untyped-def]
    return load_benchmark("bench_defocus_ab")


@pytest.mark.skipif(not _fast.available(), reason="C kernel not built")
def test_todays_defocus_against_itself_gives_the_same_frames(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert _defocus._ck is not None
    today = _renderer._DEFOCUS["fast"]
    argv = [_defocus.__file__, str(_defocus._ck.__file__), "--rounds", "1"]
    assert _module().main(argv) == 0
    assert _renderer._DEFOCUS["fast"] is today  # the renderer's own defocus is back
    out = json.loads(capsys.readouterr().out)
    assert out["same_output"] is True and out["scene"] == "bench" and out["clock"] == "cpu"
    assert math.isfinite(out["after_over_before"]) and out["after_over_before"] > 0


@pytest.mark.skipif(not _fast.available(), reason="C kernel not built")
def test_a_defocus_that_changes_the_frames_is_told_apart(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A module whose base blur is a little wider gives other frames: same_output false."""
    assert _defocus._ck is not None
    src = Path(_defocus.__file__).read_text()
    changed = src.replace("def defocus(", "def _defocus_today(", 1) + (
        "\n\ndef defocus(*args, **kw):  # type: ignore[no-untyped-def]\n"
        "    kw['base_sigma_px'] = kw.get('base_sigma_px', 0.5) * 1.5\n"
        "    return _defocus_today(*args, **kw)\n"
    )
    path = tmp_path / "wider_defocus.py"
    path.write_text(changed)
    assert _module().main([str(path), str(_defocus._ck.__file__), "--rounds", "1"]) == 0
    assert json.loads(capsys.readouterr().out)["same_output"] is False


def test_missing_inputs_are_clear_errors(capsys: pytest.CaptureFixture[str]) -> None:
    assert _module().main(["/nonexistent/_defocus.py", "/nonexistent/before.so"]) == 2
    assert "no such kernel build" in capsys.readouterr().err
    if _fast.available():
        assert _defocus._ck is not None
        so = str(_defocus._ck.__file__)
        assert _module().main(["/nonexistent/_defocus.py", so]) == 2
        assert "no such defocus module" in capsys.readouterr().err
        assert _module().main([_defocus.__file__, so, "--scene", "doorwy", "--rounds", "1"]) == 2
        assert "doorway" in capsys.readouterr().err  # the did-you-mean
