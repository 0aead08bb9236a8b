"""A simulated run recorded as a rosbag2 MCAP, read back with an independent reader."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from _bags import read_mcap

from focusnav.io import SimBagRecorder, mono8_to_labels
from focusnav.io.bags import SIM_EPOCH_NS


def test_simulated_run_bag(tmp_path: Path) -> None:
    from focusnav import depth_map
    from focusnav.sim.run import simulate

    out = tmp_path / "sim"
    with SimBagRecorder(out) as rec:
        # a start away from the origin and turned 40 degrees, so that odometry and tf
        # that swapped x and y or mirrored the yaw would show
        result = simulate(
            "empty-floor",
            duration_s=1.0,
            overrides={"world.start": (0.5, -0.3, 40.0)},
            recorder=rec,
            movie_frames=0,
        )
    assert rec.cycles == 4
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

    def on(topic: str) -> list:  # type: ignore[type-arg]
        return [d for t, _, _, d in msgs if t == topic]

    odom, tf = on("/odom"), on("/tf")
    cams = [on(f"/focusnav/camera/{c}/image_raw") for c in ("near", "medium", "far")]
    assert len(odom) == len(tf) == 4 and all(len(c) == 4 for c in cams)
    assert result.path[0, 1:4].tolist() == [0.5, -0.3, math.radians(40.0)]
    for k, (o, f) in enumerate(zip(odom, tf, strict=True)):
        t, x, y, yaw = result.path[k, :4]
        assert o.header.stamp.sec * 10**9 + o.header.stamp.nanosec == SIM_EPOCH_NS + round(t * 1e9)
        assert (o.header.frame_id, o.child_frame_id) == ("odom", "base_link")
        assert (o.pose.pose.position.x, o.pose.pose.position.y) == (x, y)
        q = o.pose.pose.orientation
        assert (q.x, q.y) == (0.0, 0.0)
        assert abs(q.z - math.sin(yaw / 2)) < 1e-12 and abs(q.w - math.cos(yaw / 2)) < 1e-12
        tr = f.transforms[0]
        assert (tr.transform.translation.x, tr.transform.translation.y) == (x, y)
        assert (tr.transform.rotation.z, tr.transform.rotation.w) == (q.z, q.w)
    assert (cams[0][0].height, cams[0][0].width, cams[0][0].encoding) == (480, 640, "mono8")
    # each recorded depth map is depth_map of the three recorded images of its cycle
    dms = on("/focusnav/depth_map")
    assert len(dms) == 4

    def pixels(m: Any) -> np.ndarray:
        return np.frombuffer(bytes(m.data), np.uint8).reshape(m.height, m.width)

    for k, dm in enumerate(dms):
        images = np.stack([pixels(c[k]) for c in cams])
        labels = mono8_to_labels(pixels(dm))
        np.testing.assert_array_equal(labels, depth_map(images).labels)
    # the command of each cycle, in both forms, agrees with its status line
    cmd, stamped = on("/cmd_vel"), on("/cmd_vel_stamped")
    status = [json.loads(d.data) for d in on("/focusnav/status")]
    assert len(cmd) == len(stamped) == len(status) == 4
    for c, s, st in zip(cmd, stamped, status, strict=True):
        assert (c.linear.x, c.angular.z) == (s.twist.linear.x, s.twist.angular.z)
        assert (st["reason"] == "clear") == (c.linear.x > 0)
    assert cmd[-1].linear.x == 0.3048  # bare floor: the paper's full speed, once cleared


def test_sim_source_renders_poses_deterministically() -> None:
    """Each stack is the render at its own pose: stack k equals a direct render of the
    scenario's world at poses[k], drawing noise from one generator seeded with ``seed`` (as
    SimSource does), and stack 1 differs from the pose-0 render by far more than the noise."""
    from focusnav.io.simsource import SimSource
    from focusnav.sim.run import _build_renderer
    from focusnav.sim.scenarios import load_scenario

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

    # the same renders made directly, the noise drawn in sequence from one seeded generator
    scenario = load_scenario("empty-floor", overrides=small)
    renderer = _build_renderer(scenario)
    world = scenario.world
    scene = world.scene(())
    rng = np.random.default_rng(5)
    direct = [
        np.asarray(
            renderer.render(scene, pose=p, rng=rng, base_z=world.floor_height(p[0], p[1])).images
        )
        for p in poses
    ]
    for k in range(2):
        np.testing.assert_array_equal(a[k].images, direct[k])
    # pose 1 really is another view: its stack is ~5.8 DN (mean abs) from the pose-0 one,
    # where two noise draws at one pose differ by ~1.4 DN
    diff = np.abs(a[1].images.astype(float) - a[0].images.astype(float))
    assert diff.mean() > 3.5
