"""Automatic dimension weighting from the transition model: which state variables Q may depend on.

Section 1.4 learns Sigma by gradient descent on the TD error, which needs neighbours first: with
irrelevant dimensions at the same bandwidth as the relevant ones, no stored instance lies within
tau_k of a query and the gradient is never computed. The structure of the task gives the answer
directly: in a factored MDP a future reward can depend only on the state variables from which a
path of the dynamic Bayes net leads to the reward (Boutilier, Dearden & Goldszmidt 2000), so Q
depends on no other variable.

The learner fits that net from the transitions it sees: each next state variable and the reward,
regressed by least squares on [1, u, u_state^2] (u: scaled state and action; the squares let a
symmetric reward such as -y^2 show its parent). An edge j -> o exists when the linear or the
quadratic coefficient of j has |t| > ``relevance_t`` and a standardised effect above
``relevance_effect``. The relevant set is the reward's parents,
closed under "is a parent of a relevant variable". The metric holds Sigma's entry of every other
state variable at ``sigma_min_eig`` (the kernel ignores it); actions are always kept.
"""

from __future__ import annotations

import numpy as np

_RIDGE = 1e-6  # keeps the normal equations solvable when a variable has not varied yet


class Relevance:
    """Running least-squares statistics of the transition model and the relevant set they imply."""

    def __init__(
        self,
        state_dim: int,
        action_dim: int,
        t_threshold: float,
        min_effect: float,
        warmup: int,
        every: int,
    ) -> None:
        self.state_dim, self.action_dim = int(state_dim), int(action_dim)
        self.t_threshold, self.min_effect = float(t_threshold), float(min_effect)
        self.warmup, self.every = int(warmup), int(every)
        p = 1 + self.state_dim + self.action_dim + self.state_dim
        outputs = self.state_dim + 1  # next state variables, then the reward
        self.xtx = np.zeros((p, p))
        self.xty = np.zeros((p, outputs))
        self.yty = np.zeros(outputs)
        self.count = 0
        self.since = 0
        self.relevant = np.ones(self.state_dim, bool)

    def features(self, u: np.ndarray) -> np.ndarray:
        """[1, u, u_state^2] for one scaled state-action u."""
        return np.concatenate([[1.0], u, u[: self.state_dim] ** 2])

    def observe(self, u: np.ndarray, u_next: np.ndarray, reward: float) -> bool:
        """Add one transition (scaled state-action, scaled next state, reward); the relevant
        set is estimated after ``warmup`` transitions, then every ``every``. True when it
        changed."""
        phi = self.features(u)
        y = np.concatenate([u_next, [reward]])
        self.xtx += np.outer(phi, phi)
        self.xty += np.outer(phi, y)
        self.yty += y * y
        self.count += 1
        self.since += 1
        if self.count < self.warmup:
            return False
        if self.count > self.warmup and self.since < self.every:  # first estimate at warmup
            return False
        self.since = 0
        new = self.closure(self.edges())
        changed = bool(np.any(new != self.relevant))
        self.relevant = new
        return changed

    def fit(self) -> tuple[np.ndarray, np.ndarray]:
        """(|t|, standardised effect |beta| std(x) / std(y)) of every coefficient (features x
        outputs) of the least-squares fit."""
        p, n = len(self.xtx), max(self.count, 1)
        inv = np.linalg.inv(self.xtx + _RIDGE * n * np.eye(p))
        beta = inv @ self.xty
        sse = np.maximum(self.yty - np.sum(beta * self.xty, axis=0), 0.0)
        s2 = sse / max(self.count - p, 1)
        se = np.sqrt(np.outer(np.diag(inv), s2))
        x_std = np.sqrt(np.maximum(np.diag(self.xtx) / n - (self.xtx[0] / n) ** 2, 0.0))
        y_std = np.sqrt(np.maximum(self.yty / n - (self.xty[0] / n) ** 2, 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.abs(beta) / se
            effect = np.abs(beta) * x_std[:, None] / y_std[None, :]
        return np.nan_to_num(t, nan=0.0), np.nan_to_num(effect, nan=0.0)

    def edges(self) -> np.ndarray:
        """(state_dim, state_dim + 1) bool: state variable j is a parent of output o (the next
        value of state variable o, or the reward in the last column): its linear or quadratic
        coefficient is significant (|t| > t_threshold) and not negligible (effect > min_effect,
        which keeps the small biases of a misspecified linear fit out)."""
        ds, da = self.state_dim, self.action_dim
        t, effect = self.fit()
        edge = (t > self.t_threshold) & (effect > self.min_effect)
        return edge[1 : 1 + ds] | edge[1 + ds + da :]

    @staticmethod
    def closure(edges: np.ndarray) -> np.ndarray:
        """The ancestors of the reward (last column of ``edges``) among the state variables."""
        relevant = edges[:, -1].copy()
        while True:
            grown = relevant | edges[:, :-1][:, relevant].any(axis=1)
            if np.array_equal(grown, relevant):
                return relevant
            relevant = grown

    def state_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("xtx", "xty", "yty", "count", "since", "relevant")}

    def load_state_dict(self, s: dict) -> None:
        self.xtx, self.xty = np.array(s["xtx"], float), np.array(s["xty"], float)
        self.yty = np.array(s["yty"], float)
        self.count, self.since = int(s["count"]), int(s["since"])
        self.relevant = np.array(s["relevant"], bool)
