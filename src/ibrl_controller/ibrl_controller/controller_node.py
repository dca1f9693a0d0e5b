"""ibrl_controller_node: the IBRL controller as a ROS 2 node (a thin adapter).

Subscribes /vehicle/state, /lane/geometry, /sim/reward (and /sim/tracking when the features
read the gap to a lead vehicle, or steering is 'handcoded': docs/traffic.md); pairs them per
(trial, step);
runs ControllerCore.step (the learning step of Figure 1, or the greedy policy in evaluate
mode); publishes /vehicle/command, /ibrl/transition (for the planner) and /ibrl/stats.

Safety: a non-finite or inconsistent message is rejected before it reaches the learner; when
no step completes for `state_timeout` s (no state, or a state whose lane geometry or reward
never comes) the node publishes the safe command (straight, coast) with a warning, stamped
with the newest state's (trial, step), except while `wait_for_nodes` holds answers back; every
published command is finite and within the configured limits. A bad parameter (or an
unknown one, e.g. a typo in a parameter file) stops the node at start with a message naming
it (exit status 2). The learner is checkpointed every `checkpoint_period` trials and on
shutdown (SIGINT / SIGTERM; atomic writes).

Latency: the wall time from a state's reception (the middleware's stamp) to the publication
of its command is kept in a ring buffer (`latencies`, seconds) for bench/bench_stack.py.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np
from rclpy.node import Node

from highway_sim import msg_checks, ros_convert
from highway_sim.ros import (
    STATE_QOS,
    declare_dataclass,
    node_main,
    read_dataclass,
    refuse_unknown_parameters,
)
from highway_sim.step_sync import StepSynchronizer
from ibrl_controller.controller import ControllerConfig, ControllerCore, ControllerNodeOptions
from ibrl_controller.features import TRACKING_FEATURES
from ibrl_controller.learner import CheckpointError, IBRLLearner, LearnerConfig
from ibrl_controller.supervisor import SupervisorConfig
from ibrl_msgs.msg import (
    LaneGeometry,
    LearnerStats,
    Reward,
    SupervisorEvent,
    Tracking,
    Transition,
    VehicleCommand,
    VehicleState,
)

LATENCY_WINDOW = 10_000  # [steps] latencies kept (ring buffer)
TIME_TO_EDGE_CAP = 1000.0  # [s] a car moving away from both edges: inf, sent as this


class IBRLControllerNode(Node):
    def __init__(self, learner: IBRLLearner | None = None, **kwargs):
        super().__init__("ibrl_controller_node", **kwargs)
        declare_dataclass(self, ControllerNodeOptions)
        nested = ("learner", "supervisor")
        declare_dataclass(self, ControllerConfig, exclude=nested)
        # the learner settings of the controller's defaults (they differ from LearnerConfig's)
        declare_dataclass(self, ControllerConfig().learner, prefix="learner.")
        declare_dataclass(self, SupervisorConfig, prefix="supervisor.")
        refuse_unknown_parameters(self)
        config = read_dataclass(self, ControllerConfig, exclude=nested)
        try:
            learner_params = read_dataclass(self, ControllerConfig().learner, "learner.")
            learner_config = LearnerConfig.from_dict(learner_params)
        except ValueError as exc:  # "gamma=2.0: ..." -> the parameter's name, learner.gamma
            raise ValueError(f"parameter learner.{exc}") from None
        supervisor = SupervisorConfig(**read_dataclass(self, SupervisorConfig, "supervisor."))
        self.config = ControllerConfig.from_dict(
            {**config, "learner": learner_config, "supervisor": supervisor}
        )
        options = ControllerNodeOptions(**read_dataclass(self, ControllerNodeOptions))
        self.node_params = dataclasses.asdict(options)  # read once: no lookups per step
        self._waiting_for = [n for n in self.node_params["wait_for_nodes"] if n]
        path = self.node_params["load_checkpoint"]
        if learner is None and path:
            try:
                learner = IBRLLearner.load(path)
            except (OSError, CheckpointError) as exc:
                raise ValueError(f"parameter 'load_checkpoint' ({path}): {exc}") from None
            self.get_logger().info(f"loaded learner from {path}: {learner.q.count} instances")
        self.core = ControllerCore(self.config, learner)
        self.q_views = None
        if self.node_params["rerun_q_path"]:
            from ibrl_controller.viz.q_views import QViews

            self.q_views = QViews(self.core, self.node_params["rerun_q_path"],
                                  int(self.node_params["rerun_q_period"]))  # fmt: skip

        # vehicle tracking: the step also waits for /sim/tracking (the gap to the lead)
        self.tracking = self.config.steering == "handcoded" or bool(
            set(self.config.features) & set(TRACKING_FEATURES)
        )
        self.sync = StepSynchronizer(require_tracking=self.tracking)
        self.last_command: VehicleCommand | None = None
        self.current_trial: int | None = None
        self.trials_seen = 0
        self.rejected = 0
        self.safe_commands = 0  # published by the watchdog
        self.last_step_wall = time.monotonic()  # when the last step completed (watchdog)
        self.newest_state: tuple[int, int, object] | None = None  # trial, step, stamp
        self.newest_state_wall = 0.0  # when the newest state (a new step, not a re-send) came
        self._state_received: tuple[tuple[int, int], int] | None = None  # key, ns (latency)
        self.latencies: deque[float] = deque(maxlen=LATENCY_WINDOW)  # [s] state -> command
        self.step_time = 0.0
        self.pub_command = self.create_publisher(VehicleCommand, "/vehicle/command", STATE_QOS)
        self.pub_transition = self.create_publisher(Transition, "/ibrl/transition", STATE_QOS)
        self.pub_stats = self.create_publisher(LearnerStats, "/ibrl/stats", STATE_QOS)
        self.pub_supervisor = (
            self.create_publisher(SupervisorEvent, "/ibrl/supervisor", STATE_QOS)
            if self.core.supervisor is not None
            else None
        )
        self.create_subscription(VehicleState, "/vehicle/state", self._on_state, STATE_QOS)
        self.create_subscription(LaneGeometry, "/lane/geometry", self._on_lane, STATE_QOS)
        self.create_subscription(Reward, "/sim/reward", self._on_reward, STATE_QOS)
        if self.tracking:
            self.create_subscription(Tracking, "/sim/tracking", self._on_tracking, STATE_QOS)
        self.create_timer(min(0.1, self.node_params["state_timeout"] / 2), self._watchdog)
        self._prev_state: np.ndarray | None = None
        self._prev_action: np.ndarray | None = None
        self.get_logger().info(
            f"mode {self.config.mode}, features {list(self.config.features)}, "
            f"steering_reference {self.config.steering_reference}, throttle {self.config.throttle}"
        )

    # ---- input -----------------------------------------------------------------------
    def _on_state(self, msg: VehicleState, info: dict | None = None) -> None:
        if self.sync.is_repeat(msg) and self.last_command is not None:
            self.pub_command.publish(self.last_command)  # lockstep re-send: answer again
            return
        # even a rejected state is the one a watchdog's safe command answers
        if self.newest_state is None or self.newest_state[:2] != (msg.trial, msg.step):
            self.newest_state_wall = time.monotonic()
        self.newest_state = (msg.trial, msg.step, msg.header.stamp)
        problem = msg_checks.problem(msg)
        if not problem:
            received = (info or {}).get("received_timestamp") or time.time_ns()
            self._state_received = ((msg.trial, msg.step), received)
        self._take("state", msg, problem)

    def _on_lane(self, msg: LaneGeometry) -> None:
        self._take("lane", msg, msg_checks.problem(msg))

    def _on_reward(self, msg: Reward) -> None:
        self._take("reward", msg, msg_checks.problem(msg))

    def _on_tracking(self, msg: Tracking) -> None:
        self._take("tracking", msg, msg_checks.problem(msg))

    def _take(self, kind: str, msg, problem: str) -> None:
        if problem:
            self.rejected += 1
            self.get_logger().warning(
                f"rejected {kind} message of trial {msg.trial} step {msg.step}: {problem}",
                throttle_duration_sec=5.0,
            )
            return
        if not self._peers_ready():
            return  # lockstep re-sends the state until we answer
        parts = self.sync.add(kind, msg)
        if parts is not None:
            self._control(parts)

    def _peers_ready(self) -> bool:
        """The nodes of `wait_for_nodes` subscribe to our commands (checked until true)."""
        if self._waiting_for:
            infos = self.get_subscriptions_info_by_topic("/vehicle/command")
            names = {i.node_name for i in infos}
            self._waiting_for = [n for n in self._waiting_for if n not in names]
            if not self._waiting_for:
                self.get_logger().info("every node in wait_for_nodes subscribes: answering")
        return not self._waiting_for

    # ---- the control step ------------------------------------------------------------
    def _control(self, parts) -> None:
        obs = ros_convert.observation_from_msgs(parts.state, parts.lane, parts.tracking)
        if obs.trial != self.current_trial:
            self.current_trial = obs.trial
            self.core.begin_trial()
            self._prev_state = self._prev_action = None
        reward = parts.reward.reward if parts.reward is not None else 0.0
        terminal = parts.reward is not None and parts.reward.terminal
        truncated = parts.reward is not None and parts.reward.truncated
        t0 = time.perf_counter()
        try:
            steering, acceleration = self.core.step(obs, reward, terminal, truncated)
        except ValueError as exc:  # inconsistent input the message checks cannot see
            self.rejected += 1
            self.get_logger().warning(f"step rejected: {exc}", throttle_duration_sec=5.0)
            self._publish_command(parts.state, *self.core.safe_command())
            self._prev_state = self._prev_action = None  # no transition across the gap
            return
        self.step_time = time.perf_counter() - t0
        self._publish_command(parts.state, steering, acceleration)
        self.last_step_wall = time.monotonic()
        if self.core.last_decision is not None:
            self._publish_supervisor(parts.state, self.core.last_decision)
        self._publish_transition(parts, reward, terminal and not truncated)
        if terminal:
            self.trials_seen += 1
            period = self.node_params["checkpoint_period"]
            if period and self.trials_seen % period == 0:
                self.save_checkpoint()
            if self.q_views is not None and self.trials_seen % self.q_views.period == 0:
                self.q_views.log(parts.state)
        if terminal or self.core.learner.t % self.node_params["stats_period"] == 0:
            self._publish_stats(parts.state)

    def _publish_command(self, state: VehicleState, steering: float, acceleration: float):
        steering, acceleration, unsafe = msg_checks.clamp_command(steering, acceleration)
        if unsafe:  # the core never computes one; the guard makes the contract unconditional
            self.rejected += 1
            self.get_logger().error("non-finite command replaced by (0, 0)",
                                    throttle_duration_sec=5.0)  # fmt: skip
        self.last_command = ros_convert.command_msg(state, steering, acceleration)
        self.pub_command.publish(self.last_command)
        received = self._state_received
        if received is not None and received[0] == (state.trial, state.step):
            self.latencies.append((time.time_ns() - received[1]) * 1e-9)

    def _publish_transition(self, parts, reward: float, terminal: bool) -> None:
        state, action = self.core.last_state, self.core.last_action
        # built and sent only when someone listens (planner, recorder): saves a message per step
        listened = self.pub_transition.get_subscription_count() > 0
        if self.node_params["publish_transitions"] and listened and self._prev_state is not None:
            msg = Transition(trial=parts.state.trial, reward=reward, terminal=terminal)
            msg.header = parts.state.header
            msg.state = self._prev_state.tolist()
            msg.action = self._prev_action.tolist()
            msg.next_state = state.tolist()
            self.pub_transition.publish(msg)
        self._prev_state = state
        self._prev_action = None if action is None else np.asarray(action, dtype=float)
        if self._prev_action is None:
            self._prev_state = None

    def _publish_stats(self, state: VehicleState) -> None:
        learner = self.core.learner
        msg = LearnerStats(trial=state.trial, step=learner.t, mode=self.config.mode)
        msg.header = state.header
        msg.instance_count = learner.q.count
        msg.instance_capacity = learner.cfg.max_instances
        msg.epsilon, msg.alpha = float(learner.epsilon), float(learner.alpha)
        msg.td_error = float(learner.stats.last_td_error)
        msg.q_estimate = float(getattr(learner.stats, "last_q", 0.0))
        msg.step_time = self.step_time
        msg.rejected = self.rejected
        self.pub_stats.publish(msg)

    def _publish_supervisor(self, state: VehicleState, decision) -> None:
        sup = self.core.supervisor
        msg = SupervisorEvent(trial=state.trial, step=self.core.learner.t)
        msg.header = state.header
        msg.intervene, msg.takeover = decision.intervene, decision.takeover
        msg.time_to_edge = min(decision.time_to_edge, TIME_TO_EDGE_CAP)
        msg.reason, msg.fallback = decision.reason, sup.cfg.fallback
        msg.trial_interventions = sup.trial_interventions
        msg.trial_intervention_steps = sup.trial_steps
        self.pub_supervisor.publish(msg)

    def _watchdog(self) -> None:
        """No step completed for state_timeout: the safe command, stamped with the newest
        state's (trial, step). A lockstep simulator ignores it for a step already answered
        (it re-sends that state itself); a realtime one coasts. Silent while `wait_for_nodes`
        holds every answer back: to a lockstep simulator a safe command *is* an answer, and
        it once drove a whole trial before the recorder had subscribed (no step learned)."""
        timeout = self.node_params["state_timeout"]
        # waiting since the last step, or since the newest state came if that is later (a
        # first state after a long idle must not be answered before its geometry arrives)
        waiting_since = max(self.last_step_wall, self.newest_state_wall)
        if self.newest_state is None or time.monotonic() - waiting_since <= timeout:
            return
        if not self._peers_ready():
            return
        self.get_logger().warning(
            f"no complete input (state, lane geometry, reward) for {timeout:.2f} s: "
            "publishing the safe command",
            throttle_duration_sec=5.0,
        )
        trial, step, stamp = self.newest_state
        cmd = VehicleCommand(trial=trial, step=step)
        cmd.header.stamp = stamp
        cmd.steering_angle, cmd.acceleration = self.core.safe_command()
        self.safe_commands += 1
        self.pub_command.publish(cmd)

    def latency_percentiles(self, percentiles=(50.0, 99.0)) -> dict[float, float]:
        """[s] percentiles of the state -> command latencies in the ring buffer."""
        if not self.latencies:
            return {p: math.nan for p in percentiles}
        values = np.percentile(np.fromiter(self.latencies, float), percentiles)
        return dict(zip(percentiles, values.tolist(), strict=True))

    # ---- checkpoints -----------------------------------------------------------------
    def close_views(self) -> None:
        if self.q_views is not None:
            self.q_views.close()
            self.q_views = None

    def save_checkpoint(self) -> None:
        path = self.node_params["checkpoint_path"]
        if path and self.core.learning:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            try:
                self.core.learner.save(path)
            except CheckpointError as exc:  # the previous checkpoint stays as it was
                self.get_logger().error(str(exc))
                return
            self.get_logger().info(f"checkpoint: {path} ({self.core.learner.q.count} instances)")


def make_nodes(args, context) -> list:
    """The controller node, and with --planner the planner node on the same learner."""
    controller = IBRLControllerNode(context=context)
    if not args.planner:
        return [controller]
    # One executor, one thread: planning slices run between control steps, never during a
    # learner update, so the instance memory needs no lock (docs/planning.md).
    from rclpy.parameter import Parameter

    from ibrl_controller.planner_node import make_planner_node

    action_names = (["steering"] if controller.config.steering == "learned" else []) + (
        ["acceleration"] if controller.config.throttle == "learned" else []
    )
    # the planner's model is over the controller's state features, whatever they are
    features = Parameter("features", value=list(controller.config.features))
    declared = controller.list_parameters([], 0).names
    return [controller, make_planner_node(controller.core.learner, action_names=action_names,
                                          parameter_overrides=[features],
                                          composed_parameters=declared,
                                          context=context)]  # fmt: skip


def _on_exit(nodes) -> None:
    nodes[0].save_checkpoint()  # the final checkpoint (atomic: never a torn file)
    nodes[0].close_views()


def main(argv: list[str] | None = None) -> int:
    def add_arguments(parser) -> None:
        parser.add_argument(
            "--planner", action="store_true",
            help="compose planner_node in this process, sharing the learner (its parameters: "
            "the planner_node section of a params file, e.g. config/planner.yaml)",
        )  # fmt: skip

    return node_main(
        "ibrl_controller_node",
        "IBRL lane-following controller node. Parameters: --ros-args --params-file "
        "config/ibrl_controller.yaml -p name:=value (see docs/parameters.md).",
        make_nodes,
        argv,
        add_arguments=add_arguments,
        on_exit=_on_exit,
    )


if __name__ == "__main__":
    sys.exit(main())
