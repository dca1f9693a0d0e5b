# Parameters of planner_node (ROS 2 parameter file); the ROS-free core reads the same names
# into ibrl_controller.planning.PlannerConfig. See docs/planning.md (Forbes & Andre, Section 2).
planner_node:
  ros__parameters:
    strategy: "prioritized_sweeping"   # none | dyna | forward | backward | prioritized_sweeping
    # Figure 2 step (5) "while there is available computation time":
    budget_mode: "updates"    # updates (fixed count per control step, reproducible) | time
    budget_updates: 500       # backups per control step (budget_mode updates): ~10 ms here, enough
                              # to carry a value change across the memory within a few steps
    backup: "batched"         # prioritized_sweeping: batched (kernel matrix, kernel_sweep.py) | single
    batch_size: 256           # batched: rows of largest |delta| backed up per batch
    refreshes: 8              # batched: successor argsups re-searched per slice (time mode: per batch)
    stale_distance: 0.25      # batched: successor move [kernel units] that marks its argsup stale
    outcomes: "model"         # batched / dyna: (s', r, terminal) from model | observed_reward | observed
    samples_capacity: 50000   # dyna with observed outcomes: the last N real transitions replayed
    reward_max: 0.0           # the task's reward bound (lane following: every reward <= 0)
    budget_time: 0.005        # [s] planning slice per control step (budget_mode time)
    until_next_state: false   # budget_mode time: plan until deadline_margin before the next state is due
    deadline_margin: 0.005    # [s] until_next_state: stop this long before the next state
    stats_period: 10          # [transitions] publish /ibrl/planner/stats every N
    features: ["lateral_offset", "heading_error", "curvature", "preview_curvature_2"]
    # strategy knobs
    horizon: 5                # forward: simulated steps per rollout
    rollout_noise: 0.3        # forward: first-action noise of later rollouts (action half-range)
    predecessors: 8           # backward / sweeping: likely predecessors looked up per state
    min_priority: 1.0e-05     # sweeping: smaller priorities are not queued
    model_change_tol: 0.001   # sweeping: relative model change that raises priorities
    model_push_cap: 32        # sweeping: most instances queued per model change
    refresh_every: 20         # [transitions] predecessor index rebuilt at most this often
    # deferred work, done in pieces inside the slices (budget_mode time) or whole (updates)
    index_shard: 4096         # [instances] predecessor-index shard (rebuilt in 2 budgeted pieces)
    maintenance_batch: 2048   # [instances] sweeping: model-change pass batch (one piece)
    maintenance_share: 0.5    # time mode: share of a slice deferred work may take before updates
    # guards against planning amplifying over-estimation (simulated backups compound model errors)
    alpha_scale: 0.5          # planning step size = alpha_scale * alpha(t) ...
    alpha_max: 0.5            # ... at most this
    require_support: true     # skip simulated pairs whose s' has no instance within tau_k
    # beside each new real instance, instances at this many actions per action dimension across
    # the range, valued by the model (planning/action_fan.py; 0: off, the paper's planner)
    action_fan: 0
    # The DBN (Section 2): each next-state node (primed) and the reward, with its parents.
    # Terms: x, sq(x), abs(x), x*y over state features and actions (steering = the learned
    # action: the correction around the curvature feed-forward, or the road-wheel angle);
    # reward parents may be next-state variables (primed). A bias is always included.
    # Unlisted nodes get all state and action variables (full linear).
    structure:
      - "lateral_offset' <- lateral_offset, heading_error, steering, curvature"
      - "heading_error' <- heading_error, steering, curvature, preview_curvature_2"
      - "curvature' <- curvature, preview_curvature_2"
      - "preview_curvature_2' <- preview_curvature_2"
      - "reward <- sq(lateral_offset'), sq(heading_error')"
    terminal: "abs(lateral_offset) > 2.0"   # predicted off road (road_half_width): no bootstrap
    ridge: 0.001              # RLS prior P0 = I / ridge (regularises parents that never vary)
    forgetting: 1.0           # RLS forgetting factor in (0, 1]; < 1 tracks changing dynamics
    error_rate: 0.01          # rate of the running residual-variance / model-error averages
    seed: 0
