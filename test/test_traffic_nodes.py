"""Traffic over real DDS (docs/traffic.md): highway_sim_node with a scenario publishes
/sim/tracking and /sim/traffic; what arrives equals a headless run bit for bit, the gap and
relative speed equal those of the published poses; the PD tracking node and the IBRL node
(learned acceleration, hand-coded steering) drive it; non-finite gap data is rejected before
the learner; a bag records the traffic and its Rerun recording draws every vehicle."""

from __future__ import annotations

import math
import signal
import sys

import numpy as np
import pytest
import yaml

from highway_sim.ros import STATE_QOS
from highway_sim.ros_convert import observation_from_msgs
from highway_sim.sim_node import HighwaySimNode
from highway_sim.simulator import SimConfig, Simulator
from highway_sim.step_sync import StepSynchronizer
from highway_sim.traffic.baseline import TrackingPDController
from highway_sim.traffic.scenario import load_scenario, resolve_scenario_path
from ros_harness import ros_process

pytestmark = pytest.mark.ros

PD = TrackingPDController()


@pytest.fixture
def scenario(tmp_path) -> str:
    """oval_traffic with 3 s trials (a curve, two lanes, IDM traffic, a sinusoidal lead)."""
    data = yaml.safe_load(resolve_scenario_path("oval_traffic").read_text())
    data["max_trial_time"] = 3.0
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def sim_params(scenario: str, **overrides):
    from rclpy.parameter import Parameter

    values = {"scenario": scenario, "seed": 3, "resend_period": 0.2, **overrides}
    return [Parameter(name, value=value) for name, value in values.items()]


class TrafficListener:
    """Pairs state + lane + tracking per step, keeps /sim/traffic, answers with PD."""

    def __init__(self, node, answer: bool = True):
        from ibrl_msgs.msg import (
            LaneGeometry,
            Tracking,
            Traffic,
            TrialResult,
            VehicleCommand,
            VehicleState,
        )

        self.answer = answer
        self.sync = StepSynchronizer(require_reward=False, require_tracking=True)
        self.observations, self.traffic, self.results = [], {}, []
        self.last = None
        self.pub = node.create_publisher(VehicleCommand, "/vehicle/command", STATE_QOS)
        node.create_subscription(VehicleState, "/vehicle/state", self._state, STATE_QOS)
        node.create_subscription(
            LaneGeometry,
            "/lane/geometry",
            lambda m: self._done(self.sync.add("lane", m)),
            STATE_QOS,
        )
        node.create_subscription(
            Tracking, "/sim/tracking", lambda m: self._done(self.sync.add("tracking", m)), STATE_QOS
        )
        node.create_subscription(
            Traffic,
            "/sim/traffic",
            lambda m: self.traffic.setdefault((m.trial, m.step), m),
            STATE_QOS,
        )
        node.create_subscription(TrialResult, "/sim/trial_result", self.results.append, STATE_QOS)
        self._cmd = VehicleCommand  # fmt: skip

    def _state(self, msg) -> None:
        if self.sync.is_repeat(msg):
            if self.last is not None:
                self.pub.publish(self.last)
            return
        self._done(self.sync.add("state", msg))

    def _done(self, parts) -> None:
        if parts is None:
            return
        obs = observation_from_msgs(parts.state, parts.lane, parts.tracking)
        self.observations.append(obs)
        if self.answer:
            steering, acc = PD.command(obs)
            cmd = self._cmd(trial=obs.trial, step=obs.step)
            cmd.steering_angle, cmd.acceleration = float(steering), float(acc)
            self.last = cmd
            self.pub.publish(cmd)


def headless(scenario: str, trials: int):
    sim = Simulator(SimConfig(scenario=scenario, seed=3))
    out = []
    for _ in range(trials):
        obs = sim.reset()
        out.append(obs)
        while True:
            res = sim.step(*PD.command(obs))
            obs = res.observation
            out.append(obs)
            if res.terminal:
                break
    return out, sim


