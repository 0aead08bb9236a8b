"""``focusnav depth`` and ``focusnav bench`` command lines."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from focusnav.cli import main

FOCAL = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "focal"


def run(capsys, *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return rc, out, err


def _textures(shape=(60, 80), seed=0):
    rng = np.random.default_rng(seed)
    sharp = rng.integers(40, 216, shape).astype(np.float64)
    soft = (sharp + np.roll(sharp, 1, 0) + np.roll(sharp, 1, 1) + np.roll(sharp, 1, (0, 1))) / 4
    softer = (soft + np.roll(soft, 2, 0) + np.roll(soft, 2, 1) + np.roll(soft, 2, (0, 1))) / 4
    return [np.rint(a).astype(np.uint8) for a in (sharp, soft, softer)]


def test_example_text_and_json(capsys):
    rc, out, _ = run(capsys, "depth", "--example")
    assert rc == 0
    assert "40 of 40 cells match" in out
    assert out.splitlines()[0] == "F F F F F F F F"
    rc, out, _ = run(capsys, "depth", "--example", "--json")
    assert rc == 0
    data = json.loads(out)
    assert data["labels"] == data["truth"]
    assert set(data) >= {"labels", "margin", "sharpness", "measure", "grid"}
    assert data["grid"] == [5, 8] and len(data["labels"]) == 5 and len(data["labels"][0]) == 8


def test_files_grid_and_measure(capsys, tmp_path):
    near, mid, far = _textures()
    paths = []
    for name, im in (("a.png", far), ("b.png", mid), ("c.png", near)):
        Image.fromarray(im).save(tmp_path / name)
        paths.append(str(tmp_path / name))
    # Order nearest focus first: a.png (blurriest) is the nearest camera here, so the
    # sharpest image c.png is the farthest focus: label 0 everywhere.
    rc, out, _ = run(capsys, "depth", *paths, "--grid", "2x3", "--measure", "laplacian", "--json")
    assert rc == 0
    data = json.loads(out)
    assert data["labels"] == [[0, 0, 0], [0, 0, 0]]
    assert data["measure"] == "laplacian" and data["grid"] == [2, 3]


def test_rgb_frame_channels_r_nearest(capsys, tmp_path):
    near, mid, far = _textures()
    frame = np.stack([near, mid, far], axis=-1)  # R sharp = nearest focus sharpest
    Image.fromarray(frame).save(tmp_path / "frame.png")
    rc, out, _ = run(
        capsys, "depth", "--rgb", str(tmp_path / "frame.png"), "--grid", "2x2", "--json"
    )
    assert rc == 0
    assert json.loads(out)["labels"] == [[2, 2], [2, 2]]
    # Written by OpenCV (which takes BGR) from a BGR array: the file is the same RGB.
    import cv2

    cv2.imwrite(str(tmp_path / "cv.png"), frame[..., ::-1])
    rc, out, _ = run(capsys, "depth", "--rgb", str(tmp_path / "cv.png"), "--grid", "2x2", "--json")
    assert json.loads(out)["labels"] == [[2, 2], [2, 2]]


def test_bad_input_exit_2_names_file(capsys, tmp_path):
    near, mid, _ = _textures()
    Image.fromarray(near).save(tmp_path / "a.png")
    Image.fromarray(mid[:, :-1]).save(tmp_path / "b.png")
    (tmp_path / "junk.png").write_text("not an image")
    Image.fromarray(near).save(tmp_path / "grey.png")
    a, b = str(tmp_path / "a.png"), str(tmp_path / "b.png")
    cases = [
        (("depth", a, str(tmp_path / "nope.png")), "nope.png: no such file"),
        (("depth", a, b), "b.png: image is 79x60 pixels, expected 80x60 like"),
        (("depth", a, str(tmp_path / "junk.png")), "junk.png: not a readable image"),
        (("depth", a), "expected at least 2 image files"),
        (("depth", "--rgb", str(tmp_path / "grey.png")), "grey.png: is a greyscale image"),
        (("depth", "--example", "--grid", "5by8"), "--grid: expected ROWSxCOLS"),
        (("depth", "--example", "--measure", "sadd"), "did you mean 'sad'"),
        (("depth", "--example", "--grid", "100x100"), "too small for grid"),
        (("depth", "--example", "--min-margin", "0.5"), "min_margin"),
        (("depth", "--example", "--normalisation", str(tmp_path / "n.json")), "n.json: no such"),
    ]
    for argv, message in cases:
        rc, out, err = run(capsys, *argv)
        assert rc == 2, (argv, out, err)
        assert message in err, (argv, err)
        assert err.startswith("focusnav: error:"), err


def test_keyboard_files(capsys):
    paths = [FOCAL / "keyboard" / f"{i}.jpg" for i in ("32", "16", "01")]
    if not all(p.is_file() for p in paths):
        pytest.skip("real data not present")
    rc, out, _ = run(capsys, "depth", *map(str, paths), "--json")
    assert rc == 0
    labels = json.loads(out)["labels"]
    assert labels[4] == [2] * 8
    assert set(labels[0]) <= {0, -1}


def test_bench_merges_registered_benchmarks(capsys, monkeypatch):
    """``focusnav bench`` runs the perception and render benchmarks, in that order; it merges
    the dicts of the registered benchmarks (passing --quick on) and refuses a benchmark that
    repeats another's key, naming both."""
    from focusnav.cli import bench

    assert bench.BENCHMARKS == [bench.perception_bench, bench.render_bench]

    def first(quick: bool) -> dict:
        return {"a_ms": 1.0, "quick": quick}

    def second(quick: bool) -> dict:
        return {"b": 2}

    def clashing(quick: bool) -> dict:
        return {"b": 3, "a_ms": 4.0, "c": 5}

    monkeypatch.setattr(bench, "BENCHMARKS", [first, second])
    rc, out, err = run(capsys, "bench", "--quick", "--json")
    assert rc == 0
    assert json.loads(out) == {"a_ms": 1.0, "quick": True, "b": 2}
    assert "running first" in err and "running second" in err
    rc, out, _ = run(capsys, "bench", "--json")
    assert rc == 0 and json.loads(out)["quick"] is False
    monkeypatch.setattr(bench, "BENCHMARKS", [first, second, clashing])
    with pytest.raises(RuntimeError, match=r"^benchmark clashing repeats keys \['a_ms', 'b'\]$"):
        main(["bench", "--json"])


