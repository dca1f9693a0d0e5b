"""Message constants read the same through an independent parser (rosbags, as bag readers see the
definitions a bag carries) as through the generated Python classes."""

import importlib

import pytest
from rosbags.typesys import get_types_from_msg

from ibrl_controller.bag.definitions import full_definition

MESSAGES = [
    "LaneGeometry", "LearnerStats", "PlannerStats", "Reward", "Road", "Tracking", "Traffic",
    "Transition", "TrialResult", "VehicleCommand", "VehicleState", "SupervisorEvent",
]  # fmt: skip


@pytest.mark.parametrize("name", MESSAGES)
def test_constants_decode_to_the_generated_values(name):
    type_name = f"ibrl_msgs/msg/{name}"
    text = full_definition(type_name).split("\n" + "=" * 80 + "\n")[0]
    consts, _ = get_types_from_msg(text, type_name)[type_name]
    cls = getattr(importlib.import_module("ibrl_msgs.msg"), name)
    for const, _, value in consts:
        assert value == getattr(cls, const), f"{name}.{const}: rosbags reads {value!r}"
    generated = {k for k in dir(cls) if k.isupper() and not k.startswith("_")} - {"SLOT_TYPES"}
    assert generated == {c for c, _, _ in consts}


def test_messages_with_constants_are_covered():
    assert {"Traffic", "TrialResult"} <= set(MESSAGES)
