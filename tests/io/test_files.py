"""ImageFileSource on real encoded files; the keyboard focal stack end to end."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from _media import KEYBOARD, keyboard, require_keyboard, texture, write_video

from focusnav import InputError
from focusnav.io import ImageFileSource, VideoSource
from focusnav.perception import depth_map


def _write(path: Path, img: np.ndarray) -> Path:
    assert cv2.imwrite(str(path), img)
    return path


def test_one_glob_grouped_n_at_a_time(tmp_path: Path) -> None:
    rng = np.random.default_rng(10)
    imgs = [texture(rng) for _ in range(6)]
    for i, img in enumerate(imgs):
        _write(tmp_path / f"{i // 3:03d}_{i % 3}.png", img)
    with ImageFileSource(str(tmp_path / "*.png"), n=3, period=0.5) as src:
        stacks = list(src)
    assert len(stacks) == 2 and src.n == 3
    np.testing.assert_array_equal(stacks[1].images[2], imgs[5])
    np.testing.assert_allclose(stacks[1].stamps, 0.5)


def test_one_glob_per_camera_sorted(tmp_path: Path) -> None:
    rng = np.random.default_rng(11)
    imgs = {(cam, i): texture(rng) for cam in ("near", "medium", "far") for i in range(3)}
    for (cam, i), img in imgs.items():
        _write(tmp_path / f"{cam}_{i}.png", img)
    globs = [str(tmp_path / f"{cam}_*.png") for cam in ("near", "medium", "far")]
    with ImageFileSource(per_camera=globs) as src:
        stacks = list(src)
    assert len(stacks) == 3
    np.testing.assert_array_equal(stacks[2].images[0], imgs[("near", 2)])
    np.testing.assert_array_equal(stacks[0].images[1], imgs[("medium", 0)])


def test_sixteen_bit_png_keeps_depth(tmp_path: Path) -> None:
    rng = np.random.default_rng(12)
    imgs = [rng.integers(0, 65536, (40, 50), dtype=np.uint16) for _ in range(2)]
    paths = [_write(tmp_path / f"{k}.png", im) for k, im in enumerate(imgs)]
    with ImageFileSource(paths, n=2) as src:
        (s,) = list(src)
    assert s.images.dtype == np.uint16
    np.testing.assert_array_equal(s.images[1], imgs[1])


def test_rgb_files_r_is_nearest(tmp_path: Path) -> None:
    rng = np.random.default_rng(13)
    near, medium, far = texture(rng), texture(rng), texture(rng)
    _write(tmp_path / "f.png", np.dstack([far, medium, near]))  # cv2 writes BGR
    with ImageFileSource(tmp_path / "f.png", layout="rgb") as src:
        (s,) = list(src)
    for got, want in zip(s.images, (near, medium, far), strict=True):
        np.testing.assert_array_equal(got, want)


def test_file_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="matches no file"):
        ImageFileSource(str(tmp_path / "*.png"))
    rng = np.random.default_rng(14)
    for k in range(4):
        _write(tmp_path / f"{k}.png", texture(rng))
    with pytest.raises(InputError, match=r"4 files do not group into stacks of n=3"):
        ImageFileSource(str(tmp_path / "*.png"), n=3)
    with pytest.raises(InputError, match="different file counts"):
        ImageFileSource(per_camera=[str(tmp_path / "[012].png"), str(tmp_path / "3.png")])
    (tmp_path / "bad.png").write_bytes(b"\x89PNG broken")
    with (
        pytest.raises(InputError, match=r"bad\.png"),
        ImageFileSource([tmp_path / "0.png", tmp_path / "bad.png"], n=2) as src,
    ):
        list(src)


def test_keyboard_files_read_far_top_close_bottom() -> None:
    require_keyboard()
    paths = [KEYBOARD / f"{k}.jpg" for k in ("32", "16", "01")]
    with ImageFileSource(paths, n=3) as src:
        (s,) = list(src)
    assert s.images.shape == (3, 720, 1280)
    labels = depth_map(s.images).labels
    assert (labels[0] == 0).sum() >= 6  # far at the top
    assert (labels[-1] == 2).sum() >= 6  # close at the bottom


def test_keyboard_rgb_video_matches_files(tmp_path: Path) -> None:
    near, medium, far = keyboard(["32", "16", "01"], size=(640, 360))
    write_video(tmp_path / "rgb.avi", [np.dstack([far, medium, near])] * 2)
    with VideoSource(tmp_path / "rgb.avi", layout="rgb") as src:
        stacks = list(src)
    direct = depth_map([near, medium, far]).labels
    np.testing.assert_array_equal(depth_map(stacks[0].images).labels, direct)
    assert (direct[-1] == 2).sum() >= 6
