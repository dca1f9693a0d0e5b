"""Bounded memory size (Section 1.3): instance averaging by score, or FIFO / LRU removal.

score_i = |Q_i - Q^{-i}(x_i)| + (1/K) sum_{j in N(i)} |Q(x_j) - Q^{-i}(x_j)|

Q^{-i} is the kernel estimate without instance i. For a neighbour j,
Q(x_j) - Q^{-i}(x_j) = w_ji (Q_i - Q(x_j)) / (W_j - w_ji), with W_j the total weight at x_j.
Q(x_j) is evaluated over the local set N(i) + {i} (the K neighbours of i), so one score costs one
neighbour query plus a (K+1)^2 weight matrix: "in the time it takes for a Q evaluation".

Scores are maintained incrementally: an instance is marked *dirty* when its value or its
neighbourhood changes; a bounded batch of dirty instances is re-scored per step, and a lazy
min-heap with version stamps yields the lowest score (stale/dirty tops are re-scored on the spot).
The lowest-score instance is merged with its nearest neighbour at their midpoint with the mean
value ("instance averaging").
"""

from __future__ import annotations

import heapq
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ._jit import njit
from .coordinates import Coordinates
from .instances import InstanceMemory
from .kernel import (
    kernel_weight,
    neighbour_weights,
    normalised_value,
    normalised_weights,
    regress,
    table_value,
    weighted_mean,
)

# remove(slots); store(x, values, visits, stamp, enforce) -> slots. The Q-function's own
# storage paths, so that the index, versions and listeners follow every merge and removal.
Remove = Callable[[np.ndarray], None]
Store = Callable[[np.ndarray, np.ndarray, np.ndarray, int, bool], np.ndarray]


@dataclass(frozen=True)
class BoundSettings:
    """What the size bound reads of the configuration (LearnerConfig)."""

    policy: str  # size_bound_policy: average | fifo | lru
    max_instances: int
    score_batch: int
    k_neighbours: int
    tau_k: float
    prior_weight: float
    prior_q: float

    @classmethod
    def from_config(cls, cfg) -> BoundSettings:
        return cls(
            policy=cfg.size_bound_policy,
            max_instances=cfg.max_instances,
            score_batch=cfg.score_batch,
            k_neighbours=cfg.k_neighbours,
            tau_k=cfg.tau_k,
            prior_weight=cfg.prior_weight,
            prior_q=cfg.prior_q,
        )


