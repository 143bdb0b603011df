cmake_minimum_required(VERSION 3.8)
project(vlp_msgs)

find_package(ament_cmake REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(rosidl_default_generators REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "srv/GetPose.srv"
  DEPENDENCIES geometry_msgs
)

ament_package()
