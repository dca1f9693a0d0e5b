"""Recorder and player over real rclpy/DDS: record every ibrl_msgs type and a std_msgs type,
stop with SIGTERM (nothing lost), SIGKILL then recover, replay message for message with the
recorded timing (rate 1 and 2), and latched samples from a child process."""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path

import pytest
from test_bag_core import cdr_plain, comparable, plain

from ibrl_controller.bag.qos import qos_dict
from ibrl_controller.bag.reader import BagError, BagReader
from ibrl_controller.bag.recover import recover_bag
from ibrl_controller.bag.writer import BagWriter, TopicInfo
from msg_samples import MESSAGE_TYPES, as_plain, message_class, sample
from ros_harness import Collector, ros_process

pytestmark = pytest.mark.ros
REPO = Path(__file__).resolve().parent.parent


def recorder_argv(bag: Path, *params: str) -> list[str]:
    argv = [sys.executable, "-m", "ibrl_controller.bag.recorder_node", "--ros-args"]
    for p in (f"bag_name:={bag}", "discovery_period_s:=0.1", *params):
        argv += ["-p", p]
    return argv


def qos(latched: bool = False):
    from highway_sim.ros import LATCHED_QOS, STATE_QOS

    return LATCHED_QOS if latched else STATE_QOS


def wait_matched(spin_until, pubs, timeout=20.0) -> None:
    assert spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs), timeout), (
        "the recorder did not subscribe"
    )
    spin_until(lambda: False, 0.3)  # the reader side finishes matching too


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # mcap_ros2.reader's import warning
def test_records_every_type_and_sigterm_writes_the_last_message(tmp_path, make_node, spin_until):
    from std_msgs.msg import String

    bag = tmp_path / "rec"
    node = make_node("bag_test_publisher")
    road = node.create_publisher(String, "/rec/road", qos(latched=True))
    road.publish(String(data="latched road"))  # before the recorder exists
    pubs = {
        f"/rec/{n}": node.create_publisher(message_class(n), f"/rec/{n}", qos())
        for n in MESSAGE_TYPES
    }
    pubs["/rec/chatter"] = node.create_publisher(String, "/rec/chatter", qos())
    sent: dict[str, list] = {t: [] for t in pubs}
    with ros_process(recorder_argv(bag)) as proc:
        wait_matched(spin_until, [road, *pubs.values()])
        for k in range(5):
            for name in MESSAGE_TYPES:
                msg = sample(message_class(name), k)
                pubs[f"/rec/{name}"].publish(msg)
                sent[f"/rec/{name}"].append(as_plain(msg))
            msg = String(data=f"chat {k}")
            pubs["/rec/chatter"].publish(msg)
            sent["/rec/chatter"].append(as_plain(msg))
        pubs["/rec/chatter"].publish(String(data="last before SIGTERM"))
        sent["/rec/chatter"].append({"data": "last before SIGTERM"})
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=15) == 0
        out = proc.stdout.read()
    assert "recorder: wrote" in out

    from rosbags.highlevel import AnyReader

    got_rosbags: dict[str, list] = {}
    with AnyReader([bag]) as reader:
        for c, _, raw in reader.messages():
            got_rosbags.setdefault(c.topic, []).append(
                comparable(plain(reader.deserialize(raw, c.msgtype)))
            )
    assert got_rosbags.pop("/rec/road") == [{"data": "latched road"}]
    assert got_rosbags == sent

    from mcap_ros2.reader import read_ros2_messages

    got_mcap: dict[str, list] = {}
    for m in read_ros2_messages(str(next(bag.glob("*.mcap")))):
        got_mcap.setdefault(m.channel.topic, []).append(plain(m.ros_msg))
    got_mcap.pop("/rec/road")
    assert got_mcap == sent

    with BagReader(bag) as reader:
        assert reader.topics["/rec/road"].offered_qos_profiles[0]["durability"] == "transient_local"
        assert reader.topics["/rec/Reward"].type == "ibrl_msgs/msg/Reward"
        assert reader.topics["/rec/Reward"].type_description_hash.startswith("RIHS01_")
        assert "/rosout" not in reader.topics


def test_sigkill_loses_only_the_unflushed_tail_and_recover_repairs(tmp_path, make_node, spin_until):
    from std_msgs.msg import Int64

    bag = tmp_path / "killed"
    node = make_node("bag_kill_publisher")
    pub = node.create_publisher(Int64, "/kill/count", qos())
    with ros_process(recorder_argv(bag, "flush_period_s:=0.2")) as proc:
        wait_matched(spin_until, [pub])
        for i in range(100):
            pub.publish(Int64(data=i))
            time.sleep(0.005)
        time.sleep(0.8)  # > flush period: all 100 are in completed chunks on disk
        for i in range(100, 110):
            pub.publish(Int64(data=i))  # the tail that may still be in memory
        proc.kill()
        proc.wait(timeout=10)
    with pytest.raises(BagError, match="ibrl bag recover"):
        BagReader(bag)
    report = recover_bag(bag)
    assert report.repaired and any("lost" in w for w in report.warnings)
    with BagReader(bag) as reader:
        values = [cdr_plain(m)["data"] for m in reader.messages()]
    assert 100 <= len(values) <= 110
    assert values == list(range(len(values)))  # a prefix: nothing flushed is missing


