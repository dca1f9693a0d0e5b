"""The observation contract: what the simulator produces every control step and every
controller reads (the fields of ibrl_msgs VehicleState and LaneGeometry, plus Tracking in a
traffic scenario). It depends on nothing, so the simulator, the message conversion and the
controllers share it without importing each other.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class TrackingObservation:
    """The controlled vehicle relative to its lead (ibrl_msgs/Tracking)."""

    lead_id: int
    gap: float  # [m] lead rear bumper minus own front bumper, along the lane
    relative_speed: float  # [m/s] v_lead - v
    lead_speed: float  # [m/s]
    lead_acceleration: float  # [m/s^2]
    desired_gap: float  # [m] g* = g0 + T v
    gap_error: float  # [m] g - g*
    time_gap: float  # [s] T
    standstill_distance: float  # [m] g0


@dataclass(frozen=True, slots=True)
class Observation:
    """Everything ibrl_msgs VehicleState and LaneGeometry carry, as plain Python floats."""

    trial: int
    step: int
    time: float  # [s] simulated time within the trial
    x: float  # [m] rear-axle reference point
    y: float
    heading: float  # [rad]
    speed: float  # [m/s]
    yaw_rate: float  # [rad/s]
    lateral_velocity: float  # [m/s]
    steering_angle: float  # [rad] actual road-wheel angle
    acceleration: float  # [m/s^2] actual
    track: str
    arc_length: float  # [m]
    track_length: float  # [m]
    lateral_offset: float  # [m] left positive
    heading_error: float  # [rad] vehicle heading minus tangent heading
    lane_width: float  # [m]
    road_half_width: float  # [m]
    curvature: float  # [1/m] at arc_length
    preview_distance: tuple[float, ...]  # [m] ahead of arc_length
    preview_curvature: tuple[float, ...]  # [1/m] at each preview distance
    target_speed: float  # [m/s]
    dynamics: str
    # traffic scenarios only: the gap to the lead; else None
    tracking: TrackingObservation | None = None


def curvature_ahead(obs, distance: float) -> float:
    """Curvature `distance` ahead, linear between the observation's preview samples."""
    d_prev, k_prev = 0.0, obs.curvature
    for d, k in zip(obs.preview_distance, obs.preview_curvature):
        if distance <= d:
            w = (distance - d_prev) / (d - d_prev) if d > d_prev else 1.0
            return k_prev + w * (k - k_prev)
        d_prev, k_prev = d, k
    return k_prev
