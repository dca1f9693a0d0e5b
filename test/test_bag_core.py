"""Bag core without a ROS graph: definitions, writer -> two independent readers (rosbags and
mcap_ros2) and ours, splitting, truncation/corruption/recovery, info, the replay core."""

from __future__ import annotations

import shutil
import threading
import time
from pathlib import Path

import pytest
import yaml
from rclpy.serialization import serialize_message

from ibrl_controller.bag import definitions
from ibrl_controller.bag.info import bag_info, format_info
from ibrl_controller.bag.player import PlayConfig, Player
from ibrl_controller.bag.qos import adapted_policies, qos_dict
from ibrl_controller.bag.reader import BagError, BagReader
from ibrl_controller.bag.recover import recover_bag
from ibrl_controller.bag.selection import TopicFilter, bag_folder
from ibrl_controller.bag.writer import BagWriter, TopicInfo, WriterConfig
from msg_samples import MESSAGE_TYPES, as_plain, message_class, sample

T0 = 1_700_000_000_000_000_000  # ns


def plain(obj):
    """Nested plain form of a decoded message of rosbags or mcap_ros2 (attribute objects)."""
    if isinstance(obj, (str, bytes, int, float, bool)) or obj is None:
        return obj
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    fields = getattr(obj, "__slots__", None) or [k for k in vars(obj) if not k.startswith("_")]
    # constants (upper case) are class attributes, not fields
    return {f: plain(getattr(obj, f)) for f in fields if not f.startswith("_") and not f.isupper()}


def cdr_plain(bag_message):
    """A recorded message's content, deserialised by rclpy (CDR padding bytes are not
    deterministic, so bytes are compared through their content)."""
    from rclpy.serialization import deserialize_message

    from ibrl_controller.bag.recorder_node import message_class as cls_of

    return as_plain(deserialize_message(bag_message.data, cls_of(bag_message.type)))


def comparable(d):
    """Drop fields only one side carries (rosbags adds __msgtype__), keep the rest."""
    if isinstance(d, dict):
        return {k: comparable(v) for k, v in d.items() if not k.startswith("__")}
    if isinstance(d, list):
        return [comparable(v) for v in d]
    return d


def sample_messages(n_per_type: int = 3):
    """(topic, type, message, log_time) of every ibrl_msgs type plus std_msgs/String."""
    from std_msgs.msg import String

    out, t = [], T0
    for k in range(n_per_type):
        for name in MESSAGE_TYPES:
            out.append(
                (f"/test/{name}", f"ibrl_msgs/msg/{name}", sample(message_class(name), k), t)
            )
            t += 10_000_000
        out.append(("/chatter", "std_msgs/msg/String", String(data=f"hello {k} ä"), t))
        t += 10_000_000
    return out


def write_bag(path: Path, messages, config: WriterConfig | None = None) -> Path:
    with BagWriter(path, config) as bag:
        for topic, type_name, msg, t in messages:
            bag.add_topic(TopicInfo(topic, type_name, offered_qos_profiles=[qos_dict()]))
            bag.write(topic, serialize_message(msg), t, t - 1000)
    return path


@pytest.fixture
def samples():
    return sample_messages()


@pytest.fixture
def bag(tmp_path, samples):
    return write_bag(tmp_path / "run", samples)


# ---- definitions -------------------------------------------------------------------------
def test_full_definition_embeds_every_dependency_once_in_rosbag2_format():
    text = definitions.full_definition("ibrl_msgs/msg/Transition")
    own = (Path(definitions.definition_file("ibrl_msgs/msg/Transition"))).read_text()
    assert text.startswith(own)
    delim = "\n" + "=" * 80 + "\n"
    assert text.count(delim + "MSG: std_msgs/Header\n") == 1
    assert text.count(delim + "MSG: builtin_interfaces/Time\n") == 1
    assert text.index("MSG: std_msgs/Header") < text.index("MSG: builtin_interfaces/Time")


def test_constants_and_primitives_are_not_dependencies():
    deps = definitions.field_types(
        "string REASON=timeout  # c\nfloat64[] x\npkg2/Foo[3] f\nBar b # Baz/q z\nstring<=5 s\n",
        "pkg",
    )
    assert deps == {"pkg2/Foo", "pkg/Bar"}


def test_unknown_type_and_bad_name_raise_clearly():
    with pytest.raises(definitions.DefinitionNotFoundError, match="no_such_pkg"):
        definitions.full_definition("no_such_pkg/msg/Thing")
    with pytest.raises(ValueError, match="pkg/msg/Type"):
        definitions.split_type("not a type")
    assert definitions.type_hash("ibrl_msgs/msg/Reward").startswith("RIHS01_")


