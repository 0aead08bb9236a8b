"""Helpers that write real encoded media (videos, images) for the io tests."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
KEYBOARD = DATA / "focal" / "keyboard"


def write_video(
    path: Path, frames: Sequence[np.ndarray], *, fps: float = 10.0, fourcc: str = "FFV1"
) -> Path:
    """Write (H, W) grey or (H, W, 3) BGR uint8 frames; FFV1 (lossless) by default."""
    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, (w, h), True)
    assert writer.isOpened(), f"OpenCV cannot write {fourcc} to {path}"
    for f in frames:
        writer.write(f if f.ndim == 3 else cv2.cvtColor(f, cv2.COLOR_GRAY2BGR))
    writer.release()
    return path


def texture(rng: np.random.Generator, shape: tuple[int, int] = (60, 80)) -> np.ndarray:
    """Broadband random texture, uint8."""
    return rng.integers(0, 256, shape, dtype=np.uint8)


def keyboard(
    names: Sequence[str], *, size: tuple[int, int] | None = (320, 180)
) -> list[np.ndarray]:
    """Grey keyboard focal-stack frames (read in place), optionally resized (w, h)."""
    out = []
    for name in names:
        path = KEYBOARD / f"{name}.jpg"
        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if img is None:
            import pytest

            pytest.skip(f"shared data absent: {path}")
        if size is not None:
            img = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
        out.append(img)
    return out


def require_keyboard() -> None:
    import pytest

    if not (KEYBOARD / "01.jpg").is_file():
        pytest.skip("shared data absent: ../shared/data/focal/keyboard")
