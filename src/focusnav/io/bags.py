"""ROS 2 bags without ROS, through the ``rosbags`` library.

Reading: :class:`BagSource` pairs the messages of ``n`` image topics
(``sensor_msgs/msg/Image`` in mono8, mono16, rgb8 or bgr8, or
``sensor_msgs/msg/CompressedImage``) by header stamp into stacks. It opens rosbag2
directories (MCAP or sqlite3 storage) and bare ``.mcap`` / ``.db3`` files.

Writing: :class:`BagRecorder` writes a rosbag2 bag (MCAP storage by default, which
Foxglove and ``ros2 bag`` open) with the camera images, the depth map, the velocity command,
odometry and transforms.

The depth map is published as ``sensor_msgs/msg/Image``, encoding ``mono8``, one pixel per
grid cell (row 0 = top of the image, column 0 = left): the pixel is the
:attr:`focusnav.DepthMap.labels` value (``n - 1`` close ... ``0`` far), except UNKNOWN
(-1), written as **255**, and INVALID (-2), written as **254**. See :func:`labels_to_mono8`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from types import TracebackType
from typing import Any, Literal, Self

import numpy as np

from focusnav._util import ConfigError, InputError, did_you_mean, is_real
from focusnav.io.stack import FrameSource, Stack, StampPairer, bgr_to_grey

__all__ = [
    "DEPTH_INVALID",
    "DEPTH_UNKNOWN",
    "IMAGE_TYPES",
    "SIM_EPOCH_NS",
    "BadStack",
    "BagRecorder",
    "BagSource",
    "CorruptMessage",
    "SimBagRecorder",
    "UndecodableFrame",
    "bag_topics",
    "decode_image",
    "labels_to_mono8",
    "mono8_to_labels",
]

#: mono8 value of an UNKNOWN cell in the published depth map.
DEPTH_UNKNOWN = 255
#: mono8 value of an INVALID cell in the published depth map.
DEPTH_INVALID = 254

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
IMAGE_TYPES = (IMAGE, COMPRESSED)
ENCODINGS = ("mono8", "mono16", "rgb8", "bgr8")

StampKind = Literal["header", "log"]


def _need_rosbags() -> None:
    try:
        import rosbags  # noqa: F401
    except ImportError:  # pragma: no cover - exercised only without the extra
        raise InputError(
            "reading and writing ROS 2 bags needs the 'rosbags' package: "
            "pip install 'focusnav[bags]'"
        ) from None


@cache
def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def labels_to_mono8(labels: np.ndarray) -> np.ndarray:
    """Depth-map labels as a mono8 image: UNKNOWN -> 255, INVALID -> 254, others as is.

    Parameters
    ----------
    labels : (rows, cols) ndarray of int
        :attr:`focusnav.DepthMap.labels` (>= 0, or -1 UNKNOWN, -2 INVALID).

    Returns
    -------
    (rows, cols) ndarray of uint8
    """
    a = np.asarray(labels)
    if a.ndim != 2:
        raise InputError(f"labels: expected a (rows, cols) array, got shape {a.shape}")
    if a.dtype.kind not in "iu":  # a float label (or NaN) is no label
        raise InputError(f"labels: expected integer labels, got dtype {a.dtype.name}")
    if a.size and (a.min() < -2 or a.max() > 253):
        raise InputError(f"labels: expected values -2..253, got {a.min()}..{a.max()}")
    out = a.astype(np.int16)
    out[a == -1] = DEPTH_UNKNOWN
    out[a == -2] = DEPTH_INVALID
    return out.astype(np.uint8)


def mono8_to_labels(image: np.ndarray) -> np.ndarray:
    """Inverse of :func:`labels_to_mono8`: (rows, cols) uint8 -> int8 labels."""
    raw = np.asarray(image)
    if raw.dtype.kind not in "iu":
        raise InputError(f"image: expected mono8 pixels 0..255, got dtype {raw.dtype.name}")
    if raw.size and (raw.min() < 0 or raw.max() > 255):
        raise InputError(f"image: expected mono8 pixels 0..255, got {raw.min()}..{raw.max()}")
    a = raw.astype(np.uint8)
    out = a.astype(np.int16)
    out[a == DEPTH_UNKNOWN] = -1
    out[a == DEPTH_INVALID] = -2
    return out.astype(np.int8)


class CorruptMessage(InputError):
    """One image message whose pixels cannot be read (empty, truncated, undecodable).

    Unlike an unsupported encoding (the whole topic is unusable: bad input), this is one bad
    frame from the sensor or the recorder; :func:`focusnav.io.replay.replay_bag` hands it to
    the safety layer instead of stopping.
    """


class UndecodableFrame:
    """Stands in for a camera frame whose message could not be decoded.

    It is not an image, so the safety monitor's frame checks reject the stack holding it
    (``bad_input``, naming the camera): a corrupt frame in a log is a sensor fault.
    """

    def __init__(self, reason: str) -> None:
        self.reason = reason

    def __repr__(self) -> str:
        return f"UndecodableFrame({self.reason!r})"


def _ns(sec: int, nanosec: int) -> int:
    return int(sec) * 1_000_000_000 + int(nanosec)


def decode_image(msg: Any, msgtype: str, *, what: str = "image") -> np.ndarray:
    """Pixels of a ROS image message as one grey plane.

    Parameters
    ----------
    msg : sensor_msgs/msg/Image or sensor_msgs/msg/CompressedImage
        As deserialised by rosbags.
    msgtype : str
        The message type name.
    what : str
        Name of the message in error messages (topic and stamp).

    Returns
    -------
    (H, W) ndarray, uint8 (mono8, rgb8, bgr8, 8-bit compressed) or uint16 (mono16,
    16-bit PNG). Colour is converted to grey with the ITU-R 601 luma weights.

    Raises
    ------
    CorruptMessage
        Empty image, truncated data, undecodable compressed data (one bad frame).
    InputError
        Unsupported message type or encoding (naming it).
    """
    import cv2

    data = np.asarray(msg.data, dtype=np.uint8)
    if msgtype == COMPRESSED:
        if data.size == 0:
            raise CorruptMessage(f"{what}: the CompressedImage is empty (0 bytes of data)")
        decoded = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
        if decoded is None:
            raise CorruptMessage(
                f"{what}: cannot decode CompressedImage data (format {msg.format!r}, "
                f"{data.size} bytes)"
            )
        img = bgr_to_grey(np.asarray(decoded), what=what)
        if img.dtype not in (np.uint8, np.uint16):
            raise InputError(f"{what}: decoded pixels are {img.dtype}, expected 8 or 16 bit")
        return img
    if msgtype != IMAGE:
        raise InputError(f"{what}: expected {IMAGE} or {COMPRESSED}, got {msgtype}")
    enc = str(msg.encoding).lower()
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    channels, itemsize = {"mono8": (1, 1), "mono16": (1, 2), "rgb8": (3, 1), "bgr8": (3, 1)}.get(
        enc, (0, 0)
    )
    if not channels:
        raise InputError(
            f"{what}: image encoding {msg.encoding!r} is not supported; expected one of "
            f"{', '.join(ENCODINGS)}"
        )
    row = w * channels * itemsize
    if h < 1 or w < 1:
        raise CorruptMessage(
            f"{what}: the image is empty (height {h}, width {w}, {enc}, {data.size} bytes)"
        )
    if step < row or data.size < h * step:
        raise CorruptMessage(
            f"{what}: {h}x{w} {enc} image with step {step} needs {h * step} bytes "
            f"(step >= {row}), got {data.size}"
        )
    rows = data[: h * step].reshape(h, step)[:, :row]
    if enc == "mono16":
        dtype = np.dtype(">u2" if msg.is_bigendian else "<u2")
        return np.ascontiguousarray(rows).view(dtype).reshape(h, w).astype(np.uint16)
    if enc == "mono8":
        return np.ascontiguousarray(rows)
    pix = rows.reshape(h, w, 3)
    if enc == "rgb8":
        pix = pix[:, :, ::-1]
    return bgr_to_grey(np.ascontiguousarray(pix), what=what)


@dataclass(frozen=True)
class BadStack:
    """A paired set of messages that does not make a stack (see :meth:`BagSource.items`).

    Attributes
    ----------
    index : int
        Position in the bag's sequence of paired sets, like :attr:`Stack.index`.
    frames : list
        Per camera, nearest first: the decoded (H, W) pixels, or an
        :class:`UndecodableFrame`. Handed to the safety layer as this cycle's images.
    stamps_ns, log_ns : (n,) ndarray of int64, nanoseconds
        The messages' chosen stamps and bag log times.
    problems : list of str
        What is wrong, naming the topic and stamp.
    """

    index: int
    frames: list[Any]
    stamps_ns: np.ndarray
    log_ns: np.ndarray
    problems: list[str]

    @property
    def stamps(self) -> np.ndarray:
        """Per-camera stamps, seconds."""
        return np.asarray(self.stamps_ns, dtype=np.float64) * 1e-9

    @property
    def t(self) -> float:
        """The newest stamp, seconds (as :attr:`Stack.t`)."""
        return float(self.stamps.max())


@dataclass(frozen=True)
class _Reader:
    reader: Any
    topics: dict[str, str]


def _open_reader(path: Path) -> _Reader:
    _need_rosbags()
    from rosbags.highlevel import AnyReader, AnyReaderError

    if not path.exists():
        raise InputError(f"bag: no such file or directory {str(path)!r}")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise InputError(
            f"bag {str(path)!r}: a folder without metadata.yaml is not a rosbag2 bag; give "
            "the bag folder (holding metadata.yaml) or a bare .mcap/.db3 file"
        )
    try:
        reader = AnyReader([path], default_typestore=_typestore())
        reader.open()
    except (AnyReaderError, OSError, ValueError, KeyError) as exc:
        raise InputError(f"bag {str(path)!r}: cannot open it as a ROS 2 bag: {exc}") from None
    except Exception as exc:  # rosbags raises storage-specific errors (ReaderError, sqlite3)
        raise InputError(f"bag {str(path)!r}: cannot open it as a ROS 2 bag: {exc}") from None
    topics = {c.topic: c.msgtype for c in reader.connections}
    return _Reader(reader, topics)


def _describe(topics: dict[str, str]) -> str:
    if not topics:
        return "the bag has no topics"
    return "the bag has: " + ", ".join(f"{t} ({m})" for t, m in sorted(topics.items()))


def bag_topics(path: str | Path) -> dict[str, str]:
    """Topics of a bag and their message types, ``{topic: msgtype}``."""
    opened = _open_reader(Path(path))
    try:
        return dict(opened.topics)
    finally:
        opened.reader.close()


class BagSource(FrameSource):
    """Stacks from ``n`` image topics of a ROS 2 bag, paired by stamp.

    Parameters
    ----------
    path : str or Path
        rosbag2 directory (MCAP or sqlite3 storage), or a bare ``.mcap`` / ``.db3`` file.
    topics : sequence of str
        Image topics, nearest focus first (>= 2).
    slop : float, seconds
        Largest spread of the stamps of one stack (default 0.01).
    stamp : {"header", "log"}
        Pair by the messages' ``header.stamp`` (default) or by the bag's log time.

    Notes
    -----
    Messages are read in log-time order and paired greedily (see
    :class:`~focusnav.io.stack.StampPairer`); unpaired ones are counted in ``dropped``.
    Each stack carries ``stamps_ns`` (the chosen stamps, int ns) and
    ``extra["log_ns"]`` (the bag log times, int ns).

    Raises
    ------
    InputError
        Missing or unreadable bag; a topic that is absent or not an image type (the message
        lists the topics, with types, that the bag has).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        topics: Sequence[str],
        slop: float = 0.01,
        stamp: StampKind = "header",
    ) -> None:
        super().__init__()
        if not isinstance(path, str | os.PathLike):
            raise InputError(f"bag: expected a rosbag2 folder or file path, got {path!r}")
        if isinstance(topics, str) or not isinstance(topics, Sequence):
            raise InputError(
                f"topics: expected a list of image topics, one per camera (nearest focus first), "
                f"got {topics!r}"
            )
        self.path = Path(path)
        self.topics = [str(t) for t in topics]
        if len(self.topics) < 2:
            raise InputError(f"topics: expected >= 2 image topics, got {self.topics}")
        if len(set(self.topics)) != len(self.topics):
            raise InputError(f"topics: a topic is named twice in {self.topics}")
        if stamp not in ("header", "log"):
            raise InputError(f"stamp: expected 'header' or 'log', got {stamp!r}")
        self.stamp = stamp
        self.n = len(self.topics)
        self._pairer = StampPairer(self.n, slop=slop, names=self.topics)
        self._opened: _Reader | None = _open_reader(self.path)
        have = self._opened.topics
        for t in self.topics:
            if t not in have:
                self.close()
                raise InputError(
                    f"topic {t!r} is not in the bag{did_you_mean(t, have)}; {_describe(have)}"
                )
            if have[t] not in IMAGE_TYPES:
                self.close()
                raise InputError(
                    f"topic {t!r} is {have[t]}, expected {IMAGE} or {COMPRESSED}; {_describe(have)}"
                )
        self.msgtypes = [have[t] for t in self.topics]
        self.bag_topics = dict(have)
        #: newest stamp / log time (ns) of any image message read so far
        self.latest_ns: int | None = None
        self.latest_log_ns: int | None = None

    @property
    def pairing_dropped(self) -> list[int]:
        """Messages dropped per topic for want of partners within ``slop``."""
        return list(self._pairer.dropped)

    def __iter__(self) -> Iterator[Stack]:
        for item in self.items():
            if isinstance(item, BadStack):
                corrupt = any(isinstance(f, UndecodableFrame) for f in item.frames)
                raise (CorruptMessage if corrupt else InputError)("; ".join(item.problems))
            yield item

    def items(self) -> Iterator[Stack | BadStack]:
        """Like iterating the source, but a set of paired messages that does not decode into
        a stack (a corrupt or empty message, topics of different sizes) comes as a
        :class:`BadStack` instead of raising.

        While it runs, :attr:`latest_ns` and :attr:`latest_log_ns` follow the newest stamp
        and log time of any image message read (paired or not): the bag's own clock.

        A message that does not deserialise (a damaged chunk) comes as a :class:`BadStack`
        of its own, at the bag's clock, with that camera's frame an
        :class:`UndecodableFrame`.

        Raises
        ------
        InputError
            Unsupported message type or encoding, zero stamps.
        """
        if self._opened is None:
            raise InputError(f"bag {str(self.path)!r}: the source is closed")
        reader = self._opened.reader
        slot = {t: k for k, t in enumerate(self.topics)}
        conns = [c for c in reader.connections if c.topic in slot]
        index = 0
        for conn, log_ns, raw in reader.messages(connections=conns):
            k = slot[conn.topic]
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception as exc:
                # a corrupt message (a damaged chunk, a recorder bug) is one bad frame of
                # its camera, as an undecodable image is: the replay carries on
                yield self._undeserialisable(
                    k,
                    int(log_ns),
                    index,
                    f"{conn.topic}: cannot deserialise the message at log time {log_ns} ns: {exc}",
                )
                index += 1
                continue
            if self.stamp == "header":
                st_ns = _ns(msg.header.stamp.sec, msg.header.stamp.nanosec)
                if st_ns == 0:
                    raise InputError(
                        f"{conn.topic}: message at log time {log_ns} ns has a zero header stamp; "
                        "pair by log time instead (stamp='log', CLI --stamp log)"
                    )
            else:
                st_ns = int(log_ns)
            self.latest_ns = st_ns if self.latest_ns is None else max(self.latest_ns, st_ns)
            lg = int(log_ns)
            self.latest_log_ns = lg if self.latest_log_ns is None else max(self.latest_log_ns, lg)
            for group in self._pairer.push(k, st_ns * 1e-9, (st_ns, int(log_ns), msg)):
                yield self._stack(group, index)
                index += 1
        self.dropped += self._pairer.flush()
        self.dropped = sum(self._pairer.dropped)
        for line in self._pairer.drop_notes:
            self.note(line)

    def _undeserialisable(self, k: int, log_ns: int, index: int, problem: str) -> BadStack:
        """Camera ``k``'s message that does not deserialise, as a :class:`BadStack`.

        It has no readable header, so it is placed at the bag's clock: the newest stamp read
        so far (its log time when it comes first, or when pairing by log time). The other
        cameras' slots hold a 1x1 stand-in, so the safety monitor names camera ``k``.
        """
        self.latest_log_ns = (
            log_ns if self.latest_log_ns is None else max(self.latest_log_ns, log_ns)
        )
        st = log_ns if self.stamp == "log" or self.latest_ns is None else self.latest_ns
        n = len(self.topics)
        frames: list[Any] = [np.zeros((1, 1), np.uint8) for _ in range(n)]
        frames[k] = UndecodableFrame(problem)
        return BadStack(
            index, frames, np.full(n, st, np.int64), np.full(n, log_ns, np.int64), [problem]
        )

    def _stack(self, group: tuple[tuple[float, Any], ...], index: int) -> Stack | BadStack:
        stamps_ns = np.array([item[0] for _, item in group], dtype=np.int64)
        log_ns = np.array([item[1] for _, item in group], dtype=np.int64)
        self.dropped = sum(self._pairer.dropped)
        planes: list[Any] = []
        problems: list[str] = []
        for (_, (st_ns, _log, msg)), topic, msgtype in zip(
            group, self.topics, self.msgtypes, strict=True
        ):
            try:
                planes.append(decode_image(msg, msgtype, what=f"{topic} at {st_ns} ns"))
            except CorruptMessage as exc:
                planes.append(UndecodableFrame(str(exc)))
                problems.append(str(exc))
        if not problems:
            shapes = {(p.shape, p.dtype.name) for p in planes}
            if len(shapes) != 1:
                desc = ", ".join(
                    f"{t} {p.shape} {p.dtype.name}"
                    for t, p in zip(self.topics, planes, strict=True)
                )
                problems.append(f"stack {index}: the image topics differ in size or depth: {desc}")
        if problems:
            return BadStack(index, planes, stamps_ns, log_ns, problems)
        return Stack(
            images=np.stack(planes),
            stamps=stamps_ns * 1e-9,
            index=index,
            stamps_ns=stamps_ns,
            extra={"log_ns": log_ns},
        )

    def close(self) -> None:
        if self._opened is not None:
            self._opened.reader.close()
            self._opened = None


