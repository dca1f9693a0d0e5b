"""Conversions between the simulator core's dataclasses and ibrl_msgs messages.

With the nodes and the ROS layer (`highway_sim.ros`), the only part of highway_sim that imports
ROS. Every float is copied as a Python float (float64 on the wire), so a run through ROS sees
bit-for-bit the numbers a headless run sees.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock

from highway_sim.observation import Observation, TrackingObservation
from ibrl_msgs.msg import (
    LaneGeometry,
    Reward,
    Road,
    Tracking,
    Traffic,
    TrialResult,
    VehicleCommand,
    VehicleState,
)

__all__ = [
    "Clock",
    "LaneGeometry",
    "Reward",
    "Road",
    "Tracking",
    "Traffic",
    "TrialResult",
    "VehicleCommand",
    "VehicleState",
    "clock_msg",
    "command_msg",
    "lane_msg",
    "reward_msg",
    "road_msg",
    "state_msg",
    "tracking_msg",
    "traffic_msg",
    "trial_result_msg",
]

FRAME = "map"


def stamp(t: float) -> Time:
    """Simulation time [s] -> builtin_interfaces/Time (exact to the nanosecond)."""
    ns = round(t * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def state_msg(obs, t: float) -> VehicleState:
    msg = VehicleState()
    msg.header.stamp, msg.header.frame_id = stamp(t), FRAME
    msg.trial, msg.step = obs.trial, obs.step
    msg.trial_time, msg.dynamics = obs.time, obs.dynamics
    msg.x, msg.y, msg.heading = obs.x, obs.y, obs.heading
    msg.speed, msg.yaw_rate, msg.lateral_velocity = obs.speed, obs.yaw_rate, obs.lateral_velocity
    msg.steering_angle, msg.acceleration = obs.steering_angle, obs.acceleration
    return msg


def lane_msg(obs, t: float) -> LaneGeometry:
    msg = LaneGeometry()
    msg.header.stamp, msg.header.frame_id = stamp(t), FRAME
    msg.trial, msg.step, msg.track = obs.trial, obs.step, obs.track
    msg.target_speed = obs.target_speed
    msg.arc_length, msg.track_length = obs.arc_length, obs.track_length
    msg.lateral_offset, msg.heading_error = obs.lateral_offset, obs.heading_error
    msg.lane_width, msg.road_half_width = obs.lane_width, obs.road_half_width
    msg.curvature = obs.curvature
    msg.preview_distance = [float(v) for v in obs.preview_distance]
    msg.preview_curvature = [float(v) for v in obs.preview_curvature]
    return msg


def reward_msg(obs, reward: float, terminal: bool, truncated: bool, t: float) -> Reward:
    msg = Reward(trial=obs.trial, step=obs.step, reward=float(reward), terminal=bool(terminal))
    msg.truncated = bool(truncated)
    msg.header.stamp, msg.header.frame_id = stamp(t), FRAME
    return msg


def trial_result_msg(summary, t: float) -> TrialResult:
    msg = TrialResult()
    msg.header.stamp, msg.header.frame_id = stamp(t), FRAME
    msg.trial, msg.track, msg.dynamics = summary.trial, summary.track, summary.dynamics
    msg.target_speed, msg.total_reward = summary.target_speed, summary.total_reward
    msg.duration, msg.steps = summary.duration, summary.steps
    msg.termination_reason = summary.termination_reason
    msg.rms_lateral_error, msg.distance = summary.rms_lateral_error, summary.distance
    return msg


def road_msg(sim, spacing: float, t: float) -> Road:
    """The whole road, sampled about every `spacing` metres along the centreline."""
    track, cfg = sim.track, sim.config
    centre = track.polyline(spacing)  # rows x, y, heading; n samples from s = 0 to length
    left, right = track.edges(cfg.road_half_width, spacing)
    s = np.linspace(0.0, track.length, len(centre))
    msg = Road()
    msg.header.stamp, msg.header.frame_id = stamp(t), FRAME
    msg.track, msg.closed, msg.length = cfg.track, bool(track.closed), float(track.length)
    msg.spacing = float(s[1] - s[0])
    msg.lane_width, msg.road_half_width = float(track.lane_width), float(cfg.road_half_width)
    msg.arc_length = s.tolist()
    msg.centre_x, msg.centre_y = centre[:, 0].tolist(), centre[:, 1].tolist()
    msg.left_x, msg.left_y = left[:, 0].tolist(), left[:, 1].tolist()
    msg.right_x, msg.right_y = right[:, 0].tolist(), right[:, 1].tolist()
    msg.curvature = [float(track.curvature_at(v)) for v in s]
    return msg


def command_msg(state: VehicleState, steering: float, acceleration: float) -> VehicleCommand:
    """The command answering `state`: same (trial, step) and header stamp (lockstep pairing)."""
    cmd = VehicleCommand(trial=state.trial, step=state.step)
    cmd.header = state.header
    cmd.steering_angle, cmd.acceleration = float(steering), float(acceleration)
    return cmd


def clock_msg(t: float) -> Clock:
    return Clock(clock=stamp(t))


def tracking_msg(obs, t: float) -> Tracking:
    """The gap to the lead of a traffic scenario's Observation (obs.tracking)."""
    tr = obs.tracking
    msg = Tracking(trial=obs.trial, step=obs.step, lead_id=tr.lead_id)
    msg.header.stamp, msg.header.frame_id = stamp(t), FRAME
    for f in dataclasses.fields(tr):
        if f.name != "lead_id":
            setattr(msg, f.name, float(getattr(tr, f.name)))
    return msg


