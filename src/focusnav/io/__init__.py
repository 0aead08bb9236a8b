"""focusnav.io: frame sources (files, videos, cameras, RGB frames, focus sweeps, ROS 2 bags),
bag recording, calibration files.

Every source yields :class:`Stack` objects (``images`` (n, H, W) nearest focus first,
``stamps`` (n,) seconds, ``index``) and is a context manager.
"""

from focusnav.io.camera import CameraSource, FocusReport, NoCameraError
from focusnav.io.files import ImageFileSource, VideoSource
from focusnav.io.stack import FrameSource, Stack, StampPairer, bgr_to_grey, bgr_to_planes
from focusnav.io.sweep import SweepSource, frame_shift_px

__all__ = [
    "CameraSource",
    "FocusReport",
    "FrameSource",
    "ImageFileSource",
    "NoCameraError",
    "Stack",
    "StampPairer",
    "SweepSource",
    "VideoSource",
    "bgr_to_grey",
    "bgr_to_planes",
    "frame_shift_px",
]
