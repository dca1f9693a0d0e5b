"""Deterministic sample messages for contract tests, and a publisher process.

`sample(MsgClass, seed)` fills every field of any ROS message from its introspected field
types, so each custom message is checked field by field without a hand-written list.
Run as a script, it publishes one sample of each named ibrl_msgs type on /contract/<Type>
with reliable, transient-local QoS and stays alive until interrupted:

    python test/msg_samples.py VehicleState LaneGeometry ...
"""

from __future__ import annotations

import array
import importlib
import sys

MESSAGE_TYPES = [
    "VehicleState",
    "LaneGeometry",
    "VehicleCommand",
    "Reward",
    "TrialResult",
    "Transition",
    "LearnerStats",
    "PlannerStats",
    "Road",
    "Tracking",
    "Traffic",
    "SupervisorEvent",
]

_SCALARS = {
    "double": lambda k: 0.5 + 1.25 * k,
    "float": lambda k: 0.25 * k,
    "boolean": lambda k: k % 2 == 1,
    "string": lambda k: f"value-{k}-ä",  # non-ASCII on purpose: UTF-8 must survive
    "int32": lambda k: -7 * k,
    "int64": lambda k: -(2**40) - k,
    "uint8": lambda k: k % 256,
    "uint32": lambda k: 4_000_000_000 - k,
    "uint64": lambda k: 2**50 + k,
}


def message_class(name: str):
    return getattr(importlib.import_module("ibrl_msgs.msg"), name)


def sample(cls, seed: int = 1):
    """A message of `cls` with every field set to a distinct value derived from `seed`."""
    msg = cls()
    for k, (field, ftype) in enumerate(cls.get_fields_and_field_types().items(), start=seed):
        setattr(msg, field, _value(ftype, k))
    return msg


def _value(ftype: str, k: int):
    if ftype.startswith("sequence<"):
        inner = ftype[len("sequence<") : -1]
        return [_value(inner, k + i) for i in range(3)]
    if ftype in _SCALARS:
        return _SCALARS[ftype](k)
    if ftype == "builtin_interfaces/Time":
        from builtin_interfaces.msg import Time

        return Time(sec=1000 + k, nanosec=123_456_789 - k)
    if ftype == "std_msgs/Header":
        from std_msgs.msg import Header

        header = Header(frame_id=f"frame-{k}")
        header.stamp = _value("builtin_interfaces/Time", k)
        return header
    raise ValueError(f"no sample value for field type {ftype!r}")


def as_plain(msg):
    """Nested plain-Python form of a message, for equality checks and readable diffs."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {f: as_plain(getattr(msg, f)) for f in msg.get_fields_and_field_types()}
    if isinstance(msg, (list, tuple, array.array)) or type(msg).__name__ == "ndarray":
        return [as_plain(v) for v in msg]
    return msg


def _publish_forever(names: list[str]) -> None:
    import rclpy

    from highway_sim.ros import LATCHED_QOS as qos

    rclpy.init()
    node = rclpy.create_node("contract_publisher")
    publishers = []
    for name in names:
        cls = message_class(name)
        pub = node.create_publisher(cls, f"/contract/{name}", qos)
        pub.publish(sample(cls))
        publishers.append(pub)
    print("published", flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    _publish_forever(sys.argv[1:] or MESSAGE_TYPES)
