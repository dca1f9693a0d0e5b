"""One step of instance-based RL, DoIBRLStep of Figure 1, in plain numpy, top to bottom.

The learner (agent.py and the compiled kernels it calls) is tested against this file. Every
moving part of Section 1 is written out once on plain arrays: neighbours by scanning every
instance (no kd-tree), the kernel regression (Section 1.2), the greedy action, the TD update
(Eq. 2), storage under the density rule and the size bound by instance averaging (Section
1.3), and the learned metric Sigma (Section 1.4). Read from the top; ``step`` at the bottom
puts the parts together in the learner's order. Config names are LearnerConfig's.

Two parts are simpler here than in the learner, which does less work per step:

* argsup: a dense grid over the action box refined by a hill-climb; the learner screens a
  coarse grid and refines its best few actions by a beam search (argsup.py), so the two find
  actions of (almost) the same Q, not the same action.
* instance averaging: the lowest score over freshly scored instances; the learner keeps its
  scores up to date incrementally (size_bound.py), so its lowest may be a few steps stale.

Not covered: running input scaling (states use their configured ranges here), relevance,
eligibility traces, FIFO and LRU removal, and a supervisor's behaviour action.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .config import LearnerConfig

# ---------------------------------------------------------------- the learner's state


@dataclass
class Memory:
    """The stored instances (Section 1.1), one row each."""

    x: np.ndarray  # (n, d) inputs [s_i, a_i], raw units
    q: np.ndarray  # (n_tables, n) values Q_i, one row per value table
    visits: np.ndarray  # (n,) credit n_i: the sum of the p_i each TD update gave it
    last_used: np.ndarray  # (n,) the step it was stored or last moved by a TD update


@dataclass
class Metric:
    """Scaled units u = (x - offset) / scale and the kernel's Sigma (Section 1.4)."""

    offset: np.ndarray
    scale: np.ndarray
    sigma: np.ndarray  # committed: the Sigma every distance uses
    pending: np.ndarray  # collects the TD steps until the next commit
    steps_since_commit: int = 0


@dataclass
class Learner:
    """Everything a step reads and changes."""

    cfg: LearnerConfig
    memory: Memory
    metric: Metric
    action_low: np.ndarray
    action_high: np.ndarray
    rng: np.random.Generator
    t: int = 0  # control steps taken
    episode: int = 0  # episodes begun
    prev_x: np.ndarray | None = None  # step (8): (s_{t-1}, a_{t-1}) ...
    prev_table: int | None = None  # ... the table that chose a_{t-1} (and learns from it) ...
    prev_action: np.ndarray | None = None  # ... and a_{t-1} (ties may prefer it)


def n_tables(cfg: LearnerConfig) -> int:
    """Two value tables on the same instances for the double and clipped estimators."""
    return 1 if cfg.value_estimator == "single" else 2


def project(cfg: LearnerConfig, s: np.ndarray) -> np.ndarray:
    """Sigma with its eigenvalues clipped to [sigma_min_eig, sigma_max_eig]: it stays symmetric
    positive definite (a diagonal Sigma: its diagonal clipped)."""
    s = 0.5 * (s + s.T)
    if cfg.sigma_mode != "full":
        return np.diag(np.clip(np.diag(s), cfg.sigma_min_eig, cfg.sigma_max_eig))
    vals, vecs = np.linalg.eigh(s)
    return (vecs * np.clip(vals, cfg.sigma_min_eig, cfg.sigma_max_eig)) @ vecs.T


def new_learner(cfg, state_low, state_high, action_low, action_high, seed=0) -> Learner:
    """An empty memory; every input scaled to [-1, 1] over its range; Sigma = I / bandwidth^2."""
    lo = np.concatenate([state_low, action_low]).astype(float)
    hi = np.concatenate([state_high, action_high]).astype(float)
    bandwidth = np.full(len(lo), cfg.bandwidth)
    if cfg.action_bandwidth > 0.0:
        bandwidth[len(state_low) :] = cfg.action_bandwidth
    sigma = project(cfg, np.diag(1.0 / bandwidth**2))
    metric = Metric(0.5 * (lo + hi), np.maximum(0.5 * (hi - lo), 1e-12), sigma, sigma.copy())
    k = n_tables(cfg)
    memory = Memory(np.zeros((0, len(lo))), np.zeros((k, 0)), np.zeros(0), np.zeros(0, np.int64))
    box = np.asarray(action_low, float), np.asarray(action_high, float)
    return Learner(cfg, memory, metric, *box, np.random.default_rng(seed))


