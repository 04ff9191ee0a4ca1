<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ff_kinematics</name>
  <version>0.1.0</version>
  <description>Free-floating robot kinematics: generalized Jacobian, manipulability, null-space objectives, last-link theorem, reaction wheels and singular regions; the kinematics and simulator nodes.</description>
  <maintainer email="ff-dev@example.com">ff developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ff_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>

  <!-- Python libraries by rosdep key (test/test_architecture.py: IMPORT_KEYS). -->
  <exec_depend>coal</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-threadpoolctl</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
