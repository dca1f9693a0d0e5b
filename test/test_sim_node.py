"""highway_sim_node in lockstep, in-process over real DDS: determinism against a headless run,
re-sends, the terminal ack, /clock, /sim/road, /sim/reset, and bad commands.

The nodes run in the test's executor (one process, real rclpy publishers and subscriptions);
test_sim_node_process.py runs the executables as separate processes."""

from __future__ import annotations

import itertools
import math

import pytest

from highway_sim.handcoded import HandcodedController
from highway_sim.ros import LATCHED_QOS, STATE_QOS
from highway_sim.ros_convert import observation_from_msgs
from highway_sim.sim_node import HighwaySimNode
from highway_sim.simulator import SimConfig, Simulator
from highway_sim.step_sync import StepSynchronizer
from highway_sim.track_library import TRACK_NAMES
from ros_harness import spin_for

pytestmark = pytest.mark.ros

DT = 0.1


def params(**overrides):
    from rclpy.parameter import Parameter

    values = {"max_trial_time": 2.0, "resend_period": 0.2, "seed": 3, **overrides}
    return [Parameter(name, value=value) for name, value in values.items()]


BASELINE = HandcodedController()


def wiggle(obs):
    """A deterministic command: the baseline plus a step-dependent wiggle (the same through
    ROS and headless, and it stays on the road)."""
    steering, acceleration = BASELINE.command(obs)
    return steering + 0.002 * math.sin(0.7 * obs.step + obs.trial), acceleration + 0.3 * math.cos(
        0.3 * obs.step
    )


class ScriptedController:
    """A test controller: pairs state + lane, answers each step with command(obs) (None:
    no answer), keeps everything it receives in arrival order."""

    def __init__(self, node, command=wiggle):
        from ibrl_msgs.msg import LaneGeometry, Reward, TrialResult, VehicleCommand, VehicleState

        self.node, self.command = node, command
        self.sync = StepSynchronizer(require_reward=False)
        self.observations, self.states, self.rewards, self.results = [], [], [], []
        self.events: list[tuple] = []  # (topic, trial, step) in arrival order
        self.last_command = None
        self.pub = node.create_publisher(VehicleCommand, "/vehicle/command", STATE_QOS)
        node.create_subscription(VehicleState, "/vehicle/state", self._on_state, STATE_QOS)
        node.create_subscription(LaneGeometry, "/lane/geometry", self._on_lane, STATE_QOS)
        node.create_subscription(Reward, "/sim/reward", self._on_reward, STATE_QOS)
        node.create_subscription(TrialResult, "/sim/trial_result", self._on_result, STATE_QOS)

    def send(self, trial: int, step: int, steering: float, acceleration: float) -> None:
        from ibrl_msgs.msg import VehicleCommand

        cmd = VehicleCommand(trial=trial, step=step)
        cmd.steering_angle, cmd.acceleration = float(steering), float(acceleration)
        self.last_command = cmd
        self.pub.publish(cmd)

    def _on_state(self, msg) -> None:
        self.states.append(msg)
        self.events.append(("state", msg.trial, msg.step))
        if self.sync.is_repeat(msg):
            if self.last_command is not None:
                self.pub.publish(self.last_command)
            return
        self._complete(self.sync.add("state", msg))

    def _on_lane(self, msg) -> None:
        self._complete(self.sync.add("lane", msg))

    def _on_reward(self, msg) -> None:
        self.rewards.append(msg)
        self.events.append(("reward", msg.trial, msg.step, msg.terminal))

    def _on_result(self, msg) -> None:
        self.results.append(msg)
        self.events.append(("result", msg.trial))

    def _complete(self, parts) -> None:
        if parts is None:
            return
        obs = observation_from_msgs(parts.state, parts.lane)
        self.observations.append(obs)
        command = self.command(obs) if self.command else None
        if command is not None:
            self.send(obs.trial, obs.step, *command)


