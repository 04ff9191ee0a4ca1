<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ff_bringup</name>
  <version>0.1.0</version>
  <description>Bring-up of the ff free-floating tele-operation suite: the ff command (launch, record, play, bag, optimize, regions, link), the YAML launcher, the launch files and the demos.</description>
  <maintainer email="ff-dev@example.com">ff developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ff_bag</exec_depend>
  <exec_depend>ff_console</exec_depend>
  <exec_depend>ff_kinematics</exec_depend>
  <exec_depend>ff_msgs</exec_depend>
  <exec_depend>ff_physics</exec_depend>
  <exec_depend>ff_planner</exec_depend>
  <exec_depend>ff_teleop</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