def make_play_bag(path: Path, n: int = 21, gap: float = 0.05) -> list[tuple[str, dict]]:
    """A bag of ibrl_msgs on two topics every `gap` s plus a latched road; returns
    (topic, content) in log-time order."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    want = []
    t0 = 1_700_000_000_000_000_000
    with BagWriter(path) as bag:
        bag.add_topic(
            TopicInfo(
                "/play/state", "ibrl_msgs/msg/VehicleState", offered_qos_profiles=[qos_dict()]
            )
        )
        bag.add_topic(
            TopicInfo("/play/reward", "ibrl_msgs/msg/Reward", offered_qos_profiles=[qos_dict()])
        )
        bag.add_topic(
            TopicInfo(
                "/play/road",
                "std_msgs/msg/String",
                offered_qos_profiles=[qos_dict(depth=1, durability="transient_local")],
            )
        )
        road = String(data="road")
        bag.write("/play/road", serialize_message(road), t0)
        want.append(("/play/road", as_plain(road)))
        for i in range(n):
            topic, cls = (
                ("/play/state", "VehicleState") if i % 2 == 0 else ("/play/reward", "Reward")
            )
            msg = sample(message_class(cls), i)
            bag.write(topic, serialize_message(msg), t0 + int(i * gap * 1e9))
            want.append((topic, as_plain(msg)))
    return want


@pytest.mark.parametrize("rate", [1.0, 2.0])
def test_player_replays_message_for_message_with_timing(tmp_path, make_node, spin_until, rate):
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    from ibrl_msgs.msg import Reward, VehicleState

    bag = tmp_path / "play"
    want = make_play_bag(bag)
    node = make_node("bag_test_listener")
    got: list[tuple[float, str, dict]] = []

    def keep(topic):
        return lambda m: got.append((time.monotonic(), topic, as_plain(m)))

    node.create_subscription(VehicleState, "/play/state", keep("/play/state"), qos())
    node.create_subscription(Reward, "/play/reward", keep("/play/reward"), qos())
    node.create_subscription(String, "/play/road", keep("/play/road"), qos(latched=True))
    clock = Collector()
    node.create_subscription(Clock, "/clock", clock, 10)
    argv = [sys.executable, "-m", "ibrl_controller.bag.player_node", str(bag), "--rate", str(rate)]
    argv += ["--wait-for-subscribers", "15", "--delay", "0.3", "--clock", "50"]
    with ros_process(argv) as proc:
        assert spin_until(lambda: len(got) >= len(want), timeout=20), (
            f"got {len(got)} of {len(want)}"
        )
        spin_until(lambda: proc.poll() is not None, timeout=5)
    road = [(t, m) for _, t, m in got if t == "/play/road"]
    assert road == [w for w in want if w[0] == "/play/road"]  # replayed latched
    # 50 ms apart, so the order across topics is the recorded one too
    assert [(t, m) for _, t, m in got if t != "/play/road"] == [
        w for w in want if w[0] != "/play/road"
    ]
    timed = [arrival for arrival, topic, _ in got if topic != "/play/road"]
    assert timed[-1] - timed[0] == pytest.approx(1.0 / rate, abs=0.25)
    stamps = [c.clock.sec * 10**9 + c.clock.nanosec for c in clock.messages]
    assert stamps and stamps == sorted(stamps)
    assert stamps[0] >= 1_700_000_000_000_000_000 and stamps[-1] <= 1_700_000_001_100_000_000


def test_in_process_recorder_gets_latched_samples_from_a_child(tmp_path, make_node, spin_until):
    from rclpy.parameter import Parameter

    from ibrl_controller.bag.recorder_node import RecorderNode

    bag = tmp_path / "contract"
    with ros_process([sys.executable, str(REPO / "test" / "msg_samples.py")]) as proc:
        assert proc.stdout.readline().strip() == "published"
        recorder = make_node(
            RecorderNode,
            parameter_overrides=[
                Parameter("bag_name", value=str(bag)),
                Parameter("regex", value=["/contract/.*"]),
                Parameter("discovery_period_s", value=0.1),
            ],
        )
        full = lambda: sum(recorder.writer.counts.values()) >= len(MESSAGE_TYPES)  # noqa: E731
        assert spin_until(full, timeout=20), recorder.writer.counts
        recorder.close()
    with BagReader(bag) as reader:
        got = {m.topic: cdr_plain(m) for m in reader.messages()}
        assert {t.offered_qos_profiles[0]["durability"] for t in reader.topics.values()} == {
            "transient_local"
        }
    assert got == {f"/contract/{n}": as_plain(sample(message_class(n))) for n in MESSAGE_TYPES}
