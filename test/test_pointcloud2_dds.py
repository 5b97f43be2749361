"""Clouds made by msg_tools.pointcloud2.create_cloud survive a real rclpy publish/subscribe round trip (DDS).

Runs in its own rclpy context on the ROS_DOMAIN_ID of the environment (test/conftest.py picks one per
session), discovery limited to localhost.
"""
from __future__ import annotations

import os
import time

import numpy as np
import pytest

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

rclpy = pytest.importorskip("rclpy")
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import PointCloud2  # noqa: E402
from std_msgs.msg import Header  # noqa: E402

from msg_tools.pointcloud2 import (FLOAT32, FLOAT64, UINT8, UINT16, create_cloud, create_cloud_xyz32,  # noqa: E402
                                   point_fields, read_points, read_xyz)


def make_clouds() -> list:
    rng = np.random.default_rng(7)
    xyz = rng.standard_normal((2000, 3)).astype(np.float32)
    organised = rng.standard_normal((12, 16, 3)).astype(np.float32)
    organised[::3, ::4] = np.nan
    fields, step = point_fields([("x", FLOAT32), ("y", FLOAT32), ("z", FLOAT32), ("intensity", FLOAT32),
                                 ("ring", UINT16), ("tag", UINT8, 3), ("t", FLOAT64)], 40)
    mixed = np.column_stack([xyz[:500], rng.random((500, 1)), rng.integers(0, 64, (500, 1)),
                             rng.integers(0, 255, (500, 3)), rng.random((500, 1))])
    return [create_cloud_xyz32(Header(frame_id="xyz"), xyz),
            create_cloud_xyz32(Header(frame_id="organised"), organised),
            create_cloud(Header(frame_id="mixed"), fields, mixed, step)]


def test_publish_subscribe_round_trip():
    clouds = make_clouds()
    topic = f"/msg_tools_test/points_{os.getpid()}"
    received: dict = {}
    ctx = Context()
    rclpy.init(context=ctx)
    nodes, executor = [], None
    try:
        pub_node = rclpy.create_node("pc2_test_pub", context=ctx)
        sub_node = rclpy.create_node("pc2_test_sub", context=ctx)
        nodes = [pub_node, sub_node]
        sub_node.create_subscription(PointCloud2, topic, lambda m: received.setdefault(m.header.frame_id, m), 10)
        publisher = pub_node.create_publisher(PointCloud2, topic, 10)
        executor = SingleThreadedExecutor(context=ctx)
        for node in nodes:
            executor.add_node(node)
        deadline = time.monotonic() + 10.0
        while len(received) < len(clouds) and time.monotonic() < deadline:
            for cloud in clouds:
                if cloud.header.frame_id not in received:
                    publisher.publish(cloud)
            executor.spin_once(timeout_sec=0.1)
    finally:
        if executor is not None:
            executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=ctx)
    assert sorted(received) == sorted(c.header.frame_id for c in clouds), "not all clouds arrived within 10 s"
    for cloud in clouds:
        got = received[cloud.header.frame_id]
        assert (got.height, got.width, got.point_step, got.row_step) == (
            cloud.height, cloud.width, cloud.point_step, cloud.row_step)
        assert [f.name for f in got.fields] == [f.name for f in cloud.fields]
        sent, back = read_points(cloud), read_points(got)
        for name in sent.dtype.names:
            np.testing.assert_array_equal(back[name], sent[name])
        np.testing.assert_array_equal(read_xyz(got), read_xyz(cloud))
