"""Launch the regtr_ros ``registrar`` node with config/registrar.yaml (ROS 2 Jazzy).

    ros2 launch regtr_ros registrar.launch.py mode:=pair source_topic:=/cam0/points \
        target_topic:=/cam1/points checkpoint:=/path/to/weights.pth
    ros2 launch regtr_ros registrar.launch.py mode:=odometry points_topic:=/lidar/points

Launch arguments: ``mode``, ``source_topic``, ``target_topic``, ``points_topic``, ``checkpoint``
(empty = bundled weights), ``profile`` (bundled model: auto | lidar | rgbd), ``config`` (model config for
official-layout checkpoints), ``params_file`` (default: the package's config/registrar.yaml), ``namespace``.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    default_params = os.path.join(get_package_share_directory("regtr_ros"), "config", "registrar.yaml")
    args = [
        DeclareLaunchArgument("mode", default_value="pair", description="pair | odometry"),
        DeclareLaunchArgument("source_topic", default_value="source/points", description="pair mode source clouds"),
        DeclareLaunchArgument("target_topic", default_value="target/points", description="pair mode target clouds"),
        DeclareLaunchArgument("points_topic", default_value="points", description="odometry mode scans"),
        DeclareLaunchArgument("checkpoint", default_value="", description="weights; empty = bundled"),
        DeclareLaunchArgument("profile", default_value="auto", description="bundled model: auto | lidar | rgbd"),
        DeclareLaunchArgument("config", default_value="", description="model config of an official checkpoint"),
        DeclareLaunchArgument("params_file", default_value=default_params, description="parameter yaml"),
        DeclareLaunchArgument("namespace", default_value="", description="node namespace"),
    ]
    node = Node(
        package="regtr_ros",
        executable="registrar",
        name="registrar",
        namespace=LaunchConfiguration("namespace"),
        output="screen",
        parameters=[LaunchConfiguration("params_file"),
                    {"mode": LaunchConfiguration("mode"),
                     "checkpoint": LaunchConfiguration("checkpoint"),
                     "profile": LaunchConfiguration("profile"),
                     "config": LaunchConfiguration("config")}],
        remappings=[("source/points", LaunchConfiguration("source_topic")),
                    ("target/points", LaunchConfiguration("target_topic")),
                    ("points", LaunchConfiguration("points_topic"))],
    )
    return LaunchDescription(args + [node])
