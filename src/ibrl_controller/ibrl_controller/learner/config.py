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


class ConfigError(ValueError):
    """A configuration key is unknown or a value is out of range (the message names it)."""


_SCHEDULE_KINDS = ("constant", "exponential", "harmonic")


@dataclass
class LearnerConfig:
    # --- Q-learning (Figure 1, Eq. 1-2) ---
    gamma: float = 0.99  # discount factor, per step
    value_estimator: str = "double"  # single | double | clipped  (remedy for over-estimation)
    clip_values: bool = True  # keep stored values within the returns reward_min/max allow
    reward_min: float = float("-inf")  # the task's smallest reward (-inf: unbounded)
    reward_max: float = float("inf")  # the task's largest reward (inf: unbounded)

    # --- alpha(t): learning rate schedule, Eq. 2 ---
    alpha_schedule: str = "constant"  # constant | exponential | harmonic
    alpha_initial: float = 0.5
    alpha_floor: float = 0.05  # alpha(t) never falls below this
    alpha_decay: float = 1e-4  # exponential: a0*exp(-decay*t); harmonic: a0/(1+decay*t)
    alpha_unit: str = "step"  # step | episode: what t counts
    visit_exponent: float = 0.5  # per-instance step size alpha_i = alpha(t)/(1+n_i)^p (0: off)
    alpha_instance_floor: float = 0.02  # per-instance step size never below this
    trace_lambda: float = 0.0  # eligibility traces: E also updates earlier neighbour sets,
    trace_length: int = 32  # weighted (gamma*lambda)^age, up to this many steps (0: TD(0))

    # --- epsilon(t): exploration schedule, Figure 1 step (1) ---
    epsilon_schedule: str = "exponential"
    epsilon_initial: float = 0.2
    epsilon_floor: float = 0.01
    epsilon_decay: float = 0.05
    epsilon_unit: str = "episode"
    exploration_noise: str = "gaussian"  # uniform (paper: random action) | gaussian (around greedy)
    exploration_sigma: float = 0.3  # gaussian: std as a fraction of the action half-range

    # --- kernel regression (Sections 1.2, 1.4) ---
    bandwidth: float = 0.15  # initial Sigma = I / bandwidth^2 in scaled units (inputs ~ [-1, 1])
    action_bandwidth: float = 0.0  # the action dimensions' initial bandwidth (0: = bandwidth)
    tau_k: float = 2.0  # kernel width [kernel units]; neighbours beyond it are ignored
    k_neighbours: int = 24  # at most k nearest neighbours within tau_k
    prior_q: float = 0.0  # Q0: value predicted where no instance lies within tau_k
    prior_weight: float = 0.0  # weight of Q0 as a pseudo-instance in every average (0: off)

    # --- growth control (Section 1.3) ---
    tau_d: float = 0.5  # density threshold [kernel units]: store only if nearest > tau_d
    store_error_threshold: float = 0.0  # store only if |prediction error| > this (0: off)

    # --- bounded size (Section 1.3) ---
    max_instances: int = 20000
    size_bound_policy: str = "average"  # average | fifo | lru
    score_batch: int = 2  # dirty averaging scores recomputed per step (near the bound)
    initial_capacity: int = 1024  # preallocated slots; grows by doubling up to max_instances+1

    # --- dimension weighting and scaling (Section 1.4) ---
    sigma_mode: str = "diagonal"  # off | diagonal | full
    sigma_lr: float = 0.01  # Sigma step = sigma_lr * alpha(t) * E * dQ/dSigma
    sigma_step: str = "linear"  # linear (on Sigma) | log (on log Sigma_jj, diagonal mode only)
    sigma_max_step: float = 1e-3  # per-step change bounded to this fraction of ||Sigma||
    sigma_min_eig: float = 0.01  # eigenvalues of Sigma projected to [min, max] ...
    sigma_max_eig: float = 1e4  # ... after each commit (keeps Sigma SPD)
    metric_commit_every: int = 1000  # steps between folding Sigma updates into the tree
    metric_commit_tol: float = 0.02  # ... only if ||dSigma||/||Sigma|| exceeds this
    relevance: bool = False  # ignore state variables that are no ancestor of the reward in a
    relevance_t: float = 5.0  # linear model fitted online (an edge: |t| > relevance_t ...
    relevance_effect: float = 0.02  # ... and a standardised coefficient > relevance_effect) ...
    relevance_warmup: int = 500  # ... first estimated after this many transitions ...
    relevance_every: int = 250  # ... then every this many (relevance.py)
    scaling: str = "auto"  # auto | ranges | running | none
    scaling_warmup: int = 500  # running: samples before the scale is frozen

    # --- argsup by beam search (Section 1.2) ---
    screen_points: int = 33  # actions screened on a grid (per dimension for 1-D; total for 2-D)
    n_beams: int = 4  # best screened actions (+ the preferred one) refined by gradient ascent
    beam_iters: int = 3  # ascent iterations (each one batched line search over all beams)
    beam_resolution: float = 0.005  # finest step, fraction of the action half-range
    tie_tolerance: float = 1e-9  # Q values within this are ties ...
    tie_preference: str = "centre"  # ... broken toward: centre (the zero action) | previous
    candidate_cap: int = 1024  # most candidate instances for one state's beam search

    # --- kd-tree (Section 1.4, Moore 1991) ---
    neighbour_search: str = "kdtree"  # kdtree | brute (reference / baseline)
    rebuild_every: int = 512  # insertions (or tombstones) between kd-tree rebuilds
    leafsize: int = 16

    def __post_init__(self) -> None:
        self.validate()

    # ------------------------------------------------------------------ validation
    def validate(self) -> None:
        def need(ok: bool, name: str, what: str) -> None:
            if not ok:
                raise ConfigError(f"{name}={getattr(self, name)!r}: {what}")

        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.type in ("float", float):
                if isinstance(v, bool) or not isinstance(v, int | float):
                    raise ConfigError(f"{f.name}={v!r}: must be a number")
                setattr(self, f.name, float(v))
                if f.name not in ("reward_min", "reward_max"):  # these may be unbounded
                    need(math.isfinite(float(v)), f.name, "must be finite")
            elif f.type in ("int", int):
                if isinstance(v, bool) or not (isinstance(v, int) or float(v).is_integer()):
                    raise ConfigError(f"{f.name}={v!r}: must be an integer")
                setattr(self, f.name, int(v))
            elif f.type in ("str", str) and not isinstance(v, str):
                hint = (
                    " (YAML reads unquoted off/on/yes/no as booleans: quote it, "
                    f"{f.name}: \"off\")" if isinstance(v, bool) else ""
                )  # fmt: skip
                raise ConfigError(f"{f.name}={v!r}: must be a string{hint}")

        need(0.0 <= self.gamma < 1.0, "gamma", "must be in [0, 1)")
        need(
            self.value_estimator in ("single", "double", "clipped"),
            "value_estimator",
            "must be single, double or clipped",
        )
        for p in ("alpha", "epsilon"):
            need(
                getattr(self, f"{p}_schedule") in _SCHEDULE_KINDS,
                f"{p}_schedule",
                f"must be one of {_SCHEDULE_KINDS}",
            )
            need(
                getattr(self, f"{p}_unit") in ("step", "episode"),
                f"{p}_unit",
                "must be step or episode",
            )
            need(getattr(self, f"{p}_decay") >= 0.0, f"{p}_decay", "must be >= 0")
        need(0.0 < self.alpha_initial <= 1.0, "alpha_initial", "must be in (0, 1]")
        need(
            0.0 <= self.alpha_floor <= self.alpha_initial,
            "alpha_floor",
            "must be in [0, alpha_initial]",
        )
        need(self.visit_exponent >= 0.0, "visit_exponent", "must be >= 0")
        need(0.0 <= self.trace_lambda <= 1.0, "trace_lambda", "must be in [0, 1]")
        need(self.trace_length >= 1, "trace_length", "must be >= 1")
        need(0.0 <= self.alpha_instance_floor <= 1.0, "alpha_instance_floor", "must be in [0, 1]")
        need(0.0 <= self.epsilon_initial <= 1.0, "epsilon_initial", "must be in [0, 1]")
        need(
            0.0 <= self.epsilon_floor <= self.epsilon_initial,
            "epsilon_floor",
            "must be in [0, epsilon_initial]",
        )
        need(
            self.exploration_noise in ("uniform", "gaussian"),
            "exploration_noise",
            "must be uniform or gaussian",
        )
        need(self.exploration_sigma > 0.0, "exploration_sigma", "must be > 0")
        need(self.bandwidth > 0.0, "bandwidth", "must be > 0")
        need(self.action_bandwidth >= 0.0, "action_bandwidth", "must be >= 0")
        need(self.tau_k > 0.0, "tau_k", "must be > 0")
        need(self.k_neighbours >= 1, "k_neighbours", "must be >= 1")
        need(self.prior_weight >= 0.0, "prior_weight", "must be >= 0")
        for name in ("clip_values", "relevance"):
            need(isinstance(getattr(self, name), bool), name, "must be true or false")
        need(not math.isnan(self.reward_max) and self.reward_max > -math.inf, "reward_max",
             "must be a number or .inf (no bound)")
        need(not math.isnan(self.reward_min) and self.reward_min <= self.reward_max,
             "reward_min", "must be a number <= reward_max (-.inf: no bound)")
        need(0.0 <= self.tau_d < self.tau_k, "tau_d", "must be in [0, tau_k)")
        need(self.store_error_threshold >= 0.0, "store_error_threshold", "must be >= 0")
        need(self.max_instances >= 2, "max_instances", "must be >= 2")
        need(
            self.size_bound_policy in ("average", "fifo", "lru"),
            "size_bound_policy",
            "must be average, fifo or lru",
        )
        need(self.score_batch >= 1, "score_batch", "must be >= 1")
        need(self.initial_capacity >= 1, "initial_capacity", "must be >= 1")
        need(
            self.sigma_mode in ("off", "diagonal", "full"),
            "sigma_mode",
            "must be off, diagonal or full",
        )
        need(self.sigma_step in ("linear", "log"), "sigma_step", "must be linear or log")
        need(
            self.sigma_step == "linear" or self.sigma_mode != "full",
            "sigma_step",
            "log needs sigma_mode diagonal (or off)",
        )
        need(self.sigma_lr >= 0.0, "sigma_lr", "must be >= 0")
        need(0.0 < self.sigma_max_step <= 1.0, "sigma_max_step", "must be in (0, 1]")
        need(
            0.0 < self.sigma_min_eig < self.sigma_max_eig,
            "sigma_min_eig",
            "must be > 0 and < sigma_max_eig",
        )
        need(self.relevance_t > 0.0, "relevance_t", "must be > 0")
        need(self.relevance_effect >= 0.0, "relevance_effect", "must be >= 0")
        need(self.relevance_warmup >= 1, "relevance_warmup", "must be >= 1")
        need(self.relevance_every >= 1, "relevance_every", "must be >= 1")
        need(self.metric_commit_every >= 1, "metric_commit_every", "must be >= 1")
        need(self.metric_commit_tol >= 0.0, "metric_commit_tol", "must be >= 0")
        need(
            self.scaling in ("auto", "ranges", "running", "none"),
            "scaling",
            "must be auto, ranges, running or none",
        )
        need(self.scaling_warmup >= 1, "scaling_warmup", "must be >= 1")
        need(self.screen_points >= 3, "screen_points", "must be >= 3")
        need(self.n_beams >= 1, "n_beams", "must be >= 1")
        need(self.beam_iters >= 0, "beam_iters", "must be >= 0")
        need(0.0 < self.beam_resolution <= 1.0, "beam_resolution", "must be in (0, 1]")
        need(self.tie_tolerance >= 0.0, "tie_tolerance", "must be >= 0")
        need(
            self.tie_preference in ("centre", "previous"),
            "tie_preference",
            "must be centre or previous",
        )
        need(self.candidate_cap >= self.k_neighbours, "candidate_cap", "must be >= k_neighbours")
        need(
            self.neighbour_search in ("kdtree", "brute"),
            "neighbour_search",
            "must be kdtree or brute",
        )
        need(self.rebuild_every >= 1, "rebuild_every", "must be >= 1")
        need(self.leafsize >= 1, "leafsize", "must be >= 1")

    # ------------------------------------------------------------------ (de)serialisation
    @classmethod
    def from_dict(cls, data: dict[str, Any] | None) -> LearnerConfig:
        """Build from a mapping; unknown keys and out-of-range values raise ConfigError."""
        data = dict(data or {})
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"unknown learner config key(s): {', '.join(unknown)}")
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
