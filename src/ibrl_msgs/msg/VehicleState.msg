# Kinematic state of the controlled vehicle, published by highway_sim every control step.
# Frame: world ("map"), x east, y north, z up; angles counter-clockwise positive (REP 103).

std_msgs/Header header     # stamp = simulation time of this state; frame_id = "map"
uint32 trial               # trial number, counting from 0; increases at every reset
uint64 step                # control step within the trial, counting from 0
float64 trial_time         # [s] simulated time since the start of the trial (= step * dt) (accepted: 0 .. 1e+06)
string dynamics            # vehicle model in use: "simple" or "complex"
float64 x                  # [m] rear-axle reference point, world frame (accepted: -1e+06 .. 1e+06)
float64 y                  # [m] rear-axle reference point, world frame (accepted: -1e+06 .. 1e+06)
float64 heading            # [rad] yaw of the body axis, CCW from +x, wrapped to (-pi, pi] (accepted: -7 .. 7)
float64 speed              # [m/s] longitudinal speed along the body axis, >= 0 (accepted: 0 .. 100)
float64 yaw_rate           # [rad/s] CCW positive (accepted: -10 .. 10)
float64 lateral_velocity   # [m/s] body-frame lateral velocity, left positive (0 for simple dynamics) (accepted: -50 .. 50)
float64 steering_angle     # [rad] actual road-wheel angle after the actuator, left positive (accepted: -1 .. 1)
float64 acceleration       # [m/s^2] actual longitudinal acceleration, negative when braking (accepted: -50 .. 50)
