"""Gymnasium adapter: train / evaluate the IBRL learner on any env with Box spaces.

gymnasium is imported lazily (only ``from_env`` inspects the spaces), so the core stays
importable without it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .config import LearnerConfig
from .ibrl import IBRLLearner


class IBRLAgent:
    def __init__(self, learner: IBRLLearner) -> None:
        self.learner = learner

    @classmethod
    def from_env(cls, env, config: LearnerConfig | dict | None = None, seed: int = 0) -> IBRLAgent:
        """Build a learner for env's Box observation and action spaces (finite observation
        bounds are used for input scaling, otherwise running statistics)."""
        from gymnasium.spaces import Box

        obs, act = env.observation_space, env.action_space
        if not isinstance(obs, Box) or not isinstance(act, Box):
            raise ValueError("IBRLAgent needs Box observation and action spaces")
        if not (np.all(np.isfinite(act.low)) and np.all(np.isfinite(act.high))):
            raise ValueError("action_space: bounds must be finite")
        low, high = obs.low.reshape(-1).astype(float), obs.high.reshape(-1).astype(float)
        finite = bool(np.all(np.isfinite(low)) and np.all(np.isfinite(high)))
        learner = IBRLLearner(
            int(np.prod(obs.shape)),
            act.low.reshape(-1),
            act.high.reshape(-1),
            config,
            state_low=low if finite else None,
            state_high=high if finite else None,
            seed=seed,
        )
        return cls(learner)

    def run_episode(
        self, env, seed: int | None = None, learn: bool = True, max_steps: int | None = None
    ) -> float:
        """One episode; returns its undiscounted return."""
        ag = self.learner
        obs, _ = env.reset(seed=seed)
        obs = np.asarray(obs, float).reshape(-1)
        shape = env.action_space.shape
        total, steps = 0.0, 0
        if learn:
            ag.begin_episode()
            action = ag.step(obs, 0.0)
        else:
            action = ag.act(obs)
        while True:
            obs, reward, terminated, truncated, _ = env.step(action.reshape(shape))
            obs = np.asarray(obs, float).reshape(-1)
            total += float(reward)
            steps += 1
            cut = bool(truncated) or (max_steps is not None and steps >= max_steps)
            if learn:
                if terminated or cut:
                    ag.step(obs, reward, terminal=bool(terminated), truncated=not terminated)
                    return total
                action = ag.step(obs, reward)
            else:
                if terminated or cut:
                    return total
                action = ag.act(obs, previous_action=action)

    def train(
        self,
        env,
        episodes: int,
        seed: int | None = 0,
        callback: Callable[[int, float], None] | None = None,
        max_steps: int | None = None,
    ) -> list[float]:
        """Learn for ``episodes`` episodes (episode i reset with seed + i); returns returns."""
        returns = []
        for i in range(episodes):
            ret = self.run_episode(env, None if seed is None else seed + i, True, max_steps)
            returns.append(ret)
            if callback is not None:
                callback(i, ret)
        return returns

    def evaluate(
        self, env, episodes: int, seed: int | None = 10_000, max_steps: int | None = None
    ) -> list[float]:
        """Greedy episodes without learning (memory unchanged)."""
        return [
            self.run_episode(env, None if seed is None else seed + i, False, max_steps)
            for i in range(episodes)
        ]
