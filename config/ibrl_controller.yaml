# Parameters of ibrl_controller_node (ROS 2 parameter file). `ibrl train` (headless) reads
# the same file, so a headless run and a ROS run of the same seed are the same run.
# Every parameter, with unit and default: docs/parameters.md.
ibrl_controller_node:
  ros__parameters:
    # --- the controller (ibrl_controller.controller.ControllerConfig) ---
    mode: "learn"                  # learn | evaluate (greedy, no learning)
    # features / steering_range / learner.bandwidth: chosen by the experiments in docs/results.md
    # ("Figure 4"): one look-ahead feature sign(xi) sqrt|xi|, xi = y + 7 m sin(e), learns to stay
    # on the road within ~5 trials and gets closest to the hand-coded cost.
    features: ["lookahead_offset_sqrt"]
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
    learner.bandwidth: 0.1         # narrower kernel than the learner default 0.15 (resolution near the centre)
    # --- the safety supervisor (ibrl_controller.supervisor.SupervisorConfig), off by default ---
    supervisor.enabled: false      # true: a time-to-edge rule hands imminent departures to the fallback
    supervisor.fallback: "handcoded"  # a lane keeper plugin: handcoded | stanley | pure_pursuit | lqr
    supervisor.horizon: 1.0        # [s] intervene when the edge is predicted within this time
    supervisor.release_horizon: 2.0  # [s] hand back once no departure is predicted within this
    supervisor.edge_margin: 0.5    # [m] the edge is this far inside the road's half-width
    supervisor.intervention_penalty: -1.0  # added to the learner's reward at a take-over
    supervisor.demonstration_trials: 0  # the fallback drives the first N trials whole; the learner learns from them
    supervisor.evaluate: false     # also supervise the greedy policy (mode evaluate); false: results measure the policy alone
