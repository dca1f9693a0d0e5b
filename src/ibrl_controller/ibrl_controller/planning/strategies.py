"""How the planner chooses the state-action pairs x_i to simulate (Figure 2 step (6);
Section 2): random stored pairs (Dyna), forward search from the current pair, backward search
to the likely predecessors of the current state. Prioritized sweeping is in sweeping.py.

A strategy hands the planner one pair at a time (`next_pair`, None when it has nothing left);
the planner runs value propagation on it and reports back (`after_backup`). Bookkeeping that
grows with the number of instances (the successor-index refresh, sweeping's model-change pass)
is deferred work handed out in pieces (`maintenance`), so that a time-budgeted slice can run it
piece by piece between updates; the update-count mode does it all at once
(`finish_maintenance`) at the start of a slice.
"""

from __future__ import annotations

import heapq
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .planner import Planner


class Strategy:
    name = "none"
    uses_successors = False

    def __init__(self, planner: Planner) -> None:
        self.p = planner

    def on_observe(self, s, a, r: float, s2, terminal: bool) -> None:
        """A real transition arrived and the model was updated."""

    def maintenance(self):
        """The next piece of deferred work as (kind, callable), or None if there is none:
        here the successor-index refresh, shard by shard, for strategies that use it."""
        idx = self.p.successors
        if self.uses_successors and (idx.pending or idx.begin_refresh()):
            return (idx.next_stage, idx.refresh_step)
        return None

    def finish_maintenance(self) -> None:
        """All deferred work at once (update-count mode)."""
        if self.uses_successors:
            self.p.successors.refresh()

    def begin_slice(self) -> None:
        """A planning slice starts (between two control steps), after the deferred work."""

    def next_pair(self) -> tuple[np.ndarray, int] | None:
        """(x = [s, a], slot or -1) to simulate next, or None when there is nothing to do; a
        third item, (s' or None, r, terminal), is an observed outcome to back up instead of
        the model's."""
        return None

    def search_kind(self) -> str | None:
        """If choosing the next pair costs a search of its own (forward: a model rollout),
        its budget kind, so the budget can check it before `search()` runs it; else None."""
        return None

    def search(self) -> None:
        """Run the search announced by `search_kind`."""

    def after_backup(self, x: np.ndarray, slot: int, backup) -> None:
        """The pair was backed up (or skipped: backup.skipped)."""

    def queue_length(self) -> int:
        return 0

    def close(self) -> None:
        """The planner stops: release anything attached to the learner."""


class NoPlanning(Strategy):
    """Model learning only (the model-free baseline, with model diagnostics)."""


class Dyna(Strategy):
    """Sutton (1990): simulate uniformly random stored state-action pairs (the instances), or,
    with observed outcomes, replay uniformly random recorded real transitions."""

    name = "dyna"

    def next_pair(self):
        samples = self.p.samples
        if samples is not None:  # the sample model: a recorded real transition
            if len(samples) == 0:
                return None
            x, s2, r, term = samples.draw(self.p.rng)
            return x, -1, (s2 if self.p.cfg.outcomes == "observed" else None, r, term)
        mem = self.p.q.memory
        ids = mem.alive_ids()
        if len(ids) == 0:
            return None
        slot = int(ids[self.p.rng.integers(len(ids))])
        return mem.x[slot].copy(), slot


