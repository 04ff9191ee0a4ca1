# Parameters of sim_node (node ff_sim): the plant. Meanings and units: the node's parameter descriptors.
/**:
  ros__parameters:
    robot: tecsas
    urdf_path: ""
    ee_frame: ee
    publish_rate: 100.0                                        # Hz; also the simulation step
    initial_joint_positions: [0.3, -0.6, 0.2, 1.4, -0.3, 0.8, 0.1]  # rad; manipulability 0.33 on tecsas
    initial_base_pose: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]     # base_link in world
    momentum: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]                   # the chaser starts at rest
    command_timeout: 0.5                                       # s
    target_urdf: ""                                            # the reference target
    target_initial_pose: [3.5, 0.8, 0.0, 0.0, 0.0, 0.0, 1.0]
    target_angular_velocity: [0.0, 0.0, 0.06981317007977318]   # 4 deg/s about world z (paper, section 5.2)
    target_linear_velocity: [0.0, 0.0, 0.0]
    world_frame: world