class SizeBound:
    """Keeps memory.count <= max_instances with the configured policy."""

    def __init__(
        self,
        cfg: BoundSettings,
        memory: InstanceMemory,
        coords: Coordinates,
        remove: Remove,
        store: Store,
    ) -> None:
        self.cfg, self.memory, self.coords = cfg, memory, coords
        self.remove, self.store = remove, store
        self.policy = cfg.policy
        self.max_instances = int(cfg.max_instances)  # may be lowered at run time (tests)
        self.score_batch = int(cfg.score_batch)
        self.heap: list[tuple[float, int, int]] = []  # (score, version, slot)
        self.dirty_queue: deque[int] = deque()
        self.fifo: deque[tuple[int, int]] = deque()  # (slot, birth)
        self.merges = 0
        self.removals = 0

    # ------------------------------------------------------------------ notifications
    def on_added(self, slots: np.ndarray) -> None:
        mem = self.memory
        if self.policy == "fifo":
            self.fifo.extend(zip(slots.tolist(), mem.birth[slots].tolist()))
        elif self.policy == "average":
            self.dirty_queue.extend(slots.tolist())  # memory.add set dirty=True

    def mark_dirty(self, slots: np.ndarray) -> None:
        if self.policy != "average":
            return
        mem = self.memory
        self.dirty_queue.extend(_mark_dirty(slots, mem.alive, mem.dirty).tolist())

    # ------------------------------------------------------------------ per step
    def maintain(self) -> None:
        """Re-score a bounded batch of dirty instances (called once per control step)."""
        if self.policy != "average" or not self.dirty_queue:
            return
        if self.memory.count < 0.9 * self.max_instances:  # scores matter near the bound only
            return
        batch = self._next_dirty(self.score_batch)
        if len(batch):
            self._rescore(batch)

    def _next_dirty(self, n: int) -> np.ndarray:
        """Up to n slots off the dirty queue that are still alive and dirty (oldest first)."""
        mem, batch = self.memory, []
        while self.dirty_queue and len(batch) < n:
            s = self.dirty_queue.popleft()
            if mem.alive[s] and mem.dirty[s]:
                batch.append(s)
        return np.array(batch, np.int64)

    def enforce(self) -> int:
        """Shrink to max_instances; returns how many instances were merged or removed."""
        n = 0
        while self.memory.count > self.max_instances:
            if self.policy == "average":
                self._average_one()
            else:
                self.remove(np.array([self._victim()], np.int64))
                self.removals += 1
            n += 1
        return n

    # ------------------------------------------------------------------ scores
    def _local_sets(self, slots: np.ndarray):
        """The K neighbours of each slot (itself excluded) and the values involved."""
        cfg, mem = self.cfg, self.memory
        ids, d2 = self.coords.index.query(mem.z[slots], cfg.k_neighbours + 1, cfg.tau_k)
        self_hit = ids == slots[:, None]
        ids = np.where(self_hit, -1, ids)
        d2 = np.where(self_hit, np.inf, d2)
        return ids, d2, mem.values(ids), mem.values(slots)

    def scores(self, slots: np.ndarray) -> np.ndarray:
        """Score of each slot (one neighbour query for the batch, then a compiled kernel that
        also drops the self hits and reads the values: _local_sets in the reference)."""
        cfg, mem = self.cfg, self.memory
        ids, d2 = self.coords.index.query(mem.z[slots], cfg.k_neighbours + 1, cfg.tau_k)
        return _scores_kernel(
            slots, ids, d2, mem.q, mem.z, cfg.tau_k**2, cfg.prior_weight, cfg.prior_q
        )

    def scores_reference(self, slots: np.ndarray) -> np.ndarray:
        """The scores in plain numpy (vectorised over the batch): the kernel's reference."""
        cfg, mem = self.cfg, self.memory
        ids, d2, v, vi = self._local_sets(slots)
        q_minus, _ = regress(d2, v, cfg.prior_q, cfg.prior_weight)
        term1 = np.abs(vi - q_minus)
        # local set: i (column 0) and its neighbours; pairwise weights among them
        loc = np.concatenate([slots[:, None], ids], axis=1)
        zl = mem.z[np.maximum(loc, 0)]
        sq = np.einsum("mad,mad->ma", zl, zl)
        dd = sq[:, :, None] + sq[:, None, :] - 2.0 * (zl @ zl.transpose(0, 2, 1))
        valid = loc >= 0
        w = np.exp(-np.maximum(dd, 0.0))
        w *= (dd <= cfg.tau_k**2) & valid[:, :, None] & valid[:, None, :]
        vl = np.where(valid, np.concatenate([vi[:, None], v], axis=1), 0.0)
        wj_tot = w.sum(axis=2) + cfg.prior_weight  # W_j over the local set
        wj_tot = np.where(wj_tot > 0, wj_tot, 1.0)  # rows of missing neighbours
        qj = (np.einsum("mab,mb->ma", w, vl) + cfg.prior_weight * cfg.prior_q) / wj_tot
        wji = w[:, 1:, 0]  # weight of i at each neighbour j
        term2_j = wji * np.abs(vi[:, None] - qj[:, 1:]) / (wj_tot[:, 1:] - wji)
        kcount = np.maximum(valid[:, 1:].sum(axis=1), 1)
        term2 = np.where(valid[:, 1:], term2_j, 0.0).sum(axis=1) / kcount
        return term1 + term2

    def _rescore(self, slots: np.ndarray) -> None:
        mem = self.memory
        sc = self.scores(slots)
        mem.score[slots] = sc
        mem.score_version[slots] += 1
        mem.dirty[slots] = False
        for s, v, ver in zip(slots.tolist(), sc.tolist(), mem.score_version[slots].tolist()):
            heapq.heappush(self.heap, (v, ver, s))
        if len(self.heap) > 4 * mem.count + 1024:
            self._compact_heap()

    def _compact_heap(self) -> None:
        mem = self.memory
        ids = mem.alive_ids()
        ids = ids[np.isfinite(mem.score[ids])]
        self.heap = list(
            zip(mem.score[ids].tolist(), mem.score_version[ids].tolist(), ids.tolist())
        )
        heapq.heapify(self.heap)

    def lowest(self) -> int:
        """Slot with the lowest (fresh) score; dirty tops are re-scored first (bounded)."""
        mem = self.memory
        for _ in range(4):  # rounds of re-scoring stale tops, batched (one vectorised call)
            stale = []
            while self.heap and len(stale) < 4 * self.score_batch:
                _, ver, s = self.heap[0]
                if not mem.alive[s] or ver != mem.score_version[s]:
                    heapq.heappop(self.heap)  # obsolete entry
                elif mem.dirty[s]:
                    heapq.heappop(self.heap)
                    stale.append(s)
                else:
                    break
            if not stale:
                break
            self._rescore(np.array(stale, np.int64))
        while self.heap:
            _, ver, s = self.heap[0]
            if mem.alive[s] and ver == mem.score_version[s]:
                return s
            heapq.heappop(self.heap)
        # no fresh score on the heap (e.g. every instance new): score the next dirty ones now,
        # off the queue (O(batch), not a scan of the memory: this runs on every merge then)
        batch = self._next_dirty(max(self.score_batch, 1))
        self._rescore(batch if len(batch) else mem.alive_ids()[: self.score_batch])
        return self.heap[0][2]

    # ------------------------------------------------------------------ operations
    def _average_one(self) -> None:
        mem = self.memory
        i = self.lowest()
        # its nearest other instance; within tau_k first (a bounded search, ~4x cheaper than an
        # unbounded one), beyond only if there is none
        for radius in (self.cfg.tau_k, np.inf):
            ids, _ = self.coords.index.query(mem.z[i][None], 2, radius)
            j = int(ids[0, 1]) if ids[0, 0] == i else int(ids[0, 0])
            if j >= 0:
                break
        if j < 0:
            raise RuntimeError("averaging needs two instances")
        self._merge(i, j)

    def _merge(self, i: int, j: int) -> int:
        """Replace instances i and j by one at their midpoint with the mean value."""
        mem = self.memory
        pair = np.array([i, j], np.int64)
        x_new = ((mem.x[i] + mem.x[j]) / 2.0)[None]  # = mean of the pair, bit for bit
        q_new = ((mem.q[:, i] + mem.q[:, j]) / 2.0)[:, None]
        visits = np.array([mem.visits[i] + mem.visits[j]])
        last = int(max(mem.last_used[i], mem.last_used[j]))
        self.remove(pair)
        # finite by construction; no nested enforce (enforce's loop bounds the size)
        slot = self.store(x_new, q_new, visits, last, False)
        self.merges += 1
        return int(slot[0])

    def _victim(self) -> int:
        mem = self.memory
        if self.policy == "fifo":
            while self.fifo:
                s, b = self.fifo.popleft()
                if mem.alive[s] and mem.birth[s] == b:
                    return s
            raise RuntimeError("FIFO queue empty")
        ids = mem.alive_ids()  # LRU: least recently a neighbour in an update
        return int(ids[np.argmin(mem.last_used[ids])])

    # ------------------------------------------------------------------ checkpoint
    def state_dict(self) -> dict:
        h = np.array(self.heap, dtype=float).reshape(-1, 3)
        f = np.array(list(self.fifo), dtype=np.int64).reshape(-1, 2)
        return {
            "heap": h,
            "dirty_queue": np.array(self.dirty_queue, np.int64),
            "fifo": f,
            "merges": self.merges,
            "removals": self.removals,
        }

    def load_state_dict(self, s: dict) -> None:
        self.heap = [(float(a), int(b), int(c)) for a, b, c in np.asarray(s["heap"])]
        self.dirty_queue = deque(int(v) for v in s["dirty_queue"])
        self.fifo = deque((int(a), int(b)) for a, b in np.asarray(s["fifo"]))
        self.merges, self.removals = int(s["merges"]), int(s["removals"])


