# The controlled vehicle relative to its lead vehicle (vehicle-tracking task, docs/traffic.md).
# Published by highway_sim on /sim/tracking every control step while a traffic scenario runs,
# with the same stamp, trial and step as the VehicleState of that step. Not published for
# plain lane following (no scenario).

std_msgs/Header header         # stamp = simulation time of this state; frame_id = "map"
uint32 trial                   # trial number (as VehicleState.trial)
uint64 step                    # control step within the trial (as VehicleState.step)
uint32 lead_id                 # id of the lead vehicle in /sim/traffic
float64 gap                    # [m] bumper-to-bumper distance along the lane, lead rear minus own front; <= 0 is a collision (accepted: -10000 .. 10000)
float64 relative_speed         # [m/s] lead speed minus own speed: positive opens the gap (accepted: -200 .. 200)
float64 lead_speed             # [m/s] speed of the lead vehicle (accepted: 0 .. 100)
float64 lead_acceleration      # [m/s^2] acceleration of the lead vehicle over the last step (accepted: -50 .. 50)
float64 desired_gap            # [m] g* = standstill_distance + time_gap * own speed (accepted: 0 .. 10000)
float64 gap_error              # [m] gap - desired_gap: positive = too far behind (accepted: -10000 .. 10000)
float64 time_gap               # [s] T of the desired gap (scenario parameter) (accepted: 0 .. 100)
float64 standstill_distance    # [m] g0 of the desired gap (scenario parameter) (accepted: 0 .. 1000)
