"""ibrl_controller_node: the IBRL controller as a ROS 2 node (a thin adapter).

Subscribes /vehicle/state, /lane/geometry, /sim/reward; pairs them per (trial, step);
runs ControllerCore.step (the learning step of Figure 1, or the greedy policy in evaluate
mode); publishes /vehicle/command, /ibrl/transition (for the planner) and /ibrl/stats.

Safety: a non-finite or inconsistent message is rejected before it reaches the learner; with
no state for `state_timeout` s the node publishes the safe command (straight, coast) with a
warning; every published command is finite and within the configured limits. The learner is
checkpointed every `checkpoint_period` trials and on shutdown (atomic writes).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from highway_sim import ros_convert
from highway_sim.ros_params import declare_dataclass, read_dataclass
from highway_sim.sim_node import STATE_QOS
from highway_sim.step_sync import StepSynchronizer
from ibrl_controller.controller import ControllerConfig, ControllerCore
from ibrl_controller.learner import IBRLLearner, LearnerConfig
from ibrl_msgs.msg import (
    LaneGeometry,
    LearnerStats,
    Reward,
    Transition,
    VehicleCommand,
    VehicleState,
)

NODE_PARAMETERS = {
    "checkpoint_path": ("", "file the learner is saved to ('' = no checkpoints)"),
    "checkpoint_period": (50, "[trials] save the learner every N trials (0 = only at exit)"),
    "load_checkpoint": ("", "start from this checkpoint file ('' = a fresh learner)"),
    "state_timeout": (1.0, "[s] without a state for this long, publish the safe command"),
    "stats_period": (10, "[steps] publish /ibrl/stats every this many steps"),
    "publish_transitions": (True, "publish /ibrl/transition for the planner"),
}


class IBRLControllerNode(Node):
    def __init__(self, learner: IBRLLearner | None = None, **kwargs):
        super().__init__("ibrl_controller_node", **kwargs)
        for name, (default, doc) in NODE_PARAMETERS.items():
            self.declare_parameter(name, default, ros_convert.descriptor(doc))
        declare_dataclass(self, ControllerConfig, exclude=("learner",))
        declare_dataclass(self, LearnerConfig, prefix="learner.")
        config = read_dataclass(self, ControllerConfig, exclude=("learner",))
        config["learner"] = LearnerConfig.from_dict(read_dataclass(self, LearnerConfig, "learner."))
        self.config = ControllerConfig.from_dict(config)
        path = self.param("load_checkpoint")
        if learner is None and path:
            learner = IBRLLearner.load(path)
            self.get_logger().info(f"loaded learner from {path}: {learner.q.count} instances")
        self.core = ControllerCore(self.config, learner)

        self.sync = StepSynchronizer()
        self.last_command: VehicleCommand | None = None
        self.current_trial: int | None = None
        self.trials_seen = 0
        self.rejected = 0
        self.last_input_wall = time.monotonic()
        self.step_time = 0.0
        self.pub_command = self.create_publisher(VehicleCommand, "/vehicle/command", STATE_QOS)
        self.pub_transition = self.create_publisher(Transition, "/ibrl/transition", STATE_QOS)
        self.pub_stats = self.create_publisher(LearnerStats, "/ibrl/stats", STATE_QOS)
        self.create_subscription(VehicleState, "/vehicle/state", self._on_state, STATE_QOS)
        self.create_subscription(LaneGeometry, "/lane/geometry", self._on_lane, STATE_QOS)
        self.create_subscription(Reward, "/sim/reward", self._on_reward, STATE_QOS)
        self.create_timer(0.1, self._watchdog)
        self._prev_state: np.ndarray | None = None
        self._prev_action: np.ndarray | None = None
        self.get_logger().info(
            f"mode {self.config.mode}, features {list(self.config.features)}, "
            f"steering_reference {self.config.steering_reference}, throttle {self.config.throttle}"
        )

    def param(self, name: str):
        return self.get_parameter(name).value

    # ---- input -----------------------------------------------------------------------
    def _on_state(self, msg: VehicleState) -> None:
        if self.sync.is_repeat(msg) and self.last_command is not None:
            self.pub_command.publish(self.last_command)  # lockstep re-send: answer again
            return
        self._take("state", msg, _state_problem(msg))

    def _on_lane(self, msg: LaneGeometry) -> None:
        self._take("lane", msg, _lane_problem(msg))

    def _on_reward(self, msg: Reward) -> None:
        self._take("reward", msg, "" if math.isfinite(msg.reward) else f"reward={msg.reward}")

    def _take(self, kind: str, msg, problem: str) -> None:
        if problem:
            self.rejected += 1
            self.get_logger().warning(
                f"rejected {kind} message of trial {msg.trial} step {msg.step}: {problem}",
                throttle_duration_sec=5.0,
            )
            return
        self.last_input_wall = time.monotonic()
        parts = self.sync.add(kind, msg)
        if parts is not None:
            self._control(parts)

    # ---- the control step ------------------------------------------------------------
    def _control(self, parts) -> None:
        obs = ros_convert.observation_from_msgs(parts.state, parts.lane)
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
        except ValueError as exc:  # inconsistent input the checks above did not catch
            self.rejected += 1
            self.get_logger().warning(f"step rejected: {exc}", throttle_duration_sec=5.0)
            steering, acceleration = self.core.safe_command()
        self.step_time = time.perf_counter() - t0
        self._publish_command(parts.state, steering, acceleration)
        self._publish_transition(parts, reward, terminal and not truncated)
        if terminal:
            self.trials_seen += 1
            period = int(self.param("checkpoint_period"))
            if period and self.trials_seen % period == 0:
                self.save_checkpoint()
        if self.core.learner.t % max(1, int(self.param("stats_period"))) == 0 or terminal:
            self._publish_stats(parts.state)

    def _publish_command(self, state: VehicleState, steering: float, acceleration: float):
        cmd = VehicleCommand(trial=state.trial, step=state.step)
        cmd.header = state.header
        cmd.steering_angle, cmd.acceleration = steering, acceleration
        self.last_command = cmd
        self.pub_command.publish(cmd)

    def _publish_transition(self, parts, reward: float, terminal: bool) -> None:
        state, action = self.core.last_state, self.core.last_action
        if self.param("publish_transitions") and self._prev_state is not None:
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
        self.pub_stats.publish(msg)

    def _watchdog(self) -> None:
        timeout = float(self.param("state_timeout"))
        if time.monotonic() - self.last_input_wall > timeout and self.last_command is not None:
            self.get_logger().warning(
                f"no state for {timeout:.1f} s: publishing the safe command",
                throttle_duration_sec=5.0,
            )
            cmd = VehicleCommand(trial=self.last_command.trial, step=self.last_command.step)
            cmd.header.stamp = self.last_command.header.stamp
            cmd.steering_angle, cmd.acceleration = self.core.safe_command()
            self.pub_command.publish(cmd)

    # ---- checkpoints -----------------------------------------------------------------
    def save_checkpoint(self) -> None:
        path = self.param("checkpoint_path")
        if path and self.core.learning:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            self.core.learner.save(path)
            self.get_logger().info(f"checkpoint: {path} ({self.core.learner.q.count} instances)")


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def _state_problem(msg: VehicleState) -> str:
    fields = ("x", "y", "heading", "speed", "yaw_rate", "lateral_velocity", "steering_angle",
              "acceleration")  # fmt: skip
    bad = [f for f in fields if not math.isfinite(getattr(msg, f))]
    if bad:
        return f"non-finite {', '.join(bad)}"
    return "negative speed" if msg.speed < 0 else ""


def _lane_problem(msg: LaneGeometry) -> str:
    fields = ("lateral_offset", "heading_error", "curvature", "target_speed", "lane_width")
    bad = [f for f in fields if not math.isfinite(getattr(msg, f))]
    if bad or not all(math.isfinite(v) for v in msg.preview_curvature):
        return f"non-finite {', '.join(bad) or 'preview_curvature'}"
    if len(msg.preview_curvature) != len(msg.preview_distance):
        return "preview_curvature and preview_distance differ in length"
    return ""


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv if argv is None else argv
    parser = argparse.ArgumentParser(
        prog="ibrl_controller_node",
        description="IBRL lane-following controller node. Parameters: --ros-args --params-file "
        "config/ibrl_controller.yaml -p name:=value (see docs/parameters.md).",
    )
    parser.parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    rclpy.init(args=argv)
    node = None
    try:
        node = IBRLControllerNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:  # a bad parameter names itself
        print(f"ibrl_controller_node: {exc}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.save_checkpoint()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
