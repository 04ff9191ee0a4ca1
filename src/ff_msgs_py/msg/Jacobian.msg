# The generalized Jacobian J* of a free-floating robot (momentum conserved, base reaction included).
# Rows are the twist [vx, vy, vz, wx, wy, wz] of the point named by point_frame, in the axes of header.frame_id
# (world); columns follow column_names (arm joints, then reaction wheels). data is row-major, rows x cols.
std_msgs/Header header
string point_frame
string[] column_names
uint32 rows
uint32 cols
float64[] data
# Manipulability sqrt(det(J* J*^T)), paper eq. (5).
float64 manipulability
# Singular values of J*, in decreasing order.
float64[] singular_values