def camera_topics(n: int, *, prefix: str = "/focusnav/camera") -> list[str]:
    """Default image topics of a recorded rig: near/medium/far for 3 cameras, else 0..n-1."""
    names = ["near", "medium", "far"] if n == 3 else [str(k) for k in range(n)]
    return [f"{prefix}/{name}/image_raw" for name in names]


class BagRecorder:
    """Write a focusnav run as a rosbag2 bag (MCAP storage by default).

    Topics (all stamped with the time of the source images):

    ``/focusnav/camera/{near,medium,far}/image_raw`` : sensor_msgs/msg/Image, mono8/mono16
        The camera images (:meth:`write_images`).
    ``/focusnav/depth_map`` : sensor_msgs/msg/Image, mono8
        One pixel per cell; labels, UNKNOWN = 255, INVALID = 254 (:meth:`write_depth`).
    ``/cmd_vel`` : geometry_msgs/msg/Twist, and ``/cmd_vel_stamped`` : TwistStamped
        ``linear.x`` = v (m/s), ``angular.z`` = omega (rad/s, CCW positive) (:meth:`write_cmd`).
    ``/focusnav/status`` : std_msgs/msg/String
        One JSON object per step (state, reason, events) (:meth:`write_status`).
    ``/odom`` : nav_msgs/msg/Odometry and ``/tf`` : tf2_msgs/msg/TFMessage
        Pose of ``base_link`` in ``odom`` (:meth:`write_odom_tf`; simulator runs).

    Parameters
    ----------
    path : str or Path
        Bag directory to create; must not exist.
    storage : {"mcap", "sqlite3"}
    camera_topics : sequence of str, optional
        Image topics, nearest focus first (default near/medium/far under /focusnav/camera).
    frame_id : str
        Frame of the images and the depth map (default ``"camera"``).

    Examples
    --------
    >>> with BagRecorder(tmp / "run") as bag:  # doctest: +SKIP
    ...     bag.write_cmd(stamp_ns, 0.25, -0.1)
    """

    def __init__(
        self,
        path: str | Path,
        *,
        storage: Literal["mcap", "sqlite3"] = "mcap",
        camera_topics: Sequence[str] | None = None,
        frame_id: str = "camera",
    ) -> None:
        _need_rosbags()
        if storage not in ("mcap", "sqlite3"):
            raise InputError(f"storage: expected 'mcap' or 'sqlite3', got {storage!r}")
        if not isinstance(path, str | os.PathLike):
            raise InputError(f"BagRecorder: expected a folder path for the bag, got {path!r}")
        if camera_topics is not None:
            if isinstance(camera_topics, str) or not all(
                isinstance(t, str) and t for t in camera_topics
            ):
                raise ConfigError(
                    f"camera_topics: expected a list of topic names, one per camera, got "
                    f"{camera_topics!r}"
                )
            if len(set(camera_topics)) != len(camera_topics):
                raise ConfigError(f"camera_topics: expected distinct topics, got {camera_topics!r}")
        if not isinstance(frame_id, str):
            raise ConfigError(f"frame_id: expected a string, got {frame_id!r}")
        self.path = Path(path)
        self.storage = storage
        self.camera_topics = list(camera_topics) if camera_topics is not None else None
        self.frame_id = frame_id
        self._writer: Any = None
        self._conns: dict[str, Any] = {}
        self.counts: dict[str, int] = {}

    # -------------------------------------------------------------- lifecycle
    def open(self) -> BagRecorder:
        """Create the bag; raises InputError if ``path`` exists."""
        from rosbags.rosbag2 import StoragePlugin, Writer

        if self._writer is not None:
            return self
        if self.path.exists():
            raise InputError(f"bag output {str(self.path)!r} exists already; not overwriting")
        plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(self.path, version=9, storage_plugin=plugin)
        try:
            writer.open()
        except Exception as exc:
            raise InputError(f"bag output {str(self.path)!r}: cannot create it: {exc}") from None
        self._writer = writer
        return self

    def close(self) -> None:
        """Finish the bag (writes metadata.yaml). Safe to call twice."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            writer.close()

    def __enter__(self) -> Self:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # -------------------------------------------------------------- helpers
    def _write(self, topic: str, msgtype: str, msg: Any, log_ns: int) -> None:
        if self._writer is None:
            raise InputError(f"bag {str(self.path)!r}: write before open() (or after close())")
        log_ns = _check_ns(log_ns, "log_ns")
        ts = _typestore()
        conn = self._conns.get(topic)
        if conn is None:
            conn = self._writer.add_connection(topic, msgtype, typestore=ts)
            self._conns[topic] = conn
            self.counts[topic] = 0
        self._writer.write(conn, int(log_ns), ts.serialize_cdr(msg, msgtype))
        self.counts[topic] += 1

    @staticmethod
    def _header(stamp_ns: int, frame_id: str) -> Any:
        ts = _typestore()
        stamp_ns = _check_ns(stamp_ns, "stamp_ns")
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        time = ts.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)
        return ts.types["std_msgs/msg/Header"](stamp=time, frame_id=frame_id)

    def _image(self, stamp_ns: int, pixels: np.ndarray, frame_id: str) -> Any:
        a = np.asarray(pixels)
        if a.ndim != 2:
            raise InputError(f"image: expected (H, W) pixels, got shape {a.shape}")
        if a.dtype == np.uint8:
            enc, data = "mono8", np.ascontiguousarray(a).reshape(-1)
        elif a.dtype == np.uint16:
            enc = "mono16"
            data = np.ascontiguousarray(a.astype("<u2")).view(np.uint8).reshape(-1)
        else:
            raise InputError(f"image: expected uint8 or uint16 pixels, got {a.dtype}")
        h, w = a.shape
        return _typestore().types[IMAGE](
            header=self._header(stamp_ns, frame_id),
            height=h,
            width=w,
            encoding=enc,
            is_bigendian=0,
            step=data.size // h,
            data=data,
        )

    # -------------------------------------------------------------- topics
    def write_images(
        self, stamp_ns: int | Sequence[int], images: np.ndarray, *, log_ns: int | None = None
    ) -> None:
        """Write one stack of camera images.

        Parameters
        ----------
        stamp_ns : int or (n,) ints, nanoseconds
            Header stamp(s): one for all images or one per camera.
        images : (n, H, W) ndarray, uint8 or uint16
            Nearest focus first.
        log_ns : int, nanoseconds, optional
            Bag log time (default: the newest stamp).
        """
        imgs = np.asarray(images)
        if imgs.ndim != 3:
            raise InputError(f"images: expected (n, H, W), got shape {imgs.shape}")
        n = imgs.shape[0]
        if isinstance(stamp_ns, int | np.integer) and not isinstance(stamp_ns, bool):
            stamps = [_check_ns(stamp_ns, "stamp_ns")] * n
        elif isinstance(stamp_ns, str | bytes) or not isinstance(stamp_ns, Sequence | np.ndarray):
            raise InputError(
                f"stamp_ns: expected integer nanoseconds, one or one per camera, got {stamp_ns!r}"
            )
        else:  # every stamp checked before any image is written: no partial stack
            stamps = [_check_ns(x, f"stamp_ns[{i}]") for i, x in enumerate(stamp_ns)]
        if len(stamps) != n:
            raise InputError(f"stamp_ns: expected 1 or {n} stamps, got {len(stamps)}")
        if self.camera_topics is None:
            self.camera_topics = camera_topics(n)
        if len(self.camera_topics) != n:
            raise InputError(
                f"images: the bag's camera topics are for {len(self.camera_topics)} cameras, "
                f"got {n}"
            )
        log = max(stamps) if log_ns is None else _check_ns(log_ns, "log_ns")
        for topic, stamp, img in zip(self.camera_topics, stamps, imgs, strict=True):
            self._write(topic, IMAGE, self._image(stamp, img, self.frame_id), log)

    def write_depth(self, stamp_ns: int, labels: np.ndarray, *, log_ns: int | None = None) -> None:
        """Write a depth map as mono8, one pixel per cell (UNKNOWN 255, INVALID 254)."""
        msg = self._image(stamp_ns, labels_to_mono8(labels), self.frame_id)
        self._write("/focusnav/depth_map", IMAGE, msg, stamp_ns if log_ns is None else log_ns)

    def write_cmd(
        self, stamp_ns: int, v: float, omega: float, *, log_ns: int | None = None
    ) -> None:
        """Write the command on ``/cmd_vel`` (Twist) and ``/cmd_vel_stamped`` (TwistStamped).

        Parameters
        ----------
        v : float, m/s
            Forward speed (``linear.x``).
        omega : float, rad/s
            Yaw rate, counter-clockwise positive (``angular.z``).
        """
        for name, value in (("v", v), ("omega", omega)):
            if not (is_real(value) and math.isfinite(value)):
                raise InputError(f"{name}: expected a finite command, got {value!r}")
        stamp_ns = _check_ns(stamp_ns, "stamp_ns")  # before either topic is written
        log_ns = stamp_ns if log_ns is None else _check_ns(log_ns, "log_ns")
        ts = _typestore()
        vec = ts.types["geometry_msgs/msg/Vector3"]
        twist = ts.types["geometry_msgs/msg/Twist"](
            linear=vec(x=float(v), y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=float(omega))
        )
        self._write("/cmd_vel", "geometry_msgs/msg/Twist", twist, log_ns)
        stamped = ts.types["geometry_msgs/msg/TwistStamped"](
            header=self._header(stamp_ns, "base_link"), twist=twist
        )
        self._write("/cmd_vel_stamped", "geometry_msgs/msg/TwistStamped", stamped, log_ns)

    def write_status(self, stamp_ns: int, text: str, *, log_ns: int | None = None) -> None:
        """Write a status line (JSON text) on ``/focusnav/status`` (std_msgs/msg/String)."""
        stamp_ns = _check_ns(stamp_ns, "stamp_ns")  # its only use is the log time's default
        msg = _typestore().types["std_msgs/msg/String"](data=str(text))
        self._write(
            "/focusnav/status", "std_msgs/msg/String", msg, stamp_ns if log_ns is None else log_ns
        )

    def write_odom_tf(
        self,
        stamp_ns: int,
        *,
        x: float,
        y: float,
        yaw: float,
        v: float = 0.0,
        omega: float = 0.0,
        log_ns: int | None = None,
    ) -> None:
        """Write the robot pose on ``/odom`` (Odometry) and ``/tf`` (odom -> base_link).

        Parameters
        ----------
        x, y : float, m
            Position in the ``odom`` frame (REP-103: x forward at start, y left).
        yaw : float, rad
            Heading, counter-clockwise positive.
        v : float, m/s
            Forward speed (twist in ``base_link``).
        omega : float, rad/s
            Yaw rate.
        """
        for name, value in (("x", x), ("y", y), ("yaw", yaw), ("v", v), ("omega", omega)):
            if not (is_real(value) and math.isfinite(value)):
                raise InputError(f"{name}: expected a finite value, got {value!r}")
        stamp_ns = _check_ns(stamp_ns, "stamp_ns")
        log_ns = stamp_ns if log_ns is None else _check_ns(log_ns, "log_ns")
        ts = _typestore()
        t = ts.types
        quat = t["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0)
        )
        point = t["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0)
        vec = t["geometry_msgs/msg/Vector3"]
        pose = t["geometry_msgs/msg/PoseWithCovariance"](
            pose=t["geometry_msgs/msg/Pose"](position=point, orientation=quat),
            covariance=np.zeros(36, dtype=np.float64),
        )
        twist = t["geometry_msgs/msg/TwistWithCovariance"](
            twist=t["geometry_msgs/msg/Twist"](
                linear=vec(x=float(v), y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=float(omega))
            ),
            covariance=np.zeros(36, dtype=np.float64),
        )
        odom = t["nav_msgs/msg/Odometry"](
            header=self._header(stamp_ns, "odom"),
            child_frame_id="base_link",
            pose=pose,
            twist=twist,
        )
        self._write("/odom", "nav_msgs/msg/Odometry", odom, log_ns)
        tf = t["geometry_msgs/msg/TransformStamped"](
            header=self._header(stamp_ns, "odom"),
            child_frame_id="base_link",
            transform=t["geometry_msgs/msg/Transform"](
                translation=vec(x=float(x), y=float(y), z=0.0), rotation=quat
            ),
        )
        self._write(
            "/tf", "tf2_msgs/msg/TFMessage", t["tf2_msgs/msg/TFMessage"](transforms=[tf]), log_ns
        )


def _check_ns(value: Any, name: str) -> int:
    # an integer: not a bool, a string (int("123") reads it) or a float (1.7e18 is not exact)
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise InputError(f"{name}: expected an integer number of nanoseconds, got {value!r}")
    out = int(value)
    if out < 0:
        raise InputError(f"{name}: expected nanoseconds >= 0, got {out}")
    return out


def seconds_to_ns(t: float) -> int:
    """Seconds (float) to integer nanoseconds, rounded."""
    if not math.isfinite(t) or t < 0:
        raise InputError(f"time: expected finite seconds >= 0, got {t!r}")
    return round(t * 1e9)


#: Simulated runs are stamped from this epoch (2000-01-01T00:00:00Z): deterministic, and
#: never the zero stamp that ROS tools read as "unset".
SIM_EPOCH_NS = 946_684_800 * 1_000_000_000


class SimBagRecorder:
    """Record a simulated run as a rosbag2 MCAP bag, one call per control cycle.

    Pass it to :func:`focusnav.sim.run.simulate` (``recorder=``) or call :meth:`cycle`
    yourself. Per cycle it writes the camera images, the depth map, the command that the
    pipeline produced (``/cmd_vel``, ``/cmd_vel_stamped``), the status line, and the robot's
    pose (``/odom``, ``/tf`` odom -> base_link). Stamps are simulated time from
    :data:`SIM_EPOCH_NS`.

    Parameters
    ----------
    path : str or Path
        Bag directory to create; must not exist.
    images : bool
        Record the camera images (the largest part of the bag).
    """

    def __init__(self, path: str | Path, *, images: bool = True) -> None:
        self.bag = BagRecorder(path)
        self.images = images
        self.cycles = 0

    def open(self) -> SimBagRecorder:
        self.bag.open()
        return self

    def cycle(
        self,
        t: float,
        *,
        images: np.ndarray | None,
        result: Any,
        pose: tuple[float, float, float],
        v: float,
        omega: float,
    ) -> None:
        """Write one cycle.

        Parameters
        ----------
        t : float, s
            Simulated time.
        images : (n, H, W) ndarray or None
            What the cameras delivered this cycle (None: no frame).
        result : focusnav.runtime.StepResult
        pose : (x, y, yaw) : m, m, rad
            Robot pose in the world (``odom``) frame.
        v, omega : float
            The robot's actual speed (m/s) and yaw rate (rad/s).
        """
        if self.bag._writer is None:
            self.open()
        ns = SIM_EPOCH_NS + round(float(t) * 1e9)
        if images is not None and self.images:
            self.bag.write_images(ns, np.asarray(images))
        if result.depth is not None:
            self.bag.write_depth(ns, np.asarray(result.depth.labels))
        self.bag.write_cmd(ns, result.command.v, result.command.omega)
        import json

        status = {"state": str(result.state), "reason": result.command.reason}
        status["events"] = list(result.events)
        self.bag.write_status(ns, json.dumps(status))
        x, y, yaw = (float(p) for p in pose)
        self.bag.write_odom_tf(ns, x=x, y=y, yaw=yaw, v=float(v), omega=float(omega))
        self.cycles += 1

    def close(self) -> None:
        self.bag.close()

    def __enter__(self) -> Self:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
