"""Value propagation for one simulated state-action pair (Figure 2 steps (4) and (7)).

For x_i = (s_i, a_i): s' = model mean, r = reward model, and

    target = r + gamma max_a' Q(s', a')        (r alone if the model predicts a terminal s')
    Q_j <- Q_j + alpha_p (target - Q(x_i)) w_j / sum_k w_k   for the neighbours j of x_i (Eq. 2)

Guards against planning amplifying over-estimation (a biased value, backed up many times, grows):
  * double estimator: with two value tables one selects a' and the other evaluates it (the
    learner's own van Hasselt scheme), alternating tables between planning updates;
  * support: if (s', a') has no instance within tau_k, Q(s', a') is only the prior Q0 (0, an
    optimistic value when every reward is <= 0): the pair is skipped, not backed up;
  * bounds: the target is clipped to the returns the observed rewards allow,
    [min(r_lo, r_lo/(1-gamma)), max(r_hi, r_hi/(1-gamma))]; with rewards <= 0 no planned value
    can drift positive;
  * step size: alpha_p = alpha_scale * alpha(t) (the learner's schedule), at most alpha_max.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ibrl_controller.learner.planning_api import PlanningLearner, return_range


def target_bounds(model, gamma: float) -> tuple[float, float]:
    """The returns the model's observed rewards allow, its reward above reward_max never:
    [min(r_lo, r_lo / (1 - gamma)), max(r_hi, r_hi / (1 - gamma))], r_hi = min(observed,
    reward_max); (-inf, inf) before any reward was observed. Planned targets are clipped to it."""
    if not np.isfinite(model.reward_low):
        return -np.inf, np.inf
    return return_range(model.reward_low, min(model.reward_high, model.reward_max), gamma)


@dataclass
class Backup:
    """Result of one value propagation."""

    error: float  # target - Q(x) before the update (0 when skipped)
    target: float
    next_state: np.ndarray
    terminal: bool
    skipped: bool = False


class ValuePropagation:
    def __init__(self, learner: PlanningLearner, model, alpha_scale: float = 0.5,
                 alpha_max: float = 0.5, require_support: bool = True) -> None:  # fmt: skip
        if not 0.0 < alpha_scale <= 1.0:
            raise ValueError(f"alpha_scale={alpha_scale}: must be in (0, 1]")
        if not 0.0 < alpha_max <= 1.0:
            raise ValueError(f"alpha_max={alpha_max}: must be in (0, 1]")
        self.learner, self.model = learner, model
        self.q = learner.q
        self.alpha_scale, self.alpha_max = alpha_scale, alpha_max
        self.require_support = require_support
        self._parity = 0
        self.skipped = 0

    @property
    def alpha(self) -> float:
        return min(self.alpha_max, self.alpha_scale * float(self.learner.alpha))

    def _tables(self):
        q = self.q
        if q.n_tables == 1:
            return None, None
        self._parity ^= 1
        t = self._parity
        return t, (1 - t) if self.learner.cfg.value_estimator == "double" else "min"

    def bounds(self) -> tuple[float, float]:
        return target_bounds(self.model, self.learner.cfg.gamma)

    def greedy_value(self, s: np.ndarray, table, other) -> tuple[float, np.ndarray, bool]:
        """max_a Q(s, a) (selected with `table`, evaluated with `other`), the argsup, and
        whether any instance supports (s, argsup)."""
        search = self.q.search
        cand = search.candidates(s)
        a = search.argsup(s, table, None, cand)
        ids, d2 = search.neighbours_at(cand, a)
        v = self.q.value_at(ids[0], d2[0], other)
        return v, a, bool(np.any(ids >= 0))

    def __call__(self, x: np.ndarray, outcome=None) -> Backup:
        """Back up x. ``outcome`` = (s' or None, r, terminal): a recorded real transition's
        (s' None: the model predicts it); None: the model predicts all three."""
        q, ds = self.q, self.q.state_dim
        s, a = x[:ds], x[ds:]
        if outcome is None or outcome[0] is None:
            S2, R, T = self.model.predict(s[None], a[None])
            s2, r, term = S2[0], float(R[0]), bool(T[0])
        if outcome is not None:
            s2 = s2 if outcome[0] is None else np.asarray(outcome[0], float)
            r, term = float(outcome[1]), bool(outcome[2])
        table, other = self._tables()
        target = r
        if not term:
            if not np.all(np.isfinite(s2)):
                self.skipped += 1
                return Backup(0.0, r, s2, term, skipped=True)
            v, _, supported = self.greedy_value(s2, table, other)
            if self.require_support and not supported:
                self.skipped += 1
                return Backup(0.0, r, s2, term, skipped=True)
            target = r + self.learner.cfg.gamma * v
        lo, hi = self.bounds()
        target = float(np.clip(target, lo, hi))
        err = q.update(x, target, self.alpha, table)
        return Backup(float(err), target, s2, term)
