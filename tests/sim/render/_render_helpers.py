"""Helpers of the renderer tests (imported as ``from _render_helpers import ...``: a name
no other test folder uses, unlike ``conftest``)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
from numpy.typing import NDArray

from focusnav.sim.primitives import Box, Material, Scene

BENCHMARKS = Path(__file__).resolve().parents[3] / "benchmarks"


def load_benchmark(name: str) -> ModuleType:
    """The script ``benchmarks/NAME.py`` as a module (registered under NAME in sys.modules)."""
    spec = importlib.util.spec_from_file_location(name, BENCHMARKS / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def region_sad(image: NDArray[np.generic], grid: tuple[int, int] = (5, 8)) -> NDArray[np.float64]:
    """The paper's SAD per region (DESIGN §3): ``|I(x+1,y)-I(x,y)| + |I(x,y+1)-I(x,y)|``."""
    im = np.asarray(image, dtype=np.float64)
    h, w = im.shape
    g = np.zeros((h, w))
    g[:, :-1] += np.abs(np.diff(im, axis=1))
    g[:-1, :] += np.abs(np.diff(im, axis=0))
    rows, cols = grid
    re = [r * h // rows for r in range(rows + 1)]
    ce = [c * w // cols for c in range(cols + 1)]
    return np.array(
        [[g[re[a] : re[a + 1], ce[b] : ce[b + 1]].sum() for b in range(cols)] for a in range(rows)]
    )


def carpet_floor(texture: str = "carpet") -> Scene:
    """A large bare floor, top at z = 0."""
    return Scene(
        (Box(x=0, y=0, lx=40, ly=40, z0=-0.1, z1=0.0, kind="floor", material=Material(texture)),)
    )
