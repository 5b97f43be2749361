"""Broadcasting on ``/tf`` and ``/tf_static`` with or without ``tf2_ros``.

``tf2_ros`` (a full ROS 2 install) is used when importable. Otherwise, where the ``tf2_msgs`` message
package is importable (``scripts/build_tf2_msgs.sh`` builds its type support from the ROS 2 generator
wheels on PyPI), the same ``tf2_msgs/msg/TFMessage`` is published directly with tf2_ros's QoS: ``/tf``
reliable, depth 100; ``/tf_static`` reliable, transient local, depth 1 (latched, all static transforms in
one message). With neither, nothing is broadcast and :attr:`TfOutput.backend` is "none".
"""
from __future__ import annotations

from typing import Any


class TfOutput:
    """``send`` (dynamic) and ``send_static`` (latched) TransformStamped lists for one rclpy node."""

    def __init__(self, node: Any) -> None:
        self._node = node
        self._static: dict[str, Any] = {}
        self._dynamic_pub = self._static_pub = None
        self._broadcaster = self._static_broadcaster = None
        try:
            from tf2_ros import StaticTransformBroadcaster, TransformBroadcaster
        except ImportError:
            self.backend = self._make_publishers()
        else:
            self._broadcaster, self._static_broadcaster = TransformBroadcaster(node), StaticTransformBroadcaster(node)
            self.backend = "tf2_ros"

    def _make_publishers(self) -> str:
        try:
            from tf2_msgs.msg import TFMessage
        except ImportError:
            return "none"
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        self._dynamic_pub = self._node.create_publisher(
            TFMessage, "/tf", QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self._static_pub = self._node.create_publisher(
            TFMessage, "/tf_static", QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                                durability=DurabilityPolicy.TRANSIENT_LOCAL))
        return "tf2_msgs"

    def send(self, transforms: list[Any]) -> None:
        """Broadcast TransformStamped messages on /tf."""
        if self._broadcaster is not None:
            self._broadcaster.sendTransform(transforms)
        elif self._dynamic_pub is not None:
            from tf2_msgs.msg import TFMessage

            self._dynamic_pub.publish(TFMessage(transforms=list(transforms)))

    def send_static(self, transform: Any) -> None:
        """Latch one TransformStamped on /tf_static (kept with the earlier ones, keyed by child frame)."""
        self._static[transform.child_frame_id] = transform
        if self._static_broadcaster is not None:
            self._static_broadcaster.sendTransform(list(self._static.values()))
        elif self._static_pub is not None:
            from tf2_msgs.msg import TFMessage

            self._static_pub.publish(TFMessage(transforms=list(self._static.values())))
