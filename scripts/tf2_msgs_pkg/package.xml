<?xml version="1.0"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.1.0</version>
  <description>
    Minimal tf2_msgs for regtr_ros: only the TFMessage message (the type of /tf and /tf_static),
    built from the ROS 2 Jazzy generator wheels on PyPI by scripts/build_tf2_msgs.sh.
  </description>
  <maintainer email="regtr_ros@example.invalid">regtr_ros maintainers</maintainer>
  <license>MIT</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>geometry_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