# ---- writer -> readers ----------------------------------------------------------------------
def test_bag_reads_back_identically_with_rosbags(bag, samples):
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        got = [
            (c.topic, c.msgtype, t, comparable(plain(reader.deserialize(raw, c.msgtype))))
            for c, t, raw in reader.messages()
        ]
        assert {c.topic: c.msgcount for c in reader.connections} == {
            topic: sum(1 for s in samples if s[0] == topic) for topic, *_ in samples
        }
    want = [(topic, type_name, t, as_plain(msg)) for topic, type_name, msg, t in samples]
    assert got == want


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_bag_reads_back_identically_with_mcap_ros2(bag, samples):
    from mcap_ros2.reader import read_ros2_messages

    got = [
        (m.channel.topic, m.schema.name, m.log_time_ns, m.publish_time_ns, plain(m.ros_msg))
        for m in read_ros2_messages(str(bag / "run_0.mcap"))
    ]
    want = [(topic, ty, t, t - 1000, as_plain(msg)) for topic, ty, msg, t in samples]
    assert got == want


def test_our_reader_gives_bytes_times_and_decoded_fields(bag, samples):
    with BagReader(bag) as reader:
        assert reader.message_count == len(samples)
        raw = list(reader.messages())
        assert [(m.topic, m.type, m.log_time, m.publish_time) for m in raw] == [
            (topic, ty, t, t - 1000) for topic, ty, _, t in samples
        ]
        assert [cdr_plain(m) for m in raw] == [as_plain(msg) for _, _, msg, _ in samples]
        state = reader.topics["/test/VehicleState"]
        assert state.type == "ibrl_msgs/msg/VehicleState"
        assert state.offered_qos_profiles[0]["reliability"] == "reliable"
        assert state.type_description_hash.startswith("RIHS01_")
        decoded = [plain(obj) for _, obj in reader.decoded(["/test/TrialResult"])]
    assert decoded == [as_plain(m) for topic, _, m, _ in samples if topic == "/test/TrialResult"]


def test_metadata_yaml_is_rosbag2_version_9(bag, samples):
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9
    assert meta["storage_identifier"] == "mcap"
    assert meta["ros_distro"] == "kilted"
    assert meta["relative_file_paths"] == ["run_0.mcap"]
    assert meta["message_count"] == len(samples)
    assert meta["starting_time"]["nanoseconds_since_epoch"] == samples[0][3]
    assert meta["duration"]["nanoseconds"] == samples[-1][3] - samples[0][3]
    assert meta["compression_format"] == "" and meta["compression_mode"] == ""
    topic = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    reward = topic["/test/Reward"]
    assert reward["message_count"] == 3
    assert set(reward["topic_metadata"]) == {
        "name",
        "type",
        "serialization_format",
        "offered_qos_profiles",
        "type_description_hash",
    }
    assert reward["topic_metadata"]["serialization_format"] == "cdr"
    assert reward["topic_metadata"]["offered_qos_profiles"][0]["durability"] == "volatile"
    assert meta["files"][0]["message_count"] == len(samples)