def test_tracking_and_traffic_topics_equal_a_headless_run(make_node, spin_until, scenario):
    listener = TrafficListener(make_node("traffic_listener"))
    sim = make_node(HighwaySimNode, parameter_overrides=sim_params(scenario, max_trials=2))
    assert sim.sim.config.track == "oval" and sim.pub_traffic is not None

    def done() -> bool:
        return (
            len(listener.results) == 2
            and len(listener.observations) >= 62
            and len(listener.traffic) >= 62
        )

    assert spin_until(done, 20.0), (len(listener.results), len(listener.observations))
    expected, core = headless(scenario, 2)
    assert listener.observations == expected  # every float identical, tracking included
    assert all(o.tracking is not None for o in listener.observations)

    track, length = core.track, load_scenario(scenario).length
    for obs in listener.observations:
        msg = listener.traffic[(obs.trial, obs.step)]
        assert list(msg.role[:2]) == ["ego", "lead"] and set(msg.role[2:]) == {"idm"}
        assert (msg.x[0], msg.y[0], msg.speed[0]) == (obs.x, obs.y, obs.speed)
        # the gap from the poses: both vehicles projected onto the track
        ego_s = track.project(msg.x[0], msg.y[0], s_hint=msg.arc_length[0]).s
        lead_s = track.project(msg.x[1], msg.y[1], s_hint=msg.arc_length[1]).s
        gap = math.remainder(lead_s - ego_s, track.length) - length
        assert obs.tracking.gap == pytest.approx(gap, abs=1e-6)
        assert obs.tracking.relative_speed == msg.speed[1] - msg.speed[0]


def test_pd_tracking_node_drives_a_scenario_without_collision(make_node, spin_until, scenario):
    from highway_sim.traffic.tracking_node import TrackingControllerNode
    from ibrl_msgs.msg import TrialResult

    results = []
    make_node("result_listener").create_subscription(TrialResult, "/sim/trial_result",
                                                     results.append, STATE_QOS)  # fmt: skip
    make_node(TrackingControllerNode)
    sim = make_node(HighwaySimNode, parameter_overrides=sim_params("braking", max_trials=1))
    assert spin_until(lambda: len(results) == 1, 30.0), sim.observation.step
    assert results[0].termination_reason == "timeout" and results[0].duration == pytest.approx(60)
    assert sim.sim.tracking_stats.min_gap > 2.0


def test_ibrl_node_learns_acceleration_and_rejects_non_finite_gaps(make_node, spin_until, scenario):
    from rclpy.parameter import Parameter

    from ibrl_controller.controller_node import IBRLControllerNode
    from ibrl_msgs.msg import Tracking, TrialResult

    params = {"features": ["gap_error", "relative_speed"], "steering": "handcoded",
              "throttle": "learned", "acceleration_range": 6.0}  # fmt: skip
    ctrl = make_node(
        IBRLControllerNode, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()]
    )
    assert ctrl.core.learner.action_dim == 1 and ctrl.tracking
    results = []
    make_node("results").create_subscription(TrialResult, "/sim/trial_result", results.append,
                                             STATE_QOS)  # fmt: skip
    make_node(HighwaySimNode, parameter_overrides=sim_params(scenario, max_trials=1))
    assert spin_until(lambda: len(results) == 1 and ctrl.trials_seen == 1, 20.0)
    spin_until(lambda: False, 0.2)  # nothing else is on its way (the simulator is idle)
    assert ctrl.core.learner.t >= 30 and ctrl.rejected == 0
    # a non-finite gap is refused by name; the learner never sees it
    t_before, count_before = ctrl.core.learner.t, ctrl.core.learner.q.count
    bad = make_node("bad_gaps").create_publisher(Tracking, "/sim/tracking", STATE_QOS)
    assert spin_until(lambda: bad.get_subscription_count() > 0, 5.0)
    bad.publish(Tracking(trial=9, step=3, gap=float("nan")))
    assert spin_until(lambda: ctrl.rejected == 1, 5.0)
    assert (ctrl.core.learner.t, ctrl.core.learner.q.count) == (t_before, count_before)


