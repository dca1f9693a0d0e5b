# One experienced transition (s, a, r, s'), sent from the controller to the planner.
# Vectors are in the controller's feature space (see config/ibrl_controller.yaml, features).

std_msgs/Header header     # stamp = simulation time of next_state
uint32 trial               # trial number
float64[] state            # state features s_t (raw units, as listed in the controller's features) (accepted: -1e+06 .. 1e+06)
float64[] action           # action a_t: [steering_angle rad] or [steering_angle rad, acceleration m/s^2] (accepted: -1e+06 .. 1e+06)
float64 reward             # [1] reward r_t received for the transition (accepted: -1e+06 .. 1e+06)
float64[] next_state       # state features s_{t+1}, same layout as state (accepted: -1e+06 .. 1e+06)
bool terminal              # true when s_{t+1} ended the trial (no bootstrap from it)
