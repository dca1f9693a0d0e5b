# Every vehicle on the road, for viewers and recorders (vehicle-tracking task, docs/traffic.md).
# Published by highway_sim on /sim/traffic every control step while a traffic scenario runs,
# with the same stamp, trial and step as the VehicleState of that step. All arrays have one
# entry per vehicle, in the same order; entry 0 is the controlled vehicle.

# the controlled vehicle
string ROLE_EGO=ego
# the lead vehicle: follows the scenario's speed profile
string ROLE_LEAD=lead
# other traffic: Intelligent Driver Model, keeps its lane
string ROLE_IDM=idm

std_msgs/Header header         # stamp = simulation time; frame_id = "map"
uint32 trial                   # trial number
uint64 step                    # control step within the trial
uint32[] id                    # vehicle id (0 = the controlled vehicle), stable within a scenario
string[] role                  # one of the ROLE_* constants
int32[] lane                   # lane index, 0 = the rightmost lane; the controlled vehicle's lane is the track centreline
float64[] x                    # [m] reference point (the body's centre; for the controlled vehicle its rear axle), world frame
float64[] y                    # [m]
float64[] heading              # [rad] yaw, CCW from +x
float64[] speed                # [m/s] longitudinal speed
float64[] acceleration         # [m/s^2] longitudinal acceleration over the last step
float64[] arc_length           # [m] arc length along the track centreline
float64[] length               # [m] body length
float64[] width                # [m] body width
