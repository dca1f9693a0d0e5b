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


# ----------------------------------------------------------------------------------------------
# Task hooks: what a trial rewards, what ends it and what its observation adds (HighwayEnv's
# task/environment split). The simulator calls them around the vehicle dynamics each step.
# ----------------------------------------------------------------------------------------------
REASON_TIMEOUT, REASON_OFF_ROAD, REASON_RESET = "timeout", "off_road", "reset"
REASON_COLLISION = "collision"  # traffic scenarios only (docs/traffic.md)
REASON_LOST_LEAD = "lost_lead"  # traffic scenarios only: fell max_gap_error behind the lead


@dataclass(frozen=True)
class StepScore:
    """A step's reward, the reason it ends the trial (None: it goes on) and the observation's
    task-specific part (vehicle tracking: the gap to the lead)."""

    reward: float
    reason: str | None
    extra: object = None


class LaneFollowing:
    """Section 3's task: the quadratic lane reward; leaving the road ends the trial."""

    def __init__(self, config) -> None:
        self.cfg = config  # SimConfig: dt, heading_weight, road_half_width, off_road_penalty

    def begin_trial(self, s: float, speed: float):
        """The observation's task part at the start of a trial (none here)."""
        return None

    def before_dynamics(self, dt: float, s: float, speed: float) -> None:
        """Called before the car moves (other vehicles move from the same instant)."""

    def score(self, y: float, e: float, s: float, speed: float, acceleration: float) -> StepScore:
        cfg = self.cfg
        if abs(y) > cfg.road_half_width:
            return StepScore(cfg.off_road_penalty, REASON_OFF_ROAD)
        return StepScore(lane_reward(y, e, cfg.dt, cfg.heading_weight), None)
