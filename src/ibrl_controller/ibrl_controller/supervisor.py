"""The safety supervisor: a safety driver for a learner that must not leave the road while it
learns (no ROS import).

Each control step it predicts the time until the car reaches the edge of the road from the
lane-frame lateral rate (a time-to-edge rule: dy/dt = v sin(e) + v_lat cos(e), held constant)
and, when that time is shorter than `horizon`, hands the step to a fallback controller (the
hand-coded lane keeper or Stanley, a plugin loaded by name: lane_keepers). It hands control
back once no departure is predicted within `release_horizon` (> horizon, so it does not
toggle every step). The controller still lets the learner learn from the fallback's steps
(off-policy: the executed action is stored, the target bootstraps on the greedy action) and,
when `intervention_penalty` < 0, from the take-over itself (the penalty is added to the
reward of the step that led to it, the intervention being the signal, as a safety driver's
is in Kendall et al. 2018). With `demonstration_trials` N > 0 the fallback drives the first
N trials whole and the learner learns from them off-policy (learning from demonstration,
Smart & Kaelbling 2000).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from highway_sim.validation import param, refuse_unknown, validate
from ibrl_controller import lane_keepers
from ibrl_controller.features import lane_lateral_rate


@dataclass
class SupervisorConfig:
    """Supervisor parameters (`supervisor.<name>` in config/ibrl_controller.yaml)."""

    enabled: bool = param(False, "a safety driver for learning: off unless asked for")
    fallback: str = param(
        "handcoded",
        "who drives when the supervisor intervenes: a lane keeper plugin (handcoded, stanley,"
        " pure_pursuit, lqr)",
    )
    horizon: float = param(1.0, "[s] intervene when the edge is predicted within this time", gt=0.0)
    release_horizon: float = param(
        2.0, "[s] hand back once no departure is predicted within this (>= horizon)", gt=0.0
    )
    edge_margin: float = param(0.5, '[m] the "edge" is this far inside road_half_width', ge=0.0)
    intervention_penalty: float = param(
        -1.0, "added to the learner's reward at a take-over (<= 0)", le=0.0
    )
    demonstration_trials: int = param(
        0, "the fallback drives the first N trials whole (enabled or not)", ge=0
    )
    evaluate: bool = param(
        False, "also supervise the greedy policy (mode evaluate); else only learning"
    )

    def __post_init__(self) -> None:
        validate(self, "supervisor.{name}={value!r}: must be {rule}")
        if self.release_horizon < self.horizon:
            raise ValueError("supervisor: need 0 < horizon <= release_horizon")
        lane_keepers.check_name(self.fallback, "supervisor.fallback")

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SupervisorConfig:
        """From `supervisor.<name>` values without the prefix; an unknown name is refused."""
        return cls(**refuse_unknown(cls, data, "supervisor parameter"))


@dataclass(frozen=True)
class Decision:
    """One step's decision: who drives, and why."""

    intervene: bool
    takeover: bool  # this step starts an intervention
    time_to_edge: float  # [s] predicted; inf when moving away from both edges
    reason: str  # "" when the learner drives


def time_to_edge(y: float, rate: float, edge: float) -> float:
    """Time [s] until |y| reaches `edge` at a constant lateral rate (0 beyond it)."""
    if abs(y) >= edge:
        return 0.0
    if rate > 0.0:
        return (edge - y) / rate
    if rate < 0.0:
        return (edge + y) / -rate
    return math.inf


class SafetySupervisor:
    """Decides per step whether the fallback drives; counts interventions per trial."""

    def __init__(self, config: SupervisorConfig):
        self.cfg = config
        self.fallback = lane_keepers.load(config.fallback, "supervisor.fallback")
        self.trials_begun = 0
        self.active = False
        self.trial_interventions = 0  # take-overs in this trial
        self.trial_steps = 0  # steps the fallback drove in this trial
        self.total_interventions = 0
        self.total_steps = 0

    @property
    def demonstrating(self) -> bool:
        """The fallback drives this whole trial (one of the first demonstration_trials)."""
        return 0 < self.trials_begun <= self.cfg.demonstration_trials

    def begin_trial(self) -> None:
        self.trials_begun += 1
        self.active = False
        self.trial_interventions = self.trial_steps = 0

    def decide(self, obs) -> Decision:
        edge = obs.road_half_width - self.cfg.edge_margin
        tte = time_to_edge(obs.lateral_offset, lane_lateral_rate(obs), edge)
        if self.demonstrating:  # learning from demonstration: no take-over, no penalty
            self.trial_steps += 1
            self.total_steps += 1
            return Decision(True, False, tte, "demonstration")
        if not self.cfg.enabled:
            return Decision(False, False, tte, "")
        takeover = not self.active and tte < self.cfg.horizon
        if takeover:
            self.active = True
            self.trial_interventions += 1
            self.total_interventions += 1
        elif self.active and tte > self.cfg.release_horizon:
            self.active = False
        if not self.active:
            return Decision(False, False, tte, "")
        self.trial_steps += 1
        self.total_steps += 1
        reason = f"edge in {tte:.2f} s < {self.cfg.horizon:g} s" if takeover else "holding"
        return Decision(True, takeover, tte, reason)

    def command(self, obs) -> tuple[float, float]:
        return self.fallback.command(obs)
