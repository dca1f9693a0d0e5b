# Learner diagnostics, published by ibrl_controller every stats_period steps.

std_msgs/Header header     # stamp = simulation time
uint32 trial               # trial number
uint64 step                # total learning steps since start (all trials)
uint32 instance_count      # number of stored instances
uint32 instance_capacity   # maximum number of instances (size bound)
float64 epsilon            # [1] exploration rate epsilon(t) in use
float64 alpha              # [1] learning rate alpha(t) in use
float64 td_error           # [1] last prediction error E = Q(s,a) - (r + gamma Q(s',a'))
float64 q_estimate         # [1] Q(s_t, a_t) of the last action
float64 step_time          # [s] wall time of the last learning step (policy + update)
string mode                # "learn" or "evaluate"
uint64 rejected            # input messages and steps dropped since start (bad values: highway_sim/msg_checks.py)
