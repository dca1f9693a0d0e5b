# Parameters of ibrl_controller_node (ROS 2 parameter file) for the `lane` representation: the
# paper's raw lane state, no engineered feature (docs/results.md, "The lane representation"). `ibrl train` (headless) reads
# the same file, so a headless run and a ROS run of the same seed are the same run.
# Every parameter, with unit and default: docs/parameters.md.
ibrl_controller_node:
  ros__parameters:
    # --- the controller (ibrl_controller.controller.ControllerConfig) ---
    mode: "learn"                  # learn | evaluate (greedy, no learning)
    # the `lane` representation: raw observed variables (lateral offset, heading error, curvature
    # under the car, curvature 2 previews ahead); the planner's lane DBN and terminal predicate
    # are written for exactly these names (config/planner.yaml)
    features: ["lateral_offset", "heading_error", "curvature", "preview_curvature_2"]
    steering_reference: "feedforward"   # none (learn the wheel angle) | feedforward (learn a correction around asin(W kappa))
    feedforward_preview: -1        # curvature the feed-forward uses: -1 under the car, i = preview i
    steering_range: 0.05           # [rad] half-range of the learned steering action
    steering_action: "angle"       # angle | lateral_acceleration (m/s^2, turned into a tyre angle by the simple model's inverse)
    lateral_acceleration_range: 2.0  # [m/s^2] half-range of the learned action when steering_action is lateral_acceleration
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
    learner.sigma_mode: "diagonal" # Sigma learned per dimension (the paper's Section 1.4)
    learner.state_warp: "none"     # the kernel sees the scaled state as it is
    learner.epsilon_decay: 0.05    # epsilon reaches its 0.01 floor after 60 trials
    # --- the safety supervisor (ibrl_controller.supervisor.SupervisorConfig; the rest at its defaults) ---
    supervisor.enabled: false      # true: the hand-coded controller takes over a predicted road departure
