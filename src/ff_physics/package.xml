<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ff_physics</name>
  <version>0.1.0</version>
  <description>A MuJoCo physics plant of the free-floating chaser and the tumbling target, built at run time from the suite's URDFs (through their Pinocchio models), with the kinematic plant's interface.</description>
  <maintainer email="ff-dev@example.com">ff developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ff_kinematics</exec_depend>

  <!-- Python libraries by rosdep key (test/test_architecture.py: IMPORT_KEYS). -->
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-mujoco-pip</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
