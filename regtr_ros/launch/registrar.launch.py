"""Launch the regtr_ros ``registrar`` node with config/registrar.yaml (ROS 2 Jazzy).

    ros2 launch regtr_ros registrar.launch.py mode:=pair source_topic:=/cam0/points \
        target_topic:=/cam1/points checkpoint:=/path/to/weights.pth
    ros2 launch regtr_ros registrar.launch.py mode:=odometry points_topic:=/lidar/points \
        driver_launch:=/path/to/lidar_driver.launch.py

Launch arguments: ``mode``, ``source_topic``, ``target_topic``, ``points_topic``, ``checkpoint``
(empty = bundled weights), ``profile`` (bundled model: auto | lidar | rgbd), ``config`` (model config for
official-layout checkpoints), ``params_file`` (default: the package's config/registrar.yaml), ``namespace``,
``driver_launch`` (a launch file, e.g. the LiDAR driver's, started beside the node; empty = none) and
``large_data_profile`` (true: every process this launch starts, the driver included, gets the package's
config/fastdds.xml unless FASTRTPS_DEFAULT_PROFILES_FILE / FASTDDS_DEFAULT_PROFILES_FILE is already set;
docs/NODE.md, "Large clouds over DDS").
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription, SetEnvironmentVariable
from launch.conditions import IfCondition
from launch.launch_description_sources import AnyLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration, NotEqualsSubstitution
from launch_ros.actions import Node

from regtr_ros.live import large_data_profile


def generate_launch_description() -> LaunchDescription:
    share = get_package_share_directory("regtr_ros")
    default_params = os.path.join(share, "config", "registrar.yaml")
    profile = os.path.join(share, "config", "fastdds.xml")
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
        DeclareLaunchArgument("driver_launch", default_value="", description="launch file started beside the node"),
        DeclareLaunchArgument("large_data_profile", default_value="true",
                              description="give every process started here config/fastdds.xml (unless a profile "
                                          "is set already)"),
    ]
    # before anything is started, so that the driver's participant gets the profile too
    wanted = IfCondition(LaunchConfiguration("large_data_profile"))
    profile_env = [SetEnvironmentVariable(name, profile, condition=wanted) for name in large_data_profile(os.environ)]
    driver = IncludeLaunchDescription(AnyLaunchDescriptionSource(LaunchConfiguration("driver_launch")),
                                      condition=IfCondition(NotEqualsSubstitution(LaunchConfiguration("driver_launch"),
                                                                                  "")))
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
    return LaunchDescription(args + profile_env + [driver, node])
