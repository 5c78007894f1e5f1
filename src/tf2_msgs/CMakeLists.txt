cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

# The two messages of ROS 2 Jazzy's tf2_msgs (ros2/geometry2), definitions unchanged, so that
# /tf and /tf_static have the upstream type (same RIHS01 type hash; tests/unit/test_tf2_msgs.py
# checks it). tf2_msgs has no PyPI wheel; its services/action are not needed here.
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TF2Error.msg"
  "msg/TFMessage.msg"
  DEPENDENCIES builtin_interfaces geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
