"""Hostile input against every subscribing node (the short version of bench/hostile_input.py):
each survives a seeded stream of hostile and paired-but-extreme messages, publishes nothing
non-finite or out of bounds, exits cleanly on SIGINT, and leaves a loadable checkpoint (the IBRL
controller) or a readable bag (the recorder)."""

from __future__ import annotations

import hostile_input
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.mark.parametrize("name", list(hostile_input.TARGETS))
def test_node_survives_hostile_input(name):
    rep = hostile_input.fuzz(name, seconds=2.0, seed=11)
    assert rep.sent > 100, "the stream did not run"
    assert hostile_input.report_problems(rep) == []
    if hostile_input.TARGETS[name].outputs:
        assert rep.outputs > 0, f"{name} published nothing: the check saw no output"
    if name in ("controller", "planner"):  # their stats count what they dropped
        assert rep.rejected > 0
