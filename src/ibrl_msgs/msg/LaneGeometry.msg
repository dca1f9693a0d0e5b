# The vehicle's pose relative to the lane it follows, and a preview of the road ahead.
# Published by highway_sim with the same stamp as the VehicleState of the same step.

std_msgs/Header header            # stamp = simulation time; frame_id = "map"
uint32 trial                      # trial number (as VehicleState.trial)
uint64 step                       # control step within the trial (as VehicleState.step)
string track                      # name of the track being driven, e.g. "oval"
float64 arc_length                # [m] distance along the centreline of the closest point, in [0, track length) (accepted: 0 .. 1e+07)
float64 track_length              # [m] length of the centreline (one lap) (accepted: 0.001 .. 1e+07)
float64 lateral_offset            # [m] signed distance from the lane centre, left of travel direction positive (accepted: -100 .. 100)
float64 heading_error             # [rad] vehicle heading minus lane tangent heading, CCW positive, in (-pi, pi] (accepted: -3.2 .. 3.2)
float64 lane_width                # [m] width of the lane; the car is off the road when |lateral_offset| > road_half_width (accepted: 0.5 .. 50)
float64 road_half_width           # [m] distance from the lane centre at which the trial ends (off_road) (accepted: 0.25 .. 100)
float64 target_speed              # [m/s] speed the vehicle is to hold on this trial (the set speed) (accepted: 0 .. 100)
float64 curvature                 # [1/m] centreline curvature at the closest point, left turn positive (accepted: -1 .. 1)
float64[] preview_distance        # [m] distances ahead along the centreline at which curvature is sampled (accepted: 0 .. 10000)
float64[] preview_curvature       # [1/m] curvature at each preview_distance (same length), left turn positive (accepted: -1 .. 1)
