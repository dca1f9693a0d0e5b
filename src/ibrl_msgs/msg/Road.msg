# Geometry of the whole road, for viewers and recorders. Published once per track change by
# highway_sim on /sim/road with transient-local ("latched") QoS, so late joiners get it.
# Points are sampled along the centreline every `spacing` metres.

std_msgs/Header header     # stamp = simulation time of the (re)publication; frame_id = "map"
string track               # track name
bool closed                # true for a loop (the last point joins the first)
float64 length             # [m] centreline length
float64 spacing            # [m] arc-length step between samples
float64 lane_width         # [m]
float64 road_half_width    # [m] |lateral_offset| beyond which the car is off the road
float64[] arc_length       # [m] arc length of each sample
float64[] centre_x         # [m] centreline, world frame
float64[] centre_y         # [m]
float64[] left_x           # [m] left road edge (lateral offset +road_half_width)
float64[] left_y           # [m]
float64[] right_x          # [m] right road edge (lateral offset -road_half_width)
float64[] right_y          # [m]
float64[] curvature        # [1/m] centreline curvature at each sample, left turn positive
