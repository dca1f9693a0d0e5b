"""Live Rerun view of a running stack: a ROS adapter that feeds LiveViz from the topics.

It subscribes on a node of the caller's (the `ibrl run` monitor), so the viewer is just one
more subscriber on the graph: it never slows the control loop, and it shows exactly what
crossed DDS. Steps are logged once their state, lane geometry and reward are all in. In a
traffic scenario (docs/traffic.md) every /sim/traffic message draws every vehicle at once.
"""

from __future__ import annotations

import numpy as np

from highway_sim.ros import LATCHED_QOS, STATE_QOS
from highway_sim.step_sync import StepSynchronizer
from ibrl_controller.viz import drive
from ibrl_controller.viz.live import LiveViz
from ibrl_msgs.msg import (
    LaneGeometry,
    LearnerStats,
    PlannerStats,
    Reward,
    Road,
    SupervisorEvent,
    Traffic,
    TrialResult,
    VehicleState,
)


def _t(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


class LiveFeed:
    """Subscriptions on `node` that log the drive, trials and statistics to `viz`."""

    def __init__(self, node, viz: LiveViz):
        self.viz = viz
        self.sync = StepSynchronizer()
        self.steps = 0
        sub = node.create_subscription
        sub(Road, "/sim/road", self._on_road, LATCHED_QOS)
        sub(VehicleState, "/vehicle/state", lambda m: self._part("state", m), STATE_QOS)
        sub(LaneGeometry, "/lane/geometry", lambda m: self._part("lane", m), STATE_QOS)
        sub(Reward, "/sim/reward", lambda m: self._part("reward", m), STATE_QOS)
        sub(TrialResult, "/sim/trial_result", self._on_trial, STATE_QOS)
        sub(LearnerStats, "/ibrl/stats", self._on_learner, STATE_QOS)
        sub(PlannerStats, "/ibrl/planner/stats", self._on_planner, STATE_QOS)
        sub(Traffic, "/sim/traffic", self._on_traffic, STATE_QOS)
        sub(SupervisorEvent, "/ibrl/supervisor", self._on_supervisor, STATE_QOS)

    def _on_road(self, msg: Road) -> None:
        xy = lambda xs, ys: np.column_stack([np.asarray(xs), np.asarray(ys)])  # noqa: E731
        self.viz.log_road(xy(msg.centre_x, msg.centre_y), xy(msg.left_x, msg.left_y),
                          xy(msg.right_x, msg.right_y), sim_time=_t(msg.header),
                          closed=msg.closed)  # fmt: skip

    def _part(self, kind: str, msg) -> None:
        parts = self.sync.add(kind, msg)
        if parts is None:
            return
        s, lane = parts.state, parts.lane
        self.viz.log_step(
            _t(s.header), s.trial, s.step, x=s.x, y=s.y, heading=s.heading, speed=s.speed,
            lateral_offset=lane.lateral_offset, heading_error=lane.heading_error,
            steering=s.steering_angle,
            reward=parts.reward.reward if parts.reward is not None else None,
            target_speed=lane.target_speed,
        )  # fmt: skip
        self.steps += 1

    def _on_traffic(self, msg: Traffic) -> None:
        """Every vehicle's outline (one row: a few vehicles, at most once per step)."""
        cols = {"sim_time": [_t(msg.header)], "trial": [msg.trial], "role": [list(msg.role)]}
        for k in ("x", "y", "heading", "length", "width"):
            cols[k] = [np.asarray(getattr(msg, k), dtype=np.float64)]
        drive.send_traffic(self.viz.rec, cols)

    def _on_supervisor(self, msg: SupervisorEvent) -> None:
        self.viz.log_supervisor(_t(msg.header), msg.trial, intervene=msg.intervene,
                                takeover=msg.takeover, time_to_edge=msg.time_to_edge,
                                reason=msg.reason,
                                trial_interventions=msg.trial_interventions)  # fmt: skip

    def _on_trial(self, msg: TrialResult) -> None:
        self.viz.log_trial(msg.trial, _t(msg.header), msg.total_reward, msg.termination_reason,
                           steps=msg.steps, duration=msg.duration,
                           rms_lateral_error=msg.rms_lateral_error)  # fmt: skip

    def _on_learner(self, msg: LearnerStats) -> None:
        self.viz.log_learner(_t(msg.header), msg.trial, instances=msg.instance_count,
                             td_error=msg.td_error, epsilon=msg.epsilon,
                             step_time=msg.step_time, alpha=msg.alpha,
                             q_estimate=msg.q_estimate)  # fmt: skip

    def _on_planner(self, msg: PlannerStats) -> None:
        self.viz.log_planner(_t(msg.header), updates=msg.updates, queue_length=msg.queue_length,
                             model_error=msg.model_error,
                             budget_used=msg.budget_used)  # fmt: skip
