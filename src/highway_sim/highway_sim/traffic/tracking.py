"""The vehicle-tracking task: keep a desired time gap behind the lead vehicle (docs/traffic.md).

    g*  = g0 + T v                      desired gap: standstill distance + time gap x own speed
    e   = g - g*                        gap error (g: bumper-to-bumper gap to the lead)
    dv  = v_lead - v                    relative speed (positive: the gap opens)
    r   = -(w_g H(e) + w_v dv^2 + w_a a^2) dt  +  r_lane      per control step
    H(e) = e^2 for |e| <= c, c (2|e| - c) beyond   (Huber, c = gap_error_scale: a vehicle far
                                        behind still gains by closing in, but a lost lead
                                        does not dwarf every other trial's cost)
    r   = collision_penalty             instead, on the step that ends in a collision (g <= 0
                                        or any overlap with another vehicle), which ends the trial
    r   = lost_penalty                  instead, on the step where e > max_gap_error: the lead
                                        is lost (trial ends 'lost_lead'), which bounds the task

a is the controlled vehicle's actual acceleration (the harsh-acceleration term); r_lane is the
lane-following reward of Section 3 (tiny when the lane keeper steers; it matters once the
learner steers too). Leaving the road still ends the trial with the off-road penalty.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from highway_sim.observation import TrackingObservation
from highway_sim.validation import param, validate


@dataclass(frozen=True)
class TrackingConfig:
    time_gap: float = param(1.5, "[s] T", ge=0.0)
    standstill_distance: float = param(2.0, "[m] g0", ge=0.0)
    gap_weight: float = param(0.01, "[1/m^2] w_g", ge=0.0)
    gap_error_scale: float = param(
        10.0, "[m] c: the gap term is quadratic up to |e| = c, then linear", ge=0.0
    )
    relative_speed_weight: float = param(0.1, "[s^2/m^2] w_v", ge=0.0)
    acceleration_weight: float = param(0.05, "[s^4/m^2] w_a", ge=0.0)
    collision_penalty: float = param(-100.0, "reward of the step that collides", le=0.0)
    max_gap_error: float = param(50.0, "[m] e beyond this loses the lead: the trial ends", gt=0.0)
    lost_penalty: float = param(-100.0, "reward of the step that loses the lead", le=0.0)

    def __post_init__(self) -> None:
        validate(self, "tracking.{name} must be {failed}, got {value!r}")

    def desired_gap(self, speed: float) -> float:
        """g* = g0 + T v."""
        return self.standstill_distance + self.time_gap * speed


def tracking_reward(cfg: TrackingConfig, obs: TrackingObservation, acceleration: float,
                    dt: float) -> float:  # fmt: skip
    """-(w_g H(e) + w_v dv^2 + w_a a^2) dt, without the lane term and the collision case."""
    e, dv, c = abs(obs.gap_error), obs.relative_speed, cfg.gap_error_scale
    huber = e * e if e <= c else c * (2.0 * e - c)
    cost = (cfg.gap_weight * huber + cfg.relative_speed_weight * dv * dv
            + cfg.acceleration_weight * acceleration * acceleration)  # fmt: skip
    return -cost * dt


@dataclass
class TrackingStats:
    """Per-trial totals of the tracking task (the experiment's table)."""

    steps: int = 0
    sum_sq_gap_error: float = 0.0
    sum_sq_acceleration: float = 0.0
    min_gap: float = math.inf
    collided: bool = False
    lost: bool = False

    def add(self, obs: TrackingObservation, acceleration: float) -> None:
        self.steps += 1
        self.sum_sq_gap_error += obs.gap_error * obs.gap_error
        self.sum_sq_acceleration += acceleration * acceleration
        self.min_gap = min(self.min_gap, obs.gap)

    @property
    def rms_gap_error(self) -> float:
        return math.sqrt(self.sum_sq_gap_error / self.steps) if self.steps else 0.0

    @property
    def rms_acceleration(self) -> float:
        return math.sqrt(self.sum_sq_acceleration / self.steps) if self.steps else 0.0


class VehicleTracking:
    """The vehicle-tracking task (docs/traffic.md) as simulator hooks: the lane task plus a
    lead vehicle and IDM traffic. Reward r_lane + r_tracking; a collision or falling
    max_gap_error behind the lead ends the trial; the observation carries the gap."""

    def __init__(self, config, scenario, track) -> None:
        from highway_sim.task import LaneFollowing
        from highway_sim.traffic.world import TrafficWorld

        self.lane = LaneFollowing(config)
        self.tracking = scenario.tracking
        self.world = TrafficWorld(scenario, track)
        self.stats = TrackingStats()

    def begin_trial(self, s: float, speed: float) -> TrackingObservation:
        self.world.reset(s)
        self.stats = TrackingStats()
        return self.world.observe(s, speed)

    def before_dynamics(self, dt: float, s: float, speed: float) -> None:
        self.world.step(dt, s, speed)  # from the state at the step's start, like the car

    def score(self, y: float, e: float, s: float, speed: float, acceleration: float):
        from highway_sim.task import REASON_COLLISION, REASON_LOST_LEAD, StepScore

        gap = self.world.observe(s, speed)
        self.stats.add(gap, acceleration)
        lane = self.lane.score(y, e, s, speed, acceleration)
        if lane.reason is not None:  # off the road
            return StepScore(lane.reward, lane.reason, gap)
        if self.world.collides(s, y):
            self.stats.collided = True
            return StepScore(self.tracking.collision_penalty, REASON_COLLISION, gap)
        if gap.gap_error > self.tracking.max_gap_error:
            self.stats.lost = True
            return StepScore(self.tracking.lost_penalty, REASON_LOST_LEAD, gap)
        reward = lane.reward + tracking_reward(self.tracking, gap, acceleration,
                                               self.lane.cfg.dt)  # fmt: skip
        return StepScore(reward, None, gap)
