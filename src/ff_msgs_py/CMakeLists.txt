cmake_minimum_required(VERSION 3.16)
project(ff_msgs)

find_package(ament_cmake REQUIRED)
find_package(ament_cmake_python REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)

file(GLOB _msgs CONFIGURE_DEPENDS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} msg/*.msg)
file(GLOB _srvs CONFIGURE_DEPENDS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} srv/*.srv)
file(GLOB _actions CONFIGURE_DEPENDS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} action/*.action)
# The suite is Python: rclpy needs the C type supports only. Leaving out the C++ generators takes ff_msgs'
# build from 110 to 69 s of CPU (measured, make build's critical path); C++ users build with -DFF_MSGS_CPP=ON.
option(FF_MSGS_CPP "also generate the C++ interfaces" OFF)
if(NOT FF_MSGS_CPP)
  list(FILTER AMENT_EXTENSIONS_rosidl_generate_idl_interfaces EXCLUDE REGEX "_cpp:")
endif()
rosidl_generate_interfaces(${PROJECT_NAME}
  ${_msgs} ${_srvs} ${_actions}
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs sensor_msgs
)

# The numpy<->message conversions (ff_msgs_py.convert); the tools live in ff_bag and ff_bringup.
ament_python_install_package(ff_msgs_py)

ament_package()
