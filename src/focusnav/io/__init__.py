"""focusnav.io: frame sources (files, videos, cameras, RGB frames, focus sweeps, ROS 2 bags),
bag recording, the live loop, and calibration files.

Every source yields :class:`Stack` objects (``images`` (n, H, W) nearest focus first,
``stamps`` (n,) seconds, ``index``) and is a context manager.
"""

from focusnav.io.bags import (
    DEPTH_INVALID,
    DEPTH_UNKNOWN,
    BagRecorder,
    BagSource,
    SimBagRecorder,
    bag_topics,
    labels_to_mono8,
    mono8_to_labels,
)
from focusnav.io.calibration import (
    Calibration,
    CalibrationRefused,
    calibrate_floor,
    load_calibration,
    save_calibration,
)
from focusnav.io.camera import CameraSource, FocusReport, NoCameraError
from focusnav.io.files import ImageFileSource, VideoSource
from focusnav.io.loop import (
    BagSink,
    JsonLinesSink,
    LiveReport,
    UdpSink,
    make_pipeline,
    run_live,
)
from focusnav.io.replay import ReplaySummary, replay_bag
from focusnav.io.simsource import SimSource
from focusnav.io.stack import FrameSource, Stack, StampPairer, bgr_to_grey, bgr_to_planes
from focusnav.io.sweep import SweepSource, frame_shift_px

__all__ = [
    "DEPTH_INVALID",
    "DEPTH_UNKNOWN",
    "BagRecorder",
    "BagSink",
    "BagSource",
    "Calibration",
    "CalibrationRefused",
    "CameraSource",
    "FocusReport",
    "FrameSource",
    "ImageFileSource",
    "JsonLinesSink",
    "LiveReport",
    "NoCameraError",
    "ReplaySummary",
    "SimBagRecorder",
    "SimSource",
    "Stack",
    "StampPairer",
    "SweepSource",
    "UdpSink",
    "VideoSource",
    "bag_topics",
    "bgr_to_grey",
    "bgr_to_planes",
    "calibrate_floor",
    "frame_shift_px",
    "labels_to_mono8",
    "load_calibration",
    "make_pipeline",
    "mono8_to_labels",
    "replay_bag",
    "run_live",
    "save_calibration",
]
