"""Evaluate a controller on every track x speed, against the hand-coded baseline (no ROS).

Each cell runs the same seeded trials for both controllers, so their rewards compare
trial for trial.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from highway_sim.classic import discrete_lqr_gain
from highway_sim.handcoded import HandcodedController
from highway_sim.simulator import SimConfig, Simulator
from ibrl_controller.controller import ControllerConfig, ControllerCore
from ibrl_controller.training import run_trial


class FixedLaw:
    """A no-learning control row: a fixed law of the controller's state features, in its action
    units (so through its feed-forward and action conversion). It tells how much of a learner's
    number a simple law already explains."""

    def __init__(self, config, law):
        self.core = ControllerCore(config)
        self.law = law  # state features -> action (clipped to the action box)

    def command(self, obs) -> tuple[float, float]:
        lo, hi = self.core.action_box()
        action = np.clip(self.law(self.core.features(obs)), lo, hi)
        return self.core.command_from_action(obs, action)


def lane_rate_lqr_gain(dt: float = 0.1, rate_weight: float = 0.05, action_weight: float = 1e-5):
    """The LQR gain K (a = -K (y, dy/dt)) of the lane_rate state's exact model, the double
    integrator y' = y + dt dy + dt^2 a / 2, dy' = dy + dt a, for the stage cost
    y^2 + rate_weight (dy/dt)^2 + action_weight a^2 (the reward's 25 e^2 ~ 25 (dy/dt)^2 / v^2
    is 0.02-0.11 (dy/dt)^2 at 15-35 m/s; a small action weight lets the box decide)."""
    a = np.array([[1.0, dt], [0.0, 1.0]])
    b = np.array([[dt * dt / 2], [dt]])
    q, r = np.diag([1.0, rate_weight]), np.array([[action_weight]])
    return discrete_lqr_gain(a, b, q, r)[0]


def control_laws(lateral_acceleration_range: float = 8.0) -> dict[str, FixedLaw]:
    """The no-learning control rows of the lane results, by name. `xi_gain`: the feed-forward
    plus clip(-0.05 xi, +-0.05 rad) on the look-ahead point xi = y + 7 m sin(e) (the engineered
    state's law); on the lane_rate state, in lateral acceleration clipped to
    +-lateral_acceleration_range: `rate_pd`, -(0.49 y + 1.4 dy/dt), critically damped at
    0.7 rad/s, untuned (one choice, not searched); `rate_lqr`, the LQR law of the exact model
    (lane_rate_lqr_gain; domain knowledge: the model and a cost close to the reward), what a
    linear law gets within the action box."""
    xi = ControllerConfig(features=("lookahead_offset",))
    rate = ControllerConfig(
        features=("lateral_offset", "offset_rate"),
        steering_action="lateral_acceleration",
        lateral_acceleration_range=lateral_acceleration_range,
    )
    k = lane_rate_lqr_gain()
    return {
        "xi_gain": FixedLaw(xi, lambda s: -0.05 * s),
        "rate_pd": FixedLaw(rate, lambda s: np.array([-(0.49 * s[0] + 1.4 * s[1])])),
        "rate_lqr": FixedLaw(rate, lambda s: np.array([-(k[0] * s[0] + k[1] * s[1])])),
    }


@dataclass
class CellResult:
    track: str
    speed: float
    dynamics: str
    mean_reward: float
    completed: float  # share of trials that did not leave the road
    rms_lateral_error: float
    handcoded_reward: float
    handcoded_completed: float

    @property
    def ratio(self) -> float:
        """Cost relative to the hand-coded controller (1 = as good; lower is better)."""
        return self.mean_reward / self.handcoded_reward if self.handcoded_reward else float("nan")


def _run_cell(agent, config: SimConfig, track: str, speed: float, trials: int, seed: int):
    sim = Simulator(config.replace(track=track, speed=speed), seed=seed)
    return [run_trial(sim, agent, track, speed) for _ in range(trials)]


def evaluate(
    agent,
    tracks: Sequence[str],
    speeds: Sequence[float],
    dynamics: str = "simple",
    trials: int = 2,
    seed: int = 1000,
    config: SimConfig | None = None,
) -> list[CellResult]:
    config = dataclasses.replace(config or SimConfig(), dynamics=dynamics)
    baseline = HandcodedController()
    cells = []
    for track in tracks:
        for speed in speeds:
            ours = _run_cell(agent, config, track, speed, trials, seed)
            ref = _run_cell(baseline, config, track, speed, trials, seed)
            cells.append(
                CellResult(
                    track, float(speed), dynamics,
                    float(np.mean([s.total_reward for s in ours])),
                    float(np.mean([s.termination_reason != "off_road" for s in ours])),
                    float(np.mean([s.rms_lateral_error for s in ours])),
                    float(np.mean([s.total_reward for s in ref])),
                    float(np.mean([s.termination_reason != "off_road" for s in ref])),
                )
            )  # fmt: skip
    return cells
