# The simulated suite with the operator console: ff_sim (tecsas, the target spinning at 4 deg/s),
# ff_kinematics (J*, /tf, /robot_description, the singular regions), ff_teleop, ff_planner and the
# console (page on http://127.0.0.1:8080/, Foxglove on ws://127.0.0.1:8765). Run by `make console`, or:
#   ff launch install/ff_console/share/ff_console/launch/console_demo.yaml [port:=8080] [foxglove_port:=8765]
#     [urdf_path:=robot.urdf ee_frame:=tool0]   (`make console URDF=robot.urdf EE_FRAME=tool0`)
# The robot goes to the nodes that model it; the console draws what ff_kinematics publishes on
# /robot_description and is told only the tool frame.
arguments:
  urdf_path: ""               # the chaser's URDF (root link: the base); empty: the reference robot tecsas
  ee_frame: ee                # its tool frame
  plant: kinematic            # ff_sim's plant: kinematic or mujoco (docs/physics.md)
  port: "8080"
  foxglove_port: "8765"
  singular_regions_file: ""   # `ff regions --robot tecsas --json` output; empty: ff_kinematics computes them (about 8 s)
processes:
  - name: ff_sim
    package: ff_kinematics
    executable: sim_node
    parameters: [$(find-pkg-share ff_kinematics)/config/sim.yaml]
    ros_arguments: [-p, 'urdf_path:="$(var urdf_path)"', -p, "ee_frame:=$(var ee_frame)", -p, "plant:=$(var plant)"]
    ready: "simulating"
  - name: ff_kinematics
    package: ff_kinematics
    executable: kinematics_node
    parameters: [$(find-pkg-share ff_kinematics)/config/kinematics.yaml]
    ros_arguments: [-p, 'urdf_path:="$(var urdf_path)"', -p, "ee_frame:=$(var ee_frame)",
                    -p, 'singular_regions_file:="$(var singular_regions_file)"']
  - name: ff_teleop
    package: ff_teleop
    executable: teleop_node
    parameters: [$(find-pkg-share ff_teleop)/config/teleop.yaml]
    ros_arguments: [-p, 'urdf_path:="$(var urdf_path)"', -p, "ee_frame:=$(var ee_frame)",
                    -p, 'singular_regions_file:="$(var singular_regions_file)"']
    ready: "teleop ready"
  - name: ff_planner
    package: ff_planner
    executable: planner_node
    parameters: [$(find-pkg-share ff_planner)/config/planner.yaml]
    ros_arguments: [-p, 'urdf_path:="$(var urdf_path)"', -p, "ee_frame:=$(var ee_frame)"]
  - name: ff_console
    package: ff_console
    executable: console_node
    parameters: [$(find-pkg-share ff_console)/config/console.yaml]
    ros_arguments: [-p, "port:=$(var port)", -p, "foxglove_port:=$(var foxglove_port)", -p, "ee_frame:=$(var ee_frame)"]
