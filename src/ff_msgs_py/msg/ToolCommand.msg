# A command to the chaser's capture tool, from ff_teleop to ff_sim on tool_command (docs/interfaces.md).
uint8 GRASP = 1                      # close the tool on the target (it may miss when outside the tolerance)

std_msgs/Header header
uint8 command                        # GRASP
string reason                        # who asked and why (logged by ff_sim, recorded in the bag)
