# The kinematics demo: ff_sim driven by a scripted joint motion, ff_kinematics publishing J*,
# everything recorded. Run by `make demo` (python -m ff_bringup.kinematics_demo), or by hand:
#   ff launch install/ff_bringup/share/ff_bringup/launch/kinematics_demo.yaml bag_dir:=bags/x
arguments:
  urdf_path: ""               # the chaser's URDF (root link: the base); empty: the reference robot tecsas
  ee_frame: ee                # its tool frame
  plant: kinematic            # ff_sim's plant: kinematic or mujoco (docs/physics.md)
  bag_dir: bags/kinematics_demo
  duration: "20.0"
ros_arguments: [-p, 'urdf_path:="$(var urdf_path)"', -p, "ee_frame:=$(var ee_frame)"]  # every node: the one robot
processes:
  - name: recorder
    # A new bag file every 64 MiB or 10 min (docs/bags.md): a demo's minute stays one file.
    command: [ff, record, -o, $(var bag_dir), --max-bag-size, "67108864", --max-bag-duration, "600", --regex, "^/(joint_states|base_pose|base_twist|target_pose|target_twist|joint_velocity_commands|tool_command|ff_sim/(contact_wrench|capture_status)|ff_kinematics/.*)$"]
    ready: "ff record: ready"
    required: false
  - name: ff_sim
    package: ff_kinematics
    executable: sim_node
    parameters: [$(find-pkg-share ff_kinematics)/config/sim.yaml]
    ros_arguments: [-p, "plant:=$(var plant)"]
  - name: ff_kinematics
    package: ff_kinematics
    executable: kinematics_node
    parameters: [$(find-pkg-share ff_kinematics)/config/kinematics.yaml]
  - name: scripted_joint_motion
    package: ff_kinematics
    executable: scripted_joint_motion
    ros_arguments: [-p, "duration:=$(var duration)"]
    # The motion starts once the recorder hears every topic: DDS discovery here can take seconds.
    wait_for:
      - {process: recorder, line: "subscribed /joint_states "}
      - {process: recorder, line: "subscribed /base_pose "}
      - {process: recorder, line: "subscribed /base_twist "}
      - {process: recorder, line: "subscribed /ff_kinematics/manipulability "}
      - {process: recorder, line: "subscribed /ff_kinematics/generalized_jacobian "}
