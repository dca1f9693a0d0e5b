"""Gymnasium adapter: train / evaluate the IBRL learner on any env with Box spaces.

gymnasium is imported lazily (only ``from_env`` inspects the spaces), so the core stays
importable without it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .agent import IBRLLearner
from .config import LearnerConfig


class IBRLAgent:
    """The learner on a Gymnasium env. ``planner`` (optional, e.g. a
    ibrl_controller.planning.Planner on this learner) observes every real transition and plans
    after it, as the controller's spare time would (Figure 2)."""

    def __init__(self, learner: IBRLLearner, planner=None) -> None:
        self.learner = learner
        self.planner = planner
        self.steps = 0  # environment steps taken while learning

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
            prev = obs
            obs, reward, terminated, truncated, _ = env.step(action.reshape(shape))
            obs = np.asarray(obs, float).reshape(-1)
            total += float(reward)
            steps += 1
            cut = bool(truncated) or (max_steps is not None and steps >= max_steps)
            if learn:
                self.steps += 1
                a_taken = np.asarray(action, float).reshape(-1)
                if terminated or cut:
                    ag.step(obs, reward, terminal=bool(terminated), truncated=not terminated)
                    if self.planner is not None:
                        self.planner.observe(prev, a_taken, float(reward), obs, bool(terminated))
                    return total
                action = ag.step(obs, reward)
                if self.planner is not None:  # the controller's order: act, observe, plan
                    self.planner.observe(prev, a_taken, float(reward), obs, False)
                    self.planner.plan()
            else:
                if terminated or cut:
                    return total
                action = ag.act(obs, previous_action=action)

    def train(
        self,
        env,
        episodes: int | None = None,
        seed: int | None = 0,
        callback: Callable[[int, float], None] | None = None,
        max_steps: int | None = None,
        steps: int | None = None,
    ) -> list[float]:
        """Learn for ``episodes`` episodes, or until ``steps`` environment steps (the episode
        under way is finished); episode i resets with seed + i. Returns the episodes' returns."""
        if (episodes is None) == (steps is None):
            raise ValueError("train: give exactly one of episodes= and steps=")
        if (episodes is not None and episodes < 0) or (steps is not None and steps < 0):
            raise ValueError("train: episodes and steps must be >= 0")
        returns, start = [], self.steps
        i = 0
        while (i < episodes) if episodes is not None else (self.steps - start < steps):
            ret = self.run_episode(env, None if seed is None else seed + i, True, max_steps)
            returns.append(ret)
            if callback is not None:
                callback(i, ret)
            i += 1
        return returns

    def evaluate(
        self, env, episodes: int, seed: int | None = 10_000, max_steps: int | None = None
    ) -> list[float]:
        """Greedy episodes without learning (memory unchanged)."""
        return [
            self.run_episode(env, None if seed is None else seed + i, False, max_steps)
            for i in range(episodes)
        ]
