# The grasp approach of section 5.2: ff_sim (tecsas, target spinning at 4 deg/s, docking point on a
# 0.4 m circle), ff_kinematics, ff_teleop in tracking mode, the scripted operator station closing the
# standoff to the docking point, everything recorded. The target is held at rest until ff_teleop tracks;
# track_start then sets it turning (ff_sim/reset), so tracking begins where the plan assumed. Run by `make demo` (python -m ff_bringup.teleop_demo),
# which computes the start arguments; by hand:
#   ff launch install/ff_bringup/share/ff_bringup/launch/teleop_demo.yaml bag_dir:=bags/x q0:="[...]" ...
arguments:
  urdf_path: ""               # the chaser's URDF (root link: the base); empty: the reference robot tecsas
  ee_frame: ee                # its tool frame
  plant: kinematic            # ff_sim's plant: kinematic or mujoco (docs/physics.md)
  bag_dir: bags/teleop_demo
  duration: "60.0"
  q0: "[0.392, -0.475, -0.45, 1.43, -1.133, 0.497, -1.728]"
  base_pose: "[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]"
  target_pose: "[3.5, 0.8, 0.0, 0.0, 0.0, 0.0, 1.0]"
  target_angular_velocity: "[0.0, 0.0, 0.06981317007977318]"
  operator_noise: "0.002"   # m/s and rad/s, the station's tremor per axis
  singular_regions_file: "" # `ff regions --robot tecsas --json` output; empty: computed at start (once, cached)
ros_arguments: [-p, 'urdf_path:="$(var urdf_path)"', -p, "ee_frame:=$(var ee_frame)"]  # every node: the one robot
processes:
  - name: recorder
    # A new bag file every 64 MiB or 10 min (docs/bags.md): a demo's minute stays one file.
    command: [ff, record, -o, $(var bag_dir), --max-bag-size, "67108864", --max-bag-duration, "600", --regex, "^/(joint_states|base_pose|base_twist|target_pose|target_twist|joint_velocity_commands|tool_command|ff_sim/(contact_wrench|capture_status)|ff_kinematics/.*|ff_teleop/.*)$"]
    ready: "ff record: ready"
    required: false
  - name: ff_sim
    package: ff_kinematics
    executable: sim_node
    parameters: [$(find-pkg-share ff_kinematics)/config/sim.yaml]
    ros_arguments:
      - -p
      - "plant:=$(var plant)"
      - -p
      - "initial_joint_positions:=$(var q0)"
      - -p
      - "initial_base_pose:=$(var base_pose)"
      - -p
      - "target_initial_pose:=$(var target_pose)"
      - -p
      - "target_angular_velocity:=[0.0, 0.0, 0.0]"   # at rest until tracking begins (track_start)
    ready: "simulating"
  - name: track_start
    package: ff_teleop
    executable: track_start
    ros_arguments: [-p, "target_angular_velocity:=$(var target_angular_velocity)"]
    required: false   # it exits once the target turns
    ready: "track start: waiting"
  - name: ff_kinematics
    package: ff_kinematics
    executable: kinematics_node
    parameters: [$(find-pkg-share ff_kinematics)/config/kinematics.yaml]
    ros_arguments: [-p, 'singular_regions_file:="$(var singular_regions_file)"']
  - name: ff_teleop
    package: ff_teleop
    executable: teleop_node
    parameters: [$(find-pkg-share ff_teleop)/config/teleop.yaml]
    ros_arguments: [-p, 'singular_regions_file:="$(var singular_regions_file)"']
    ready: "teleop ready"
  - name: operator_station
    package: ff_teleop
    executable: operator_station
    parameters: [$(find-pkg-share ff_teleop)/config/operator_station.yaml]
    ros_arguments:
      - -p
      - "duration:=$(var duration)"
      - -p
      - "linear_noise:=$(var operator_noise)"
      - -p
      - "angular_noise:=$(var operator_noise)"
    # The approach starts once the recorder hears every topic: DDS discovery here can take seconds.
    wait_for:
      - {process: recorder, line: "subscribed /joint_states "}
      - {process: recorder, line: "subscribed /base_pose "}
      - {process: recorder, line: "subscribed /target_pose "}
      - {process: recorder, line: "subscribed /ff_teleop/status "}
      - {process: recorder, line: "subscribed /joint_velocity_commands "}
