"""Pair the per-step messages of one simulator step: state, lane geometry and reward.

highway_sim publishes three topics per step; DDS keeps order within a topic, not across
them. A controller acts once it holds all parts of a step, keyed by (trial, step). The first
state of a trial has no reward. Parts of older steps are dropped once a newer step completes,
and the buffer is bounded, so a lost sample never grows memory. A *state* older than the step
completed last cannot be a late sample (the simulator only re-sends its current state): it
means the simulator restarted, so the synchronizer starts over instead of ignoring it forever.

Plain Python (no ROS): the nodes feed it messages; tests feed it anything with .trial/.step.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass


@dataclass
class StepParts:
    state: object = None
    lane: object = None
    reward: object = None
    tracking: object = None  # /sim/tracking, in a traffic scenario (docs/traffic.md)

    def complete(self, step: int, require_reward: bool, require_tracking: bool = False) -> bool:
        has_reward = self.reward is not None or step == 0 or not require_reward
        has_tracking = self.tracking is not None or not require_tracking
        return self.state is not None and self.lane is not None and has_reward and has_tracking


class StepSynchronizer:
    """Collects parts; `add(kind, msg)` returns the StepParts of a step that just completed."""

    def __init__(
        self, require_reward: bool = True, max_pending: int = 64, require_tracking: bool = False
    ):
        self.require_reward = require_reward  # a hand-coded controller needs no reward
        self.require_tracking = require_tracking  # a vehicle-tracking controller needs the gap
        self.max_pending = max_pending
        self._pending: OrderedDict[tuple[int, int], StepParts] = OrderedDict()
        self.last_completed: tuple[int, int] | None = None

    def add(self, kind: str, msg) -> StepParts | None:
        if kind not in ("state", "lane", "reward", "tracking"):
            raise ValueError(f"unknown part {kind!r}")
        key = (int(msg.trial), int(msg.step))
        if self.last_completed is not None and key <= self.last_completed:
            if kind != "state" or key == self.last_completed:
                return None  # a re-sent or late part of a step already handled
            self.reset()  # a state from before the last one: the simulator restarted
        parts = self._pending.setdefault(key, StepParts())
        setattr(parts, kind, msg)
        while len(self._pending) > self.max_pending:
            self._pending.popitem(last=False)
        if not parts.complete(key[1], self.require_reward, self.require_tracking):
            return None
        self.last_completed = key
        for older in [k for k in self._pending if k <= key]:
            del self._pending[older]
        return parts

    def is_repeat(self, msg) -> bool:
        """True for a re-sent part of the step answered last: in lockstep the simulator
        re-sends a state whose command it did not get, so the controller re-sends it."""
        return self.last_completed == (int(msg.trial), int(msg.step))

    def reset(self) -> None:
        self._pending.clear()
        self.last_completed = None
