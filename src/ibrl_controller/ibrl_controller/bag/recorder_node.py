"""recorder_node: record topics of the ROS graph into a rosbag2 MCAP bag, without
deserialising anything.

Every `discovery_period` s it polls the graph; each new topic that passes the filter (and has
a publisher, so its QoS can be matched) gets a raw subscription whose bytes go straight to
BagWriter. QoS follows rosbag2's rule: reliable unless a publisher is best effort,
transient local only if every publisher is (so a latched /sim/road is received), with a deep
queue (`qos_depth`) so bursts are not dropped. log_time is the receive time: the
middleware's reception stamp (system clock), or the node's clock with use_sim_time.

SIGINT/SIGTERM: stop discovering, drain what the middleware still holds, close the bag
(summary + metadata.yaml). After SIGKILL: `ibrl bag recover <bag>`.

    ros2 run ibrl_controller recorder_node --ros-args --params-file config/recorder.yaml
"""

from __future__ import annotations

import importlib
import sys
import threading
import time
from dataclasses import dataclass

from rclpy.node import Node

from highway_sim.ros import (
    adapted_qos,
    declare_dataclass,
    node_main,
    read_dataclass,
    refuse_unknown_parameters,
)
from highway_sim.validation import param, validate
from ibrl_controller.bag.definitions import split_type
from ibrl_controller.bag.qos import adapted_policies, qos_dict
from ibrl_controller.bag.selection import TopicFilter, bag_folder
from ibrl_controller.bag.writer import BagWriter, TopicInfo, WriterConfig

DEFAULT_EXCLUDE = ("/rosout", "/parameter_events", ".*/_action/.*", ".*/_service_event")
_TAKE_BATCH = 256  # extra messages taken per callback (the executor's per-callback cost is high)


@dataclass(frozen=True)
class RecorderOptions:
    """The recorder's parameters (config/recorder.yaml); validated at the node's start."""

    topics: tuple[str, ...] = param(
        (), "exact topic names to record; with regex empty too ([''] counts as empty): every topic"
    )
    regex: tuple[str, ...] = param(
        (), "Python regular expressions a recorded topic's whole name matches"
    )
    exclude: tuple[str, ...] = param(
        DEFAULT_EXCLUDE, "never recorded (regular expressions, whole name)"
    )
    output_dir: str = param("bags", "bags go to <output_dir>/<name_prefix>_YYYYmmdd_HHMMSS/")
    name_prefix: str = param("ibrl", "the start of the timestamped bag name")
    bag_name: str = param("", "replaces the timestamped name (a path with '/' is used as it is)")
    max_bag_size_mb: float = param(0.0, "[MB] start a new .mcap after this size (0: never)", ge=0.0)
    max_bag_duration_s: float = param(
        0.0, "[s] start a new .mcap after this recorded time span (0: never)", ge=0.0
    )
    compression: str = param(
        "zstd", "chunk compression: zstd | lz4 | none", choices=("zstd", "lz4", "none")
    )
    chunk_size_kb: int = param(
        1024, "[KiB] a chunk is written at this size (uncompressed) ...", ge=1
    )
    flush_period_s: float = param(
        1.0,
        "[s] ... or this long after the last write: at most this much is lost to a SIGKILL",
        ge=0.0,
    )
    discovery_period_s: float = param(
        0.25, "[s] how often the graph is polled for new topics", gt=0.0
    )
    qos_depth: int = param(1000, "subscription queue depth per topic", ge=1)

    def __post_init__(self) -> None:
        validate(self, "{name} must be {failed}, got {value!r}")


def message_class(type_name: str):
    """The generated Python class of 'pkg/msg/Type' (ImportError/AttributeError if absent)."""
    package, namespace, name = split_type(type_name)
    return getattr(importlib.import_module(f"{package}.{namespace}"), name)


def offered_qos(endpoint_qos) -> dict:
    """rclpy QoSProfile of a discovered publisher -> rosbag2 profile dict."""
    return qos_dict(
        history=endpoint_qos.history.name.lower(),
        depth=endpoint_qos.depth,
        reliability=endpoint_qos.reliability.name.lower(),
        durability=endpoint_qos.durability.name.lower(),
        deadline_ns=endpoint_qos.deadline.nanoseconds,
        lifespan_ns=endpoint_qos.lifespan.nanoseconds,
        liveliness=endpoint_qos.liveliness.name.lower(),
        liveliness_lease_duration_ns=endpoint_qos.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=endpoint_qos.avoid_ros_namespace_conventions,
    )


class _Sink:
    """Subscription callback of one topic: bytes + message info -> the bag."""

    def __init__(self, recorder: RecorderNode, topic: str, msg_class):
        self.recorder, self.topic, self.msg_class = recorder, topic, msg_class
        self.subscription = None

    def __call__(self, data: bytes, info: dict) -> None:
        rec = self.recorder
        rec.store(self.topic, data, info)
        # Take what else is queued on this topic now: one executor round per message costs
        # far more than the take itself.
        handle = self.subscription.handle
        with handle:
            for _ in range(_TAKE_BATCH):
                taken = handle.take_message(self.msg_class, True)
                if taken is None:
                    break
                rec.store(self.topic, taken[0], taken[1])