def tracking_from_msg(msg: Tracking):
    """The inverse of tracking_msg: a TrackingObservation (floats bit for bit)."""
    return TrackingObservation(**{f.name: getattr(msg, f.name)
                                  for f in dataclasses.fields(TrackingObservation)})  # fmt: skip


def traffic_msg(sim, t: float) -> Traffic:
    """Every vehicle of the simulator's scenario: entry 0 the controlled vehicle, then the
    lead, then the IDM traffic (ids 0, 1, 2, ...)."""
    obs, w, sc = sim.observation, sim.traffic, sim.scenario
    poses = w.poses()
    n = w.n + 1
    msg = Traffic(trial=obs.trial, step=obs.step)
    msg.header.stamp, msg.header.frame_id = stamp(t), FRAME
    msg.id = list(range(n))
    msg.role = [Traffic.ROLE_EGO, Traffic.ROLE_LEAD] + [Traffic.ROLE_IDM] * (n - 2)
    msg.lane = [int(sc.ego_lane)] + [int(v) for v in w.lane]
    msg.x = [float(obs.x), *poses[:, 0].tolist()]
    msg.y = [float(obs.y), *poses[:, 1].tolist()]
    msg.heading = [float(obs.heading), *poses[:, 2].tolist()]
    msg.speed = [float(obs.speed), *w.v.tolist()]
    msg.acceleration = [float(obs.acceleration), *w.acc.tolist()]
    msg.arc_length = [float(obs.arc_length), *w.s.tolist()]
    msg.length = [float(sc.length)] * n
    msg.width = [float(sc.width)] * n
    return msg


def observation_from_msgs(
    state: VehicleState, lane: LaneGeometry, tracking: Tracking | None = None
):
    """Rebuild the core's Observation from the two messages of one step (the inverse of
    state_msg + lane_msg; + tracking_msg in a traffic scenario), so controllers run the same
    code through ROS as headless."""
    values = {}
    for f in dataclasses.fields(Observation):
        if f.name == "tracking":
            values["tracking"] = None if tracking is None else tracking_from_msg(tracking)
        elif f.name == "time":
            values["time"] = state.trial_time
        elif f.name in ("preview_distance", "preview_curvature"):
            values[f.name] = tuple(float(v) for v in getattr(lane, f.name))
        elif hasattr(state, f.name) and f.name not in ("header",):
            values[f.name] = getattr(state, f.name)
        else:
            values[f.name] = getattr(lane, f.name)
    return Observation(**values)
