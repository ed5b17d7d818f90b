# corral_msgs for a ROS 2 (Jazzy) workspace: copy or link this folder into <ws>/src, then
# `colcon build --packages-select corral_msgs` and `source install/setup.bash`.
# (Without a ROS 2 install, `corral ros2-interfaces` builds the same package into a venv.)
cmake_minimum_required(VERSION 3.8)
project(corral_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "srv/Edit.srv"
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