def headless(config: SimConfig, command, trials: int):
    """Observations and rewards of `trials` trials run by the core alone."""
    sim = Simulator(config)
    observations, rewards = [], []
    for _ in range(trials):
        obs = sim.reset()
        observations.append(obs)
        while True:
            res = sim.step(*command(obs))
            obs = res.observation
            observations.append(obs)
            rewards.append((obs.trial, obs.step, res.reward, res.terminal))
            if res.terminal:
                break
    return observations, rewards


@pytest.fixture
def controller(make_node):
    """A scripted controller, created before the simulator so it hears the first state."""
    return ScriptedController(make_node("scripted_controller"))


def start_sim(make_node, spin_until, **overrides) -> HighwaySimNode:
    sim = make_node(HighwaySimNode, parameter_overrides=params(**overrides))
    assert spin_until(lambda: sim.pub_state.get_subscription_count() > 0, 10.0)
    return sim


# ---- determinism ---------------------------------------------------------------------------
def test_lockstep_states_equal_a_headless_run_bit_for_bit(make_node, spin_until, controller):
    config = SimConfig(track="winding", speed=30.0, max_trial_time=2.0, seed=3)
    expected, expected_rewards = headless(config, wiggle, trials=2)
    assert len(expected) == 2 * 21
    sim = start_sim(make_node, spin_until, max_trials=2, track="winding", speed=30.0)
    done = lambda: len(controller.results) == 2 and len(controller.observations) >= 42  # noqa: E731
    assert spin_until(done, 20.0), controller.events[-5:]
    assert controller.observations == expected  # dataclass equality: every float identical
    got_rewards = [(r.trial, r.step, r.reward, r.terminal) for r in controller.rewards]
    assert got_rewards == expected_rewards
    assert [r.termination_reason for r in controller.results] == ["timeout", "timeout"]
    assert sim.idle
    spin_for(sim.executor, 0.3)  # idle: nothing more is published, not even re-sends
    assert len(controller.observations) == 42


# ---- re-send of an unanswered state ---------------------------------------------------------
def test_an_unanswered_state_is_re_sent_and_one_answer_advances_once(
    make_node, spin_until, controller
):
    controller.command = None  # answer nothing
    sim = start_sim(make_node, spin_until, resend_period=0.15)
    assert spin_until(lambda: len(controller.states) >= 3, 5.0)
    assert {(s.trial, s.step) for s in controller.states} == {(0, 0)}
    assert len({(s.x, s.y, s.heading, s.header.stamp.nanosec) for s in controller.states}) == 1
    # a late joiner still gets the state that waits for its answer
    late = []
    other = make_node("late_subscriber")
    other.create_subscription(type(controller.states[0]), "/vehicle/state", late.append, STATE_QOS)
    assert spin_until(lambda: len(late) >= 1, 5.0)
    assert (late[0].trial, late[0].step) == (0, 0)
    # one answer (sent three times, and one for a step that does not exist) advances one step
    for _ in range(3):
        controller.send(0, 0, 0.0, 0.0)
    controller.send(0, 7, 0.0, 0.0)
    assert spin_until(lambda: sim.observation.step == 1, 5.0)
    spin_for(sim.executor, 0.3)
    assert sim.observation.step == 1 and sim.observation.trial == 0


# ---- the terminal ack --------------------------------------------------------------------
def test_trial_result_and_terminal_reward_come_before_the_next_trial_starts(
    make_node, spin_until, controller
):
    def hold_terminal(obs):
        return None if obs.step == 5 else (0.0, 0.0)  # 0.5 s trials: step 5 is terminal

    controller.command = hold_terminal
    sim = start_sim(make_node, spin_until, max_trial_time=0.5, resend_period=30.0)
    assert spin_until(lambda: len(controller.results) == 1, 10.0)
    spin_for(sim.executor, 0.4)  # the terminal state stays unanswered: no new trial
    assert all(e[1] == 0 for e in controller.events), controller.events
    assert controller.events[-3:] == [("state", 0, 5), ("reward", 0, 5, True), ("result", 0)]
    assert controller.rewards[-1].truncated  # a timeout: the learner bootstraps
    controller.send(0, 5, 0.0, 0.0)  # the ack
    assert spin_until(lambda: ("state", 1, 0) in controller.events, 5.0)
    first_of_trial_1 = controller.events.index(("state", 1, 0))
    assert controller.events.index(("result", 0)) < first_of_trial_1
    assert controller.events.index(("reward", 0, 5, True)) < first_of_trial_1
    assert not any(e[0] == "reward" and e[1] == 1 and e[2] == 0 for e in controller.events)


