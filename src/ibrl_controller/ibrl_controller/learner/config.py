"""Typed hyper-parameters of the IBRL learner (Forbes & Andre, Section 1).

One flat dataclass so that it maps 1:1 onto a YAML file and onto ROS parameters. Distances
(tau_k, tau_d) are in *kernel units*: the Euclidean distance in whitened coordinates
z = L . scale(x), i.e. D(x, y)^2 = (x - y)^T Sigma (x - y) (Section 1.4), so a neighbour at
distance D has weight exp(-D^2).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from highway_sim.validation import param, refuse_unknown, validate


class ConfigError(ValueError):
    """A configuration key is unknown or a value is out of range (the message names it)."""


_SCHEDULE_KINDS = ("constant", "exponential", "harmonic")
_UNITS = ("step", "episode")


@dataclass
class LearnerConfig:
    # --- Q-learning (Figure 1, Eq. 1-2) ---
    gamma: float = param(0.99, "discount factor, per step", ge=0.0, lt=1.0)
    value_estimator: str = param(
        "double",
        "single | double | clipped (remedy for over-estimation)",
        choices=("single", "double", "clipped"),
    )
    clip_values: bool = param(True, "keep stored values within the returns reward_min/max allow")
    reward_min: float = param(
        -math.inf, "the task's smallest reward (-inf: unbounded)", finite=False
    )
    reward_max: float = param(math.inf, "the task's largest reward (inf: unbounded)", finite=False)

    # --- alpha(t): learning rate schedule, Eq. 2 ---
    alpha_schedule: str = param(
        "constant", "constant | exponential | harmonic", choices=_SCHEDULE_KINDS
    )
    alpha_initial: float = param(0.5, "alpha(0), the learning rate's start", gt=0.0, le=1.0)
    alpha_floor: float = param(
        0.05, "alpha(t) never falls below this (<= alpha_initial)", ge=0.0, le=1.0
    )
    alpha_decay: float = param(
        1e-4, "exponential: a0*exp(-decay*t); harmonic: a0/(1+decay*t)", ge=0.0
    )
    alpha_unit: str = param("step", "step | episode: what t counts", choices=_UNITS)
    visit_exponent: float = param(
        0.5, "per-instance step size alpha_i = alpha(t)/(1+n_i)^p (0: off)", ge=0.0
    )
    alpha_instance_floor: float = param(
        0.02, "per-instance step size never below this", ge=0.0, le=1.0
    )
    trace_lambda: float = param(
        0.0,
        "eligibility traces: E also updates earlier neighbour sets, weighted "
        "(gamma*lambda)^age (0: TD(0))",
        ge=0.0,
        le=1.0,
    )
    trace_length: int = param(32, "[steps] earlier neighbour sets a trace reaches back", ge=1)

    # --- epsilon(t): exploration schedule, Figure 1 step (1) ---
    epsilon_schedule: str = param(
        "exponential", "constant | exponential | harmonic", choices=_SCHEDULE_KINDS
    )
    epsilon_initial: float = param(0.2, "epsilon(0), the exploration rate's start", ge=0.0, le=1.0)
    epsilon_floor: float = param(
        0.01, "epsilon(t) never falls below this (<= epsilon_initial)", ge=0.0, le=1.0
    )
    epsilon_decay: float = param(
        0.05, "exponential: e0*exp(-decay*t); harmonic: e0/(1+decay*t)", ge=0.0
    )
    epsilon_unit: str = param("episode", "step | episode: what t counts", choices=_UNITS)
    exploration_noise: str = param(
        "gaussian",
        "uniform (paper: random action) | gaussian (around greedy)",
        choices=("uniform", "gaussian"),
    )
    exploration_sigma: float = param(
        0.3, "gaussian: std as a fraction of the action half-range", gt=0.0
    )

    # --- kernel regression (Sections 1.2, 1.4) ---
    bandwidth: float = param(
        0.15, "initial Sigma = I / bandwidth^2 in scaled units (inputs ~ [-1, 1])", gt=0.0
    )
    action_bandwidth: float = param(
        0.0, "the action dimensions' initial bandwidth (0: = bandwidth)", ge=0.0
    )
    tau_k: float = param(
        2.0, "kernel width [kernel units]; neighbours beyond it are ignored", gt=0.0
    )
    k_neighbours: int = param(24, "at most k nearest neighbours within tau_k", ge=1)
    prior_q: float = param(0.0, "Q0: value predicted where no instance lies within tau_k")
    prior_weight: float = param(
        0.0, "weight of Q0 as a pseudo-instance in every average (0: off)", ge=0.0
    )

    # --- growth control (Section 1.3) ---
    tau_d: float = param(
        0.5, "density threshold [kernel units]: store only if nearest > tau_d (< tau_k)", ge=0.0
    )
    store_error_threshold: float = param(
        0.0, "store only if |prediction error| > this (0: off)", ge=0.0
    )

    # --- bounded size (Section 1.3) ---
    max_instances: int = param(20000, "the size bound: most instances stored", ge=2)
    size_bound_policy: str = param(
        "average", "average | fifo | lru", choices=("average", "fifo", "lru")
    )
    score_batch: int = param(2, "dirty averaging scores recomputed per step (near the bound)", ge=1)
    initial_capacity: int = param(
        1024, "preallocated slots; grows by doubling up to max_instances+1", ge=1
    )

    # --- dimension weighting and scaling (Section 1.4) ---
    sigma_mode: str = param(
        "diagonal", "off | diagonal | full", choices=("off", "diagonal", "full")
    )
    sigma_lr: float = param(0.01, "Sigma step = sigma_lr * alpha(t) * E * dQ/dSigma", ge=0.0)
    sigma_step: str = param(
        "linear",
        "linear (on Sigma) | log (on log Sigma_jj, diagonal mode only)",
        choices=("linear", "log"),
    )
    sigma_max_step: float = param(
        1e-3, "per-step change bounded to this fraction of ||Sigma||", gt=0.0, le=1.0
    )
    sigma_min_eig: float = param(
        0.01,
        "eigenvalues of Sigma projected to [min, max] after each commit (keeps Sigma SPD): min",
        gt=0.0,
    )
    sigma_max_eig: float = param(1e4, "... and max (> sigma_min_eig)")
    metric_commit_every: int = param(
        1000, "steps between folding Sigma updates into the tree ...", ge=1
    )
    metric_commit_tol: float = param(0.02, "... only if ||dSigma||/||Sigma|| exceeds this", ge=0.0)
    relevance: bool = param(
        False,
        "ignore state variables that are no ancestor of the reward in a linear model "
        "fitted online (relevance.py)",
    )
    relevance_t: float = param(5.0, "an edge of that model: |t| > relevance_t ...", gt=0.0)
    relevance_effect: float = param(
        0.02, "... and a standardised coefficient > relevance_effect", ge=0.0
    )
    relevance_warmup: int = param(500, "[transitions] before the first estimate", ge=1)
    relevance_every: int = param(250, "[transitions] between later estimates", ge=1)
    scaling: str = param(
        "auto", "auto | ranges | running | none", choices=("auto", "ranges", "running", "none")
    )
    scaling_warmup: int = param(500, "running: samples before the scale is frozen", ge=1)
    state_warp: str = param(
        "none",
        "none | signed_sqrt: scaled state coordinates u -> sign(u) sqrt(|u|) before the kernel "
        "(a kernel width is finer near the centre, coarser far out; needs sigma_mode off)",
        choices=("none", "signed_sqrt"),
    )

    # --- argsup by beam search (Section 1.2) ---
    screen_points: int = param(
        33, "actions screened on a grid (per dimension for 1-D; total for 2-D)", ge=3
    )
    n_beams: int = param(
        4, "best screened actions (+ the preferred one) refined by gradient ascent", ge=1
    )
    beam_iters: int = param(
        3, "ascent iterations (each one batched line search over all beams)", ge=0
    )
    beam_resolution: float = param(
        0.005, "finest step, fraction of the action half-range", gt=0.0, le=1.0
    )
    tie_tolerance: float = param(1e-9, "Q values within this are ties ...", ge=0.0)
    tie_preference: str = param(
        "centre",
        "... broken toward: centre (the zero action) | previous",
        choices=("centre", "previous"),
    )
    local_linear_ridge: float = param(
        0.0,
        "the argsup's Q locally linear in the state (a slope fitted in every kernel average, "
        "kernel.py): the slope's ridge, relative to the total weight; 0: off (kernel regression)",
        ge=0.0,
    )
    local_linear_scope: str = param(
        "everywhere",
        "where that correction applies: everywhere (every argsup, backups' maxima included) | "
        "acting (only the actions driven)",
        choices=("everywhere", "acting"),
    )
    candidate_cap: int = param(
        1024, "most candidate instances for one state's beam search (>= k_neighbours)", ge=1
    )

    # --- kd-tree (Section 1.4, Moore 1991) ---
    neighbour_search: str = param(
        "kdtree", "kdtree | brute (reference / baseline)", choices=("kdtree", "brute")
    )
    rebuild_every: int = param(512, "insertions (or tombstones) between kd-tree rebuilds", ge=1)
    leafsize: int = param(16, "most instances in a kd-tree leaf", ge=1)

    def __post_init__(self) -> None:
        self.validate()

    # ------------------------------------------------------------------ validation
    def validate(self) -> None:
        """Every field against its declaration, then the rules that tie fields together."""
        validate(self, error=ConfigError)

        log_ok = self.sigma_step == "linear" or self.sigma_mode != "full"
        rules = (  # name, holds, what it must be
            ("reward_max", self.reward_max > -math.inf, "a number or .inf (no bound)"),
            ("reward_min", self.reward_min <= self.reward_max, "<= reward_max (-.inf: no bound)"),
            ("alpha_floor", self.alpha_floor <= self.alpha_initial, "<= alpha_initial"),
            ("epsilon_floor", self.epsilon_floor <= self.epsilon_initial, "<= epsilon_initial"),
            ("tau_d", self.tau_d < self.tau_k, "< tau_k"),
            ("sigma_step", log_ok, "linear with sigma_mode full (log needs diagonal or off)"),
            ("sigma_min_eig", self.sigma_min_eig < self.sigma_max_eig, "< sigma_max_eig"),
            ("candidate_cap", self.candidate_cap >= self.k_neighbours, ">= k_neighbours"),
            # the learned Sigma's gradient is taken in linearly scaled units
            (
                "state_warp",
                self.state_warp == "none" or self.sigma_mode == "off",
                "none unless sigma_mode is off",
            ),
        )
        for name, holds, what in rules:
            if not holds:
                raise ConfigError(f"{name}={getattr(self, name)!r}: must be {what}")

    # ------------------------------------------------------------------ (de)serialisation
    @classmethod
    def from_dict(cls, data: dict[str, Any] | None) -> LearnerConfig:
        """Build from a mapping; unknown keys and out-of-range values raise ConfigError."""
        data = refuse_unknown(cls, dict(data or {}), "learner config key", ConfigError)
        return cls(**data)

    @classmethod
    def from_yaml(cls, path: str | Path, section: str | None = None) -> LearnerConfig:
        """Load from a YAML file (optionally one top-level section of it)."""
        import yaml

        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh) or {}
        if section is not None:
            data = data.get(section) or {}
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: expected a mapping of learner parameters")
        return cls.from_dict(data)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def replace(self, **changes: Any) -> LearnerConfig:
        return LearnerConfig.from_dict({**self.to_dict(), **changes})
