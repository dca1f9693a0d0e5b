# Parameters of highway_sim_node (ROS 2 parameter file). The ROS-free core reads the same
# names into highway_sim.config.SimConfig (load_sim_config); keys it does not know are left
# to the node. Units: SI (m, s, rad).
highway_sim_node:
  ros__parameters:
    track: "oval"              # figure_eight | oval | winding | straight | winding_highway | path/to/track.yaml
    dynamics: "simple"         # simple (paper's model) | complex (dynamic bicycle, config/vehicle_complex.yaml)
    speed: 25.0                # [m/s] target and initial speed (the paper uses 15-35, 45 for complex)
    dt: 0.1                    # [s] control period: 10 Hz (see docs/simulator.md)
    max_trial_time: 200.0      # [s] the paper's trial length
    seed: 0                    # seeds the sequence of trial seeds
    # reward: r = -(y^2 + (heading_weight * e)^2) * dt; off_road_penalty on leaving the road
    heading_weight: 5.0
    off_road_penalty: -10.0
    road_half_width: 2.0       # [m] |lateral offset| beyond which the trial ends (3.7 m lane)
    # initial state of a trial
    random_start: true         # seeded random arc length; false: start_arc_length
    start_arc_length: 0.0      # [m]
    initial_lateral_offset_max: 0.5    # [m] y0 ~ U(-0.5, 0.5)
    initial_heading_error_max: 0.02    # [rad] e0 ~ U(-0.02, 0.02)
    preview_distance: [5.0, 10.0, 20.0, 40.0]   # [m] curvature preview ahead
    # actuator limits (commands are clamped to these)
    max_steering: 0.15         # [rad] road-wheel angle; tightest built-in curve needs 0.047
    min_acceleration: -8.0     # [m/s^2]
    max_acceleration: 3.0      # [m/s^2]
    wheelbase: 2.8             # [m] W of the simple model
    vehicle_params_file: ""    # complex-model parameters; "" = built-in defaults (= config/vehicle_complex.yaml)
    scenario: ""               # traffic for vehicle tracking (docs/traffic.md): a config/scenarios name
                               #   (steady, sinusoidal, braking, oval_traffic) or .yaml; "" = no traffic
    # ---- the node's own parameters (highway_sim_node; the core ignores them) ----
    mode: "lockstep"           # lockstep: step on each answered state (deterministic, as fast as the
                               #   controller); realtime: step every dt of wall time with the latest command
    publish_clock: true        # publish /clock (rosgraph_msgs/Clock) with the simulation time
    resend_period: 0.5         # [s] lockstep: re-send a state left unanswered this long
    command_timeout: 0.5       # [s] realtime: with no valid command this long, coast and steer straight
    max_trials: 0              # stop stepping after this many trials (off_road or timeout); 0 = forever
    road_spacing: 2.0          # [m] sample spacing of the /sim/road polyline (latched)
    schedule_tracks: [""]      # tracks cycled over trials, e.g. ["oval", "winding"]; [""] = `track`
    schedule_speeds: [0.0]     # [m/s] speeds cycled over trials, e.g. [15.0, 25.0, 35.0]; [0.0] = `speed`
    schedule_order: "cycle"    # cycle: trial i = combination i mod n (tracks vary fastest); random: seeded by `seed`
