"""rosbag2 bag writer (MCAP storage) for pre-serialized CDR messages. No ROS import.

The layout follows rosbag2's MCAP storage plugin, so `ros2 bag info|play`, Foxglove, rosbags
and mcap_ros2 open the result:
- a folder with `metadata.yaml` (rosbag2_bagfile_information, version 9) and one or more
  `<folder name>_<i>.mcap` files (split by size or duration);
- MCAP profile "ros2"; one schema per type, named `pkg/msg/Type`, encoding "ros2msg", holding
  the full definition text with dependencies (definitions.full_definition);
- one channel per topic, message encoding "cdr", metadata `offered_qos_profiles` (YAML) and
  `topic_type_hash` (RIHS01);
- messages with log_time = receive time, publish_time = send time (ns);
- zstd-compressed chunks (chunk CRCs on), message indexes and a summary at close, plus a
  "rosbag2" metadata record with the serialized metadata, as rosbag2 writes.

Crash safety: a chunk is completed and handed to the OS at least every `flush_period_s` and
metadata.yaml is rewritten (atomically) with the counts flushed so far, so after a SIGKILL
everything but the last `flush_period_s` of data can be recovered (recover.py).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.writer import CompressionType, Writer

from highway_sim.validation import param, validate
from ibrl_controller.bag import definitions
from ibrl_controller.bag.qos import dump_profiles

ROS_DISTRO = "kilted"
METADATA_VERSION = 9
LIBRARY = "ibrl_controller.bag (mcap-python)"
_COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": None}


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag, as rosbag2's TopicMetadata."""

    name: str
    type: str  # 'pkg/msg/Type' (also accepted: 'pkg/Type')
    serialization_format: str = "cdr"
    offered_qos_profiles: list[dict] = field(default_factory=list)  # qos.qos_dict() entries
    type_description_hash: str = ""

    def metadata_dict(self) -> dict:
        return {
            "name": self.name,
            "type": self.type,
            "serialization_format": self.serialization_format,
            "offered_qos_profiles": list(self.offered_qos_profiles),
            "type_description_hash": self.type_description_hash,
        }


@dataclass(frozen=True)
class WriterConfig:
    """How a bag is written. 0 disables a limit."""

    chunk_size: int = param(
        1024 * 1024, "[bytes] uncompressed chunk size before it is written", ge=1024
    )
    compression: str = param("zstd", "zstd | lz4 | none (per chunk)", choices=sorted(_COMPRESSIONS))
    flush_period_s: float = param(
        1.0, "[s, wall] longest time a received message stays in memory", ge=0.0, finite=False
    )
    max_file_size: int = param(0, "[bytes] start a new .mcap after this size", ge=0)
    max_file_duration_s: float = param(
        0.0, "[s, log time] start a new .mcap after this span", ge=0.0, finite=False
    )

    def __post_init__(self) -> None:
        validate(self, "{name} must be {failed}, got {value!r}")


@dataclass
class _FileStats:
    path: str
    start: int = 0
    end: int = 0
    count: int = 0

    def add(self, log_time: int) -> None:
        if self.count == 0 or log_time < self.start:
            self.start = log_time
        self.end = max(self.end, log_time)
        self.count += 1

    def metadata_dict(self) -> dict:
        return {
            "path": self.path,
            "starting_time": {"nanoseconds_since_epoch": self.start},
            "duration": {"nanoseconds": self.end - self.start},
            "message_count": self.count,
        }


@dataclass
class _Topic:
    info: TopicInfo
    definition: str
    encoding: str
    count: int = 0
    flushed: int = 0  # messages handed to the OS (what metadata.yaml reports)
    channel_id: int = 0  # in the current file


