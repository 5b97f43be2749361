"""The package imports, its heavy dependencies import, and a PointCloud2 crosses DDS on loopback."""
import importlib
import os
import time

import pytest


@pytest.mark.parametrize("name", ["regtr_core", "msg_tools", "regtr_ros", "torch", "open3d", "rclpy", "rosbags", "mcap"])
def test_imports(name: str) -> None:
    importlib.import_module(name)


def test_ros_environment_is_local() -> None:
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert 0 <= int(os.environ["ROS_DOMAIN_ID"]) <= 101


@pytest.mark.dds
def test_pointcloud2_round_trip_over_dds() -> None:
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import PointCloud2, PointField

    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    talker = rclpy.create_node("skeleton_talker", context=context)
    listener = rclpy.create_node("skeleton_listener", context=context)
    try:
        qos = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)
        received: list[PointCloud2] = []
        listener.create_subscription(PointCloud2, "skeleton/points", received.append, qos)
        publisher = talker.create_publisher(PointCloud2, "skeleton/points", qos)
        executor.add_node(talker)
        executor.add_node(listener)

        cloud = PointCloud2()
        cloud.header.frame_id = "sensor"
        cloud.height, cloud.width = 1, 2
        cloud.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                        for i, n in enumerate("xyz")]
        cloud.point_step, cloud.row_step = 12, 24
        cloud.data = bytes(range(24))
        cloud.is_dense = True

        deadline = time.monotonic() + 15.0
        while not received and time.monotonic() < deadline:
            publisher.publish(cloud)
            executor.spin_once(timeout_sec=0.1)
        assert received, "no PointCloud2 received over DDS within 15 s"
        got = received[0]
        assert got.header.frame_id == "sensor"
        assert (got.width, got.point_step) == (2, 12)
        assert bytes(got.data) == bytes(range(24))
    finally:
        executor.shutdown()
        talker.destroy_node()
        listener.destroy_node()
        rclpy.shutdown(context=context)
