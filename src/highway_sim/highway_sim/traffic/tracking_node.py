"""tracking_controller_node: the hand-coded vehicle-tracking baselines as a node (PD on gap
error and relative speed with the hill-climbed gains, or the IDM as a controller), steering by
the hand-coded lane keeper (docs/traffic.md).

Subscribes /vehicle/state, /lane/geometry, /sim/tracking; answers every complete step on
/vehicle/command (stamped with the step it answers, as lockstep mode needs). A /sim/tracking
message with a non-finite field is dropped with a warning (no command answers it).

    ros2 run highway_sim tracking_controller_node --ros-args -p controller:=pd \
        -p gains_file:=config/tracking_pd.yaml
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

from highway_sim.handcoded_node import StepAnsweringNode
from highway_sim.ros import (
    STATE_QOS,
    declare_dataclass,
    node_main,
    read_dataclass,
    refuse_unknown_parameters,
)
from highway_sim.traffic.baseline import IDMController, TrackingPDController, load_pd_gains
from highway_sim.validation import param, validate
from ibrl_msgs.msg import Tracking

CONTROLLERS = ("pd", "idm")


@dataclass(frozen=True)
class TrackingNodeOptions:
    controller: str = param(
        "pd",
        "pd (gap error + relative speed, hill-climbed gains) | idm (Treiber's IDM)",
        choices=CONTROLLERS,
    )
    gains_file: str = param("", "PD gains YAML (config/tracking_pd.yaml); '' = the tuned defaults")

    def __post_init__(self) -> None:
        validate(self, "parameter {name!r} must be {rule}, got {value!r}")


class TrackingControllerNode(StepAnsweringNode):
    def __init__(self, **kwargs):
        super().__init__("tracking_controller", require_tracking=True, **kwargs)
        declare_dataclass(self, TrackingNodeOptions)
        refuse_unknown_parameters(self, "controller and gains_file only")
        options = TrackingNodeOptions(**read_dataclass(self, TrackingNodeOptions))
        kind, path = options.controller, options.gains_file
        if kind == "pd":
            self.controller = TrackingPDController(load_pd_gains(path) if path else None)
        else:
            self.controller = IDMController()
        self.create_subscription(Tracking, "/sim/tracking", self._on_tracking, STATE_QOS)

    def command(self, obs) -> tuple[float, float]:
        return self.controller.command(obs)

    def _on_tracking(self, msg: Tracking) -> None:
        if self._accepted("/sim/tracking", msg):
            self._answer(self.sync.add("tracking", msg))


def main(argv: list[str] | None = None) -> int:
    return node_main(
        "tracking_controller_node",
        "Hand-coded vehicle-tracking controller node (--ros-args -p controller:=pd|idm "
        "-p gains_file:=config/tracking_pd.yaml).",
        lambda _args, context: TrackingControllerNode(context=context),
        argv,
    )


if __name__ == "__main__":
    sys.exit(main())