# ---------------------------------------------------------------- compiled kernels (numba)


@njit
def _mark_dirty(slots, alive, dirty):
    """Flag the alive, clean slots (>= 0) dirty; returns them sorted, once each."""
    out = np.empty(len(slots), np.int64)
    n = 0
    for s in slots:
        if s >= 0 and alive[s] and not dirty[s]:
            dirty[s] = True
            out[n] = s
            n += 1
    return np.sort(out[:n])


@njit
def _scores_kernel(slots, ids, d2, qtab, z, tau2, w0, q0):
    """score_i = |Q_i - Q^{-i}(x_i)| + (1/K) sum_j w_ji |Q_i - Q(x_j)| / (W_j - w_ji) per row
    (SizeBound.scores_reference, the same arithmetic row by row). ids, d2: each slot's K + 1
    nearest (itself among them: dropped here, as _local_sets does). Q(x_j) and W_j over the
    local set {i} + N(i); pairwise weights from |z_a|^2 + |z_b|^2 - 2 z_a . z_b."""
    m, k = ids.shape
    ids = ids.copy()
    d2 = d2.copy()
    v = np.empty((m, k))
    vi = np.empty(m)
    for r in range(m):
        vi[r] = table_value(qtab, -1, slots[r])  # the mean
        for c in range(k):
            if ids[r, c] == slots[r]:
                ids[r, c], d2[r, c] = -1, np.inf
            v[r, c] = table_value(qtab, -1, max(ids[r, c], 0))
    dz = z.shape[1]
    out = np.empty(m)
    loc = np.empty(k + 1, np.int64)
    vl = np.empty(k + 1)
    sq = np.empty(k + 1)
    w = np.empty((k + 1, k + 1))
    wrow = np.empty(k)
    prow = np.empty(k)
    for r in range(m):
        # Q^{-i}(x_i): kernel regression over i's neighbours (kernel.regress)
        total = neighbour_weights(ids[r], d2[r], w0, wrow)
        p_prior = normalised_weights(wrow, total, w0, prow)
        qm = normalised_value(qtab, -1, ids[r], prow, p_prior, q0)
        term1 = abs(vi[r] - qm)
        loc[0], vl[0] = slots[r], vi[r]
        for c in range(k):
            loc[c + 1] = ids[r, c]
            vl[c + 1] = v[r, c] if ids[r, c] >= 0 else 0.0
        for a in range(k + 1):
            acc = 0.0
            if loc[a] >= 0:
                for j in range(dz):
                    acc += z[loc[a], j] * z[loc[a], j]
            sq[a] = acc
        for a in range(k + 1):  # w is symmetric (dd is, to the bit): the upper half, mirrored
            for b in range(a, k + 1):
                if loc[a] < 0 or loc[b] < 0:
                    w[a, b] = w[b, a] = 0.0
                    continue
                dot = 0.0
                for j in range(dz):
                    dot += z[loc[a], j] * z[loc[b], j]
                dd = sq[a] + sq[b] - 2.0 * dot
                w[a, b] = w[b, a] = kernel_weight(max(dd, 0.0)) if dd <= tau2 else 0.0
        term2 = 0.0
        kcount = 0
        for a in range(1, k + 1):
            if loc[a] < 0:
                continue
            kcount += 1
            wt = w0
            wv = 0.0
            for b in range(k + 1):
                wt += w[a, b]
                wv += w[a, b] * vl[b]
            if not wt > 0.0:
                wt = 1.0
            qj = weighted_mean(wv, wt, w0, q0)
            term2 += w[a, 0] * abs(vi[r] - qj) / (wt - w[a, 0])
        out[r] = term1 + term2 / max(kcount, 1)
    return out
