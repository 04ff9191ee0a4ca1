<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <!-- The directory src/ff_msgs_py holds the ROS package ff_msgs (the interfaces, generated as Python
       package ff_msgs) and the Python package ff_msgs_py (their numpy conversions); the layout names it. -->
  <name>ff_msgs</name>
  <version>0.1.0</version>
  <description>Interfaces of the ff free-floating tele-operation suite (msg, srv, action) and their numpy conversions (Python package ff_msgs_py).</description>
  <maintainer email="ff-dev@example.com">ff developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>ament_cmake_python</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>action_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>rclpy</exec_depend>  <!-- convert.py: rclpy.serialization, a joint state sized from its CDR bytes -->
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
