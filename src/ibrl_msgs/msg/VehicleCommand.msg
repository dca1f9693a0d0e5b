# Command to the vehicle, published by a controller (learned or hand-coded).
# highway_sim clamps each field to its limits and rejects non-finite values.

std_msgs/Header header     # stamp = stamp of the VehicleState this command answers (lockstep pairing)
uint32 trial               # trial of the state this command answers
uint64 step                # step of the state this command answers
float64 steering_angle     # [rad] demanded road-wheel angle, left positive; limit: sim parameter max_steering (accepted: -0.6 .. 0.6)
float64 acceleration       # [m/s^2] demanded longitudinal acceleration, negative brakes; limits: sim parameters (accepted: -20 .. 20)
