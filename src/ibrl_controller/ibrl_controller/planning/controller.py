"""PlanningController: the controller core plus a planner, one control step at a time.

    command = core.step(obs, r_{t-1})          the learner's DoIBRLStep (Figure 2 (2), (4))
    planner.observe(s_{t-1}, a_{t-1}, r, s_t)  (3) the model learns the real transition
    planner.plan()                             (5)-(7) planning in the step's spare time

The same order the ROS stack runs in one executor (controller node, then planner node on the
transition it publishes), so headless training (training.train) and the nodes agree. Anything
with begin_trial/step and a .learner can be trained; the controller core is not modified.
"""

from __future__ import annotations

import numpy as np

from .planner import Planner


class PlanningController:
    def __init__(self, core, planner: Planner) -> None:
        if planner.learner is not core.learner:
            raise ValueError("the planner must work on the controller's learner")
        self.core, self.planner = core, planner
        self._prev: tuple[np.ndarray, np.ndarray] | None = None

    @classmethod
    def build(cls, core, config) -> PlanningController:
        """A planner (PlannerConfig `config`) on the core's learner, its DBN over the core's
        features with their nominal ranges as scale, as planner_node builds it."""
        lo, hi = core.features.nominal_ranges()
        planner = Planner.build(core.learner, config, state_names=core.features.names,
                                state_scale=(hi - lo) / 2)  # fmt: skip
        return cls(core, planner)

    @property
    def learner(self):
        return self.core.learner

    @property
    def cfg(self):
        return self.core.cfg

    def begin_trial(self) -> None:
        self.core.begin_trial()
        self.planner.begin_trial()
        self._prev = None

    def step(self, obs, reward: float = 0.0, terminal: bool = False, truncated: bool = False):
        command = self.core.step(obs, reward, terminal, truncated)
        if self.core.learning:
            state = self.core.last_state
            if self._prev is not None:
                s, a = self._prev
                self.planner.observe(s, a, reward, state, terminal and not truncated)
                if not terminal:
                    self.planner.plan()
            action = self.core.last_action
            self._prev = None if action is None else (state.copy(), np.array(action, float))
        return command
