"""A simulated run recorded as a rosbag2 MCAP, read back with an independent reader."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from _bags import read_mcap

from focusnav.io import SimBagRecorder, mono8_to_labels
from focusnav.io.bags import SIM_EPOCH_NS


def test_simulated_run_bag(tmp_path: Path) -> None:
    from focusnav.sim.run import simulate

    out = tmp_path / "sim"
    with SimBagRecorder(out) as rec:
        result = simulate(
            "empty-floor",
            duration_s=0.5,
            overrides={"rig.width_px": 160, "rig.height_px": 120},
            recorder=rec,
        )
    assert rec.cycles == 2
    msgs = read_mcap(out)
    types = {topic: schema for topic, schema, _, _ in msgs}
    assert types == {
        "/focusnav/camera/near/image_raw": "sensor_msgs/msg/Image",
        "/focusnav/camera/medium/image_raw": "sensor_msgs/msg/Image",
        "/focusnav/camera/far/image_raw": "sensor_msgs/msg/Image",
        "/focusnav/depth_map": "sensor_msgs/msg/Image",
        "/focusnav/status": "std_msgs/msg/String",
        "/cmd_vel": "geometry_msgs/msg/Twist",
        "/cmd_vel_stamped": "geometry_msgs/msg/TwistStamped",
        "/odom": "nav_msgs/msg/Odometry",
        "/tf": "tf2_msgs/msg/TFMessage",
    }
    odom = [d for t, _, _, d in msgs if t == "/odom"]
    tf = [d for t, _, _, d in msgs if t == "/tf"]
    near = [d for t, _, _, d in msgs if t == "/focusnav/camera/near/image_raw"]
    assert len(odom) == len(tf) == len(near) == 2
    for k, (o, f) in enumerate(zip(odom, tf, strict=True)):
        t, x, y, yaw = result.path[k, :4]
        assert o.header.stamp.sec * 10**9 + o.header.stamp.nanosec == SIM_EPOCH_NS + round(t * 1e9)
        assert (o.header.frame_id, o.child_frame_id) == ("odom", "base_link")
        assert (o.pose.pose.position.x, o.pose.pose.position.y) == (x, y)
        q = o.pose.pose.orientation
        assert (q.x, q.y) == (0.0, 0.0)
        assert abs(math.atan2(2 * q.w * q.z, 1 - 2 * q.z**2) - yaw) < 1e-12
        tr = f.transforms[0]
        assert (tr.transform.translation.x, tr.transform.translation.y) == (x, y)
    assert (near[0].height, near[0].width, near[0].encoding) == (120, 160, "mono8")
    dms = [d for t, _, _, d in msgs if t == "/focusnav/depth_map"]
    labels = mono8_to_labels(
        np.frombuffer(bytes(dms[0].data), np.uint8).reshape(dms[0].height, dms[0].width)
    )
    assert labels.shape == (5, 8) and labels.min() >= -2 and labels.max() <= 2


def test_sim_source_renders_poses_deterministically() -> None:
    from focusnav.io.simsource import SimSource

    small = {"rig.width_px": 160, "rig.height_px": 120}
    poses = [(0.0, 0.0, 0.0), (0.5, 0.0, 0.3)]
    with SimSource("empty-floor", poses=poses, seed=5, overrides=small) as src:
        a = list(src)
    with SimSource("empty-floor", poses=poses[:1], seed=5, overrides=small) as src:
        b = list(src)
    assert len(a) == 2 and a[0].images.shape == (3, 120, 160) and a[0].images.dtype == np.uint8
    np.testing.assert_array_equal(a[0].images, b[0].images)  # same seed, same frame
    np.testing.assert_allclose(a[1].stamps, 0.25)
    assert a[1].extra["pose"] == (0.5, 0.0, 0.3)
