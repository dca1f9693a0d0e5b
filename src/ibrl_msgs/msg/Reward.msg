# Reward earned by the transition that ended in the state of the same step
# (r_{t-1} in the paper's Figure 1). See docs/architecture.md for the formula.

std_msgs/Header header     # stamp = simulation time of the state reached
uint32 trial               # trial number
uint64 step                # step of the state reached (the first state of a trial has no reward)
float64 reward             # [1] reward of the last step, <= 0 for lane following (accepted: -1e+06 .. 1e+06)
bool terminal              # true when this step ended the trial (off road, timeout or collision)
bool truncated             # true when the trial was cut by its time limit, not ended by failure:
                           # a learner bootstraps from this state (terminal is true as well)
