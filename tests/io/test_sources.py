"""Frame sources on real encoded files written in tmp_path (and the shared focal stack)."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from _media import keyboard, texture, write_video

from focusnav import InputError
from focusnav.io import CameraSource, SweepSource, VideoSource, frame_shift_px


def _three_videos(
    tmp_path: Path, rng: np.random.Generator, frames: int = 5
) -> list[list[np.ndarray]]:
    clips = [[texture(rng) for _ in range(frames)] for _ in range(3)]
    for k, clip in enumerate(clips):
        write_video(tmp_path / f"cam{k}.avi", clip, fps=8.0)
    return clips


def test_video_per_camera_lockstep_exact(tmp_path: Path) -> None:
    clips = _three_videos(tmp_path, np.random.default_rng(1))
    with VideoSource([tmp_path / f"cam{k}.avi" for k in range(3)]) as src:
        stacks = list(src)
    assert src.n == 3 and len(stacks) == 5 and src.dropped == 0
    for k, s in enumerate(stacks):
        assert s.index == k
        assert s.images.shape == (3, 60, 80) and s.images.dtype == np.uint8
        for cam in range(3):
            np.testing.assert_array_equal(s.images[cam], clips[cam][k])  # FFV1 is lossless
        np.testing.assert_allclose(s.stamps, k / 8.0)


def test_video_unequal_lengths_counts_dropped(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    write_video(tmp_path / "a.avi", [texture(rng) for _ in range(4)])
    write_video(tmp_path / "b.avi", [texture(rng) for _ in range(6)])
    with VideoSource([tmp_path / "a.avi", tmp_path / "b.avi"]) as src:
        assert len(list(src)) == 4
    assert src.dropped == 1  # b's 5th frame was read, a had none; the 6th is never read
    assert "different lengths" in src.events[0]


def test_video_errors_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such video file"):
        VideoSource([tmp_path / "missing.avi"])
    bad = tmp_path / "bad.avi"
    bad.write_bytes(b"not a video at all")
    with pytest.raises(InputError, match="cannot open"):
        VideoSource(bad)


def test_rgb_multiplexed_video_r_is_nearest(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    near, medium, far = texture(rng), texture(rng), texture(rng)
    bgr = np.dstack([far, medium, near])  # OpenCV order: B, G, R
    write_video(tmp_path / "rgb.avi", [bgr, bgr], fps=4.0)
    with VideoSource(tmp_path / "rgb.avi", layout="rgb") as src:
        stacks = list(src)
    assert src.n == 3 and len(stacks) == 2
    np.testing.assert_array_equal(stacks[0].images[0], near)
    np.testing.assert_array_equal(stacks[0].images[1], medium)
    np.testing.assert_array_equal(stacks[0].images[2], far)
    np.testing.assert_allclose(stacks[1].stamps, 0.25)


def test_rgb_multiplexed_mjpg_keeps_channel_order(tmp_path: Path) -> None:
    # lossy codec: the channels must still land in the right cameras (bright R only)
    r = np.full((48, 64), 220, np.uint8)
    z = np.full((48, 64), 20, np.uint8)
    write_video(tmp_path / "rgb.avi", [np.dstack([z, z, r])] * 2, fourcc="MJPG")
    with VideoSource(tmp_path / "rgb.avi", layout="rgb") as src:
        s = next(iter(src))
    means = s.images.reshape(3, -1).mean(axis=1)
    assert means[0] > 180 and means[1] < 70 and means[2] < 70


def test_camera_source_on_video_devices_pairs_by_clock(tmp_path: Path) -> None:
    clips = _three_videos(tmp_path, np.random.default_rng(4), frames=4)
    ticks = iter(np.arange(0, 100, 0.001))
    paths = [str(tmp_path / f"cam{k}.avi") for k in range(3)]
    with CameraSource(paths, focus=[40, 100, 200], slop=0.005, clock=lambda: next(ticks)) as src:
        reports = src.focus_reports
        stacks = list(src)
    # a file "camera" takes no focus setting; the report says so instead of pretending
    assert [r.focus_took for r in reports] == [False, False, False]
    assert [r.autofocus_off for r in reports] == [False] * 3
    assert len(stacks) == 4 and src.dropped == 0
    np.testing.assert_array_equal(stacks[2].images[1], clips[1][2])
    np.testing.assert_allclose(np.diff(stacks[0].stamps), 0.001)
    # a video file "camera" that runs out has ended, it has not failed
    assert src.error is None
    assert src.ended == f"the file source {paths[0]!r} has no more frames (end of the recording)"


def test_camera_source_drops_unpaired_frames(tmp_path: Path) -> None:
    _three_videos(tmp_path, np.random.default_rng(5), frames=3)
    ticks = iter(np.arange(0, 100, 0.01))
    paths = [str(tmp_path / f"cam{k}.avi") for k in range(3)]
    with CameraSource(paths, slop=0.001, clock=lambda: next(ticks)) as src:
        stacks = list(src)
    assert stacks == [] and src.dropped >= 6
    assert sum(src.pairing_dropped) == src.dropped


def test_camera_source_absent_device() -> None:
    from focusnav.io import NoCameraError

    with pytest.raises(NoCameraError, match="no camera at device 97"):
        CameraSource([97])


def test_frame_shift_px_refuses_what_it_cannot_correlate() -> None:
    a = np.random.default_rng(0).random((32, 32))
    for bad in (0, 2.5, True):
        with pytest.raises(InputError, match=f"max_side: expected a whole number >= 4, got {bad}"):
            frame_shift_px(a, a, max_side=bad)
    with pytest.raises(InputError, match=r"at least 4x4 pixels expected, got \(2, 32\)"):
        frame_shift_px(a[:2], a[:2])


def test_frame_shift_px_analytic() -> None:
    rng = np.random.default_rng(6)
    base = cv2.GaussianBlur(texture(rng, (240, 320)).astype(np.float32), (0, 0), 2.0)
    shifted = np.roll(base, (3, -5), axis=(0, 1))
    dx, dy = frame_shift_px(base, shifted)
    assert dx == pytest.approx(-5, abs=0.15) and dy == pytest.approx(3, abs=0.15)
    # a gain change between focus positions does not read as motion
    dx, dy = frame_shift_px(base, 1.3 * base + 7)
    assert math.hypot(dx, dy) < 0.1


@pytest.mark.parametrize(("shift", "radius"), [((0, 0), 9), ((2, -3), 9), ((2, -3), 12)])
def test_frame_shift_px_between_very_different_focus(shift: tuple[int, int], radius: int) -> None:
    # a disc blur's response turns negative past its first zero, reversing the phase in
    # rings of frequencies: whitened phase correlation alone then finds a noise peak
    rng = np.random.default_rng(1)
    scene = texture(rng, (480, 640)).astype(np.float32)
    yy, xx = np.mgrid[:480, :640]
    yy, xx = np.minimum(yy, 480 - yy), np.minimum(xx, 640 - xx)
    disc = (xx**2 + yy**2 <= radius**2).astype(np.float32)  # centred on pixel (0, 0)
    near = np.fft.irfft2(np.fft.rfft2(scene) * np.fft.rfft2(disc / disc.sum()), s=scene.shape)
    far = np.roll(scene, shift, axis=(0, 1))
    near = (near + rng.normal(0, 2.0, near.shape)).astype(np.float32)
    far = far + rng.normal(0, 2.0, far.shape).astype(np.float32)
    dx, dy = frame_shift_px(near, far)
    assert dx == pytest.approx(shift[1], abs=0.3) and dy == pytest.approx(shift[0], abs=0.3)


def test_sweep_of_real_focal_stack(tmp_path: Path) -> None:
    near, medium, far = keyboard(["32", "16", "01"])
    write_video(tmp_path / "sweep.avi", [near, medium, far] * 3, fps=30.0)
    with SweepSource(VideoSource(tmp_path / "sweep.avi"), focus=[400, 150, 10]) as src:
        stacks = list(src)
    assert src.n == 3 and len(stacks) == 3
    np.testing.assert_array_equal(stacks[1].images[0], near)
    np.testing.assert_array_equal(stacks[1].images[2], far)
    np.testing.assert_allclose(stacks[1].stamps, np.array([3, 4, 5]) / 30.0)
    assert stacks[0].motion_px is not None and stacks[0].motion_px.shape == (2,)
    # aligned stack (the phone breathes a little between focus positions): under a pixel
    assert float(stacks[0].motion_px.max()) < 1.0


def test_sweep_reports_motion_and_drops_partial(tmp_path: Path) -> None:
    near, medium, far = keyboard(["32", "16", "01"])
    moved = np.roll(far, (0, 6), axis=(0, 1))  # the scene slides 6 px right before the far frame
    write_video(tmp_path / "sweep.avi", [near, medium, moved, near, medium])
    with SweepSource(VideoSource(tmp_path / "sweep.avi"), focus=[3, 2, 1]) as src:
        stacks = list(src)
    assert len(stacks) == 1 and src.dropped == 2
    assert stacks[0].motion_px is not None
    assert stacks[0].motion_px[0] < 0.5
    assert stacks[0].motion_px[1] == pytest.approx(6.0, abs=0.5)


def test_sweep_phase_and_validation(tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    frames = [texture(rng) for _ in range(7)]
    write_video(tmp_path / "s.avi", frames)
    with SweepSource(VideoSource(tmp_path / "s.avi"), focus=[2, 1], phase=1) as src:
        stacks = list(src)
    assert len(stacks) == 3
    np.testing.assert_array_equal(stacks[0].images[0], frames[1])
    with pytest.raises(InputError, match="single-image source"):
        SweepSource(VideoSource([tmp_path / "s.avi"] * 2), focus=[1, 2])
    with pytest.raises(InputError, match="focus: expected >= 2"):
        SweepSource(VideoSource(tmp_path / "s.avi"), focus=[1])
