# Parameters of keyboard_station.
/**:
  ros__parameters:
    rate: 20.0
    linear_speed: 0.02     # m/s
    angular_speed: 0.02    # rad/s
    key_timeout: 0.6       # s
    frame: world           # world | ee
    teleop_node: /ff_teleop
