"""The message contract: every custom ibrl_msgs type crosses a process boundary over real
DDS with equal content, and serialisation round-trips."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from msg_samples import MESSAGE_TYPES, as_plain, message_class, sample
from ros_harness import Collector, ros_process

pytestmark = pytest.mark.ros


@pytest.mark.parametrize("name", MESSAGE_TYPES)
def test_serialisation_round_trips(name):
    from rclpy.serialization import deserialize_message, serialize_message

    cls = message_class(name)
    msg = sample(cls, seed=3)
    data = serialize_message(msg)
    assert as_plain(deserialize_message(data, cls)) == as_plain(msg)
    # A different sample must give different bytes: the check above is not vacuous.
    assert serialize_message(sample(cls, seed=4)) != data


def test_every_message_crosses_processes_unchanged(make_node, spin_until):
    from highway_sim.ros import LATCHED_QOS as qos

    node = make_node("contract_listener")
    received = {}
    for name in MESSAGE_TYPES:
        received[name] = Collector()
        node.create_subscription(message_class(name), f"/contract/{name}", received[name], qos)
    script = str(Path(__file__).with_name("msg_samples.py"))
    with ros_process([sys.executable, script, *MESSAGE_TYPES]):
        assert spin_until(lambda: all(len(c) for c in received.values()), timeout=20.0), {
            n: len(c) for n, c in received.items()
        }
    for name in MESSAGE_TYPES:
        assert as_plain(received[name].last) == as_plain(sample(message_class(name)))


def test_reset_service_types_round_trip():
    from rclpy.serialization import deserialize_message, serialize_message

    from ibrl_msgs.srv import ResetTrial

    req = ResetTrial.Request(track="winding", speed=35.0, seed=7, dynamics="complex")
    back = deserialize_message(serialize_message(req), ResetTrial.Request)
    assert (back.track, back.speed, back.seed, back.dynamics) == ("winding", 35.0, 7, "complex")
    res = ResetTrial.Response(success=False, message="unknown track 'x'", trial=3)
    back = deserialize_message(serialize_message(res), ResetTrial.Response)
    assert (back.success, back.message, back.trial) == (False, "unknown track 'x'", 3)