# ---- /clock and /sim/road ------------------------------------------------------------------
def test_clock_advances_by_dt_per_step_and_stamps_follow_it(make_node, spin_until, controller):
    from rosgraph_msgs.msg import Clock

    clocks = []
    make_node("clock_listener").create_subscription(Clock, "/clock", clocks.append, STATE_QOS)
    sim = start_sim(make_node, spin_until, max_trials=2, max_trial_time=1.0)
    assert spin_until(lambda: len(controller.results) == 2, 10.0)
    spin_for(sim.executor, 0.3)  # the last /clock may be handled after the last result
    ns = sorted({c.clock.sec * 10**9 + c.clock.nanosec for c in clocks})
    steps = {(s.trial, s.step) for s in controller.states}
    assert len(ns) == len(steps) == 22  # two trials of 10 steps + their first states
    # one tick per step and one per trial boundary: every state has its own stamp
    assert all(abs(b - a - round(DT * 1e9)) <= 1 for a, b in itertools.pairwise(ns))
    stamps = [s.header.stamp.sec * 10**9 + s.header.stamp.nanosec for s in controller.states]
    assert stamps == sorted(stamps) and set(stamps) == set(ns)


def test_the_road_is_latched_for_a_late_subscriber(make_node, spin_until, executor):
    from ibrl_msgs.msg import Road

    sim = make_node(HighwaySimNode, parameter_overrides=params(track="figure_eight"))
    spin_for(executor, 0.3)  # published at start, long before anyone listens
    roads = []
    make_node("late_viewer").create_subscription(Road, "/sim/road", roads.append, LATCHED_QOS)
    assert spin_until(lambda: len(roads) == 1, 5.0)
    road = roads[0]
    assert road.track == "figure_eight" and road.closed
    assert road.length == pytest.approx(sim.sim.track.length)
    assert len(road.centre_x) == len(road.left_x) == len(road.curvature) == len(road.arc_length)
    assert road.spacing == pytest.approx(2.0, rel=0.01)
    assert road.road_half_width == sim.sim.config.road_half_width


# ---- /sim/reset ------------------------------------------------------------------------
def call_reset(node, spin_until, **fields):
    from ibrl_msgs.srv import ResetTrial

    client = getattr(node, "_reset_client", None) or node.create_client(ResetTrial, "/sim/reset")
    node._reset_client = client
    assert spin_until(client.service_is_ready, 5.0)
    request = ResetTrial.Request(seed=-1)
    for name, value in fields.items():
        setattr(request, name, value)
    future = client.call_async(request)
    assert spin_until(future.done, 5.0)
    return future.result()


def test_reset_with_valid_names_starts_the_requested_trial(make_node, spin_until, controller):
    from ibrl_msgs.msg import Road

    roads = []
    client = make_node("reset_client")
    client.create_subscription(Road, "/sim/road", roads.append, LATCHED_QOS)
    sim = start_sim(make_node, spin_until, max_trial_time=20.0)
    assert spin_until(lambda: len(controller.observations) >= 5 and roads, 5.0)
    answer = call_reset(client, spin_until, track="winding", speed=18.0, dynamics="complex", seed=7)
    assert answer.success, answer.message
    assert answer.trial == 1 and "winding" in answer.message
    assert spin_until(lambda: any(o.trial == 1 for o in controller.observations), 5.0)
    assert spin_until(lambda: len(roads) == 2, 5.0)
    assert roads[-1].track == "winding"
    # the interrupted trial is reported with reason 'reset'
    assert spin_until(lambda: len(controller.results) == 1, 5.0)
    assert controller.results[0].termination_reason == "reset" and controller.results[0].trial == 0
    # the new trial is the one a headless reset with the same arguments gives
    first = next(o for o in controller.observations if o.trial == 1)
    ref = Simulator(SimConfig(max_trial_time=20.0, seed=3))
    ref.reset()
    assert first == ref.reset(track="winding", speed=18.0, dynamics="complex", seed=7)
    # empty fields keep the current settings
    answer = call_reset(client, spin_until)
    assert answer.success and answer.trial == 2
    assert spin_until(lambda: any(o.trial == 2 for o in controller.observations), 5.0)
    last = controller.observations[-1]
    assert (last.track, last.target_speed, last.dynamics) == ("winding", 18.0, "complex")
    assert sim.sim.config.track == "winding"


