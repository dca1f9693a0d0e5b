"""ibrl_controller_node over real rclpy and DDS, in the test's executor: lockstep through ROS
gives, bit for bit, the commands of a headless run; bad or inconsistent messages never reach
the learner; missing input gives the safe command and a warning; a checkpoint reloads with
identical predictions."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from rclpy.parameter import Parameter

from highway_sim import ros_convert
from highway_sim.ros import STATE_QOS
from highway_sim.schedule import TrialSchedule
from highway_sim.sim_node import HighwaySimNode
from highway_sim.simulator import SimConfig, Simulator
from ibrl_controller.controller import LANE_FEATURES, ControllerConfig, ControllerCore
from ibrl_controller.controller_node import IBRLControllerNode
from ibrl_controller.learner import IBRLLearner
from ibrl_controller.training import train
from ibrl_msgs.msg import (
    LaneGeometry,
    LearnerStats,
    Reward,
    TrialResult,
    VehicleCommand,
    VehicleState,
)
from ros_harness import Collector

pytestmark = pytest.mark.ros  # starts real rclpy nodes

# Two tracks in a seeded random order, trials short enough that some time out (truncated)
# and some leave the road (terminal): every branch of the trial loop runs.
TRACKS, SPEEDS, ORDER, SEED = ["oval", "winding"], [25.0, 30.0], "random", 3
TRIALS, TRIAL_TIME = 4, 1.5


def _params(**values) -> list[Parameter]:
    return [Parameter(name, value=value) for name, value in values.items()]


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("learner.gamma", 2.0),
        ("learner.gama", 0.9),  # a typo is refused, not silently ignored
        ("state_timeout", -1.0),
        ("stats_period", 0),
        ("mode", "fly"),
        ("steering_range", 0.0),
        ("features", ["lateral_offset", "altitude"]),
        ("load_checkpoint", "/nonexistent/learner.npz"),
    ],
)
def test_a_bad_parameter_is_refused_by_name(ros_context, name, value):
    with pytest.raises(ValueError, match=name.split(".")[-1] if name != "features" else value[1]):
        IBRLControllerNode(context=ros_context, parameter_overrides=_params(**{name: value}))


def _headless_commands(config: ControllerConfig) -> dict[tuple[int, int], tuple[float, float]]:
    """(trial, step) -> command of training.train on the same task, seed and schedule."""
    core = ControllerCore(config)
    commands = {}
    step = core.step

    def recording_step(obs, *args, **kwargs):
        commands[(obs.trial, obs.step)] = command = step(obs, *args, **kwargs)
        return command

    core.step = recording_step
    sim = Simulator(SimConfig(track=TRACKS[0], speed=SPEEDS[0], max_trial_time=TRIAL_TIME,
                              seed=SEED))  # fmt: skip
    train(sim, core, TrialSchedule.of(TRACKS, SPEEDS, ORDER, SEED), TRIALS)
    return commands, core


def test_lockstep_through_ros_is_the_headless_run_bit_for_bit(make_node, spin_until):
    config = ControllerConfig(seed=SEED)
    controller = make_node(IBRLControllerNode, parameter_overrides=_params(seed=SEED))
    probe = make_node("probe")
    commands, states, results = Collector(), Collector(), Collector()
    probe.create_subscription(VehicleCommand, "/vehicle/command", commands, STATE_QOS)
    probe.create_subscription(VehicleState, "/vehicle/state", states, STATE_QOS)
    probe.create_subscription(TrialResult, "/sim/trial_result", results, STATE_QOS)
    sim = make_node(HighwaySimNode, parameter_overrides=_params(
        track=TRACKS[0], speed=SPEEDS[0], max_trial_time=TRIAL_TIME, seed=SEED,
        max_trials=TRIALS, schedule_tracks=TRACKS, schedule_speeds=SPEEDS, schedule_order=ORDER,
    ))  # fmt: skip
    assert spin_until(lambda: len(results) >= TRIALS and sim.idle, timeout=60)
    spin_until(lambda: (commands.last.trial, commands.last.step) == max(
        (m.trial, m.step) for m in states.messages), timeout=5)  # fmt: skip

    expected, core = _headless_commands(config)
    first: dict[tuple[int, int], tuple[float, float]] = {}
    for m in commands.messages:
        first.setdefault((m.trial, m.step), (m.steering_angle, m.acceleration))
    assert set(first) == set(expected)
    mismatched = [k for k in sorted(expected) if first[k] != expected[k]]
    assert not mismatched, f"first differing (trial, step): {mismatched[:3]}"
    assert {r.termination_reason for r in results.messages} == {"off_road", "timeout"}
    # every state (re-sends included) is answered by a command of the same (trial, step)
    assert {(m.trial, m.step) for m in states.messages} == set(first)
    # the learner went through the same steps
    assert controller.core.learner.t == core.learner.t
    assert controller.core.learner.q.count == core.learner.q.count
    # every published command is finite and within the configured limits
    for m in commands.messages:
        assert math.isfinite(m.steering_angle) and math.isfinite(m.acceleration)
        assert abs(m.steering_angle) <= config.max_steering
        assert config.min_acceleration <= m.acceleration <= config.max_acceleration


# ---- feeding the node by hand --------------------------------------------------------------
class Feeder:
    """Publishes one simulator step's messages (made by ros_convert from a headless
    Simulator) and waits for the node's command."""

    def __init__(self, make_node, spin_until):
        self.node = make_node("feeder")
        self.spin_until = spin_until
        self.pub = {
            "state": self.node.create_publisher(VehicleState, "/vehicle/state", STATE_QOS),
            "lane": self.node.create_publisher(LaneGeometry, "/lane/geometry", STATE_QOS),
            "reward": self.node.create_publisher(Reward, "/sim/reward", STATE_QOS),
        }
        self.commands = Collector()
        self.node.create_subscription(VehicleCommand, "/vehicle/command", self.commands,
                                      STATE_QOS)  # fmt: skip
        self.sim = Simulator(SimConfig(max_trial_time=5.0, seed=1))

    def wait_connected(self, controller) -> None:
        assert self.spin_until(lambda: all(
            p.get_subscription_count() for p in self.pub.values())
            and controller.pub_command.get_subscription_count(), timeout=10)  # fmt: skip

    def messages(self, obs, reward=None):
        msgs = {"state": ros_convert.state_msg(obs, 0.0), "lane": ros_convert.lane_msg(obs, 0.0)}
        if reward is not None:
            msgs["reward"] = ros_convert.reward_msg(obs, reward, False, False, 0.0)
        return msgs

    def send(self, msgs: dict, expect_command: bool = True, timeout: float = 5.0):
        before = len(self.commands)
        for kind, msg in msgs.items():
            self.pub[kind].publish(msg)
        key = (msgs["state"].trial, msgs["state"].step)
        if not expect_command:
            self.spin_until(lambda: False, timeout=0.3)
            return [m for m in self.commands.messages[before:] if (m.trial, m.step) == key]
        assert self.spin_until(
            lambda: any((m.trial, m.step) == key for m in self.commands.messages[before:]),
            timeout=timeout,
        ), f"no command for {key}"
        return next(m for m in self.commands.messages[before:] if (m.trial, m.step) == key)

    def drive(self, n_steps: int) -> list:
        """n_steps of one trial, each answered by the node's command."""
        obs, reward, out = self.sim.reset(), None, []
        for _ in range(n_steps):
            cmd = self.send(self.messages(obs, reward))
            out.append((obs, reward, cmd))
            result = self.sim.step(cmd.steering_angle, cmd.acceleration)
            obs, reward = result.observation, result.reward
            if result.terminal:
                break
        return out, obs, reward


