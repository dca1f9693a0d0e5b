"""Read the stack's topics from a rosbag2 bag into numpy columns, with `rosbags` (no rclpy).

Each topic becomes a dict of equal-length arrays: `sim_time` [s] from the header stamp (the
simulation clock) plus the message fields the viewer uses. Types are resolved from the ROS 2
Kilted type store, the installed ibrl_msgs .msg files, and the definitions embedded in the bag
(rosbag2 MCAP stores each type's .msg text), so a bag is readable even where ibrl_msgs is not
installed.
"""

from __future__ import annotations

import operator
import os
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rosbags.interfaces import MessageDefinitionFormat
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

IBRL_PACKAGE = "ibrl_msgs"

# Fields read per message type (besides the header stamp), in the order they are stored.
FIELDS: dict[str, tuple[str, ...]] = {
    "ibrl_msgs/msg/VehicleState": (
        "trial",
        "step",
        "x",
        "y",
        "heading",
        "speed",
        "yaw_rate",
        "steering_angle",
        "acceleration",
    ),
    "ibrl_msgs/msg/LaneGeometry": (
        "trial",
        "step",
        "lateral_offset",
        "heading_error",
        "target_speed",
        "curvature",
        "arc_length",
    ),
    "ibrl_msgs/msg/VehicleCommand": ("trial", "step", "steering_angle", "acceleration"),
    "ibrl_msgs/msg/Reward": ("trial", "step", "reward", "terminal"),
    "ibrl_msgs/msg/TrialResult": (
        "trial",
        "track",
        "dynamics",
        "target_speed",
        "total_reward",
        "duration",
        "steps",
        "termination_reason",
        "rms_lateral_error",
        "distance",
    ),
    "ibrl_msgs/msg/LearnerStats": (
        "trial",
        "step",
        "instance_count",
        "instance_capacity",
        "epsilon",
        "alpha",
        "td_error",
        "q_estimate",
        "step_time",
        "mode",
    ),
    "ibrl_msgs/msg/PlannerStats": (
        "strategy",
        "transitions",
        "rejected",
        "updates",
        "updates_last_step",
        "queue_length",
        "model_error",
        "budget_used",
    ),
    "ibrl_msgs/msg/Road": (
        "track",
        "closed",
        "length",
        "spacing",
        "lane_width",
        "road_half_width",
        "arc_length",
        "centre_x",
        "centre_y",
        "left_x",
        "left_y",
        "right_x",
        "right_y",
        "curvature",
    ),
    "rosgraph_msgs/msg/Clock": (),
    # traffic scenarios (docs/traffic.md)
    "ibrl_msgs/msg/Traffic": ("trial", "step", "id", "role", "x", "y", "heading", "speed",
                              "length", "width"),
    "ibrl_msgs/msg/Tracking": ("trial", "step", "gap", "relative_speed", "desired_gap",
                               "gap_error"),
    # the safety supervisor (ibrl_controller/supervisor.py)
    "ibrl_msgs/msg/SupervisorEvent": ("trial", "step", "intervene", "takeover", "time_to_edge",
                                      "reason", "trial_interventions",
                                      "trial_intervention_steps"),
}  # fmt: skip

# The stack's topics and their types (docs/architecture.md); `read_bag(topics=...)` overrides.
DEFAULT_TOPICS: dict[str, str] = {
    "/sim/road": "ibrl_msgs/msg/Road",
    "/vehicle/state": "ibrl_msgs/msg/VehicleState",
    "/lane/geometry": "ibrl_msgs/msg/LaneGeometry",
    "/vehicle/command": "ibrl_msgs/msg/VehicleCommand",
    "/sim/reward": "ibrl_msgs/msg/Reward",
    "/sim/trial_result": "ibrl_msgs/msg/TrialResult",
    "/ibrl/stats": "ibrl_msgs/msg/LearnerStats",
    "/ibrl/planner/stats": "ibrl_msgs/msg/PlannerStats",
    "/clock": "rosgraph_msgs/msg/Clock",
}

# Read too by default, but never reported missing: only traffic scenarios (/sim/traffic,
# /sim/tracking) and an enabled safety supervisor (/ibrl/supervisor) publish them.
OPTIONAL_TOPICS: dict[str, str] = {
    "/sim/traffic": "ibrl_msgs/msg/Traffic",
    "/sim/tracking": "ibrl_msgs/msg/Tracking",
    "/ibrl/supervisor": "ibrl_msgs/msg/SupervisorEvent",  # only with supervisor.enabled
}

# Fields kept as Python lists (strings, variable-length arrays), not stacked into one array.
_ROW_FIELDS = {"ibrl_msgs/msg/Road", "ibrl_msgs/msg/Traffic"}


class BagReadError(RuntimeError):
    """The bag cannot be opened or a topic cannot be decoded."""


@dataclass
class BagColumns:
    """Per-topic columns read from a bag.

    topics:  topic -> {"sim_time": (n,) float64 [s], field: (n,) array, ...}; Road fields are
             lists (one entry per message) since each message holds whole arrays.
    counts:  topic -> number of messages read.
    missing: expected topics that the bag does not have (or has with no messages).
    skipped: topics in the bag that were not read (not expected, or of another type).
    """

    topics: dict[str, dict[str, np.ndarray | list]] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    missing: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)

    def get(self, topic: str) -> dict[str, np.ndarray | list] | None:
        return self.topics.get(topic)


