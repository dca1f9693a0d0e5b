"""Model-valued instances across the action range at each newly stored state (an extension).

A real step stores one instance (s, a). Every other action at s then has no instance near it:
Q(s, a') is the prior (pessimistic) and the argsup cannot choose it, so the greedy policy in
rarely visited states (a trial's start correction) is whatever exploration happened to try.
The action fan adds, beside each newly stored real instance, instances (s, a_j) on a grid over
the action range, each valued by the model's one-step backup r(s, a_j) + gamma V(s'(s, a_j));
the sweep then backs them up like every other instance (their outcomes come from the model,
kernel_sweep's `outcomes: model`). Grid actions within tau_d of a stored instance are skipped,
as the learner's density bound would skip them.
"""

from __future__ import annotations

import itertools

import numpy as np

from ..learner.planning_api import PlanningLearner


def action_grid(low: np.ndarray, high: np.ndarray, per_dim: int) -> np.ndarray:
    """The (per_dim ** action_dim, action_dim) grid of evenly spaced actions, ends included."""
    axes = [np.linspace(lo, hi, per_dim) for lo, hi in zip(low, high, strict=True)]
    return np.array(list(itertools.product(*axes)), dtype=float).reshape(-1, len(axes))


class ActionFan:
    """fill(s, a) after each real transition: the fan at s if the learner stored (s, a)."""

    def __init__(self, learner: PlanningLearner, model, per_dim: int) -> None:
        self.learner, self.q, self.model = learner, learner.q, model
        self.grid = action_grid(self.q.action_low, self.q.action_high, per_dim)
        self._unseen_from = self.q.memory.next_birth

    def fill(self, s: np.ndarray, a: np.ndarray) -> int:
        """Store the fan at s when the instance (s, a) was born since the last call. Returns
        how many fan instances were stored."""
        q, mem = self.q, self.q.memory
        slots = mem.born_since(self._unseen_from)
        self._unseen_from = mem.next_birth
        x = np.concatenate([s, a])
        if slots is None or not np.any(np.all(mem.x[slots] == x, axis=1)):
            return 0
        fan = np.hstack([np.repeat(s[None], len(self.grid), axis=0), self.grid])
        _, d2 = q.neighbours(fan)
        fan = fan[~(d2[:, 0] <= q.cfg.tau_d**2)]  # inf (no neighbour) is far
        if not len(fan):
            return 0
        values = self.one_step_values(fan)
        for row, value in zip(fan, values, strict=True):  # one at a time: the size bound
            q.add_instances(row[None], value[None])  # merges at max_instances after each
        self._unseen_from = mem.next_birth  # the fan's own births are not real instances
        return len(fan)

    def one_step_values(self, x: np.ndarray) -> np.ndarray:
        """r + gamma max_a' Q(s', a') for rows x = (s, a), outcomes from the model (0 future
        value where it predicts a terminal state), clipped to the learner's value bounds."""
        ds = self.q.state_dim
        s2, reward, terminal = self.model.predict(x[:, :ds], x[:, ds:])
        v_next, _ = self.q.greedy(s2)
        lo, hi = self.q.value_bounds()
        target = reward + self.learner.cfg.gamma * np.where(terminal, 0.0, v_next)
        return np.clip(target, lo, hi)
