"""StepSynchronizer: pairing state, lane and reward of one simulator step by (trial, step)."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from highway_sim.step_sync import StepSynchronizer


@dataclass
class Part:
    trial: int
    step: int
    tag: str = ""


def feed(sync, *items):
    """Feed (kind, trial, step) items; return the (trial, step) of each completed step."""
    done = []
    for kind, trial, step in items:
        parts = sync.add(kind, Part(trial, step, kind))
        if parts is not None:
            done.append((parts.state.trial, parts.state.step))
    return done


def test_a_step_completes_with_state_lane_and_reward_in_any_order():
    sync = StepSynchronizer()
    assert feed(sync, ("reward", 0, 1), ("lane", 0, 1)) == []
    parts = sync.add("state", Part(0, 1, "s"))
    assert parts is not None and parts.state.tag == "s" and parts.lane.tag == "lane"
    assert parts.reward.tag == "reward"
    assert sync.last_completed == (0, 1)


def test_the_first_state_of_a_trial_needs_no_reward():
    sync = StepSynchronizer()
    assert feed(sync, ("state", 3, 0), ("lane", 3, 0)) == [(3, 0)]
    assert feed(sync, ("state", 3, 1), ("lane", 3, 1)) == []  # step 1 waits for its reward
    assert feed(sync, ("reward", 3, 1)) == [(3, 1)]


def test_require_reward_false_completes_on_state_and_lane():
    sync = StepSynchronizer(require_reward=False)
    assert feed(sync, ("lane", 0, 5), ("state", 0, 5)) == [(0, 5)]


def test_interleaved_steps_complete_separately_and_stale_parts_are_dropped():
    sync = StepSynchronizer(require_reward=False)
    done = feed(sync, ("state", 0, 1), ("state", 0, 2), ("lane", 0, 2), ("lane", 0, 1))
    assert done == [(0, 2)]  # step 1's lane came after step 2 completed: too late
    assert sync._pending == {}


def test_re_sent_parts_of_a_completed_step_are_ignored_and_flagged_as_repeat():
    sync = StepSynchronizer(require_reward=False)
    feed(sync, ("state", 1, 4), ("lane", 1, 4))
    assert sync.is_repeat(Part(1, 4))
    assert not sync.is_repeat(Part(1, 5))
    assert feed(sync, ("state", 1, 4), ("lane", 1, 4)) == []


def test_a_new_trial_follows_the_last_step_of_the_previous_one():
    sync = StepSynchronizer()
    feed(sync, ("state", 0, 0), ("lane", 0, 0))
    feed(sync, ("state", 0, 1), ("lane", 0, 1), ("reward", 0, 1))
    assert feed(sync, ("state", 1, 0), ("lane", 1, 0)) == [(1, 0)]


def test_a_state_older_than_the_last_completed_step_means_a_simulator_restart():
    sync = StepSynchronizer(require_reward=False)
    feed(sync, ("state", 4, 10), ("lane", 4, 10))
    assert feed(sync, ("lane", 0, 0)) == []  # an old lane alone is a late part: dropped
    assert feed(sync, ("state", 0, 0), ("lane", 0, 0)) == [(0, 0)]  # the restart is followed
    assert sync.last_completed == (0, 0)


def test_pending_parts_are_bounded():
    sync = StepSynchronizer(max_pending=8)
    for step in range(1, 100):  # states whose lanes never come
        sync.add("state", Part(0, step))
    assert len(sync._pending) == 8
    assert min(sync._pending) == (0, 92)  # the oldest were dropped


def test_unknown_part_kind_is_a_value_error_naming_it():
    with pytest.raises(ValueError, match="unknown part 'clock'"):
        StepSynchronizer().add("clock", Part(0, 0))


def test_reset_forgets_everything():
    sync = StepSynchronizer(require_reward=False)
    feed(sync, ("state", 2, 3), ("lane", 2, 3), ("state", 2, 4))
    sync.reset()
    assert sync.last_completed is None and sync._pending == {}
    assert feed(sync, ("state", 0, 0), ("lane", 0, 0)) == [(0, 0)]