def test_bench_references_compute_the_same_sharpness():
    from focusnav import depth_map
    from focusnav.perception._bench import numpy_reference, opencv_reference
    from focusnav.perception._depth import _geometry
    from focusnav.perception._example import example_stack

    stack, _ = example_stack(shape=(97, 131), seed=2)
    re, ce, _ = _geometry(97, 131, 5, 8)
    ours = depth_map(stack).sharpness
    np.testing.assert_array_equal(numpy_reference(stack, re, ce), ours)
    np.testing.assert_array_equal(opencv_reference(stack, re, ce), ours)


def test_perception_bench_reports_the_promised_keys():
    from focusnav.perception._bench import perception_bench

    out = perception_bench(quick=True)
    for key in (
        "depth_map_ms",
        "numpy_reference_ms",
        "opencv_reference_ms",
        "memcpy_ms",
        "depth_map_normalised_ms",
        "pixel_normalised_reference_ms",
        "depth_map_tenengrad_ms",
        "depth_map_laplacian_ms",
        "depth_map_glvn_ms",
        "depth_map_float64_ms",
    ):
        assert out[key] > 0
    assert out["opencv_over_depth_map"] == pytest.approx(
        out["opencv_reference_ms"] / out["depth_map_ms"], rel=0.01
    )
    json.dumps(out)  # JSON-able


def test_example_on_another_grid_has_no_truth_to_compare(capsys):
    """The example's true depth is per cell of its 5x8 grid: on another grid the labels are
    printed without it (the comparison raised a broadcasting error)."""
    assert main(["depth", "--example", "--grid", "3x4"]) == 0
    text = capsys.readouterr().out
    assert "grid 3x4" in text and "synthetic example" not in text
    assert main(["depth", "--example", "--grid", "3x4", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["labels"]) == 3 and len(out["labels"][0]) == 4 and "truth" not in out
