"""`ibrl bag recover`: repair a bag whose recorder died (SIGKILL, power loss, full disk).

A killed recorder leaves .mcap files without their summary and footer, possibly ending in a
half-written record. The recorder completes a chunk at least every flush period, so everything
up to the last completed chunk is on disk. Recovery streams each damaged file record by record
(no index needed) until the truncation point, keeps every complete chunk whose CRC checks,
rewrites a valid, indexed .mcap from them, keeps the damaged original as `<file>.damaged`,
and rewrites metadata.yaml from what the files now hold. It reports what was lost.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from ibrl_controller.bag.reader import BagError, BagReader, check_mcap_complete
from ibrl_controller.bag.writer import LIBRARY, METADATA_VERSION, ROS_DISTRO, write_metadata_yaml

_RECORD_LIMIT = 1 << 30  # a garbage length in a torn record must not allocate gigabytes


@dataclass
class FileRecovery:
    """What recovery found in one .mcap file."""

    name: str
    intact: bool
    messages: int = 0
    size_bytes: int = 0
    kept_bytes: int = 0  # end of the last complete record
    damaged_chunks: int = 0
    first_log_time: int = 0
    last_log_time: int = 0
    problem: str = ""
    backup: str = ""


@dataclass
class RecoveryReport:
    path: str
    files: list[FileRecovery] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)  # per topic, after recovery
    expected: dict[str, int] = field(default_factory=dict)  # from the old metadata.yaml
    warnings: list[str] = field(default_factory=list)

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    @property
    def repaired(self) -> bool:
        return any(not f.intact for f in self.files)

    def text(self) -> str:
        lines = [f"Bag: {self.path}"]
        for f in self.files:
            if f.intact:
                lines.append(f"  {f.name}: intact, {f.messages} messages")
            else:
                lines.append(
                    f"  {f.name}: {f.problem}; recovered {f.messages} messages "
                    f"({f.kept_bytes} of {f.size_bytes} bytes readable"
                    + (f", {f.damaged_chunks} damaged chunks skipped" if f.damaged_chunks else "")
                    + (f"); original kept as {f.backup}" if f.backup else ")")
                )
        lines.append(f"  total: {self.message_count} messages on {len(self.counts)} topics")
        lines += [f"WARNING: {w}" for w in self.warnings]
        return "\n".join(lines)


def _salvage(path: Path) -> tuple[list[Schema], list[Channel], list[Message], FileRecovery]:
    """Every complete record of a (possibly truncated) .mcap, read front to back."""
    size = path.stat().st_size
    report = FileRecovery(path.name, intact=False, size_bytes=size)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[Message] = []

    def take(record) -> None:
        if isinstance(record, Schema):
            schemas.setdefault(record.id, record)
        elif isinstance(record, Channel):
            channels.setdefault(record.id, record)
        elif isinstance(record, Message):
            messages.append(record)

    with path.open("rb") as f:
        reader = StreamReader(f, emit_chunks=True, record_size_limit=_RECORD_LIMIT)
        try:
            for record in reader.records:
                if isinstance(record, Chunk):
                    try:
                        for inner in breakup_chunk(record, validate_crc=True):
                            take(inner)
                    except Exception as exc:  # CRC mismatch, zstd/lz4 error, torn record
                        report.damaged_chunks += 1
                        report.problem = f"damaged chunk ({type(exc).__name__})"
                else:
                    take(record)
                report.kept_bytes = f.tell()
            report.problem = report.problem or "complete but unreadable summary"
        except Exception as exc:  # EndOfFile, InvalidMagic, struct.error: the truncation point
            report.problem = (
                "truncated (no footer)"
                if report.kept_bytes
                else f"unreadable from the start ({type(exc).__name__})"
            )
    messages.sort(key=lambda m: m.log_time)
    report.messages = len(messages)
    if messages:
        report.first_log_time, report.last_log_time = messages[0].log_time, messages[-1].log_time
    return list(schemas.values()), list(channels.values()), messages, report


def _plan(path: Path) -> tuple[Path, FileRecovery, tuple | None]:
    """(path, what was found, None if the file is intact else its salvaged records)."""
    try:
        check_mcap_complete(path)
        with BagReader(path) as bag:
            for _ in bag.messages():
                pass
            count = bag.message_count
        size = path.stat().st_size
        return path, FileRecovery(path.name, True, count, size, size), None
    except BagError:
        pass
    schemas, channels, messages, fr = _salvage(path)
    return path, fr, (schemas, channels, messages)


def _rewrite(path: Path, schemas, channels, messages, report: FileRecovery, lost: list[str]):
    """Write the salvaged records as a complete, indexed .mcap at `path` (atomically)."""
    tmp = path.with_suffix(".mcap.tmp")
    with tmp.open("wb") as out:
        writer = Writer(out, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library=LIBRARY)
        schema_ids = {}
        for s in schemas:
            schema_ids[s.id] = writer.register_schema(s.name, s.encoding, s.data)
        channel_ids = {}
        for c in channels:
            if c.schema_id and c.schema_id not in schema_ids:
                lost.append(f"{path.name}: schema of {c.topic} was in a lost chunk")
                continue
            channel_ids[c.id] = writer.register_channel(
                c.topic, c.message_encoding, schema_ids.get(c.schema_id, 0), dict(c.metadata)
            )
        orphans = 0
        for m in messages:
            cid = channel_ids.get(m.channel_id)
            if cid is None:
                orphans += 1
                continue
            writer.add_message(cid, m.log_time, m.data, m.publish_time, m.sequence)
        if orphans:
            lost.append(
                f"{path.name}: {orphans} messages dropped: their channel was in a lost chunk"
            )
            report.messages -= orphans
        writer.finish()
    os.replace(tmp, path)


def _file_summary(path: Path) -> tuple[dict, dict[str, dict]]:
    """(files entry, {topic: topics_with_message_count entry}) of one complete .mcap."""
    with path.open("rb") as f:
        summary = SeekingReader(f).get_summary()
    stats = summary.statistics
    start, end = (
        (stats.message_start_time, stats.message_end_time) if stats.message_count else (0, 0)
    )
    topics = {}
    for cid, c in summary.channels.items():
        schema = summary.schemas.get(c.schema_id)
        topics[c.topic] = {
            "topic_metadata": {
                "name": c.topic,
                "type": schema.name if schema else "",
                "serialization_format": c.message_encoding,
                "offered_qos_profiles": yaml.safe_load(
                    c.metadata.get("offered_qos_profiles") or "[]"
                )
                or [],
                "type_description_hash": c.metadata.get("topic_type_hash", ""),
            },
            "message_count": stats.channel_message_counts.get(cid, 0),
        }
    entry = {
        "path": path.name,
        "starting_time": {"nanoseconds_since_epoch": start},
        "duration": {"nanoseconds": end - start},
        "message_count": stats.message_count,
    }
    return entry, topics


def metadata_from_files(folder: Path, files: list[Path], custom_data: dict | None = None) -> dict:
    """rosbag2_bagfile_information (version 9) computed from complete .mcap files."""
    entries, topics = [], {}
    for path in files:
        entry, file_topics = _file_summary(path)
        entries.append(entry)
        for name, t in file_topics.items():
            if name in topics:
                topics[name]["message_count"] += t["message_count"]
            else:
                topics[name] = t
    counted = [e for e in entries if e["message_count"]]
    start = min((e["starting_time"]["nanoseconds_since_epoch"] for e in counted), default=0)
    end = max(
        (
            e["starting_time"]["nanoseconds_since_epoch"] + e["duration"]["nanoseconds"]
            for e in counted
        ),
        default=0,
    )
    return {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": end - start},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(e["message_count"] for e in entries),
        "topics_with_message_count": list(topics.values()),
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [p.name for p in files],
        "files": entries,
        "custom_data": dict(custom_data or {}),
        "ros_distro": ROS_DISTRO,
    }


def _old_metadata(folder: Path) -> dict | None:
    try:
        return yaml.safe_load((folder / "metadata.yaml").read_text(encoding="utf-8"))[
            "rosbag2_bagfile_information"
        ]
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return None


def recover_bag(path: str | os.PathLike, keep_backup: bool = True) -> RecoveryReport:
    """Repair the bag folder `path` in place; returns what was recovered and lost.

    Intact files are left as they are. A damaged file is replaced by a valid one holding
    every message that could be read (the original is kept as `<file>.damaged` unless
    keep_backup is False). metadata.yaml is rewritten to match. Raises BagError when the
    folder holds no .mcap file or nothing at all could be recovered.
    """
    folder = Path(path)
    if folder.is_file() and folder.suffix == ".mcap":
        folder = folder.parent
    if not folder.is_dir():
        raise BagError(f"{folder}: no such bag folder")
    old = _old_metadata(folder)
    listed = [folder / p for p in (old or {}).get("relative_file_paths", [])]
    on_disk = sorted(folder.glob("*.mcap"))
    files = [p for p in listed if p.is_file()] + [p for p in on_disk if p not in listed]
    report = RecoveryReport(str(folder))
    for p in listed:
        if not p.is_file():
            report.warnings.append(
                f"{p.name} is listed in metadata.yaml but missing: its data is lost"
            )
    if not files:
        raise BagError(f"{folder}: no .mcap file to recover")
    if old:
        report.expected = {
            t["topic_metadata"]["name"]: int(t.get("message_count", 0))
            for t in old.get("topics_with_message_count", [])
        }

    # read everything first: when nothing can be recovered, nothing on disk is changed
    plans = [_plan(p) for p in files]
    report.files = [fr for _, fr, _ in plans]
    if not any(salvage is None or salvage[2] or salvage[1] for _, _, salvage in plans):
        problems = "; ".join(f"{fr.name}: {fr.problem}" for fr in report.files)
        raise BagError(f"{folder}: nothing could be recovered ({problems}); nothing was changed")
    kept: list[Path] = []
    for p, fr, salvage in plans:
        if salvage is None:  # intact
            kept.append(p)
            continue
        schemas, channels, messages = salvage
        if not messages and not channels:
            if keep_backup:
                fr.backup = p.name + ".damaged"
                os.replace(p, p.with_name(fr.backup))
            else:
                p.unlink()
            report.warnings.append(
                f"{p.name}: nothing readable ({fr.problem}); "
                + (f"moved to {fr.backup}" if fr.backup else "deleted")
            )
            continue
        if keep_backup:
            fr.backup = p.name + ".damaged"
            # copy first: the rewrite replaces p atomically, the backup keeps the original bytes
            p.with_name(fr.backup).write_bytes(p.read_bytes())
        _rewrite(p, schemas, channels, messages, fr, report.warnings)
        kept.append(p)
        if fr.kept_bytes < fr.size_bytes:
            report.warnings.append(
                f"{p.name}: {fr.size_bytes - fr.kept_bytes} bytes after the last complete record "
                "were discarded (an incomplete record at the end of the file)"
            )
        if fr.damaged_chunks:
            report.warnings.append(
                f"{p.name}: {fr.damaged_chunks} damaged chunks skipped: their messages are lost"
            )

    custom = (old or {}).get("custom_data") or {}
    metadata = metadata_from_files(folder, kept, custom)
    write_metadata_yaml(folder, metadata)
    report.counts = {
        t["topic_metadata"]["name"]: t["message_count"]
        for t in metadata["topics_with_message_count"]
    }
    if report.repaired:
        short = {
            name: n - report.counts.get(name, 0)
            for name, n in report.expected.items()
            if report.counts.get(name, 0) < n
        }
        if short:
            report.warnings.append(
                "fewer messages than the last metadata.yaml reported as written: "
                + ", ".join(f"{name} -{n}" for name, n in sorted(short.items()))
            )
        last = max((f.last_log_time for f in report.files), default=0)
        if any(f.problem.startswith("truncated") for f in report.files):
            report.warnings.append(
                "a file ends without its footer (the recorder was stopped by a kill or a crash): "
                "messages received after its last completed chunk were still in the recorder's "
                "memory and are lost (at most one flush period, 1 s by default); the last "
                f"recovered message has log time {last / 1e9:.3f} s"
            )
    return report
