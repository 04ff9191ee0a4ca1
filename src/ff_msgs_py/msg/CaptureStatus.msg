# The capture tool's state, published by ff_sim (plant:=mujoco) on ~/capture_status every step
# (ff_physics.capture; docs/interfaces.md). The errors are the tool frame's relative to the target's
# docking frame (held at the grasp orientation).
string APPROACHING = "approaching"     # the tool outside the capture tolerance, open
string IN_TOLERANCE = "in_tolerance"   # inside every tolerance: a grasp commanded now should capture
string CLOSING = "closing"             # the tool closing after a grasp command
string CAPTURED = "captured"           # latched: the target rigidly held by the last link (section 3)
string MISSED = "missed"               # the tool closed without latching the target
string RELEASED = "released"           # the latch opened (e.g. a contact force above the tool's limit)

std_msgs/Header header
string state                         # one of the constants above
string reason                        # why the state is what it is (empty when nothing to say)
float64 position_error               # m, tool origin to docking point
float64 angle_error                  # rad, tool orientation to the grasp orientation
float64 relative_speed               # m/s, tool origin's velocity relative to the docking point
float64 relative_rate                # rad/s, tool's angular velocity relative to the target's
bool in_tolerance                    # every error within its capture tolerance
# The capture tolerance the plant judges in_tolerance by (ff_physics.capture.CaptureTolerance), so a
# display shows each error against its bound; 0 where a publisher does not say.
float64 position_tolerance           # m
float64 angle_tolerance              # rad
float64 speed_tolerance              # m/s
float64 rate_tolerance               # rad/s
float64 max_contact_force            # N, the tool's limit: the latch opens above it
