"""The one ROS layer every node stands on: process life (context, signals, executor, the
phased main), the topics' QoS profiles and parameter declaration. Nodes import it; it imports
no node and no core."""

from highway_sim.ros.params import (
    declare_dataclass,
    declare_parameters,
    descriptor,
    read_dataclass,
    refuse_unknown_parameters,
)
from highway_sim.ros.process import EXECUTORS, RosArgumentsError, RosProcess, node_main
from highway_sim.ros.qos import LATCHED_QOS, STATE_QOS, adapted_qos

__all__ = [
    "EXECUTORS",
    "LATCHED_QOS",
    "STATE_QOS",
    "RosArgumentsError",
    "RosProcess",
    "adapted_qos",
    "declare_dataclass",
    "declare_parameters",
    "descriptor",
    "node_main",
    "read_dataclass",
    "refuse_unknown_parameters",
]
