# ibrl_controller_node for the vehicle-tracking task (docs/traffic.md): the learner chooses the
# acceleration (throttle and brake), the hand-coded lane keeper steers. Use with a traffic
# scenario in the simulator (scenario:=braking). The parameters not listed here keep
# config/ibrl_controller.yaml's values (pass both files, this one last).
# bench/experiments/tracking.py trains with exactly these settings.
ibrl_controller_node:
  ros__parameters:
    # [m] g - (g0 + T v), [m/s] v_lead - v, [m/s^2] the lead's acceleration; chosen by probe
    # runs (docs/traffic.md: without the lead's acceleration steady tracking stayed far back)
    features: ["gap_error", "relative_speed", "lead_acceleration"]
    steering: "handcoded"          # learned | handcoded (the lane keeper of highway_sim.handcoded)
    throttle: "learned"            # the action: acceleration in [-acceleration_range, +range]
    acceleration_range: 6.0        # [m/s^2]; published commands are clamped to [-8, 3]
    learner.bandwidth: 0.25        # [scaled units] wider than lane following's 0.1 (a 3-D state)