class ForwardSearch(Strategy):
    """From the current pair x = (s_t, a_t), simulate the next N steps with the model and the
    greedy policy and back up along the trajectory, the pair furthest from x first (so each
    backup already sees its successor's new value). Later rollouts in the same slice perturb
    their first action (rollout_noise, a fraction of the action half-range)."""

    name = "forward"

    def __init__(self, planner: Planner) -> None:
        super().__init__(planner)
        self.current: tuple[np.ndarray, np.ndarray, bool] | None = None  # (x_t, s_{t+1}, term)
        self.pending: list[np.ndarray] = []
        self.rollouts = 0
        self._build: tuple[np.ndarray, list] | None = None  # (state, pairs) of a rollout

    def on_observe(self, s, a, r, s2, terminal):
        self.current = (np.concatenate([s, a]), np.asarray(s2, float), bool(terminal))

    def begin_slice(self):
        self.pending, self.rollouts, self._build = [], 0, None

    def _rollout_step(self) -> None:
        """One simulated step of the rollout under construction (a beam search for the greedy
        action and a model prediction); the last one queues the rollout's pairs."""
        p, q = self.p, self.p.q
        x0, s0, terminal = self.current
        if self._build is None:
            self._build = (s0, [])
        s, pairs = self._build
        if not terminal:
            a = q.search.argsup(s, None, None)
            if not pairs and self.rollouts > 0:  # later rollouts perturb their first action
                half = 0.5 * (q.action_high - q.action_low)
                noise = p.rng.normal(0.0, p.cfg.rollout_noise, q.action_dim) * half
                a = np.clip(a + noise, q.action_low, q.action_high)
            pairs.append(np.concatenate([s, a]))
            S2, _, T = p.model.predict(s[None], a[None])
            if not (T[0] or not np.all(np.isfinite(S2[0])) or len(pairs) >= p.cfg.horizon):
                self._build = (S2[0], pairs)
                return
        self._build = None
        self.rollouts += 1
        self.pending = [*pairs[::-1], x0]  # furthest first, the current pair last

    def search_kind(self):
        # one rollout step at a time: a whole rollout costs `horizon` beam searches
        return "rollout_step" if self.current is not None and not self.pending else None

    def search(self) -> None:
        self._rollout_step()

    def next_pair(self):
        if self.current is None:
            return None
        while not self.pending:
            self._rollout_step()
        return self.pending.pop(0), -1


class BackwardSearch(Strategy):
    """From the current state, find the likely predecessors (stored instances whose predicted
    successor lies near it, weighted by the transition weight) and back them up, most likely
    first; then their predecessors in turn (weights multiply), best-first, within the slice."""

    name = "backward"
    uses_successors = True

    def __init__(self, planner: Planner) -> None:
        super().__init__(planner)
        self.current: np.ndarray | None = None
        self.frontier: list = []  # (-weight, seq, state)
        self.pairs: list = []  # (-weight, seq, slot)
        self.seen: set[int] = set()
        self._seq = 0
        self._weight: dict[int, float] = {}

    def on_observe(self, s, a, r, s2, terminal):
        self.current = np.asarray(s2, float)

    def begin_slice(self):
        self.frontier, self.pairs, self.seen, self._weight = [], [], set(), {}
        if self.current is not None:
            self._push_state(self.current, 1.0)

    def _push_state(self, s, w):
        self._seq += 1
        heapq.heappush(self.frontier, (-w, self._seq, s))

    def _expand(self) -> None:
        p = self.p
        negw, _, s = heapq.heappop(self.frontier)
        slots, w = p.successors.predecessors(s[None], p.cfg.predecessors, p.q.cfg.tau_k)
        for slot, wi in zip(slots[0], w[0]):
            if slot >= 0 and wi > 0 and int(slot) not in self.seen:
                self.seen.add(int(slot))
                self._seq += 1
                self._weight[int(slot)] = -negw * wi
                heapq.heappush(self.pairs, (negw * wi, self._seq, int(slot)))

    def next_pair(self):
        mem = self.p.q.memory
        while not self.pairs and self.frontier:
            self._expand()
        while self.pairs:
            _, _, slot = heapq.heappop(self.pairs)
            if mem.alive[slot]:
                return mem.x[slot].copy(), slot
        return None

    def after_backup(self, x, slot, backup):
        if slot >= 0 and not backup.skipped:  # search on from this predecessor's state
            self._push_state(x[: self.p.q.state_dim].copy(), self._weight.get(slot, 0.0))
