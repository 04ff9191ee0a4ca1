# Parameters of kinematics_node (node ff_kinematics). Every parameter, with its meaning, is listed by
# the node's descriptors; these are the values the suite runs with.
/**:
  ros__parameters:
    robot: tecsas          # reference robot: tecsas | tecsas_rw (ignored when urdf_path is set)
    urdf_path: ""          # any URDF whose root link is the spacecraft base
    ee_frame: ee
    point: [0.0, 0.0, 0.0] # point of the last link (ee coordinates, m) where J* is evaluated
    world_frame: world