class BagWriter:
    """Write a rosbag2 MCAP bag into folder `path` (created; must not exist or be empty).

    >>> with BagWriter("bags/run") as bag:
    ...     bag.add_topic(TopicInfo("/vehicle/state", "ibrl_msgs/msg/VehicleState"))
    ...     bag.write("/vehicle/state", cdr_bytes, log_time=t_ns)
    """

    def __init__(
        self,
        path: str | os.PathLike,
        config: WriterConfig | None = None,
        *,
        definition_source: Callable[[str], str] = definitions.full_definition,
        custom_data: dict[str, str] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.path = Path(path)
        self.config = config or WriterConfig()
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise FileExistsError(f"bag folder {self.path} already exists and is not empty")
        self.path.mkdir(parents=True, exist_ok=True)
        self._definition_source = definition_source
        self._custom_data = dict(custom_data or {})
        self._clock = clock
        self._topics: dict[str, _Topic] = {}
        self._schema_ids: dict[str, int] = {}  # type -> schema id, current file
        self._files: list[_FileStats] = []
        self._mcap: Writer | None = None
        self._stream = None
        self._unflushed = 0
        self._last_flush = clock()
        self._closed = False
        self._open_file()
        self.write_metadata()

    # ---- public API -------------------------------------------------------------------
    @property
    def topics(self) -> dict[str, TopicInfo]:
        return {name: t.info for name, t in self._topics.items()}

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic (including those not yet flushed)."""
        return {name: t.count for name, t in self._topics.items()}

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self._topics.values())

    @property
    def files(self) -> list[Path]:
        return [self.path / f.path for f in self._files]

    def add_topic(
        self, topic: TopicInfo, definition: str | None = None, encoding: str = "ros2msg"
    ) -> None:
        """Register a topic. `definition` (the schema text) defaults to the installed .msg
        definition of the type; a type without one is recorded with an empty schema."""
        if self._closed:
            raise ValueError("bag is closed")
        if topic.name in self._topics:
            if self._topics[topic.name].info.type != definitions.normalize_type(topic.type):
                raise ValueError(
                    f"topic {topic.name!r} already registered with type "
                    f"{self._topics[topic.name].info.type}, not {topic.type}"
                )
            return
        type_name = definitions.normalize_type(topic.type)
        hash_ = topic.type_description_hash or definitions.type_hash(type_name)
        info = TopicInfo(
            topic.name,
            type_name,
            topic.serialization_format,
            list(topic.offered_qos_profiles),
            hash_,
        )
        if definition is None:
            try:
                definition = self._definition_source(type_name)
            except (definitions.DefinitionNotFoundError, ValueError):
                definition = ""  # still recorded; decoders without the type cannot decode it
        entry = _Topic(info, definition, encoding)
        self._topics[topic.name] = entry
        self._register(entry)

    def write(
        self,
        topic: str,
        data: bytes,
        log_time: int,
        publish_time: int | None = None,
        sequence: int = 0,
    ) -> None:
        """Append one serialized message; log_time/publish_time in ns."""
        entry = self._topics.get(topic)
        if entry is None:
            raise KeyError(f"topic {topic!r} was not added to the bag (add_topic first)")
        stats = self._files[-1]
        span = self.config.max_file_duration_s
        if span and stats.count and log_time - stats.start >= span * 1e9:
            self._roll()
            stats = self._files[-1]
        self._mcap.add_message(
            entry.channel_id,
            log_time,
            data,
            log_time if publish_time is None else publish_time,
            sequence & 0xFFFFFFFF,
        )
        entry.count += 1
        stats.add(log_time)
        self._unflushed += 1
        period = self.config.flush_period_s
        if period and self._clock() - self._last_flush >= period:
            self.flush()
        elif self.config.max_file_size and self._stream.tell() >= self.config.max_file_size:
            self._roll()

    def flush(self) -> None:
        """Complete the open chunk, hand it to the OS and update metadata.yaml."""
        self._last_flush = self._clock()
        if self._closed or not self._unflushed:
            return
        self._mcap.flush()
        self._unflushed = 0
        for entry in self._topics.values():
            entry.flushed = entry.count
        self.write_metadata()
        if self.config.max_file_size and self._stream.tell() >= self.config.max_file_size:
            self._roll()

    def flush_if_due(self) -> None:
        """flush() when `flush_period_s` has passed since the last one (for idle timers)."""
        period = self.config.flush_period_s
        if period and self._clock() - self._last_flush >= period:
            self.flush()

    def close(self) -> None:
        """Finish the .mcap (summary, indexes) and write the final metadata.yaml."""
        if self._closed:
            return
        self._close_file()
        self._closed = True
        for entry in self._topics.values():
            entry.flushed = entry.count
        self.write_metadata()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- metadata ---------------------------------------------------------------------
    def metadata(self) -> dict:
        """rosbag2_bagfile_information of what has been flushed (all of it once closed)."""
        counted = [f for f in self._files if f.count]
        start = min((f.start for f in counted), default=0)
        end = max((f.end for f in counted), default=0)
        return {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": end - start},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": sum(t.flushed for t in self._topics.values()),
            "topics_with_message_count": [
                {"topic_metadata": t.info.metadata_dict(), "message_count": t.flushed}
                for t in self._topics.values()
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [f.path for f in self._files],
            "files": [f.metadata_dict() for f in self._files],
            "custom_data": dict(self._custom_data),
            "ros_distro": ROS_DISTRO,
        }

    def write_metadata(self) -> None:
        write_metadata_yaml(self.path, self.metadata())

    # ---- files ------------------------------------------------------------------------
    def _open_file(self) -> None:
        name = f"{self.path.name}_{len(self._files)}.mcap"
        self._stream = open(self.path / name, "wb")  # noqa: SIM115 - closed in _close_file
        self._mcap = Writer(
            self._stream,
            chunk_size=self.config.chunk_size,
            compression=_COMPRESSIONS[self.config.compression] or CompressionType.NONE,
        )
        self._mcap.start(profile="ros2", library=LIBRARY)
        self._files.append(_FileStats(name))
        self._schema_ids = {}
        for entry in self._topics.values():
            self._register(entry)

    def _register(self, entry: _Topic) -> None:
        info = entry.info
        schema_id = self._schema_ids.get(info.type)
        if schema_id is None:
            schema_id = self._mcap.register_schema(
                info.type, entry.encoding, entry.definition.encode("utf-8")
            )
            self._schema_ids[info.type] = schema_id
        entry.channel_id = self._mcap.register_channel(
            info.name,
            info.serialization_format,
            schema_id,
            {
                "offered_qos_profiles": dump_profiles(info.offered_qos_profiles),
                "topic_type_hash": info.type_description_hash,
            },
        )

    def _close_file(self) -> None:
        for entry in self._topics.values():
            entry.flushed = entry.count
        meta = self.metadata()
        self._mcap.add_metadata(
            "rosbag2",
            {"serialized_metadata": yaml.safe_dump(meta, sort_keys=False)},
        )
        self._mcap.finish()
        self._stream.close()
        self._unflushed = 0

    def _roll(self) -> None:
        self._close_file()
        self._open_file()
        self.write_metadata()


def write_metadata_yaml(folder: str | os.PathLike, info: dict) -> Path:
    """Write metadata.yaml atomically (a reader never sees half a file)."""
    path = Path(folder) / "metadata.yaml"
    tmp = path.with_suffix(".yaml.tmp")
    text = yaml.safe_dump(
        {"rosbag2_bagfile_information": info}, sort_keys=False, default_flow_style=False
    )
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)
    return path
