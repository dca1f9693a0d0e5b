"""Read the stack's topics from a rosbag2 MCAP bag into numpy columns, no rclpy.

Each topic becomes a dict of equal-length arrays: `sim_time` [s] from the header stamp (the
simulation clock) plus the message fields the viewer uses. Messages are read and decoded by the
project's bag reader (ibrl_controller.bag.reader: mcap and the definitions rosbag2 embeds in the
bag), so a bag is readable even where ibrl_msgs is not installed.
"""

from __future__ import annotations

import operator
import os
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ibrl_controller.bag.reader import BagError, open_bag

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


def _stamp_seconds(msg, msgtype: str) -> float:
    stamp = msg.clock if msgtype == "rosgraph_msgs/msg/Clock" else msg.header.stamp
    return stamp.sec + stamp.nanosec * 1e-9


def read_bag(path: str | os.PathLike, topics: Mapping[str, str] | None = None) -> BagColumns:
    """Read the expected `topics` (topic -> type; default DEFAULT_TOPICS) from the bag at
    `path` into columns. Topics the bag lacks are listed in `missing`, not an error."""
    expected = dict({**DEFAULT_TOPICS, **OPTIONAL_TOPICS} if topics is None else topics)
    for topic, msgtype in expected.items():
        if msgtype not in FIELDS:
            raise ValueError(f"topics[{topic!r}]: no column layout for type {msgtype!r}")
    out = BagColumns()
    try:
        reader = open_bag(path)
    except BagError as exc:
        raise BagReadError(f"cannot open bag {str(path)!r}: {exc}") from exc
    with reader:
        wanted = {}
        for name, topic in reader.topics.items():
            if expected.get(name) == topic.type:
                wanted[name] = topic.type
            elif name not in out.skipped:
                out.skipped.append(name)
        rows: dict[str, list] = {topic: [] for topic in wanted}
        times: dict[str, list[float]] = {topic: [] for topic in wanted}
        fields: dict[str, tuple[str, ...]] = {}
        getters: dict[str, operator.attrgetter | None] = {}
        stream = reader.decoded(list(wanted), log_time_order=False) if wanted else ()
        try:
            for bag_msg, msg in stream:
                topic, msgtype = bag_msg.topic, wanted[bag_msg.topic]
                if topic not in fields:
                    # only the fields this bag's version of the type has (older bags lack some)
                    names = tuple(f for f in FIELDS[msgtype] if hasattr(msg, f))
                    fields[topic] = names
                    getters[topic] = operator.attrgetter(*names) if names else None
                times[topic].append(_stamp_seconds(msg, msgtype))
                if getters[topic] is not None:
                    rows[topic].append(getters[topic](msg))
        except BagError as exc:
            raise BagReadError(f"bag {str(path)!r}: {exc}") from exc
        except Exception as exc:  # the CDR decoder raises several types; one message
            raise BagReadError(f"bag {str(path)!r}: cannot decode a message: {exc}") from exc
    for topic, msgtype in wanted.items():
        if not times[topic]:
            continue
        out.topics[topic] = _columns(msgtype, fields[topic], times[topic], rows[topic])
        out.counts[topic] = len(times[topic])
    out.missing = [t for t in expected if t not in out.topics and t not in OPTIONAL_TOPICS]
    return out  # columns are sorted by stamp (_columns): the file order of the chunks is enough


def _array(value):
    """A sequence field as a numpy array (the decoder gives lists), anything else as it is."""
    return np.asarray(value) if isinstance(value, list | tuple | bytes) else value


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
            cols[name] = [_array(values[i]) for i in order]
        elif isinstance(values[0], str):
            cols[name] = np.asarray(values, dtype=object)[order]
        else:
            cols[name] = np.asarray(values)[order]
    return cols