def _learner_snapshot(learner: IBRLLearner, probes: np.ndarray) -> tuple:
    return (learner.q.count, learner.t, learner.episode, learner.q.predict(probes).tobytes(),
            str(learner.rng.bit_generator.state))  # fmt: skip


def test_bad_and_inconsistent_messages_never_touch_the_learner(make_node, spin_until):
    # the full lane state, so that a short curvature preview is an inconsistent message too
    controller = make_node(IBRLControllerNode, parameter_overrides=_params(
        state_timeout=30.0, features=list(LANE_FEATURES)))  # fmt: skip
    feeder = Feeder(make_node, spin_until)
    feeder.wait_connected(controller)
    driven, obs, reward = feeder.drive(8)
    assert len(driven) == 8 and controller.core.learner.q.count > 0
    rng = np.random.default_rng(0)
    lo, hi = controller.core.features.nominal_ranges()
    probes = np.column_stack([rng.uniform(lo, hi, (50, len(lo))), rng.uniform(-0.03, 0.03, 50)])
    before = _learner_snapshot(controller.core.learner, probes)
    rejected = controller.rejected

    def bad(step: int, kind: str, change) -> dict:
        o = dataclasses.replace(obs, step=step)
        msgs = feeder.messages(o, reward)
        change(msgs[kind])
        return msgs

    nan, inf = float("nan"), float("inf")
    cases = {
        "non-finite state": bad(100, "state", lambda m: setattr(m, "x", nan)),
        "negative speed": bad(101, "state", lambda m: setattr(m, "speed", -1.0)),
        "non-finite preview": bad(102, "lane", lambda m: m.preview_curvature.__setitem__(0, inf)),
        "preview lengths differ": bad(103, "lane", lambda m: setattr(
            m, "preview_distance", list(m.preview_distance)[:2])),
        "non-finite lateral offset": bad(104, "lane", lambda m: setattr(m, "lateral_offset", nan)),
        "non-finite reward": bad(105, "reward", lambda m: setattr(m, "reward", nan)),
        "truncated, not terminal": bad(106, "reward", lambda m: setattr(m, "truncated", True)),
    }  # fmt: skip
    for name, msgs in cases.items():
        assert feeder.send(msgs, expect_command=False) == [], name
    assert controller.rejected == rejected + len(cases)
    # consistent messages, but fewer previews than the features read: the step is refused
    # and answered with the safe command
    few = dataclasses.replace(obs, step=107, preview_distance=(5.0, 10.0),
                              preview_curvature=obs.preview_curvature[:2])  # fmt: skip
    cmd = feeder.send(feeder.messages(few, reward))
    assert (cmd.steering_angle, cmd.acceleration) == (0.0, 0.0)
    assert controller.rejected == rejected + len(cases) + 1
    # a stale message (a step already answered) is ignored
    feeder.send(feeder.messages(driven[2][0]), expect_command=False)
    assert _learner_snapshot(controller.core.learner, probes) == before
    # and the node goes on learning from good input
    t = controller.core.learner.t
    feeder.send(feeder.messages(dataclasses.replace(obs, step=200), reward))
    assert controller.core.learner.t == t + 1


