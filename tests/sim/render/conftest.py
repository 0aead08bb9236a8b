"""Fixtures of the renderer tests (their helpers are in ``_render_helpers``)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from numpy.typing import NDArray


@pytest.fixture
def labels() -> Callable[[NDArray[np.uint8]], NDArray[np.int64]]:
    """Labels of a focal stack through ``focusnav.depth_map`` (the perception module)."""
    from focusnav import depth_map

    def f(images: NDArray[np.uint8]) -> NDArray[np.int64]:
        return np.asarray(depth_map(images).labels, dtype=np.int64)

    return f
