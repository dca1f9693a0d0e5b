"""Recorded real transitions as a sample model (Dyna with ``outcomes`` other than ``model``).

The DBN predicts an outcome for any state-action pair; a sample model can only replay the
outcomes it has seen, but replays them exactly. Where the reward is no linear function of the
DBN's terms (Pendulum's theta^2 of (cos, sin)), the planned targets of a sample model are
unbiased and the DBN's are not. A bounded FIFO of the last ``capacity`` transitions.
"""

from __future__ import annotations

import numpy as np


class TransitionSamples:
    """The last `capacity` real transitions (x = [s, a], r, s', terminal), drawn uniformly."""

    def __init__(self, state_dim: int, action_dim: int, capacity: int) -> None:
        if int(capacity) < 1:
            raise ValueError(f"capacity={capacity!r}: must be >= 1")
        self.capacity = int(capacity)
        self.x = np.zeros((self.capacity, state_dim + action_dim))
        self.next_state = np.zeros((self.capacity, state_dim))
        self.reward = np.zeros(self.capacity)
        self.terminal = np.zeros(self.capacity, bool)
        self.count = 0  # transitions ever added

    def __len__(self) -> int:
        return min(self.count, self.capacity)

    def add(self, s, a, r: float, s2, terminal: bool) -> None:
        i = self.count % self.capacity
        self.x[i] = np.concatenate([s, a])
        self.next_state[i], self.reward[i], self.terminal[i] = s2, r, terminal
        self.count += 1

    def draw(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, float, bool]:
        """One stored transition, uniformly: (x, s', r, terminal)."""
        i = int(rng.integers(len(self)))
        return (
            self.x[i].copy(),
            self.next_state[i].copy(),
            float(self.reward[i]),
            bool(self.terminal[i]),
        )
