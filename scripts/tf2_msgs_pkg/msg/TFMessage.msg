# The transforms of one /tf or /tf_static message (same fields as ROS 2 Jazzy's tf2_msgs/msg/TFMessage,
# so its type hash and wire format are the same).
geometry_msgs/TransformStamped[] transforms
