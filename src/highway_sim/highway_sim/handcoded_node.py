"""handcoded_controller_node: the paper's hand-coded baseline (curvature feed-forward + PD
steering, P speed control) as a node, so the whole loop runs without learning.

Subscribes /vehicle/state and /lane/geometry, answers every complete step on
/vehicle/command (stamped with the step it answers, as lockstep mode needs)."""

from __future__ import annotations

import sys
from dataclasses import dataclass

from rclpy.node import Node

from highway_sim import msg_checks, ros_convert
from highway_sim.dynamics import DYNAMICS_NAMES
from highway_sim.handcoded import HandcodedController, load_handcoded_gains
from highway_sim.ros import (
    STATE_QOS,
    declare_dataclass,
    node_main,
    read_dataclass,
    refuse_unknown_parameters,
)
from highway_sim.step_sync import StepSynchronizer
from highway_sim.validation import param, validate
from ibrl_msgs.msg import LaneGeometry, VehicleCommand, VehicleState


class StepAnsweringNode(Node):
    """Answers every complete step (VehicleState + LaneGeometry, and Tracking if
    `require_tracking`) with `self.command(obs)` on /vehicle/command, stamped with the step it
    answers; re-sends the last answer when lockstep re-sends a state. Base of the hand-coded
    baseline nodes (lane keeping here, vehicle tracking in traffic/tracking_node.py)."""

    def __init__(self, name: str, require_tracking: bool = False, **kwargs):
        super().__init__(name, **kwargs)
        self.sync = StepSynchronizer(require_reward=False, require_tracking=require_tracking)
        self.last_command: VehicleCommand | None = None
        self.rejected = 0  # input messages dropped (msg_checks)
        self.unsafe = 0  # commands the controller computed but that were not finite
        self.pub = self.create_publisher(VehicleCommand, "/vehicle/command", STATE_QOS)
        self.create_subscription(VehicleState, "/vehicle/state", self._on_state, STATE_QOS)
        self.create_subscription(LaneGeometry, "/lane/geometry", self._on_lane, STATE_QOS)

    def command(self, obs) -> tuple[float, float]:
        raise NotImplementedError

    def _accepted(self, topic: str, msg) -> bool:
        """False (and counted, with a throttled warning) for a message msg_checks refuses."""
        problem = msg_checks.problem(msg)
        if problem:
            self.rejected += 1
            self.get_logger().warning(
                f"rejected {topic} of trial {msg.trial} step {msg.step}: {problem} "
                f"({self.rejected} rejected so far)", throttle_duration_sec=5.0,
            )  # fmt: skip
        return not problem

    def _on_state(self, msg: VehicleState) -> None:
        if not self._accepted("/vehicle/state", msg):
            return
        if self.sync.is_repeat(msg) and self.last_command is not None:
            self.pub.publish(self.last_command)  # the simulator did not get it: re-send
            return
        self._answer(self.sync.add("state", msg))

    def _on_lane(self, msg: LaneGeometry) -> None:
        if self._accepted("/lane/geometry", msg):
            self._answer(self.sync.add("lane", msg))

    def _answer(self, parts) -> None:
        if parts is None:
            return
        obs = ros_convert.observation_from_msgs(parts.state, parts.lane, parts.tracking)
        steering, acceleration, unsafe = msg_checks.clamp_command(*self.command(obs))
        if unsafe:  # never published
            self.unsafe += 1
            self.get_logger().warning("non-finite command replaced by (0, 0)",
                                      throttle_duration_sec=5.0)  # fmt: skip
        self.last_command = ros_convert.command_msg(parts.state, steering, acceleration)
        self.pub.publish(self.last_command)


@dataclass(frozen=True)
class HandcodedNodeOptions:
    gains_file: str = param("", "gains YAML (config/handcoded.yaml); '' = the tuned defaults")

    def __post_init__(self) -> None:
        validate(self, "parameter {name!r} must be {rule}, got {value!r}")


class HandcodedControllerNode(StepAnsweringNode):
    def __init__(self, **kwargs):
        super().__init__("handcoded_controller", **kwargs)
        declare_dataclass(self, HandcodedNodeOptions)
        refuse_unknown_parameters(self, "gains_file only")
        path = HandcodedNodeOptions(**read_dataclass(self, HandcodedNodeOptions)).gains_file
        # one controller per dynamics model: each has its own tuned gains
        self.controllers = {
            dyn: HandcodedController(load_handcoded_gains(path, dyn) if path else None)
            for dyn in DYNAMICS_NAMES
        }

    def command(self, obs) -> tuple[float, float]:
        return self.controllers[obs.dynamics].command(obs)


def main(argv: list[str] | None = None) -> int:
    return node_main(
        "handcoded_controller_node",
        "Hand-coded lane-following controller node (gains: --ros-args "
        "-p gains_file:=config/handcoded.yaml).",
        lambda _args, context: HandcodedControllerNode(context=context),
        argv,
    )


if __name__ == "__main__":
    sys.exit(main())
