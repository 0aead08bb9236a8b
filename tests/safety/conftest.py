"""Fixtures of the safety tests."""

from __future__ import annotations

import numpy as np
import pytest
from _safety_synth import FLOOR, SMALL_RIG, SynthStack

from focusnav import Rig


@pytest.fixture
def rig() -> Rig:
    """The paper's rig delivered at 160x120 (logic tests only)."""
    return SMALL_RIG


@pytest.fixture
def floor_source() -> SynthStack:
    """Stacks that read the paper's bare floor FFF/MM."""
    return SynthStack(FLOOR)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