def test_missing_input_gives_the_safe_command_and_a_warning(make_node, spin_until):
    from rcl_interfaces.msg import Log

    controller = make_node(IBRLControllerNode, parameter_overrides=_params(state_timeout=0.3))
    feeder = Feeder(make_node, spin_until)
    logs = Collector()
    feeder.node.create_subscription(Log, "/rosout", logs, 100)
    feeder.wait_connected(controller)
    _, obs, reward = feeder.drive(3)
    # a state whose lane geometry never comes: after state_timeout, the safe command answers it
    state_only = {"state": feeder.messages(obs, reward)["state"]}
    key = (obs.trial, obs.step)
    feeder.send(state_only, expect_command=False)
    assert spin_until(lambda: any((m.trial, m.step) == key for m in feeder.commands.messages),
                      timeout=3)  # fmt: skip
    safe = [m for m in feeder.commands.messages if (m.trial, m.step) == key]
    assert all((m.steering_angle, m.acceleration) == (0.0, 0.0) for m in safe)
    assert spin_until(lambda: any(
        m.name == "ibrl_controller_node" and m.level == Log.WARN and "safe command" in m.msg
        for m in logs.messages), timeout=3)  # fmt: skip
    # no input at all: the safe command keeps coming
    n = controller.safe_commands
    assert spin_until(lambda: controller.safe_commands >= n + 2, timeout=3)


def test_first_state_after_a_long_idle_is_answered_by_the_learner(make_node, spin_until):
    """The watchdog's clock starts when there is something to answer: a node idle for longer
    than state_timeout answered a first state with the safe command when its lane geometry
    and reward came a moment later (a lockstep simulator takes that as the step's command:
    the demo's trial 0 then differed from the same run headless)."""
    controller = make_node(IBRLControllerNode, parameter_overrides=_params(state_timeout=0.3))
    feeder = Feeder(make_node, spin_until)
    feeder.wait_connected(controller)
    spin_until(lambda: False, timeout=0.8)  # idle: more than two state timeouts
    msgs = feeder.messages(feeder.sim.reset())  # a trial's first step: state, lane geometry
    feeder.pub["state"].publish(msgs["state"])
    spin_until(lambda: False, timeout=0.15)  # the watchdog ticks (0.1 s) while the lane is late
    feeder.pub["lane"].publish(msgs["lane"])
    key = (msgs["state"].trial, msgs["state"].step)
    assert spin_until(lambda: any((m.trial, m.step) == key for m in feeder.commands.messages),
                      timeout=5)  # fmt: skip
    assert controller.safe_commands == 0
    assert controller.core.learner.t == 1  # the learner's step answered it