def ibrl_msg_dirs() -> list[Path]:
    """Directories that may hold ibrl_msgs' .msg files: AMENT_PREFIX_PATH, then sys.prefix."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    dirs = [Path(p) / "share" / IBRL_PACKAGE / "msg" for p in prefixes]
    return [d for d in dirs if d.is_dir()]


def make_typestore(msg_dirs: list[Path] | None = None) -> Typestore:
    """The Kilted type store plus the installed ibrl_msgs definitions (first directory wins)."""
    store = get_typestore(Stores.ROS2_KILTED)
    types: dict = {}
    for directory in reversed(ibrl_msg_dirs() if msg_dirs is None else msg_dirs):
        for path in sorted(Path(directory).glob("*.msg")):
            types.update(get_types_from_msg(path.read_text(), f"{IBRL_PACKAGE}/msg/{path.stem}"))
    store.register(types)
    return store


def _register_from_bag(store: Typestore, connection) -> None:
    """Register a type the store lacks from the .msg text rosbag2 embedded in the bag."""
    if connection.msgtype in store.fielddefs:
        return
    msgdef = connection.msgdef
    if msgdef is None or msgdef.format != MessageDefinitionFormat.MSG or not msgdef.data:
        raise BagReadError(
            f"topic {connection.topic}: type {connection.msgtype} is neither installed nor "
            "described in the bag"
        )
    store.register(get_types_from_msg(msgdef.data, connection.msgtype))


def _stamp_seconds(msg, msgtype: str) -> float:
    stamp = msg.clock if msgtype == "rosgraph_msgs/msg/Clock" else msg.header.stamp
    return stamp.sec + stamp.nanosec * 1e-9


def read_bag(
    path: str | os.PathLike,
    topics: Mapping[str, str] | None = None,
    typestore: Typestore | None = None,
) -> BagColumns:
    """Read the expected `topics` (topic -> type; default DEFAULT_TOPICS) from the bag folder
    `path` into columns. Topics the bag lacks are listed in `missing`, not an error."""
    expected = dict({**DEFAULT_TOPICS, **OPTIONAL_TOPICS} if topics is None else topics)
    for topic, msgtype in expected.items():
        if msgtype not in FIELDS:
            raise ValueError(f"topics[{topic!r}]: no column layout for type {msgtype!r}")
    store = make_typestore() if typestore is None else typestore
    out = BagColumns()
    try:
        reader = Reader(Path(path))
        reader.open()
    except Exception as exc:  # rosbags raises several types; name the bag in one message
        raise BagReadError(f"cannot open bag {str(path)!r}: {exc}") from exc
    try:
        wanted = []
        for conn in reader.connections:
            if expected.get(conn.topic) == conn.msgtype:
                _register_from_bag(store, conn)
                wanted.append(conn)
            elif conn.topic not in out.skipped:
                out.skipped.append(conn.topic)
        rows: dict[str, list] = {conn.topic: [] for conn in wanted}
        times: dict[str, list[float]] = {conn.topic: [] for conn in wanted}
        getters = {}
        fields: dict[str, tuple[str, ...]] = {}
        for conn in wanted:
            # Only the fields this bag's version of the type has (older bags lack some).
            present = {name for name, _ in store.fielddefs[conn.msgtype][1]}
            fields[conn.topic] = tuple(f for f in FIELDS[conn.msgtype] if f in present)
            names = fields[conn.topic]
            getters[conn.topic] = operator.attrgetter(*names) if names else None
        deserialize = store.deserialize_cdr
        for conn, _, raw in reader.messages(connections=wanted):
            try:
                msg = deserialize(raw, conn.msgtype)
            except Exception as exc:
                raise BagReadError(f"topic {conn.topic}: cannot decode a message: {exc}") from exc
            times[conn.topic].append(_stamp_seconds(msg, conn.msgtype))
            getter = getters[conn.topic]
            if getter is not None:
                rows[conn.topic].append(getter(msg))
    finally:
        reader.close()
    types = {conn.topic: conn.msgtype for conn in wanted}
    for topic, msgtype in types.items():
        if not times[topic]:
            continue
        out.topics[topic] = _columns(msgtype, fields[topic], times[topic], rows[topic])
        out.counts[topic] = len(times[topic])
    out.missing = [t for t in expected if t not in out.topics and t not in OPTIONAL_TOPICS]
    return out


def _columns(msgtype: str, names: tuple[str, ...], times: list[float], rows: list) -> dict:
    """Rows of field tuples -> one column per field, in time order (stable for equal stamps)."""
    order = np.argsort(np.asarray(times), kind="stable")
    cols: dict[str, np.ndarray | list] = {"sim_time": np.asarray(times)[order]}
    if len(names) == 1:
        rows = [(value,) for value in rows]
    if not names:
        return cols
    for name, values in zip(names, zip(*rows)):
        if msgtype in _ROW_FIELDS:
            cols[name] = [values[i] for i in order]
        elif isinstance(values[0], str):
            cols[name] = np.asarray(values, dtype=object)[order]
        else:
            cols[name] = np.asarray(values)[order]
    return cols
