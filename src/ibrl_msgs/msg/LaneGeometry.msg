# The vehicle's pose relative to the lane it follows, and a preview of the road ahead.
# Published by highway_sim with the same stamp as the VehicleState of the same step.

std_msgs/Header header            # stamp = simulation time; frame_id = "map"
uint32 trial                      # trial number (as VehicleState.trial)
uint64 step                       # control step within the trial (as VehicleState.step)
string track                      # name of the track being driven, e.g. "oval"
float64 arc_length                # [m] distance along the centreline of the closest point, in [0, track length)
float64 track_length              # [m] length of the centreline (one lap)
float64 lateral_offset            # [m] signed distance from the lane centre, left of travel direction positive
float64 heading_error             # [rad] vehicle heading minus lane tangent heading, CCW positive, in (-pi, pi]
float64 lane_width                # [m] width of the lane; the car is off the road when |lateral_offset| > road_half_width
float64 road_half_width           # [m] distance from the lane centre at which the trial ends (off_road)
float64 target_speed              # [m/s] speed the vehicle is to hold on this trial (the set speed)
float64 curvature                 # [1/m] centreline curvature at the closest point, left turn positive
float64[] preview_distance        # [m] distances ahead along the centreline at which curvature is sampled
float64[] preview_curvature       # [1/m] curvature at each preview_distance (same length), left turn positive
