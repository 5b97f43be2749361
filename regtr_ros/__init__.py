"""The regtr_ros ROS 2 node and its tools."""
