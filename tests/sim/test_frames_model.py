"""stored_frames_model: one rule for results stored before the frames model was recorded."""

from __future__ import annotations

import math

import numpy as np
import pytest

from focusnav.sim import FRAMES_MODEL, stored_frames_model


@pytest.mark.parametrize("missing", [None, math.nan, np.float64("nan")])
def test_a_result_that_names_no_model_is_of_model_1(missing: object) -> None:
    assert stored_frames_model(missing) == 1


@pytest.mark.parametrize("value", [2, 2.0, np.int64(2), np.float64(2.0)])
def test_a_named_model_is_read_as_an_int(value: object) -> None:
    got = stored_frames_model(value)
    assert got == 2 and type(got) is int


def test_todays_model_reads_back_as_itself() -> None:
    assert stored_frames_model(FRAMES_MODEL) == FRAMES_MODEL
