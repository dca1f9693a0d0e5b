# The safety supervisor's decision, published by ibrl_controller every step while the
# supervisor is enabled (supervisor.enabled; ibrl_controller/supervisor.py).

std_msgs/Header header          # stamp = simulation time of the state decided on
uint32 trial                    # trial number
uint64 step                     # total learning steps since start (all trials)
bool intervene                  # true: the fallback controller drove this step
bool takeover                   # true: this step started an intervention
float64 time_to_edge            # [s] predicted time to the road edge, capped at 1000
string reason                   # why it intervened ("" when the learner drove)
string fallback                 # "handcoded" or "stanley"
uint32 trial_interventions      # take-overs so far in this trial
uint32 trial_intervention_steps # steps the fallback drove so far in this trial
