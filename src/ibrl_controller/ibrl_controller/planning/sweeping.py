"""Generalized prioritized sweeping (Andre, Friedman & Parr 1997; Moore & Atkeson 1993) on the
instance-based Q and the DBN model (Section 2).

The priority of an instance i (a stored pair x_i) estimates how much its value would change if
it were backed up now: |Delta Theta . dQ(x_i)/dTheta| for the changes of the value parameters
(the instance values Q_j) and of the model parameters since its last backup. Two sources:

  value change   after any TD update (a real step of the learner or a planning backup) that
                 changes Q_j by dQ_j, every likely predecessor i of x_j (predicted successor
                 s'_i near s_j, transition weight w_ij = exp(-D^2), successors.py) gains
                 gamma |dQ_j| w_ij: the change of r + gamma max_a Q(s'_i, a) through Q_j, since
                 dQ(s'_i, a)/dQ_j = w_j / sum_k w_k <= w_ij (up to normalisation);
  model change   after a model update with parameter change dTheta_M, every instance gains
                 |delta r_i| + gamma g |delta s'_i| (the effect of dTheta_M on its predicted
                 outcome, outcome_change in dbn.py; g = spread of the stored values per
                 kernel unit, a coarse sensitivity of Q to s'); only when the model's relative
                 change exceeds model_change_tol, and only the top model_push_cap instances.
                 The pass over all instances is deferred work: it runs in batches of
                 maintenance_batch instances as budgeted pieces of the planning slices
                 (model changes arriving meanwhile add up, dTheta being linear in phi . dTheta,
                 and are swept by the next pass).
  new instance   a newly stored instance is itself unswept: it enters with the learner's last
                 |TD error|, and its predecessors gain as for a value change of that size.

Priorities of one instance accumulate until it is backed up (then it leaves the queue). The
queue is a heap with lazy deletion: an entry is valid only if it is the instance's latest; a
removed instance's entries die with it. The highest priority is simulated first; entries below
min_priority are not queued, so the queue can run dry before the budget does.
"""

from __future__ import annotations

import heapq
import logging
import weakref
from dataclasses import dataclass, field

import numpy as np

from .dbn import ModelUpdate
from .strategies import Strategy

_log = logging.getLogger(__name__)


def _listener(ref: weakref.ref):
    """Q-function listener holding the strategy weakly: a dropped or closed planner costs the
    learner nothing and can never raise into its update."""

    def listen(kind, slots, delta):
        strategy = ref()
        if strategy is None or strategy.closed:
            return
        try:
            strategy.on_q_change(kind, slots, delta)
        except Exception:  # never break the learner's step; stop listening instead
            _log.exception("prioritized sweeping: listener failed; planner detached")
            strategy.closed = True

    return listen


def _add_change(total: ModelUpdate | None, upd: ModelUpdate) -> ModelUpdate:
    """Sum of parameter changes (outcome_change is linear in dtheta); the first is kept as is."""
    if total is None:
        return upd
    return ModelUpdate(upd.errors, upd.reward_error,
                       [a + b for a, b in zip(total.dtheta, upd.dtheta)],
                       total.dtheta_reward + upd.dtheta_reward,
                       max(total.relative_change, upd.relative_change))  # fmt: skip


@dataclass
class _ModelPass:
    """A model-change pass under way over the instances alive when it started."""

    delta: ModelUpdate
    ids: np.ndarray
    g: float
    cursor: int = 0
    top_slots: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    top_pr: np.ndarray = field(default_factory=lambda: np.zeros(0))


