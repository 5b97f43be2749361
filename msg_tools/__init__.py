"""ROS message tools without torch: PointCloud2 <-> numpy, approximate-time pairing, rosbag2 I/O.

Modules: ``pointcloud2`` (read_points, read_xyz, create_cloud), ``sync`` (ApproximateTimeSynchronizer),
``bags`` (read_messages, BagWriter, to_rclpy), ``ground_truth`` (TransformBuffer, Trajectory, TUM/KITTI),
``transforms`` (quaternion/matrix helpers), ``record`` (fixture bags). Submodules load on demand.
"""
from msg_tools.errors import BagError, GroundTruthError, PointCloudFormatError, SyncError

__all__ = ["BagError", "GroundTruthError", "PointCloudFormatError", "SyncError"]
