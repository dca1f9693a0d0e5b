"""tracking_controller_node: the hand-coded vehicle-tracking baselines as a node (PD on gap
error and relative speed with the hill-climbed gains, or the IDM as a controller), steering by
the hand-coded lane keeper (docs/traffic.md).

Subscribes /vehicle/state, /lane/geometry, /sim/tracking; answers every complete step on
/vehicle/command (stamped with the step it answers, as lockstep mode needs). A /sim/tracking
message with a non-finite field is dropped with a warning (no command answers it).

    python -m highway_sim.traffic.tracking_node --ros-args -p controller:=pd \
        -p gains_file:=config/tracking_pd.yaml
"""

from __future__ import annotations

import math
import sys

from rclpy.node import Node

from highway_sim import ros_convert
from highway_sim.sim_node import STATE_QOS, spin_main
from highway_sim.step_sync import StepSynchronizer
from highway_sim.traffic.baseline import IDMController, TrackingPDController, load_pd_gains
from ibrl_msgs.msg import LaneGeometry, Tracking, VehicleCommand, VehicleState

CONTROLLERS = ("pd", "idm")


class TrackingControllerNode(Node):
    def __init__(self, **kwargs):
        super().__init__("tracking_controller", **kwargs)
        self.declare_parameter("controller", "pd", ros_convert.descriptor(
            "pd (gap error + relative speed, hill-climbed gains) | idm (Treiber's IDM)"))
        self.declare_parameter("gains_file", "", ros_convert.descriptor(
            "PD gains YAML (config/tracking_pd.yaml); '' = the tuned defaults"))  # fmt: skip
        kind = self.get_parameter("controller").value
        if kind not in CONTROLLERS:
            raise ValueError(f"parameter 'controller' must be one of {CONTROLLERS}, got {kind!r}")
        path = self.get_parameter("gains_file").value
        if kind == "pd":
            self.controller = TrackingPDController(load_pd_gains(path) if path else None)
        else:
            self.controller = IDMController()
        self.sync = StepSynchronizer(require_reward=False, require_tracking=True)
        self.last_command: VehicleCommand | None = None
        self.rejected = 0
        self.pub = self.create_publisher(VehicleCommand, "/vehicle/command", STATE_QOS)
        self.create_subscription(VehicleState, "/vehicle/state", self._on_state, STATE_QOS)
        self.create_subscription(LaneGeometry, "/lane/geometry", self._on_lane, STATE_QOS)
        self.create_subscription(Tracking, "/sim/tracking", self._on_tracking, STATE_QOS)

    def _on_state(self, msg: VehicleState) -> None:
        if self.sync.is_repeat(msg) and self.last_command is not None:
            self.pub.publish(self.last_command)  # the simulator did not get it: re-send
            return
        self._answer(self.sync.add("state", msg))

    def _on_lane(self, msg: LaneGeometry) -> None:
        self._answer(self.sync.add("lane", msg))

    def _on_tracking(self, msg: Tracking) -> None:
        values = [getattr(msg, f) for f in ("gap", "relative_speed", "gap_error", "desired_gap",
                                            "lead_speed", "time_gap", "standstill_distance")]
        if not all(math.isfinite(v) for v in values):
            self.rejected += 1
            self.get_logger().warning(f"rejected non-finite /sim/tracking of trial {msg.trial} "
                                      f"step {msg.step}", throttle_duration_sec=5.0)  # fmt: skip
            return
        self._answer(self.sync.add("tracking", msg))

    def _answer(self, parts) -> None:
        if parts is None:
            return
        obs = ros_convert.observation_from_msgs(parts.state, parts.lane, parts.tracking)
        steering, acceleration = self.controller.command(obs)
        self.last_command = ros_convert.command_msg(parts.state, steering, acceleration)
        self.pub.publish(self.last_command)


def main(argv: list[str] | None = None) -> int:
    return spin_main(
        "tracking_controller_node",
        "Hand-coded vehicle-tracking controller node (--ros-args -p controller:=pd|idm "
        "-p gains_file:=config/tracking_pd.yaml).",
        TrackingControllerNode,
        argv,
    )


if __name__ == "__main__":
    sys.exit(main())