@pytest.mark.parametrize(
    ("fields", "expected"),
    [
        ({"track": "moon_base"}, ["moon_base", *TRACK_NAMES]),
        ({"dynamics": "hover"}, ["hover", "simple", "complex"]),
        ({"track": "oval", "dynamics": "bogus"}, ["bogus", "simple", "complex"]),
        ({"speed": -3.0}, ["speed"]),
        ({"speed": float("nan")}, ["speed"]),
        ({"track": "/no/such/track.yaml"}, ["/no/such/track.yaml"]),
    ],
)
def test_reset_with_invalid_fields_is_refused_and_changes_nothing(
    make_node, spin_until, controller, fields, expected
):
    client = make_node("reset_client")
    sim = start_sim(make_node, spin_until, max_trial_time=20.0)
    assert spin_until(lambda: len(controller.observations) >= 3, 5.0)
    controller.command = None  # hold the simulator still while we compare
    spin_for(sim.executor, 0.2)
    before = (sim.observation, sim.sim.config, sim.sim.trial, len(controller.results))
    answer = call_reset(client, spin_until, **fields)
    assert not answer.success
    for word in expected:
        assert word in answer.message
    assert answer.trial == 0
    assert (sim.observation, sim.sim.config, sim.sim.trial, len(controller.results)) == before


# ---- bad commands ------------------------------------------------------------------------
@pytest.mark.parametrize(
    "command", [(math.nan, 0.0), (0.0, math.inf), (-math.inf, math.nan), (math.nan, 1.0)]
)
def test_a_non_finite_command_never_reaches_the_dynamics(
    make_node, spin_until, controller, command
):
    controller.command = None
    sim = start_sim(make_node, spin_until, resend_period=30.0)
    assert spin_until(lambda: len(controller.observations) == 1, 5.0)
    initial = sim.observation
    for _ in range(5):
        controller.send(0, 0, *command)
    spin_for(sim.executor, 0.3)
    assert sim.observation == initial and sim.sim.observation == initial
    assert len(controller.states) == 1  # nothing new was published
    # a valid answer afterwards gives exactly the headless step from the untouched state
    controller.send(0, 0, 0.01, 0.5)
    assert spin_until(lambda: len(controller.observations) == 2, 5.0)
    ref = Simulator(SimConfig(max_trial_time=2.0, seed=3))
    ref.reset()
    assert controller.observations[1] == ref.step(0.01, 0.5).observation


def test_an_out_of_range_command_is_clamped_to_the_limit_value(make_node, spin_until, controller):
    def beyond_limits(obs):  # far outside |steering| <= 0.15, -8 <= a <= 3
        return (5.0, -100.0) if obs.step % 2 else (-1e300, 1e300)

    def limits(obs):
        return (0.15, -8.0) if obs.step % 2 else (-0.15, 3.0)

    controller.command = beyond_limits
    config = SimConfig(track="straight", max_trial_time=1.0, seed=3)
    expected, _ = headless(config, limits, trials=1)
    start_sim(make_node, spin_until, max_trials=1, max_trial_time=1.0, track="straight")
    n = len(expected)
    assert spin_until(lambda: controller.results and len(controller.observations) >= n, 10.0)
    assert controller.observations == expected
    assert {o.steering_angle for o in expected[1:]} == {0.15, -0.15}  # the limits were applied