def test_core_refuses_non_finite_gap_features():
    from ibrl_controller.controller import ControllerConfig, ControllerCore

    core = ControllerCore(ControllerConfig(features=("gap_error", "relative_speed"),
                                           steering="handcoded", throttle="learned"))  # fmt: skip
    sim = Simulator(SimConfig(scenario="steady"))
    obs = sim.reset()
    core.begin_trial()
    core.step(obs)
    t = core.learner.t
    from dataclasses import replace

    bad = replace(obs, tracking=replace(obs.tracking, gap_error=float("inf")))
    with pytest.raises(ValueError, match="non-finite state features"):
        core.step(bad, -0.1)
    with pytest.raises(ValueError, match="needs a lead vehicle"):
        core.step(replace(obs, tracking=None), -0.1)
    assert core.learner.t == t


@pytest.mark.usefixtures("rerun_home")
@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_bag_records_traffic_and_rerun_draws_every_vehicle(
    make_node, spin_until, scenario, tmp_path
):
    from ibrl_controller.viz import drive
    from ibrl_controller.viz.convert import convert_bag
    from ibrl_controller.viz.rrdread import read_rrd

    bag = tmp_path / "bag"
    argv = [sys.executable, "-m", "ibrl_controller.bag.recorder_node", "--ros-args",
            "-p", f"bag_name:={bag}", "-p", "discovery_period_s:=0.1"]  # fmt: skip
    listener = TrafficListener(make_node("traffic_listener"), answer=False)
    with ros_process(argv) as proc:
        sim = make_node(HighwaySimNode, parameter_overrides=sim_params(scenario, max_trials=1))
        subscribed = lambda: sim.pub_traffic.get_subscription_count() >= 2  # noqa: E731
        assert spin_until(subscribed, 20.0), "the recorder did not subscribe to /sim/traffic"
        spin_until(lambda: False, 0.3)
        listener.answer = True
        listener.pub.publish(_command(listener, sim.observation))
        assert spin_until(lambda: len(listener.results) == 1, 20.0)
        spin_until(lambda: False, 0.5)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=15) == 0
    report = convert_bag(bag, tmp_path / "run.rrd")
    assert report.counts["/sim/traffic"] == report.counts["/sim/tracking"] >= 31
    rrd = read_rrd(tmp_path / "run.rrd")
    traffic = rrd[drive.TRAFFIC]
    strips = traffic.columns["LineStrips2D:strips"]
    n_vehicles = 2 + len(load_scenario(scenario).vehicles)
    assert traffic.rows >= 31 and all(len(s) == n_vehicles for s in strips)
    # the controlled vehicle's outline is centred on its published pose
    first = listener.traffic[(0, 0)]
    box = np.asarray(strips[0][0])
    assert box.shape == (5, 2)
    assert box[:4].mean(axis=0) == pytest.approx([first.x[0], first.y[0]], abs=1e-3)  # float32
    assert "plots/tracking/gap" in rrd and rrd["plots/tracking/gap"].rows == traffic.rows


def _command(listener, obs):
    steering, acc = PD.command(obs)
    cmd = listener._cmd(trial=obs.trial, step=obs.step)
    cmd.steering_angle, cmd.acceleration = float(steering), float(acc)
    listener.last = cmd
    return cmd


@pytest.mark.usefixtures("rerun_home")
def test_live_view_draws_every_vehicle(make_node, spin_until, scenario, tmp_path):
    """`ibrl run --rerun`'s feed: each /sim/traffic message draws every vehicle live."""
    from ibrl_controller.viz import drive
    from ibrl_controller.viz.live import LiveViz
    from ibrl_controller.viz.ros_feed import LiveFeed
    from ibrl_controller.viz.rrdread import read_rrd

    listener = TrafficListener(make_node("traffic_listener"))
    with LiveViz(mode="save", path=tmp_path / "live.rrd") as viz:
        feed = LiveFeed(make_node("live_feed"), viz)
        sim = make_node(HighwaySimNode, parameter_overrides=sim_params(scenario, max_trials=1))
        assert spin_until(lambda: len(listener.results) == 1 and len(listener.traffic) >= 31, 20)
        spin_until(lambda: False, 0.3)
        assert feed.steps >= 1
    traffic = read_rrd(tmp_path / "live.rrd")[drive.TRAFFIC]
    strips = traffic.columns["LineStrips2D:strips"]
    assert traffic.rows == len(listener.traffic) == sim.observation.step + 1
    assert all(len(s) == 2 + len(load_scenario(scenario).vehicles) for s in strips)
