"""The trial loop: one trial of a controller on the simulator, no ROS. Every headless run
(tuning, training, evaluation, the peers' comparisons) drives its trials through `run_trial`,
the same loop, step for step, as the nodes run in lockstep mode:

    obs = sim.reset(...)
    loop: command = agent.step(obs, r_{t-1})        # a learner's DoIBRLStep
          result = sim.step(command)
    agent.step(obs, r, terminal, truncated)         # the terminal update (learners)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from highway_sim.observation import Observation
from highway_sim.simulator import Simulator, StepResult
from highway_sim.task import TrialSummary


class Agent(Protocol):
    """A controller that sees rewards: the learners (ibrl_controller's ControllerCore)."""

    def begin_trial(self) -> None: ...

    def step(
        self, obs: Observation, reward: float, terminal: bool = False, truncated: bool = False
    ) -> tuple[float, float]: ...


class Controller(Protocol):
    """A fixed control law: the hand-coded, classic and tracking baselines."""

    def command(self, obs: Observation) -> tuple[float, float]: ...


@dataclass
class CommandAgent:
    """A fixed control law as an Agent: rewards and the terminal update are ignored."""

    controller: Controller

    def begin_trial(self) -> None:
        pass

    def step(self, obs, reward, terminal=False, truncated=False) -> tuple[float, float]:
        return (0.0, 0.0) if terminal else self.controller.command(obs)


def as_agent(controller: Agent | Controller) -> Agent:
    """An Agent as it is; a control law (``command(obs)``, no ``step``) wrapped."""
    return controller if hasattr(controller, "step") else CommandAgent(controller)


# called after every simulator step with the command sent and the step's result
OnStep = Callable[[tuple[float, float], StepResult], None]


def run_trial(
    sim: Simulator, controller: Agent | Controller, on_step: OnStep | None = None, **reset
) -> TrialSummary:
    """One trial of `controller` on `sim` (``reset`` goes to Simulator.reset: track, speed,
    seed); returns its TrialSummary."""
    agent = as_agent(controller)
    obs = sim.reset(**reset)
    agent.begin_trial()
    reward = 0.0
    while True:
        command = agent.step(obs, reward)
        result = sim.step(*command)
        if on_step is not None:
            on_step(command, result)
        obs, reward = result.observation, result.reward
        if result.terminal:
            truncated = result.summary.termination_reason == "timeout"
            agent.step(obs, reward, terminal=True, truncated=truncated)
            return result.summary