def test_no_safe_command_while_waiting_for_nodes(make_node, spin_until):
    """wait_for_nodes holds every answer back, the watchdog's too: to a lockstep simulator a
    safe command is an answer (it drove whole trials unlearned before the recorder came)."""
    controller = make_node(IBRLControllerNode, parameter_overrides=_params(
        state_timeout=0.2, wait_for_nodes=["late_recorder"]))  # fmt: skip
    feeder = Feeder(make_node, spin_until)
    feeder.wait_connected(controller)
    first = feeder.messages(feeder.sim.reset())  # a trial's first step (no reward yet)
    feeder.send(first, expect_command=False)
    spin_until(lambda: False, timeout=1.0)  # five state timeouts
    assert feeder.commands.messages == [] and controller.safe_commands == 0
    late = make_node("late_recorder")  # the awaited node subscribes: answers start
    late.create_subscription(VehicleCommand, "/vehicle/command", lambda m: None, STATE_QOS)
    assert spin_until(lambda: controller.pub_command.get_subscription_count() >= 2, timeout=10)
    feeder.send(first)  # a lockstep re-send of the same state: answered now


def test_checkpoint_reload_gives_identical_commands(make_node, spin_until, tmp_path):
    # a learner trained headless, saved
    config = ControllerConfig(seed=5)
    core = ControllerCore(config)
    sim_config = SimConfig(max_trial_time=3.0, seed=5)
    train(Simulator(sim_config), core, TrialSchedule.of(["oval"], [25.0]), 3)
    path = tmp_path / "learner.npz"
    core.learner.save(path)
    observations = list(_trajectory(sim_config, 30))

    # evaluate mode: the node's greedy commands are the saved learner's act() commands
    node = make_node(IBRLControllerNode, parameter_overrides=_params(
        load_checkpoint=str(path), mode="evaluate"))  # fmt: skip
    assert node.core.learner.q.count == core.learner.q.count
    feeder = Feeder(make_node, spin_until)
    feeder.wait_connected(node)
    greedy = ControllerCore(dataclasses.replace(config, mode="evaluate"), core.learner)
    greedy.begin_trial()
    for obs in observations:
        cmd = feeder.send(feeder.messages(obs, reward=0.0 if obs.step else None))
        assert (cmd.steering_angle, cmd.acceleration) == greedy.step(obs)


def test_checkpoint_reload_resumes_learning_identically(make_node, spin_until, tmp_path):
    config = ControllerConfig(seed=6)
    core = ControllerCore(config)
    sim_config = SimConfig(max_trial_time=3.0, seed=6)
    sim = Simulator(sim_config)
    train(sim, core, TrialSchedule.of(["oval"], [25.0]), 2)
    path = tmp_path / "learner.npz"
    core.learner.save(path)
    node = make_node(IBRLControllerNode, parameter_overrides=_params(load_checkpoint=str(path)))
    feeder = Feeder(make_node, spin_until)
    feeder.sim = sim  # the next trial of the same simulator, for both
    feeder.wait_connected(node)
    driven, _, _ = feeder.drive(15)
    # the in-memory learner, continued on the same observations, commands the same
    core.begin_trial()
    for obs, reward, cmd in driven:
        assert (cmd.steering_angle, cmd.acceleration) == core.step(obs, reward or 0.0)
    assert node.core.learner.t == core.learner.t
    assert node.core.learner.q.count == core.learner.q.count


def _trajectory(config: SimConfig, n: int):
    """n observations of a hand-coded drive (varied, on the road)."""
    from highway_sim.handcoded import HandcodedController

    sim, hc = Simulator(config.replace(seed=99)), HandcodedController()
    obs = sim.reset()
    for _ in range(n):
        yield obs
        obs = sim.step(*hc.command(obs)).observation


def test_latencies_are_recorded(make_node, spin_until):
    controller = make_node(IBRLControllerNode)
    feeder = Feeder(make_node, spin_until)
    feeder.wait_connected(controller)
    feeder.drive(5)
    assert len(controller.latencies) == 5
    p = controller.latency_percentiles()
    assert 0 < p[50.0] <= p[99.0] < 5.0


def test_stats_follow_the_learner(make_node, spin_until):
    controller = make_node(IBRLControllerNode, parameter_overrides=_params(stats_period=2))
    feeder = Feeder(make_node, spin_until)
    stats = Collector()
    feeder.node.create_subscription(LearnerStats, "/ibrl/stats", stats, STATE_QOS)
    feeder.wait_connected(controller)
    feeder.drive(6)
    assert spin_until(lambda: len(stats) >= 3, timeout=3)
    last = stats.last
    assert last.step % 2 == 0 and last.mode == "learn"
    assert last.instance_count <= controller.core.learner.q.count
    assert last.instance_capacity == controller.config.learner.max_instances
