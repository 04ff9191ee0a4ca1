# One row of the planner's per-start table (the paper's Figure 4, plus evaluations and time).
string origin                      # where the start came from: figure4_set1..5, user1.., sample1..
float64[] initial_joint_positions  # rad, robot.joint_names order: the initial guess
float64 initial_arc_deg            # deg, arc tracked from the initial guess itself (0: infeasible at t = 0)
float64[] joint_positions          # rad: the best configuration found from this start
float64 arc_deg                    # deg, arc tracked from it (never below initial_arc_deg)
string stop_reason                 # joint_limit | joint_rate | distance | manipulability | arc_cap | resolver
float64 stop_time                  # s of simulated time at which tracking stopped
uint32 evaluations                 # tracking simulations run for this start
uint32 iterations                  # optimizer iterations
float64 compute_time               # s, wall time of this start in its worker
float64 cpu_time                   # s, CPU time of its worker for it (what it costs on an idle core)
string message                     # the optimizer's termination message
