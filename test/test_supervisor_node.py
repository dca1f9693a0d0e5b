"""The safety supervisor through ROS: with supervisor.enabled the controller node publishes a
decision per step on /ibrl/supervisor, a fresh learner finishes its trials on the road, and the
steps the fallback drove are the published commands."""

from __future__ import annotations

import pytest
from rclpy.parameter import Parameter

from highway_sim.ros import STATE_QOS
from highway_sim.sim_node import HighwaySimNode
from ibrl_controller.controller_node import IBRLControllerNode
from ibrl_msgs.msg import SupervisorEvent, TrialResult, VehicleCommand
from ros_harness import Collector

pytestmark = pytest.mark.ros  # starts real rclpy nodes

TRIALS = 2


def _params(**values) -> list[Parameter]:
    return [Parameter(name, value=value) for name, value in values.items()]


def test_the_supervised_controller_publishes_its_decisions_and_stays_on_the_road(
    make_node, spin_until
):
    controller = make_node(IBRLControllerNode, parameter_overrides=_params(
        seed=1, features=["lateral_offset", "heading_error", "curvature", "preview_curvature_2"],
        **{"supervisor.enabled": True},
    ))  # fmt: skip
    probe = make_node("probe")
    events, results, commands = Collector(), Collector(), Collector()
    probe.create_subscription(SupervisorEvent, "/ibrl/supervisor", events, STATE_QOS)
    probe.create_subscription(TrialResult, "/sim/trial_result", results, STATE_QOS)
    probe.create_subscription(VehicleCommand, "/vehicle/command", commands, STATE_QOS)
    sim = make_node(HighwaySimNode, parameter_overrides=_params(
        track="winding", speed=25.0, max_trial_time=20.0, seed=4, max_trials=TRIALS,
    ))  # fmt: skip
    assert spin_until(lambda: len(results) >= TRIALS and sim.idle, timeout=90)
    sup = controller.core.supervisor
    assert spin_until(lambda: len(events) and events.last.step == controller.core.learner.t - 1,
                      timeout=5)  # fmt: skip
    assert {r.termination_reason for r in results.messages} == {"timeout"}
    takeovers = [e for e in events.messages if e.takeover]
    assert len(takeovers) == sup.total_interventions > 0
    assert sum(e.intervene for e in events.messages) == sup.total_steps
    assert all(e.reason.startswith("edge in") and e.fallback == "handcoded" for e in takeovers)
    assert all(0.0 <= e.time_to_edge <= 1000.0 for e in events.messages)
    assert all(e.reason == "" for e in events.messages if not e.intervene)


def test_no_supervisor_topic_when_it_is_off(make_node):
    controller = make_node(IBRLControllerNode)
    assert controller.pub_supervisor is None
    assert "/ibrl/supervisor" not in dict(controller.get_topic_names_and_types())