class PrioritizedSweeping(Strategy):
    name = "prioritized_sweeping"
    uses_successors = True

    def __init__(self, planner) -> None:
        super().__init__(planner)
        self.heap: list = []  # (-priority, seq, slot)
        self.entry: dict[int, tuple[int, float]] = {}  # slot -> (seq, priority) of latest
        self._seq = 0
        self._changed: list[tuple[np.ndarray, np.ndarray]] = []  # (slots, |dQ|) not yet swept
        self.closed = False
        self.pushes = 0
        self._model_delta: ModelUpdate | None = None  # model change not yet swept
        self._pass: _ModelPass | None = None  # the model-change pass under way
        self.model_passes = 0
        self._turn = False  # maintenance: index and model pass alternate
        # The learner has no unsubscribe: this listener stays on the QFunction for its life;
        # it holds the strategy weakly and is a no-op once the planner is closed or dropped.
        planner.q.subscribe(_listener(weakref.ref(self)))

    # ------------------------------------------------------------------ queue
    def push(self, slots: np.ndarray, inc: np.ndarray) -> None:
        """Raise the priorities of `slots` by `inc` (accumulating), lazily re-queued."""
        floor = self.p.cfg.min_priority
        for slot, d in zip(slots.tolist(), inc.tolist()):
            old = self.entry.get(slot, (0, 0.0))[1]
            pr = old + d
            if pr < floor:
                continue
            self._seq += 1
            self.entry[slot] = (self._seq, pr)
            heapq.heappush(self.heap, (-pr, self._seq, slot))
            self.pushes += 1
        if len(self.heap) > 4 * len(self.entry) + 1024:  # compact the dead entries
            self.heap = [(-pr, seq, s) for s, (seq, pr) in self.entry.items()]
            heapq.heapify(self.heap)

    def pop(self) -> int | None:
        alive = self.p.q.memory.alive
        while self.heap:
            _, seq, slot = heapq.heappop(self.heap)
            e = self.entry.get(slot)
            if e is None or e[0] != seq:
                continue  # stale (raised again later, or removed)
            del self.entry[slot]
            if slot < len(alive) and alive[slot]:
                return slot
        return None

    def priority(self, slot: int) -> float:
        return self.entry.get(int(slot), (0, 0.0))[1]

    def queue_length(self) -> int:
        return len(self.entry)

    # ------------------------------------------------------------------ sources
    def on_q_change(self, kind: str, slots: np.ndarray, delta) -> None:
        if kind == "update":
            self._changed.append((np.array(slots), np.abs(delta).mean(axis=0)))
        elif kind == "add":
            err = abs(float(self.p.learner.stats.last_td_error))
            mag = np.full(len(slots), err)
            self._changed.append((np.array(slots), mag))
            self.push(np.asarray(slots), mag)
        elif kind == "remove":
            for s in np.asarray(slots).tolist():
                self.entry.pop(s, None)
        if len(self._changed) > 4096:  # bounded between slices
            self._changed = self._changed[-4096:]

    def sweep_value_changes(self) -> None:
        """Predecessors of the changed instances gain gamma |dQ_j| w_ij."""
        if not self._changed:
            return
        slots = np.concatenate([c[0] for c in self._changed])
        mags = np.concatenate([c[1] for c in self._changed])
        self._changed = []
        uniq, inv = np.unique(slots, return_inverse=True)
        dq = np.zeros(len(uniq))
        np.add.at(dq, inv, mags)
        p, mem = self.p, self.p.q.memory
        keep = mem.alive[uniq]
        uniq, dq = uniq[keep], dq[keep]
        if len(uniq) == 0:
            return
        S = mem.x[uniq, : p.q.state_dim]
        pred, w = p.successors.predecessors(S, p.cfg.predecessors, p.q.cfg.tau_k)
        inc = p.learner.cfg.gamma * dq[:, None] * w
        ok = pred >= 0
        if not ok.any():
            return
        ps, pinc = pred[ok], inc[ok]
        u, inv = np.unique(ps, return_inverse=True)
        tot = np.zeros(len(u))
        np.add.at(tot, inv, pinc)
        self.push(u, tot)

    def on_observe(self, s, a, r, s2, terminal):
        """A model update above model_change_tol is remembered (summed with others not yet
        swept); the pass over the instances is deferred work (maintenance)."""
        p = self.p
        upd = p.model.last_update
        if upd is None or upd.relative_change < p.cfg.model_change_tol:
            return
        self._model_delta = _add_change(self._model_delta, upd)

    def _start_model_pass(self) -> None:
        mem, p = self.p.q.memory, self.p
        ids = mem.alive_ids()
        delta, self._model_delta = self._model_delta, None
        vals = p.q.values_of(ids)
        g = float(np.std(vals)) if len(vals) > 1 else 0.0  # coarse sensitivity of Q to s'
        self._pass = _ModelPass(delta, ids, g)

    def model_pass_step(self, batch: int | None = None) -> None:
        """One batch of the model-change pass: priorities |delta r_i| + gamma g |delta s'_i|
        of the next `batch` instances (all if None); the top model_push_cap of the whole pass
        are queued when it ends."""
        p, mp = self.p, self._pass
        ids = mp.ids[mp.cursor :] if batch is None else mp.ids[mp.cursor : mp.cursor + batch]
        mp.cursor += len(ids)
        ids = ids[p.q.memory.alive[ids]]  # removed since the pass started
        if len(ids):
            X = p.q.memory.x[ids]
            ds = p.q.state_dim
            dS, dR = p.model.outcome_change(X[:, :ds], X[:, ds:], mp.delta)
            pr = dR + p.learner.cfg.gamma * mp.g * np.sqrt(np.sum(dS**2, axis=1))
            slots, pr = np.concatenate([mp.top_slots, ids]), np.concatenate([mp.top_pr, pr])
            cap = min(p.cfg.model_push_cap, len(slots))
            top = np.argpartition(-pr, cap - 1)[:cap]
            mp.top_slots, mp.top_pr = slots[top], pr[top]
        if mp.cursor >= len(mp.ids):
            self._pass = None
            self.model_passes += 1
            self.push(mp.top_slots, mp.top_pr)

    def maintenance(self):
        """Deferred work, one budgeted piece at a time: the model-change pass (in batches)
        and the successor-index refresh (one shard at a time), taking turns so that a model
        changing at every step cannot starve the index."""
        self._turn = not self._turn
        if self._turn:
            index = super().maintenance()
            if index is not None:
                return index
        if self._pass is None and self._model_delta is not None:
            self._start_model_pass()
        if self._pass is not None:
            return ("model_pass", lambda: self.model_pass_step(self.p.cfg.maintenance_batch))
        return super().maintenance()

    def finish_maintenance(self) -> None:
        """All deferred work at once (update-count mode: deterministic, as one pass)."""
        if self._pass is not None:
            self.model_pass_step(None)
        if self._model_delta is not None:
            self._start_model_pass()
            self.model_pass_step(None)
        super().finish_maintenance()

    # ------------------------------------------------------------------ strategy
    def begin_slice(self) -> None:
        self.sweep_value_changes()

    def next_pair(self):
        slot = self.pop()
        if slot is None:
            return None
        return self.p.q.memory.x[slot].copy(), slot

    def after_backup(self, x, slot, backup) -> None:
        self.sweep_value_changes()  # this backup's |dQ| raises its predecessors at once

    def close(self) -> None:
        self.closed = True
        self._changed = []
        self._model_delta = self._pass = None
