"""Perception: a focal stack in, a coarse depth map out (the paper's vision module).

Public names: :func:`depth_map`, :class:`DepthMap`, :data:`UNKNOWN`, :data:`INVALID`,
:data:`MEASURES`, :class:`GainNormalisation`, :func:`split_rgb`, :func:`example_stack`.
"""

from focusnav.perception._depth import INVALID, MEASURES, UNKNOWN, DepthMap, depth_map
from focusnav.perception._example import example_stack
from focusnav.perception._normalise import GainNormalisation
from focusnav.perception._rgb import split_rgb

__all__ = [
    "INVALID",
    "MEASURES",
    "UNKNOWN",
    "DepthMap",
    "GainNormalisation",
    "depth_map",
    "example_stack",
    "split_rgb",
]
