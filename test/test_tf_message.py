"""tf2_msgs/msg/TFMessage over real DDS (loopback): a publisher node in a child process sends two
TransformStamped on /tf, a subscriber node here receives them with their frames, stamps and values.

tf2_msgs has no PyPI wheel; scripts/build_tf2_msgs.sh builds its type support from the ROS 2 Jazzy
generator wheels. Without it this module skips.
"""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time
import uuid

import pytest

pytest.importorskip("rclpy")
try:
    from tf2_msgs.msg import TFMessage
except ImportError as exc:  # the normal case without the optional build
    pytest.skip(f"tf2_msgs is not importable ({exc}); build it with: bash scripts/build_tf2_msgs.sh",
                allow_module_level=True)

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

pytestmark = [pytest.mark.dds, pytest.mark.timeout(180)]

RECEIVE_TIMEOUT = 60.0
# RIHS01 type hash of ROS 2 Jazzy's tf2_msgs/msg/TFMessage: our build must be wire-compatible with it.
JAZZY_TFMESSAGE_HASH = "e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"
# tf2_ros' QoS for /tf
TF_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

# (parent, child, sec, nanosec, translation, rotation (x, y, z, w))
TRANSFORMS = [
    ("odom", "base_link", 1_700_000_000, 123_456_789, (1.5, -2.25, 0.125),
     (0.0, 0.0, 0.38268343236508984, 0.9238795325112867)),
    ("base_link", "lidar", 1_700_000_001, 999_999_999, (-0.3, 0.0, 1.75),
     (0.5, -0.5, 0.5, -0.5)),
]

PUBLISHER = textwrap.dedent("""
    import sys, time
    import rclpy
    from rclpy.context import Context
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage

    suffix, transforms, duration = sys.argv[1], eval(sys.argv[2]), float(sys.argv[3])
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("tf_message_test_pub", context=ctx)
    try:
        pub = node.create_publisher(TFMessage, "/tf", qos)
        msg = TFMessage()
        for parent, child, sec, nanosec, t, q in transforms:
            ts = TransformStamped()
            ts.header.frame_id, ts.child_frame_id = parent + suffix, child + suffix
            ts.header.stamp.sec, ts.header.stamp.nanosec = sec, nanosec
            ts.transform.translation.x, ts.transform.translation.y, ts.transform.translation.z = t
            (ts.transform.rotation.x, ts.transform.rotation.y, ts.transform.rotation.z,
             ts.transform.rotation.w) = q
            msg.transforms.append(ts)
        deadline = time.monotonic() + duration
        while time.monotonic() < deadline:  # ends by itself; the test stops it once it has the message
            if pub.get_subscription_count():
                pub.publish(msg)
            time.sleep(0.1)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
""")


def test_tf_message_type():
    msg = TFMessage()
    assert list(msg.transforms) == []
    assert TFMessage.__module__.startswith("tf2_msgs.msg")
    assert [name for name in TFMessage.get_fields_and_field_types()] == ["transforms"]
    assert TFMessage.get_fields_and_field_types()["transforms"] == "sequence<geometry_msgs/TransformStamped>"


def test_tf_message_over_dds():
    suffix = "_" + uuid.uuid4().hex[:8]  # our frames only: /tf on this domain may carry other traffic
    child = subprocess.Popen(
        [sys.executable, "-c", PUBLISHER, suffix, repr(TRANSFORMS), str(RECEIVE_TIMEOUT + 30.0)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=dict(os.environ))
    received: list = []
    ctx = Context()
    rclpy.init(context=ctx, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = executor = None
    publisher_infos: list = []
    try:
        node = rclpy.create_node("tf_message_test_sub", context=ctx)
        node.create_subscription(
            TFMessage, "/tf",
            lambda m: received.append(m) if m.transforms and m.transforms[0].header.frame_id.endswith(suffix)
            else None, TF_QOS)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        deadline = time.monotonic() + RECEIVE_TIMEOUT
        # the graph (node names) comes by its own discovery topic, possibly after the first message
        while not (received and publisher_infos) and time.monotonic() < deadline and child.poll() is None:
            executor.spin_once(timeout_sec=0.1)
            publisher_infos = [i for i in node.get_publishers_info_by_topic("/tf")
                               if i.node_name == "tf_message_test_pub"]
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        ctx.try_shutdown()
        if child.poll() is None:
            child.terminate()
        try:
            output = child.communicate(timeout=15)[0]
        except subprocess.TimeoutExpired:
            child.kill()
            output = child.communicate()[0]

    assert received, f"no TFMessage on /tf within {RECEIVE_TIMEOUT:.0f} s; publisher output:\n{output[-3000:]}"
    msg = received[0]
    assert len(msg.transforms) == len(TRANSFORMS)
    for got, (parent, child_frame, sec, nanosec, t, q) in zip(msg.transforms, TRANSFORMS):
        assert got.header.frame_id == parent + suffix and got.child_frame_id == child_frame + suffix
        assert (got.header.stamp.sec, got.header.stamp.nanosec) == (sec, nanosec)
        tr, rot = got.transform.translation, got.transform.rotation
        assert (tr.x, tr.y, tr.z) == t  # float64 on the wire: exact
        assert (rot.x, rot.y, rot.z, rot.w) == q
    assert publisher_infos, f"the publisher node was not seen in the graph within {RECEIVE_TIMEOUT:.0f} s"
    assert publisher_infos[0].topic_type == "tf2_msgs/msg/TFMessage"
    assert bytes(publisher_infos[0].topic_type_hash.value).hex() == JAZZY_TFMESSAGE_HASH
