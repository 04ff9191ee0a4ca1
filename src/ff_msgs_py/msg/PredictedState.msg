# The robot's state propagated over the link's delays to the present (ff_teleop.prediction), as
# ff_teleop predictor_node publishes it on ~/predicted_state for the console and any other viewer.
std_msgs/Header header                   # stamp: the present predicted (robot's clock); frame_id: world
builtin_interfaces/Time telemetry_stamp  # the newest telemetry (joint state) it was propagated from
float64 downlink_delay                   # s: header.stamp - telemetry_stamp, the time propagated over
float64 uplink_delay                     # s: the delay assumed for the commands sent (expected_link_delay)
string mode                              # the on-board loop's mode the prediction assumed (jog, track)
string status                            # its predicted status at the present (e.g. NO_WARNING, COMMAND_STALE)
string[] joint_names
float64[] joint_positions                # rad, predicted, in joint_names order
geometry_msgs/Pose base_pose             # world, predicted
geometry_msgs/Pose target_pose           # world, predicted (Euler's equations)
geometry_msgs/Twist target_twist         # the target frame origin's velocity and angular velocity, world axes
geometry_msgs/Pose ee_pose               # the tool, predicted at the present
geometry_msgs/Pose ee_pose_at_arrival    # the tool when a command sent now arrives (stamp + uplink_delay)
float64 position_error                   # m: the newest checked prediction against the telemetry of its time (NaN: none yet)
float64 orientation_error                # rad, the same for the tool's orientation
