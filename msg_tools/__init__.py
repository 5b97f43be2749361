"""ROS message tools without torch: PointCloud2 <-> numpy, approximate-time pairing, rosbag2 I/O."""