def test_mcap_follows_the_ros2_profile(bag):
    from mcap.reader import make_reader

    with (bag / "run_0.mcap").open("rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert "ibrl_msgs/msg/VehicleState" in {s.name for s in summary.schemas.values()}
        channel = next(c for c in summary.channels.values() if c.topic == "/test/Reward")
        assert channel.message_encoding == "cdr"
        assert yaml.safe_load(channel.metadata["offered_qos_profiles"])[0]["depth"] == 10
        assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        assert "rosbag2" in {m.name for m in reader.iter_metadata()}


def test_split_by_size_lists_every_file_and_reads_in_order(tmp_path, samples):
    many = [(topic, ty, msg, T0 + i * 1000) for i, (topic, ty, msg, _) in enumerate(samples * 20)]
    path = write_bag(tmp_path / "split", many, WriterConfig(chunk_size=2048, max_file_size=8000))
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert len(meta["relative_file_paths"]) > 2
    assert sum(f["message_count"] for f in meta["files"]) == len(many)
    from rosbags.rosbag2 import Reader

    with Reader(path) as r:
        assert r.message_count == len(many)
    with BagReader(path) as reader:
        assert [m.log_time for m in reader.messages()] == [t for *_, t in many]


def test_split_by_duration(tmp_path, samples):
    many = [
        (topic, ty, msg, T0 + i * 10_000_000) for i, (topic, ty, msg, _) in enumerate(samples * 3)
    ]
    path = write_bag(tmp_path / "dur", many, WriterConfig(max_file_duration_s=0.25))
    with BagReader(path) as reader:
        assert len(reader.files) == -(-len(many) // 25)  # 25 messages per 0.25 s file
        assert reader.message_count == len(many)


def test_writer_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="compression"):
        WriterConfig(compression="gzip")
    with BagWriter(tmp_path / "b") as bag:
        with pytest.raises(KeyError, match="add_topic"):
            bag.write("/nope", b"", 0)
        bag.add_topic(TopicInfo("/a", "std_msgs/msg/String"))
        with pytest.raises(ValueError, match="already registered"):
            bag.add_topic(TopicInfo("/a", "std_msgs/msg/Bool"))
    with pytest.raises(FileExistsError):
        BagWriter(tmp_path / "b")


# ---- refusing and recovering damaged bags -------------------------------------------------
def test_missing_and_empty_bags_are_refused(tmp_path):
    with pytest.raises(BagError, match="no such bag"):
        BagReader(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match=r"no \.mcap"):
        BagReader(tmp_path / "empty")


def killed_bag(tmp_path: Path, samples, flushed: int) -> Path:
    """The bag folder as a SIGKILL leaves it: `flushed` messages flushed, more in memory."""
    live = tmp_path / "live"
    writer = BagWriter(live, WriterConfig(flush_period_s=0))
    for i, (topic, ty, msg, t) in enumerate(samples):
        writer.add_topic(TopicInfo(topic, ty))
        writer.write(topic, serialize_message(msg), t)
        if i + 1 == flushed:
            writer.flush()
    dead = tmp_path / "dead"
    shutil.copytree(live, dead)  # what is on disk now; the open chunk is only in memory
    writer.close()
    return dead


def test_truncated_bag_is_refused_with_the_recovery_command(tmp_path, samples):
    dead = killed_bag(tmp_path, samples, flushed=10)
    with pytest.raises(BagError, match=r"truncated.*ibrl bag recover"):
        BagReader(dead)


def test_recover_keeps_every_flushed_message_and_says_what_was_lost(tmp_path, samples, capsys):
    dead = killed_bag(tmp_path, samples, flushed=10)
    with (dead / "live_0.mcap").open("ab") as f:  # files keep their names in a moved bag
        f.write(b"\x06" + (5000).to_bytes(8, "little") + b"torn chunk")  # a half-written record
    report = recover_bag(dead)
    assert report.repaired and report.message_count == 10
    text = report.text()
    assert "truncated" in text and "live_0.mcap.damaged" in text
    assert any("bytes after the last complete record" in w for w in report.warnings)
    assert any("lost" in w for w in report.warnings)
    with BagReader(dead) as reader:
        got = [(m.topic, m.log_time, cdr_plain(m)) for m in reader.messages()]
    assert got == [(topic, t, as_plain(msg)) for topic, _, msg, t in samples[:10]]
    from rosbags.rosbag2 import Reader

    with Reader(dead) as r:
        assert r.message_count == 10
    from ibrl_controller.cli import main

    assert main(["bag", "recover", str(dead)]) == 0
    assert "intact, 10 messages" in capsys.readouterr().out


def test_corrupt_chunk_is_refused_then_skipped_by_recovery(tmp_path, samples):
    path = write_bag(tmp_path / "c", samples * 4, WriterConfig(chunk_size=1024))
    mcap = path / "c_0.mcap"
    from mcap.reader import make_reader

    with mcap.open("rb") as f:
        chunk = make_reader(f).get_summary().chunk_indexes[1]
    data = bytearray(mcap.read_bytes())
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2  # inside the compressed data
    data[middle : middle + 16] = bytes(b ^ 0xFF for b in data[middle : middle + 16])
    mcap.write_bytes(bytes(data))
    with pytest.raises(BagError, match="corrupt"), BagReader(path) as reader:
        list(reader.messages())
    report = recover_bag(path)
    assert report.repaired and 0 < report.message_count < len(samples) * 4
    with BagReader(path) as reader:
        assert len(list(reader.messages())) == report.message_count
    # the file has its footer: nothing was killed, and the warnings do not say so
    assert any("damaged chunks skipped" in w for w in report.warnings)
    assert not any("kill" in w or "recorder's memory" in w for w in report.warnings)


@pytest.mark.parametrize("content", [b"", b"not an mcap file at all" * 10])
def test_unrecoverable_bag_is_refused_and_left_unchanged(tmp_path, content):
    folder = tmp_path / "bad"
    folder.mkdir()
    (folder / "bad_0.mcap").write_bytes(content)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    with pytest.raises(BagError, match=r"nothing could be recovered.*nothing was changed"):
        recover_bag(folder)
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before


# ---- info -----------------------------------------------------------------------------------
def test_info_lists_topics_counts_rates_and_trials(bag, capsys):
    info = bag_info(bag)
    counts = {t.name: t.count for t in info.topics}
    assert counts["/test/TrialResult"] == 3 and counts["/chatter"] == 3
    assert all(t.rate_hz > 0 for t in info.topics)
    assert [t.trial for t in info.trials] == [
        sample(message_class("TrialResult"), k).trial for k in range(3)
    ]
    from ibrl_controller.cli import main

    assert main(["bag", "info", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "/test/VehicleState" in out and "ibrl_msgs/msg/VehicleState" in out
    assert "Trials:       3" in out and sample(message_class("TrialResult"), 0).track in out
    assert format_info(info) in out
    assert main(["bag", "info", str(bag.parent / "missing")]) == 2


# ---- replay core ----------------------------------------------------------------------------
def timed_bag(tmp_path: Path, n: int = 11, gap: float = 0.05) -> Path:
    from std_msgs.msg import Int32

    with BagWriter(tmp_path / "timed") as bag:
        for topic in ("/a", "/b"):
            bag.add_topic(TopicInfo(topic, "std_msgs/msg/Int32"))
        for i in range(n):
            bag.write(
                "/a" if i % 2 else "/b", serialize_message(Int32(data=i)), T0 + int(i * gap * 1e9)
            )
    return tmp_path / "timed"


def play(path, **kw):
    got, clock = [], []
    with BagReader(path) as reader:
        player = Player(
            reader,
            PlayConfig(**kw),
            lambda m: got.append((time.monotonic(), m.topic, m.data)),
            clock.append if kw.get("clock") else None,
        )
        stats = player.run()
    return got, clock, stats


@pytest.mark.parametrize("rate", [1.0, 2.0])
def test_player_keeps_the_recorded_timing_scaled_by_rate(tmp_path, rate):
    path = timed_bag(tmp_path)
    got, _, stats = play(path, rate=rate)
    assert stats.published == 11
    span = got[-1][0] - got[0][0]
    assert span == pytest.approx(0.5 / rate, abs=0.04)


def test_player_filter_offset_clock_and_loop(tmp_path):
    from std_msgs.msg import Int32

    path = timed_bag(tmp_path)
    got, clock, _ = play(path, topics=("/a",), start_offset=0.2, clock=True, clock_hz=200)
    assert [m[2] for m in got] == [
        serialize_message(Int32(data=i)) for i in (5, 7, 9)
    ]  # no padding
    assert clock[0] == T0 + 200_000_000 and clock == sorted(clock)
    assert clock[-1] <= T0 + 500_000_000

    stop, seen = threading.Event(), []
    with BagReader(path) as reader:

        def publish(m):
            seen.append(m.data)
            if len(seen) == 33:
                stop.set()

        stats = Player(reader, PlayConfig(rate=10, loop=True), publish).run(stop)
    assert stats.loops == 2 and seen[:11] == seen[11:22] == seen[22:33]
    with pytest.raises(ValueError, match="rate"):
        PlayConfig(rate=0)
    with BagReader(path) as reader, pytest.raises(ValueError, match="/nope"):
        Player(reader, PlayConfig(topics=("/nope",)), print)


# ---- selection and qos ------------------------------------------------------------------------
def test_topic_filter_and_bag_names(tmp_path):
    f = TopicFilter.build(["/vehicle/state"], [r"/ibrl/.*"], [r"/ibrl/planner/.*"])
    assert f.matches("/vehicle/state") and f.matches("/ibrl/stats")
    assert not f.matches("/ibrl/planner/stats") and not f.matches("/sim/reward")
    assert TopicFilter.build([""], [""], ["/rosout"]).matches("/anything")
    with pytest.raises(ValueError, match="exclude"):
        TopicFilter.build(exclude=["("])
    from datetime import datetime

    first = bag_folder(tmp_path, "ibrl", datetime(2024, 5, 6, 7, 8, 9))
    assert first.name == "ibrl_20240506_070809"
    first.mkdir()
    assert bag_folder(tmp_path, "ibrl", datetime(2024, 5, 6, 7, 8, 9)).name.endswith("_2")


def test_qos_adaptation_follows_rosbag2():
    latched = qos_dict(durability="transient_local")
    assert adapted_policies([latched]) == ("reliable", "transient_local")
    assert adapted_policies([latched, qos_dict()]) == ("reliable", "volatile")
    assert adapted_policies([qos_dict(reliability="best_effort")])[0] == "best_effort"