def schedule(cfg: LearnerConfig, name: str, t: int, episode: int) -> float:
    """alpha(t) or epsilon(t): max(floor, f(t)), f constant, exponential or harmonic."""
    kind, a0, floor, decay, unit = (
        getattr(cfg, f"{name}_{part}") for part in ("schedule", "initial", "floor", "decay", "unit")
    )
    n = t if unit == "step" else episode
    if kind == "constant":
        return max(floor, a0)
    if kind == "exponential":
        return max(floor, a0 * math.exp(-decay * n))
    return max(floor, a0 / (1.0 + decay * n))


def value_bounds(cfg: LearnerConfig) -> tuple[float, float]:
    """The returns that rewards in [reward_min, reward_max] allow (unbounded: clip_values off)."""
    if not cfg.clip_values:
        return -np.inf, np.inf
    lo, hi, g = cfg.reward_min, cfg.reward_max, cfg.gamma
    lo = min(lo, lo / (1.0 - g)) if np.isfinite(lo) else -np.inf
    hi = max(hi, hi / (1.0 - g)) if np.isfinite(hi) else np.inf
    return lo, hi


# ---------------------------------------------------------------- kernel regression (1.2)


def sq_distances(metric: Metric, x: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """D^2(x, x_i) = (u - u_i)^T Sigma (u - u_i) in scaled units, for each row x_i of xs."""
    du = (x - xs) / metric.scale
    return ((du @ metric.sigma) * du).sum(axis=1)


def neighbours(learner: Learner, x: np.ndarray, k: int | None = None) -> tuple[np.ndarray, ...]:
    """The k nearest instances within tau_k of x (k_neighbours by default), nearest first:
    (row indices, D^2)."""
    cfg = learner.cfg
    d2 = sq_distances(learner.metric, x, learner.memory.x)
    near = np.flatnonzero(d2 <= cfg.tau_k**2)
    near = near[np.argsort(d2[near], kind="stable")][: cfg.k_neighbours if k is None else k]
    return near, d2[near]


def values(memory: Memory, table: int | str | None) -> np.ndarray:
    """Q_i of one value table, the mean of the tables (None) or their min ("min")."""
    if isinstance(table, int | np.integer):
        return memory.q[table]
    return memory.q.mean(axis=0) if table is None else memory.q.min(axis=0)


def regress(cfg: LearnerConfig, d2: np.ndarray, v: np.ndarray) -> tuple[float, np.ndarray]:
    """Q = (w0 Q0 + sum_i w_i Q_i) / (w0 + sum_i w_i) with w_i = exp(-D_i^2), and
    p_i = dQ/dQ_i = w_i / (w0 + sum_j w_j). With no weight at all Q = Q0 (prior_q)."""
    w = np.exp(-d2)
    total = cfg.prior_weight + w.sum()
    if total <= 0.0:
        return cfg.prior_q, np.zeros_like(w)
    return (w @ v + cfg.prior_weight * cfg.prior_q) / total, w / total


def predict(learner: Learner, x: np.ndarray, table: int | str | None = None) -> float:
    """Q(x) for x = [s, a]; table None: the mean of the value tables."""
    ids, d2 = neighbours(learner, x)
    return regress(learner.cfg, d2, values(learner.memory, table)[ids])[0]


# ---------------------------------------------------------------- the greedy action (1.2)

DENSE_POINTS = 1025  # grid actions (1-D; 32 per axis in 2-D): 30x the beam search's screen
CLIMB_RESOLUTION = 1e-4  # hill-climb steps down to this (unit box), finer than beam_resolution


def to_unit(learner: Learner, action: np.ndarray) -> np.ndarray:
    half = 0.5 * (learner.action_high - learner.action_low)
    centre = 0.5 * (learner.action_high + learner.action_low)
    return np.clip((action - centre) / half, -1.0, 1.0)


def from_unit(learner: Learner, ua: np.ndarray) -> np.ndarray:
    half = 0.5 * (learner.action_high - learner.action_low)
    centre = 0.5 * (learner.action_high + learner.action_low)
    return np.minimum(np.maximum(centre + half * ua, learner.action_low), learner.action_high)


def argsup(learner: Learner, state: np.ndarray, table, previous) -> np.ndarray:
    """argsup_a Q(s, a) over the action box: the best of a dense grid, then a hill-climb that
    halves its step until CLIMB_RESOLUTION. Q values within tie_tolerance are ties, won by the
    action nearest the preferred one (the box centre, or the previous action with
    tie_preference previous), so a flat Q never sends the action to a corner."""
    cfg, da = learner.cfg, len(learner.action_low)
    pref = np.zeros(da)
    if cfg.tie_preference == "previous" and previous is not None:
        pref = to_unit(learner, np.asarray(previous, float))

    def q_at(ua):
        return predict(learner, np.concatenate([state, from_unit(learner, ua)]), table)

    per_axis = round(DENSE_POINTS ** (1.0 / da))
    grid = np.array(list(itertools.product(np.linspace(-1.0, 1.0, per_axis), repeat=da)))
    starts = np.vstack([pref[None], grid])
    qs = np.array([q_at(ua) for ua in starts])
    ties = qs >= qs.max() - cfg.tie_tolerance
    best = int(np.argmin(np.where(ties, ((starts - pref) ** 2).sum(axis=1), np.inf)))
    ua, q, h = starts[best], qs[best], 2.0 / (per_axis - 1)
    while h >= CLIMB_RESOLUTION:
        moved = False
        for step in np.vstack([np.eye(da), -np.eye(da)]) * h:
            trial = np.clip(ua + step, -1.0, 1.0)
            q_trial = q_at(trial)
            if q_trial > q + cfg.tie_tolerance:
                ua, q, moved = trial, q_trial, True
        if not moved:
            h /= 2.0
    return from_unit(learner, ua)


def policy(learner: Learner, state, table, explore: bool, greedy: Callable) -> np.ndarray:
    """Figure 1 step (1): the greedy action, or w.p. epsilon(t) a random one (uniform over the
    box, or with exploration_noise gaussian the greedy action plus noise)."""
    cfg, rng = learner.cfg, learner.rng
    if explore and cfg.exploration_noise == "uniform":
        return rng.uniform(learner.action_low, learner.action_high)
    action = greedy(learner, state, table, learner.prev_action)
    if explore:
        half = 0.5 * (learner.action_high - learner.action_low)
        noise = rng.normal(0.0, cfg.exploration_sigma, len(half)) * half
        action = np.clip(action + noise, learner.action_low, learner.action_high)
    return action


# ---------------------------------------------------------------- learning (Eq. 2, 1.4)


def per_instance_alpha(cfg: LearnerConfig, alpha: float, visits: np.ndarray) -> np.ndarray:
    """alpha_i = alpha(t) / (1 + n_i)^visit_exponent, at least min(alpha_instance_floor,
    alpha(t)): the step falls where an instance has had much credit, averaging out TD noise."""
    if cfg.visit_exponent == 0.0:
        return np.full(len(visits), alpha)
    return np.maximum(
        min(cfg.alpha_instance_floor, alpha), alpha / (1.0 + visits) ** cfg.visit_exponent
    )


def td_update(learner: Learner, x, ids, d2, target: float, table: int | None) -> float:
    """Steps (3)-(6), Eq. 2: E = target - Q(x) and Q_i += alpha_i E p_i for the neighbours of
    x, per updated table (table None: every table, each with its own E); then the metric step
    with the values before the update. Returns the first updated table's E."""
    cfg, mem = learner.cfg, learner.memory
    alpha = schedule(cfg, "alpha", learner.t, learner.episode)
    tables = list(range(n_tables(cfg))) if table is None else [int(table)]
    before = mem.q[tables[0], ids].copy()  # the values the metric step sees
    q_x, p = regress(cfg, d2, before)  # p_i depends on the distances only: one for all tables
    error = target - q_x
    a_i = per_instance_alpha(cfg, alpha, mem.visits[ids])
    for t in tables:
        error_t = target - regress(cfg, d2, mem.q[t, ids])[0]
        mem.q[t, ids] += a_i * error_t * p
    mem.visits[ids] += p
    mem.last_used[ids] = learner.t
    lo, hi = value_bounds(cfg)
    mem.q[:, ids] = np.clip(mem.q[:, ids], lo, hi)
    if len(ids):
        sigma_step(learner, x, mem.x[ids], p, before, q_x, error, alpha)
    return error


def sigma_step(learner: Learner, x, xs, p, v, q: float, err: float, alpha: float) -> None:
    """Section 1.4: Sigma += sigma_lr alpha(t) E dQ/dSigma into pending, with
    dQ/dSigma = -sum_i p_i (Q_i - Q) du_i du_i^T, du_i = u - u_i (kernel.py), its size
    bounded to sigma_max_step ||Sigma||. sigma_step log: the step is taken on log Sigma_jj
    (dimensionless, so one sigma_lr suits every bandwidth), each entry moving by at most a
    factor exp(+-sigma_max_step)."""
    cfg, m = learner.cfg, learner.metric
    if cfg.sigma_mode == "off" or cfg.sigma_lr == 0.0:
        return
    du = (x - xs) / m.scale
    grad = -np.einsum("k,ki,kj->ij", p * (v - q), du, du)
    rate = cfg.sigma_lr * alpha * err
    if cfg.sigma_mode == "diagonal" and cfg.sigma_step == "log":
        d = np.diag(m.pending)
        step = np.clip(rate * np.diag(grad) * d, -cfg.sigma_max_step, cfg.sigma_max_step)
        m.pending = np.diag(d * np.exp(step))
    else:
        step = rate * grad
        if cfg.sigma_mode == "diagonal":
            step = np.diag(np.diag(step))
        norm, cap = np.linalg.norm(step), cfg.sigma_max_step * np.linalg.norm(m.pending)
        if norm > cap:
            step *= cap / norm
        m.pending = m.pending + 0.5 * (step + step.T)
    m.steps_since_commit += 1


def commit_metric(learner: Learner) -> None:
    """Every metric_commit_every steps pending is projected and becomes the committed Sigma,
    if it moved by more than metric_commit_tol (relative): the neighbour index is rebuilt on
    a commit, so small changes wait."""
    cfg, m = learner.cfg, learner.metric
    if cfg.sigma_mode == "off" or m.steps_since_commit < cfg.metric_commit_every:
        return
    m.steps_since_commit = 0
    m.pending = project(cfg, m.pending)
    if np.linalg.norm(m.pending - m.sigma) / np.linalg.norm(m.sigma) > cfg.metric_commit_tol:
        m.sigma = m.pending.copy()


# ---------------------------------------------------------------- storage and size (1.3)


def add_instance(memory: Memory, x, q_values, visits: float, stamp: int) -> None:
    memory.x = np.vstack([memory.x, x[None]])
    memory.q = np.hstack([memory.q, np.asarray(q_values, float).reshape(-1, 1)])
    memory.visits = np.append(memory.visits, visits)
    memory.last_used = np.append(memory.last_used, stamp)


def remove_instances(memory: Memory, rows) -> None:
    keep = np.setdiff1d(np.arange(len(memory.x)), rows)
    memory.x, memory.q = memory.x[keep], memory.q[:, keep]
    memory.visits, memory.last_used = memory.visits[keep], memory.last_used[keep]


def averaging_score(learner: Learner, i: int) -> float:
    """score_i = |Q_i - Q^{-i}(x_i)| + (1/K) sum_{j in N(i)} |Q(x_j) - Q^{-i}(x_j)|: how much
    Q changes at x_i and at its K neighbours N(i) when instance i is removed (Q^{-i}: the
    estimate without i; values: the mean of the tables). Q(x_j) is evaluated over the local
    set {i} + N(i), where Q(x_j) - Q^{-i}(x_j) = w_ji (Q_i - Q(x_j)) / (W_j - w_ji)."""
    cfg, mem = learner.cfg, learner.memory
    v = values(mem, None)
    ids, d2 = neighbours(learner, mem.x[i], cfg.k_neighbours + 1)
    keep = ids != i
    ids, d2 = ids[keep][: cfg.k_neighbours], d2[keep][: cfg.k_neighbours]
    q_minus, _ = regress(cfg, d2, v[ids])
    local = np.concatenate([[i], ids])  # the local set: i first, then N(i)
    dd = np.array([sq_distances(learner.metric, mem.x[a], mem.x[local]) for a in local])
    w = np.where(dd <= cfg.tau_k**2, np.exp(-np.maximum(dd, 0.0)), 0.0)
    change = 0.0
    for a in range(1, len(local)):  # the neighbours j
        total = cfg.prior_weight + w[a].sum()  # W_j
        q_j = (w[a] @ v[local] + cfg.prior_weight * cfg.prior_q) / total
        change += w[a, 0] * abs(v[i] - q_j) / (total - w[a, 0])
    return abs(v[i] - q_minus) + change / max(len(ids), 1)


def merge(learner: Learner, i: int, j: int) -> None:
    """Instance averaging: i and j become one instance at their midpoint with their mean
    value (every table), their summed credit and the later of their stamps."""
    mem = learner.memory
    x, q = (mem.x[i] + mem.x[j]) / 2.0, (mem.q[:, i] + mem.q[:, j]) / 2.0
    visits, stamp = mem.visits[i] + mem.visits[j], max(mem.last_used[i], mem.last_used[j])
    remove_instances(mem, [i, j])
    add_instance(mem, x, q, visits, stamp)


def bound_size(learner: Learner) -> None:
    """Section 1.3: while more than max_instances are stored, merge the instance of the lowest
    score (the one Q misses least) with its nearest other instance."""
    mem = learner.memory
    while len(mem.x) > learner.cfg.max_instances:
        scores = [averaging_score(learner, i) for i in range(len(mem.x))]
        i = int(np.argmin(scores))
        d2 = sq_distances(learner.metric, mem.x[i], mem.x)
        d2[i] = np.inf
        merge(learner, i, int(np.argmin(d2)))


def learn(learner: Learner, target: float) -> None:
    """Figure 1 steps (3)-(7) for the kept (s_{t-1}, a_{t-1}): the TD update; storing it with
    value = target (clipped to value_bounds) only where no instance lies within tau_d, and with
    store_error_threshold only where Q missed by more than that; the size bound; the metric."""
    cfg, x = learner.cfg, learner.prev_x
    ids, d2 = neighbours(learner, x)
    err = td_update(learner, x, ids, d2, target, learner.prev_table)
    far = len(d2) == 0 or d2[0] > cfg.tau_d**2
    if far and (cfg.store_error_threshold == 0.0 or abs(err) > cfg.store_error_threshold):
        lo, hi = value_bounds(cfg)
        value = np.full(n_tables(cfg), min(max(target, lo), hi))
        add_instance(learner.memory, x, value, 0.0, learner.t)
        bound_size(learner)
    commit_metric(learner)


# ---------------------------------------------------------------- DoIBRLStep (Figure 1)


def pick_tables(learner: Learner) -> tuple[int | None, int | str | None]:
    """(the table that chooses a_t and is updated next step, the table that evaluates Q(s_t,
    a_t) in the target): a fair coin between two tables, evaluated by the other one (double)
    or by the min of both (clipped)."""
    if n_tables(learner.cfg) == 1:
        return None, None
    x = int(learner.rng.integers(2))
    return x, (1 - x) if learner.cfg.value_estimator == "double" else "min"


def end_episode(learner: Learner) -> None:
    """No bootstrap across episodes: the kept state-action is forgotten."""
    learner.prev_x = learner.prev_table = learner.prev_action = None


def begin_episode(learner: Learner) -> None:
    end_episode(learner)
    learner.episode += 1


def step(
    learner: Learner,
    state: np.ndarray,
    reward: float,
    terminal: bool = False,
    truncated: bool = False,
    greedy: Callable = argsup,
) -> np.ndarray | None:
    """DoIBRLStep(s_t, r_{t-1}): returns a_t, or None when the episode ends (terminal: s_t ends
    it, target r_{t-1}; truncated: a time limit, bootstrap then end). ``greedy``: the argsup
    used (tests pass the learner's beam search to follow it step for step)."""
    cfg = learner.cfg
    if terminal:
        if learner.prev_x is not None:
            learn(learner, reward)  # (2) ObservedValue = r_{t-1}: nothing follows s_t
        end_episode(learner)
        return None
    table, other = pick_tables(learner)
    explore = learner.rng.random() < schedule(cfg, "epsilon", learner.t, learner.episode)
    action = policy(learner, state, table, explore and not truncated, greedy)  # (1)
    x = np.concatenate([state, action])
    q_next = predict(learner, x, other)  # Q(s_t, a_t), before this step changes the memory
    if learner.prev_x is not None:
        learn(learner, reward + cfg.gamma * q_next)  # (2)-(7)
    learner.t += 1
    if truncated:
        end_episode(learner)
        return None
    learner.prev_x, learner.prev_table, learner.prev_action = x, table, action  # (8)
    return action
