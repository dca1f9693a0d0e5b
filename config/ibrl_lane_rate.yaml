# Parameters of ibrl_controller_node (ROS 2 parameter file) for the `lane_rate` representation:
# the lane state in rates, (lateral offset y, its rate dy/dt = v sin(e)), and the steering action
# as a lane-frame lateral acceleration turned into a tyre angle by the simple model's inverse
# (controller.py). In these units the simple car's lateral motion is the same at every speed,
# so one learner serves every speed (docs/results.md, "The lane_rate representation"). Domain
# knowledge: the kinematic bicycle model (the action's conversion) and the curvature
# feed-forward; that the states that matter lie near the set point (the state warp).
# Everything else is config/ibrl_lane.yaml's except two settings chosen on this state's screen,
# epsilon decay and the safety supervisor (a test keeps the two files in step).
# Every parameter, with unit and default: docs/parameters.md.
ibrl_controller_node:
  ros__parameters:
    # --- the controller (ibrl_controller.controller.ControllerConfig) ---
    mode: "learn"                  # learn | evaluate (greedy, no learning)
    # the `lane_rate` state: raw observed variables in rates; the planner's DBN for exactly these
    # names is config/planner_lane_rate.yaml
    features: ["lateral_offset", "offset_rate"]
    steering_reference: "feedforward"   # none (learn the wheel angle) | feedforward (learn a correction around asin(W kappa))
    feedforward_preview: -1        # curvature the feed-forward uses: -1 under the car, i = preview i
    steering_range: 0.05           # [rad] half-range of the learned steering action
    steering_action: "lateral_acceleration"  # angle | lateral_acceleration (m/s^2, turned into a tyre angle by the simple model's inverse)
    lateral_acceleration_range: 16.0  # [m/s^2] half-range of the learned action when steering_action is lateral_acceleration (the exact model's LQR law costs 1.16x the hand-coded within +-8, 1.02x within +-16)
    max_steering: 0.15             # [rad] limit of published steering commands
    throttle: "speed_controller"   # speed_controller | learned
    steering: "learned"            # learned | handcoded (the lane keeper steers; vehicle tracking, docs/traffic.md)
    acceleration_range: 2.0        # [m/s^2] half-range of a learned acceleration
    speed_gain: 0.5                # [1/s] P gain of the speed controller
    min_acceleration: -8.0         # [m/s^2]
    max_acceleration: 3.0          # [m/s^2]
    wheelbase: 2.8                 # [m] for the feed-forward
    seed: 0
    # --- the node ---
    checkpoint_path: ""            # "" = no checkpoints
    checkpoint_period: 50          # [trials]
    load_checkpoint: ""            # start from this checkpoint
    state_timeout: 1.0             # [s] safe command after this long without a state
    stats_period: 10               # [steps] /ibrl/stats rate
    publish_transitions: true      # /ibrl/transition for the planner
    # --- the learner (ibrl_controller.learner.LearnerConfig; defaults in config/ibrl_learner.yaml) ---
    learner.gamma: 0.99
    learner.bandwidth: 0.05        # 5 % of each nominal range: 10 cm, 5 mrad of heading, 2.5 mrad of steering
    learner.prior_q: -10.0         # pessimistic Q0 (the off-road reward): unvisited actions are not tried greedily
    learner.reward_max: 0.0        # every lane-following reward is <= 0: no stored value above 0
    learner.sigma_mode: "off"      # a fixed metric: the state warp below needs it
    learner.state_warp: "signed_sqrt"  # u -> sign(u) sqrt(|u|) on the scaled state: one kernel width is 5 mm of y near the centre, 14 cm at 1 m (10 cm everywhere unwarped)
    learner.epsilon_decay: 0.025   # epsilon reaches its 0.01 floor after 120 trials (0.05: 60), the supervisor keeping the extra exploration on the road
    # --- the safety supervisor (ibrl_controller.supervisor.SupervisorConfig; the rest at its defaults) ---
    supervisor.enabled: true       # the hand-coded controller takes over a predicted road departure; the learner learns from its steps
