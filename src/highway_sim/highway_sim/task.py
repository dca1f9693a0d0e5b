"""The lane-following task's reward and the per-trial bookkeeping (Section 3, Figure 4).

Reward per control step (quadratic in lateral and heading error, so small errors cost little):
    r = -(y^2 + (c e)^2) dt,   y lateral offset [m], e heading error [rad], c = 5,
and r = off_road_penalty (-10) instead on the step that leaves the road (|y| > road half width),
which ends the trial.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


def lane_reward(lateral_offset: float, heading_error: float, dt: float, c: float = 5.0) -> float:
    """Per-step reward on the road: -(y^2 + (c e)^2) dt."""
    return -(lateral_offset * lateral_offset + (c * heading_error) ** 2) * dt


@dataclass(frozen=True, slots=True)
class TrialSummary:
    """One finished trial (ibrl_msgs/TrialResult)."""

    trial: int
    track: str
    dynamics: str
    target_speed: float
    total_reward: float
    duration: float  # [s]
    steps: int
    termination_reason: str  # 'timeout' | 'off_road' | 'reset'
    rms_lateral_error: float  # [m]
    distance: float  # [m] along the centreline
    seed: int  # the seed of the trial's initial perturbation


@dataclass
class TrialStats:
    """Running totals of one trial, turned into a TrialSummary when it ends."""

    trial: int
    track: str
    dynamics: str
    target_speed: float
    seed: int
    dt: float
    steps: int = 0
    total_reward: float = 0.0
    sum_sq_lateral: float = 0.0
    distance: float = 0.0

    def add(self, reward: float, lateral_offset: float, ds: float) -> None:
        self.steps += 1
        self.total_reward += reward
        self.sum_sq_lateral += lateral_offset * lateral_offset
        self.distance += ds

    def summary(self, reason: str) -> TrialSummary:
        rms = math.sqrt(self.sum_sq_lateral / self.steps) if self.steps else 0.0
        return TrialSummary(
            self.trial,
            self.track,
            self.dynamics,
            self.target_speed,
            self.total_reward,
            self.steps * self.dt,
            self.steps,
            reason,
            rms,
            self.distance,
            self.seed,
        )
