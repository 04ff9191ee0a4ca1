# Parameters of console_node (node ff_console). Meanings and units: the node's parameter descriptors
# (ros2 param describe); `ff console --host/--port/--expose/--token/--foxglove-port/--foxglove-teleop` set them.
/**:
  ros__parameters:
    host: 127.0.0.1          # loopback only unless expose: true (which then takes a token)
    port: 8080
    expose: false
    host_names: ""           # names/addresses (comma-separated) the page is also reached by: a request's
                             # Host must name the console (ff console --expose NAME,...)
    token: ""
    foxglove: true
    foxglove_host: 127.0.0.1 # loopback only: the Foxglove protocol has no authentication
    foxglove_port: 8765
    foxglove_teleop: false   # Foxglove clients view-only: its server checks no Origin (ff console --foxglove-teleop)
    ee_frame: ee
    world_frame: world
    scene_rate: 50.0         # Hz, scene updates to the page
    status_rate: 20.0        # Hz, status updates to the page
    max_linear_speed: 0.1    # m/s a page or Foxglove client may command
    max_angular_speed: 0.1   # rad/s
    grasp_orientation: [1.0, 0.0, 0.0, 0.0]   # desired ee orientation in the target frame (x y z w): the planner's
    teleop_node: /ff_teleop
    planner_node: /ff_planner
    sim_node: /ff_sim
    log_throttle_period: 1.0
