"""Read rosbag2 MCAP bags (a bag folder or a single .mcap file) without ROS.

Messages come back as raw CDR bytes (`messages`) or decoded with mcap_ros2's pure-Python
decoder (`decoded`), which works for any type whose definition the bag embeds, custom types
included. A truncated (recorder killed), corrupt or missing bag raises BagError with what is
wrong and, for truncation, the command that repairs it.
"""

from __future__ import annotations

import heapq
import itertools
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap_ros2.decoder import DecoderFactory

from ibrl_controller.bag.qos import load_profiles

MAGIC = b"\x89MCAP0\r\n"
_FOOTER_RECORD = 1 + 8 + 20  # opcode, length, summary_start, summary_offset_start, crc


class BagError(Exception):
    """A bag cannot be read: missing, truncated or corrupt. The message says which and how to
    fix it where that is possible."""


@dataclass(frozen=True)
class BagTopic:
    """One topic of a bag."""

    name: str
    type: str  # 'pkg/msg/Type'
    message_count: int
    serialization_format: str = "cdr"
    offered_qos_profiles: list[dict] = field(default_factory=list)
    type_description_hash: str = ""
    definition: str = ""  # schema text (ros2msg, dependencies included)
    definition_encoding: str = "ros2msg"


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: CDR bytes and its times (ns)."""

    topic: str
    type: str
    log_time: int  # receive time (the recorder's clock: wall or sim time)
    publish_time: int
    data: bytes
    sequence: int = 0


def _damaged(path: Path, what: str) -> BagError:
    return BagError(
        f"{path}: {what}. If the recorder was killed, recover the data written so far with: "
        f"ibrl bag recover {path.parent if path.suffix == '.mcap' else path}"
    )


def check_mcap_complete(path: Path) -> None:
    """Raise BagError unless `path` starts and ends like a finished MCAP file."""
    try:
        size = path.stat().st_size
        with path.open("rb") as f:
            head = f.read(len(MAGIC))
            if size >= len(MAGIC) * 2 + _FOOTER_RECORD:
                f.seek(-len(MAGIC), os.SEEK_END)
                tail = f.read(len(MAGIC))
            else:
                tail = b""
    except OSError as exc:
        raise BagError(f"{path}: cannot read: {exc}") from exc
    if size == 0:
        raise _damaged(path, "is empty")
    if head != MAGIC:
        raise BagError(f"{path}: not an MCAP file (bad magic bytes)")
    if tail != MAGIC:
        raise _damaged(path, "is truncated (no MCAP footer; the writer did not close it)")


class _McapFile:
    """One finished .mcap file of a bag, summary read."""

    def __init__(self, path: Path):
        self.path = path
        check_mcap_complete(path)
        self._file = path.open("rb")
        try:
            self.reader = SeekingReader(
                self._file, validate_crcs=True, decoder_factories=[DecoderFactory()]
            )
            self.summary = self.reader.get_summary()
            self.header = self.reader.get_header()
        except (McapError, ValueError, EOFError, KeyError) as exc:
            self._file.close()
            raise _damaged(path, f"has a corrupt index or summary ({exc})") from exc
        if self.summary is None or self.summary.statistics is None:
            self._file.close()
            raise _damaged(path, "has no summary section")
        if self.header.profile != "ros2":
            self._file.close()
            raise BagError(f"{path}: MCAP profile is {self.header.profile!r}, not 'ros2'")

    def close(self) -> None:
        self._file.close()


def _find_files(path: Path) -> tuple[Path, dict | None, list[Path]]:
    """(bag folder, metadata or None, .mcap files) for a folder or a single .mcap."""
    if not path.exists():
        raise BagError(f"{path}: no such bag (folder or .mcap file)")
    if path.is_file():
        if path.suffix != ".mcap":
            raise BagError(f"{path}: not a bag (expected a folder or a .mcap file)")
        return path.parent, None, [path]
    meta_path = path / "metadata.yaml"
    metadata = None
    if meta_path.is_file():
        try:
            loaded = yaml.safe_load(meta_path.read_text(encoding="utf-8"))
            metadata = loaded["rosbag2_bagfile_information"]
        except (yaml.YAMLError, KeyError, TypeError, OSError) as exc:
            raise BagError(f"{meta_path}: not a rosbag2 metadata file ({exc})") from exc
        storage = metadata.get("storage_identifier")
        if storage != "mcap":
            raise BagError(f"{path}: storage {storage!r} is not supported (only mcap)")
        files = [path / p for p in metadata.get("relative_file_paths", [])]
        missing = [p for p in files if not p.is_file()]
        if missing:
            raise BagError(
                f"{path}: metadata.yaml lists files that are missing: "
                + ", ".join(p.name for p in missing)
            )
    else:
        files = sorted(path.glob("*.mcap"), key=_file_index)
    if not files:
        raise BagError(f"{path}: no .mcap file in the bag folder")
    return path, metadata, files


def _file_index(p: Path) -> tuple[int, str]:
    stem = p.stem.rsplit("_", 1)
    return (int(stem[1]) if len(stem) == 2 and stem[1].isdigit() else 0, p.name)


class BagReader:
    """A finished bag, opened for reading (a context manager; close() releases the files).

    Attributes: path, metadata (the parsed metadata.yaml, or None when the bag has none),
    files, topics {name: BagTopic}, message_count, start_time, end_time (ns), duration (s).
    """

    def __init__(self, path: str | os.PathLike):
        self.path, self.metadata, self.files = _find_files(Path(path))
        self._mcaps: list[_McapFile] = []
        try:
            for f in self.files:
                self._mcaps.append(_McapFile(f))
        except BagError:
            self.close()
            raise
        self.topics = self._collect_topics()
        stats = [m.summary.statistics for m in self._mcaps if m.summary.statistics.message_count]
        self.message_count = sum(s.message_count for s in stats)
        self.start_time = min((s.message_start_time for s in stats), default=0)
        self.end_time = max((s.message_end_time for s in stats), default=0)

    @property
    def duration(self) -> float:
        """[s] from the first to the last message's log time."""
        return (self.end_time - self.start_time) / 1e9

    def _collect_topics(self) -> dict[str, BagTopic]:
        counts: dict[str, int] = {}
        first: dict[str, tuple] = {}
        for m in self._mcaps:
            channel_counts = m.summary.statistics.channel_message_counts
            for cid, channel in m.summary.channels.items():
                counts[channel.topic] = counts.get(channel.topic, 0) + channel_counts.get(cid, 0)
                if channel.topic not in first:
                    first[channel.topic] = (channel, m.summary.schemas.get(channel.schema_id))
        topics = {}
        for name, (channel, schema) in first.items():
            topics[name] = BagTopic(
                name=name,
                type=schema.name if schema else "",
                message_count=counts[name],
                serialization_format=channel.message_encoding,
                offered_qos_profiles=load_profiles(channel.metadata.get("offered_qos_profiles")),
                type_description_hash=channel.metadata.get("topic_type_hash", ""),
                definition=schema.data.decode("utf-8", "replace") if schema else "",
                definition_encoding=schema.encoding if schema else "",
            )
        return topics

    def _iter(self, topics: Iterable[str] | None, start: int | None, end: int | None, decode,
              log_time_order: bool = True):  # fmt: skip
        wanted = None if topics is None else list(topics)
        unknown = [] if wanted is None else [t for t in wanted if t not in self.topics]
        if unknown:
            raise BagError(f"{self.path}: no topic {', '.join(unknown)} in the bag")

        def one(m: _McapFile):
            kwargs = {"starting_at": start, "ending_before": end, "log_time_order": log_time_order}
            it = (
                m.reader.iter_decoded_messages(wanted, **kwargs)
                if decode
                else m.reader.iter_messages(wanted, **kwargs)
            )
            try:
                yield from it
            except (McapError, ValueError, EOFError, KeyError) as exc:
                raise _damaged(m.path, f"is corrupt ({type(exc).__name__}: {exc})") from exc
            except Exception as exc:  # zstd/lz4 decompression errors have their own types
                if type(exc).__module__.split(".")[0] in {"zstandard", "lz4", "zstd"}:
                    raise _damaged(m.path, f"has a corrupt chunk ({exc})") from exc
                raise

        streams = [one(m) for m in self._mcaps]
        if len(streams) == 1:
            return streams[0]
        if not log_time_order:
            return itertools.chain(*streams)
        return heapq.merge(*streams, key=lambda item: item[2].log_time)

    def messages(
        self,
        topics: Iterable[str] | None = None,
        start_time: int | None = None,
        end_time: int | None = None,
    ) -> Iterator[BagMessage]:
        """Raw messages in log-time order, optionally of some topics, in [start, end) ns."""
        for schema, channel, msg in self._iter(topics, start_time, end_time, decode=False):
            yield BagMessage(
                channel.topic,
                schema.name if schema else "",
                msg.log_time,
                msg.publish_time,
                msg.data,
                msg.sequence,
            )

    def decoded(
        self,
        topics: Iterable[str] | None = None,
        start_time: int | None = None,
        end_time: int | None = None,
        log_time_order: bool = True,
    ) -> Iterator[tuple[BagMessage, Any]]:
        """(BagMessage, decoded message) pairs; fields are attributes named as in the .msg
        (nested messages too), decoded from the embedded definitions, no ROS needed. Without
        log_time_order the messages come in file order (cheaper: no merge of the chunks)."""
        for item in self._iter(topics, start_time, end_time, True, log_time_order):
            schema, channel, msg, obj = (
                item.schema,
                item.channel,
                item.message,
                item.decoded_message,
            )
            bag_msg = BagMessage(
                channel.topic,
                schema.name if schema else "",
                msg.log_time,
                msg.publish_time,
                msg.data,
                msg.sequence,
            )
            yield bag_msg, obj

    def close(self) -> None:
        for m in self._mcaps:
            m.close()
        self._mcaps = []

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_bag(path: str | os.PathLike) -> BagReader:
    """Open a finished bag (folder with metadata.yaml, folder of .mcap files, or one .mcap)."""
    return BagReader(path)


__all__ = ["BagError", "BagMessage", "BagReader", "BagTopic", "open_bag"]
