# Status of ff_teleop, one per published joint command.
uint8 NO_WARNING = 0
uint8 DECELERATE_FOR_SINGULARITY = 1
uint8 HALT_FOR_SINGULARITY = 2
uint8 JOINT_RATE_SCALED = 3
uint8 JOINT_BOUND = 4
uint8 TOO_CLOSE_TO_TARGET = 5
uint8 COMMAND_STALE = 6
uint8 INVALID_COMMAND = 7
uint8 PAUSED = 8

uint8 MODE_JOG = 0
uint8 MODE_TRACK = 1
uint8 MODE_STABILISE = 2

std_msgs/Header header
uint8 code                         # the most severe condition of this cycle (constants above)
uint32 flags                       # bit (1 << code) set for every condition that applied
string text                        # human-readable: every condition, with numbers
uint8 mode                         # MODE_JOG, MODE_TRACK or MODE_STABILISE (only with the target grasped)
float64 manipulability             # eq. (5) of J* at the current configuration
float64 min_distance               # m, between chaser and target bodies (inf: no target pose yet)
float64 scale                      # uniform factor applied to the joint rates for their limit (1: none)
float64 position_error             # m, tracking error of the ee origin (tracking mode; 0 when jogging)
float64 orientation_error          # rad, tracking orientation error angle (tracking mode)
float64 singular_region_distance   # m, from the n-th joint axis point to the nearest singular region (NaN: regions or joint state not received yet; inf: no region)
string[] locked_joints             # joints held at their position margin this cycle
builtin_interfaces/Time command_stamp  # header stamp of the operator command this cycle used (receive time if unstamped; 0: none)
float64 wheel_speed_ratio          # stabilise mode: the largest |wheel rate that holds the bus at rest| over its limit (> 1: the wheels cannot hold it; 0: no wheels); NaN in other modes
float64[3] bus_rate_left           # rad/s, world axes, stabilise mode: the bus rate left once the arm is at rest and the wheels at their (clipped) rates at rest (no wheels: the grasped system's common rate); NaN in other modes
