# Instance-based RL learner (ibrl_controller.learner.LearnerConfig): documented defaults.
# Loaded with LearnerConfig.from_yaml(path); unknown keys and out-of-range values are refused.
# Distances tau_k / tau_d are in kernel units: D(x,y)^2 = (x-y)^T Sigma (x-y), weight exp(-D^2).
# Inputs are scaled to ~[-1, 1] first (action box; state ranges or running statistics).
# See docs/learner.md for the mapping to Forbes & Andre, Section 1.


# Q-learning (Figure 1, Eq. 1-2)
gamma: 0.99  # discount factor, per step
value_estimator: "double"  # single | double | clipped  (remedy for over-estimation)
clip_values: true  # keep stored values within the returns reward_min/max allow
reward_min: -.inf  # the task's smallest reward (-.inf: unbounded)
reward_max: .inf  # the task's largest reward (.inf: unbounded)

# alpha(t): learning rate schedule, Eq. 2
alpha_schedule: "constant"  # constant | exponential | harmonic
alpha_initial: 0.5
alpha_floor: 0.05  # alpha(t) never falls below this
alpha_decay: 0.0001  # exponential: a0*exp(-decay*t); harmonic: a0/(1+decay*t)
alpha_unit: "step"  # step | episode: what t counts
visit_exponent: 0.5  # per-instance step size alpha_i = alpha(t)/(1+n_i)^p (0: off)
alpha_instance_floor: 0.02  # per-instance step size never below this
trace_lambda: 0.0  # eligibility traces: E also updates earlier neighbour sets,
trace_length: 32  # weighted (gamma*lambda)^age, up to this many steps (0: TD(0))

# epsilon(t): exploration schedule, Figure 1 step (1)
epsilon_schedule: "exponential"
epsilon_initial: 0.2
epsilon_floor: 0.01
epsilon_decay: 0.05
epsilon_unit: "episode"
exploration_noise: "gaussian"  # uniform (paper: random action) | gaussian (around greedy)
exploration_sigma: 0.3  # gaussian: std as a fraction of the action half-range

# kernel regression (Sections 1.2, 1.4)
bandwidth: 0.15  # initial Sigma = I / bandwidth^2 in scaled units (inputs ~ [-1, 1])
action_bandwidth: 0.0  # the action dimensions' initial bandwidth (0: = bandwidth)
tau_k: 2.0  # kernel width [kernel units]; neighbours beyond it are ignored
k_neighbours: 24  # at most k nearest neighbours within tau_k
prior_q: 0.0  # Q0: value predicted where no instance lies within tau_k
prior_weight: 0.0  # weight of Q0 as a pseudo-instance in every average (0: off)

# growth control (Section 1.3)
tau_d: 0.5  # density threshold [kernel units]: store only if nearest > tau_d
store_error_threshold: 0.0  # store only if |prediction error| > this (0: off)

# bounded size (Section 1.3)
max_instances: 20000
size_bound_policy: "average"  # average | fifo | lru
score_batch: 2  # dirty averaging scores recomputed per step (near the bound)
initial_capacity: 1024  # preallocated slots; grows by doubling up to max_instances+1

# dimension weighting and scaling (Section 1.4)
sigma_mode: "diagonal"  # off | diagonal | full
sigma_lr: 0.01  # Sigma step = sigma_lr * alpha(t) * E * dQ/dSigma
sigma_step: "linear"  # linear (on Sigma) | log (on log Sigma_jj, diagonal mode only)
sigma_max_step: 0.001  # per-step change bounded to this fraction of ||Sigma||
sigma_min_eig: 0.01  # eigenvalues of Sigma projected to [min, max] ...
sigma_max_eig: 10000.0  # ... after each commit (keeps Sigma SPD)
metric_commit_every: 1000  # steps between folding Sigma updates into the tree
metric_commit_tol: 0.02  # ... only if ||dSigma||/||Sigma|| exceeds this
relevance: false  # ignore state variables that are no ancestor of the reward in a
relevance_t: 5.0  # linear model fitted online (an edge: |t| > relevance_t ...
relevance_effect: 0.02  # ... and a standardised coefficient > relevance_effect) ...
relevance_warmup: 500  # ... first estimated after this many transitions ...
relevance_every: 250  # ... then every this many (relevance.py)
scaling: "auto"  # auto | ranges | running | none
scaling_warmup: 500  # running: samples before the scale is frozen
state_warp: "none"  # none | signed_sqrt (scaled state u -> sign(u) sqrt(|u|); needs sigma_mode off)

# argsup by beam search (Section 1.2)
screen_points: 33  # actions screened on a grid (per dimension for 1-D; total for 2-D)
n_beams: 4  # best screened actions (+ the preferred one) refined by gradient ascent
beam_iters: 3  # ascent iterations (each one batched line search over all beams)
beam_resolution: 0.005  # finest step, fraction of the action half-range
tie_tolerance: 1.0e-09  # Q values within this are ties ...
tie_preference: "centre"  # ... broken toward: centre (the zero action) | previous
candidate_cap: 1024  # most candidate instances for one state's beam search
local_linear_ridge: 0.0  # the argsup's Q locally linear in the state: the slope's ridge (0: off)
local_linear_scope: "everywhere"  # ... in every argsup | acting (only the actions driven)

# kd-tree (Section 1.4, Moore 1991)
neighbour_search: "kdtree"  # kdtree | brute (reference / baseline)
rebuild_every: 512  # insertions (or tombstones) between kd-tree rebuilds
leafsize: 16
