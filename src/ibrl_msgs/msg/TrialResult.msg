# Summary of one finished trial, published by highway_sim when the trial ends.

# the trial lasted its maximum duration (success)
string REASON_TIMEOUT=timeout
# the vehicle left the road (failure)
string REASON_OFF_ROAD=off_road
# a /sim/reset request ended the trial early
string REASON_RESET=reset
# the vehicle hit another vehicle (tracking task)
string REASON_COLLISION=collision

std_msgs/Header header     # stamp = simulation time at the end of the trial
uint32 trial               # trial number
string track               # track name
string dynamics            # dynamics model name: "simple" or "complex"
float64 target_speed       # [m/s] speed the trial was run at
float64 total_reward       # [1] sum of per-step rewards over the trial
float64 duration           # [s] simulated duration of the trial
uint64 steps               # number of control steps taken
string termination_reason  # one of the REASON_* constants
float64 rms_lateral_error  # [m] root mean square of lateral_offset over the trial
float64 distance           # [m] distance driven along the centreline