class RecorderNode(Node):
    """Records the graph's topics (see the module docstring; parameters in
    config/recorder.yaml)."""

    def __init__(self, **kwargs):
        super().__init__("recorder", **kwargs)
        declare_dataclass(self, RecorderOptions)
        refuse_unknown_parameters(self, "config/recorder.yaml")
        p = RecorderOptions(**read_dataclass(self, RecorderOptions))
        self.filter = TopicFilter.build(p.topics, p.regex, p.exclude)
        self.qos_depth = p.qos_depth
        config = WriterConfig(
            chunk_size=p.chunk_size_kb * 1024,
            compression=p.compression,
            flush_period_s=p.flush_period_s,
            max_file_size=int(p.max_bag_size_mb * 1e6),
            max_file_duration_s=p.max_bag_duration_s,
        )
        folder = p.bag_name or str(bag_folder(p.output_dir, p.name_prefix))
        if p.bag_name and "/" not in p.bag_name:
            folder = f"{p.output_dir}/{p.bag_name}"
        self.writer = BagWriter(folder, config, custom_data={"recorded_by": "ibrl recorder_node"})
        self._lock = threading.Lock()
        self._sinks: dict[str, _Sink] = {}
        self._ignored: set[str] = set()
        self._sim_time = self.get_parameter("use_sim_time").value
        self._clock = self.get_clock()
        self.received = 0
        self._discovery = self.create_timer(p.discovery_period_s, self.discover)
        self._flusher = self.create_timer(
            max(0.05, config.flush_period_s / 2 or 0.5), self.writer.flush_if_due
        )
        self.get_logger().info(f"recording into {self.writer.path}")
        self.discover()

    # ---- discovery ------------------------------------------------------------------
    def discover(self) -> None:
        """Subscribe to every new topic that passes the filter and has a publisher."""
        for name, types in self.get_topic_names_and_types():
            if name in self._sinks or name in self._ignored:
                continue
            if not self.filter.matches(name):
                self._ignored.add(name)
                continue
            publishers = self.get_publishers_info_by_topic(name)
            if not publishers:
                continue  # QoS unknown until someone publishes; try again next poll
            self._subscribe(name, types, publishers)

    def _subscribe(self, name: str, types: list[str], publishers) -> None:
        type_name = types[0]
        if len(types) > 1:
            self.get_logger().warning(f"{name} has several types {types}; recording {type_name}")
        try:
            cls = message_class(type_name)
        except (ImportError, AttributeError, ValueError) as exc:
            self.get_logger().error(f"not recording {name}: no Python type {type_name} ({exc})")
            self._ignored.add(name)
            return
        offered = [offered_qos(p.qos_profile) for p in publishers]
        reliability, durability = adapted_policies(offered)
        qos = adapted_qos(reliability, durability, self.qos_depth)
        type_hash = str(getattr(publishers[0], "topic_type_hash", "") or "")
        if not type_hash.startswith("RIHS01_"):
            type_hash = ""
        with self._lock:
            self.writer.add_topic(TopicInfo(name, type_name, "cdr", offered, type_hash))
        sink = _Sink(self, name, cls)
        sink.subscription = self.create_subscription(cls, name, sink, qos, raw=True)
        self._sinks[name] = sink
        self.get_logger().info(f"recording {name} [{type_name}] {reliability}/{durability}")

    # ---- messages -------------------------------------------------------------------
    def store(self, topic: str, data: bytes, info: dict) -> None:
        received = info.get("received_timestamp") or 0
        if self._sim_time or not received:
            received = self._clock.now().nanoseconds
        with self._lock:
            self.writer.write(
                topic,
                data,
                received,
                info.get("source_timestamp") or received,
                info.get("publication_sequence_number") or 0,
            )
        self.received += 1

    @property
    def recorded_topics(self) -> list[str]:
        return sorted(self._sinks)

    def drain(self, executor, quiet: float = 0.2, limit: float = 3.0) -> None:
        """Stop discovery and take what the middleware still holds: spin until no message
        came for `quiet` s (at most `limit` s, for a stack that keeps publishing)."""
        self.destroy_timer(self._discovery)
        start = last_change = time.monotonic()
        seen = self.received
        while time.monotonic() - start < limit:
            executor.spin_once(timeout_sec=0.02)
            now = time.monotonic()
            if self.received != seen:
                seen, last_change = self.received, now
            elif now - last_change >= quiet:
                break

    def close(self) -> None:
        with self._lock:
            self.writer.close()


DESCRIPTION = (
    "Record ROS 2 topics into a rosbag2 MCAP bag (bags/<prefix>_<time>/). Parameters (see "
    "config/recorder.yaml) come as --ros-args -p name:=value or --params-file; SIGINT/SIGTERM "
    "closes the bag."
)


def _record(process, nodes) -> None:
    process.spin()
    nodes[0].drain(process.executor)


def _close(nodes) -> None:
    node = nodes[0]
    node.close()
    counts = node.writer.counts
    print(f"recorder: wrote {sum(counts.values())} messages on {len(counts)} topics to "
          f"{node.writer.path}", flush=True)  # fmt: skip


def run(argv: list[str]) -> int:
    """Run the recorder until SIGINT/SIGTERM; argv as sys.argv (ROS args included). The
    signal handlers are restored afterwards, since `ibrl bag record` calls it in the CLI's
    process."""
    return node_main("recorder_node", DESCRIPTION,
                     lambda _args, context: RecorderNode(context=context), argv,
                     execute=_record, on_exit=_close, executors=("single",),
                     restore_signals=True)  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    return run(sys.argv if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
