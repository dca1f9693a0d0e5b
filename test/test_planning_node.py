"""planner_node over real DDS: composed with the simulator and the controller in one executor
(in-process nodes sharing one learner), stats published, bad transitions rejected, and the
planner can be destroyed mid-run without stopping or corrupting the controller."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("rclpy")

from rclpy.parameter import Parameter

from ibrl_controller.controller import ControllerConfig, ControllerCore
from ros_harness import Collector, ros_env

pytestmark = pytest.mark.ros  # starts real rclpy nodes

LANE = ("lateral_offset", "heading_error", "curvature", "preview_curvature_2")


def _learner():  # the lane state: the node's default `features` and DBN structure
    return ControllerCore(ControllerConfig(seed=0, features=LANE)).learner


def test_help_answers_and_standalone_refuses_without_checkpoint():
    cmd = [sys.executable, "-m", "ibrl_controller.planner_node"]
    out = subprocess.run([*cmd, "--help"], env=ros_env(), capture_output=True, text=True,
                         timeout=60)  # fmt: skip
    assert out.returncode == 0 and "usage: planner_node" in out.stdout
    out = subprocess.run(cmd, env=ros_env(), capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "load_checkpoint" in out.stderr


def test_composed_planner_updates_the_shared_learner(make_node, executor, spin_until):
    from highway_sim.sim_node import HighwaySimNode
    from ibrl_controller.controller_node import IBRLControllerNode
    from ibrl_controller.planner_node import make_planner_node
    from ibrl_msgs.msg import PlannerStats, VehicleCommand

    learner = _learner()
    make_node(HighwaySimNode, parameter_overrides=[
        Parameter("max_trial_time", value=3.0), Parameter("track", value="oval"),
        Parameter("speed", value=25.0)])  # fmt: skip
    make_node(IBRLControllerNode, learner=learner,
              parameter_overrides=[Parameter("features", value=list(LANE))])  # fmt: skip
    planner_node = make_node(make_planner_node, learner, parameter_overrides=[
        Parameter("strategy", value="prioritized_sweeping"),
        Parameter("budget_updates", value=3), Parameter("stats_period", value=5)])  # fmt: skip
    probe = make_node("probe")
    stats, commands = Collector(), Collector()
    probe.create_subscription(PlannerStats, "/ibrl/planner/stats", stats, 100)
    probe.create_subscription(VehicleCommand, "/vehicle/command", commands, 100)

    assert spin_until(lambda: len(stats) >= 6 and stats.last.updates > 0, timeout=30)
    last = stats.last
    assert last.strategy == "prioritized_sweeping" and last.transitions >= 25
    assert last.rejected == 0 and 0.0 < last.budget_used <= 1.0
    assert np.isfinite(last.model_error) and last.model_error > 0
    planner = planner_node.planner
    assert planner.learner is learner and planner.stats.updates > 0
    assert planner.model.transitions == planner.stats.transitions
    learner.q.check_consistency()

    # stop the planner mid-run: the controller keeps answering, the memory stays consistent
    executor.remove_node(planner_node)
    planner_node.destroy_node()
    n_cmd, t0, updates = len(commands), learner.t, planner.stats.updates
    assert spin_until(lambda: len(commands) >= n_cmd + 30, timeout=30)
    assert learner.t > t0 and planner.stats.updates == updates and planner.closed
    learner.q.check_consistency()


def test_bad_transitions_are_rejected_and_counted(make_node, spin_until):
    from ibrl_controller.planner_node import make_planner_node
    from ibrl_msgs.msg import PlannerStats, Transition

    learner = _learner()
    node = make_node(make_planner_node, learner,
                     parameter_overrides=[Parameter("stats_period", value=1)])  # fmt: skip
    probe = make_node("probe")
    stats = Collector()
    probe.create_subscription(PlannerStats, "/ibrl/planner/stats", stats, 100)
    pub = probe.create_publisher(Transition, "/ibrl/transition", 100)
    good = dict(state=[0.1, 0.0, 0.0, 0.0], action=[0.01], next_state=[0.1, 0.001, 0.0, 0.0])
    msgs = [
        Transition(reward=-0.01, **good),
        Transition(reward=-0.01, **{**good, "state": [0.1, 0.0]}),  # wrong size
        Transition(reward=float("nan"), **good),  # non-finite
        Transition(reward=-0.01, **{**good, "action": [0.01, 0.5]}),  # wrong action size
    ]
    assert spin_until(lambda: probe.count_subscribers("/ibrl/transition") > 0, timeout=10)
    for m in msgs:
        pub.publish(m)
    assert spin_until(lambda: len(stats) >= 4, timeout=10)
    assert stats.last.transitions == 1 and stats.last.rejected == 3
    assert node.planner.model.transitions == 1
    learner.q.check_consistency()
