# Parameters of planner_node (node ff_planner). Meanings and units: the node's parameter descriptors
# (ros2 param describe, or PARAMS in ff_planner/nodes/planner_node.py). A request's empty fields take
# these values; the trajectory and constraint defaults are the paper's (ff_planner.problem).
/**:
  ros__parameters:
    robot: tecsas
    workers: 0                      # worker processes; 0 = one per core
    dt: 0.5                         # s, tracking step of the cost (docs/planner.md: arcs within ~1 deg of dt = 0.01)
    integration_method: midpoint    # rk4 | midpoint | euler (midpoint and rk4 give the same arcs to 0.01 deg)
    tracking_gain: 1.0              # 1/s, K of eq. (13)
    inverse: pseudo_inverse         # the paper's eq. (2); "damped" is ff_teleop's default
    manipulability_gain: 0.5
    joint_limit_gain: 5.0
    distance_gain: 2.0
    null_space_share: 0.5
    method: SLSQP                   # SLSQP | COBYQA | COBYLA | Nelder-Mead
    max_iterations: 5               # per start
    sample_starts: 3                # space-filling starts besides the five Figure-4 sets and the user's
