"""Exact neighbour search over the changing instance set (Section 1.4: kd-trees, Moore 1991).

Neighbours of a query z are the instances within the kernel width tau_k, capped at the k
nearest, in whitened coordinates (Euclidean = kernel metric). The index is a scipy cKDTree over
a snapshot of the instances, plus

* a brute-force scan of the few instances added since the snapshot ("pending"), and
* tombstones: removed/merged instances stay in the tree but are filtered out (in_tree False),

rebuilt every ``rebuild_every`` insertions or tombstones, so the cost per step is bounded
(amortised) and answers equal a brute-force scan exactly. Values Q_i live outside the index:
TD updates never touch it. ``BruteIndex`` is the reference / baseline (scan everything).
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.spatial import cKDTree

from .instances import InstanceMemory


def _finish(
    zq: np.ndarray, cand: np.ndarray, z: np.ndarray, k: int, radius: float
) -> tuple[np.ndarray, np.ndarray]:
    """Exact squared distances to candidate slots (rows; -1 = none), keep those within radius,
    the k nearest, sorted. Returns ids (m, k) padded with -1 and d2 padded with inf."""
    m = len(zq)
    if cand.shape[1] == 0:
        return np.full((m, k), -1, np.int64), np.full((m, k), np.inf)
    if m == 1:  # the common case, with fewer numpy calls
        c = cand[0][cand[0] >= 0]
        diff = zq[0] - z[c]
        d2 = np.einsum("kd,kd->k", diff, diff)
        keep = d2 <= radius * radius
        c, d2 = c[keep], d2[keep]
        if len(c) > k:
            part = np.argpartition(d2, k - 1)[:k]
            c, d2 = c[part], d2[part]
        order = np.argsort(d2, kind="stable")
        ids = np.full((1, k), -1, np.int64)
        out = np.full((1, k), np.inf)
        ids[0, : len(c)], out[0, : len(c)] = c[order], d2[order]
        return ids, out
    diff = zq[:, None, :] - z[np.maximum(cand, 0)]
    d2 = np.einsum("mkd,mkd->mk", diff, diff)
    d2[(cand < 0) | (d2 > radius * radius)] = np.inf
    if cand.shape[1] > k:
        part = np.argpartition(d2, k - 1, axis=1)[:, :k]
        cand, d2 = np.take_along_axis(cand, part, 1), np.take_along_axis(d2, part, 1)
    order = np.argsort(d2, axis=1, kind="stable")
    ids, d2 = np.take_along_axis(cand, order, 1), np.take_along_axis(d2, order, 1)
    ids = np.where(np.isfinite(d2), ids, -1)
    if ids.shape[1] < k:
        pad = k - ids.shape[1]
        ids = np.pad(ids, ((0, 0), (0, pad)), constant_values=-1)
        d2 = np.pad(d2, ((0, 0), (0, pad)), constant_values=np.inf)
    return ids, d2


class BruteIndex:
    """Reference: scan every alive instance for every query."""

    def __init__(self, memory: InstanceMemory) -> None:
        self.memory = memory
        self.rebuilds = 0
        self.projection: np.ndarray | None = None

    def set_projection(self, projection: np.ndarray | None) -> None:
        self.projection = projection

    def candidates(self, yq: np.ndarray, radius: float, cap: int) -> tuple[np.ndarray, bool]:
        alive = self.memory.alive_ids()
        y = self.memory.z[alive] @ self.projection
        rel = y - yq
        d2 = np.einsum("nd,nd->n", rel, rel)
        near = np.flatnonzero(d2 <= radius * radius)
        if len(near) > cap:
            near = near[np.argpartition(d2[near], cap - 1)[:cap]]
            return alive[np.sort(near)], False
        return alive[near], True

    def add(self, slots: np.ndarray) -> None:
        return

    def remove(self, slots: np.ndarray) -> None:
        return

    def rebuild(self) -> None:
        self.rebuilds += 1

    def query(self, zq: np.ndarray, k: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
        zq = np.atleast_2d(zq)
        alive = self.memory.alive_ids()
        cand = np.broadcast_to(alive, (len(zq), len(alive)))
        return _finish(zq, cand, self.memory.z, k, radius)

    def ball(self, zq: np.ndarray, radius: float) -> np.ndarray:
        zq = np.atleast_2d(zq)
        alive = self.memory.alive_ids()
        diff = zq[:, None, :] - self.memory.z[alive][None]
        near = (np.einsum("mpd,mpd->mp", diff, diff) <= radius * radius).any(axis=0)
        return alive[near]

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, s: dict) -> None:
        self.rebuild()


class NeighbourIndex:
    """cKDTree snapshot + brute-force pending list + tombstones; exact k-NN within a radius."""

    def __init__(self, memory: InstanceMemory, rebuild_every: int, leafsize: int = 16) -> None:
        self.memory = memory
        self.rebuild_every = int(rebuild_every)
        self.leafsize = int(leafsize)
        self.tree: cKDTree | None = None
        self.tree_ids = np.zeros(0, np.int64)  # slot of each tree point
        self.tree_live = np.zeros(0, np.bool_)  # tree point still an alive instance
        self.slot_tree_pos = np.full(memory.capacity, -1, np.int64)  # slot -> tree point
        self.pending: list[int] = []
        self._pending_arr: np.ndarray | None = None
        self.n_dead = 0
        self.rebuilds = 0
        # candidate tree over y = z @ projection (the directions a change of action cannot
        # reach): instances within tau_k of (s, a) for some action a are within tau_k in y
        self.projection: np.ndarray | None = None
        self.tree_y: cKDTree | None = None
        self.tree_lookup = np.full(1, -1, np.int64)

    def set_projection(self, projection: np.ndarray | None) -> None:
        """Set the candidate projection (d, d_y); takes effect at the next rebuild."""
        self.projection = projection

    # ------------------------------------------------------------------ maintenance
    def _ensure(self) -> None:
        cap = self.memory.capacity
        if len(self.slot_tree_pos) < cap:
            pad = cap - len(self.slot_tree_pos)
            self.slot_tree_pos = np.concatenate([self.slot_tree_pos, np.full(pad, -1, np.int64)])

    def add(self, slots: np.ndarray) -> None:
        self._ensure()
        self.pending.extend(int(s) for s in slots)
        self._pending_arr = None
        self._maybe_rebuild()

    def _pending_ids(self) -> np.ndarray:
        if self._pending_arr is None:
            self._pending_arr = np.asarray(self.pending, np.int64)
        return self._pending_arr

    def remove(self, slots: np.ndarray) -> None:
        self._ensure()
        for s in np.asarray(slots).tolist():
            pos = self.slot_tree_pos[s]
            if pos >= 0:  # tombstone in the tree
                self.tree_live[pos] = False
                self.tree_lookup[pos] = -1
                self.slot_tree_pos[s] = -1
                self.n_dead += 1
            else:
                self.pending.remove(s)
                self._pending_arr = None
        self._maybe_rebuild()

    def _maybe_rebuild(self) -> None:
        if len(self.pending) > self.rebuild_every or self.n_dead > self.rebuild_every:
            self.rebuild()

    def rebuild(self) -> None:
        """New snapshot of all alive instances (after many changes, or when z changed)."""
        self._ensure()
        ids = self.memory.alive_ids()
        self.slot_tree_pos[:] = -1
        self.tree_ids = ids
        self.tree_live = np.ones(len(ids), np.bool_)
        self.slot_tree_pos[ids] = np.arange(len(ids))
        self.tree = self._build(self.memory.z[ids]) if len(ids) else None
        self._build_y()
        self._make_lookup()
        self.pending, self.n_dead = [], 0
        self._pending_arr = None
        self.rebuilds += 1

    def _make_lookup(self) -> None:
        """Tree position -> live slot or -1, with a sentinel -1 at position n (cKDTree's
        "missing neighbour" index), so query results map to slots in one gather."""
        self.tree_lookup = np.append(np.where(self.tree_live, self.tree_ids, -1), -1)

    def _build(self, points: np.ndarray) -> cKDTree:
        return cKDTree(points, leafsize=self.leafsize, balanced_tree=False, compact_nodes=False)

    def _build_y(self) -> None:
        ok = self.tree is not None and self.projection is not None
        self.tree_y = self._build(self.tree.data @ self.projection) if ok else None

    # ------------------------------------------------------------------ query
    def query(self, zq: np.ndarray, k: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact: the k nearest alive instances within ``radius`` of each row of zq."""
        zq = np.atleast_2d(zq)
        parts = []
        if self.tree is not None:
            parts.append(self._tree_candidates(zq, k, radius))
        if self.pending:
            parts.append(self._pending_candidates(zq, k, radius))
        cand = np.concatenate(parts, axis=1) if parts else np.zeros((len(zq), 0), np.int64)
        return _finish(zq, cand, self.memory.z, k, radius)

    def ball(self, zq: np.ndarray, radius: float) -> np.ndarray:
        """All alive instances within ``radius`` of any row of zq (unique slot ids)."""
        zq = np.atleast_2d(zq)
        found = []
        if self.tree is not None:
            hits = self.tree.query_ball_point(zq, radius, return_sorted=False)
            j = np.fromiter(itertools.chain.from_iterable(hits), dtype=np.int64)
            found.append(self.tree_ids[j[self.tree_live[j]]])
        if self.pending:
            pend = np.asarray(self.pending, np.int64)
            diff = zq[:, None, :] - self.memory.z[pend][None]
            near = (np.einsum("mpd,mpd->mp", diff, diff) <= radius * radius).any(axis=0)
            found.append(pend[near])
        return np.unique(np.concatenate(found)) if found else np.zeros(0, np.int64)

    def candidates(self, yq: np.ndarray, radius: float, cap: int) -> tuple[np.ndarray, bool]:
        """Alive instances within ``radius`` of yq in the projected coordinates y (at most
        ``cap``, nearest first in the tree part); returns (slots, complete)."""
        if self.projection is None:
            raise RuntimeError("candidates need set_projection() and a rebuild")
        found, complete = [], True
        if self.tree_y is not None:
            n = self.tree_y.n
            kq = min(cap + self.n_dead, n)
            _, j = self.tree_y.query(yq, k=kq, distance_upper_bound=radius)
            j = np.atleast_1d(j)
            hit = j < n
            if hit.all() and kq < n:
                complete = False  # more may lie within radius
            j = self.tree_lookup[j[hit]]
            found.append(j[j >= 0])
        if self.pending:
            pend = self._pending_ids()
            rel = self.memory.z[pend] @ self.projection - yq
            found.append(pend[np.einsum("pd,pd->p", rel, rel) <= radius * radius])
        ids = np.concatenate(found) if found else np.zeros(0, np.int64)
        if len(ids) > cap:
            complete = False
            rel = self.memory.z[ids] @ self.projection - yq
            ids = ids[np.argpartition(np.einsum("pd,pd->p", rel, rel), cap - 1)[:cap]]
        return ids, complete

    def _pending_candidates(self, zq: np.ndarray, k: int, radius: float) -> np.ndarray:
        """Brute-force scan of the instances added since the last rebuild (k best per row)."""
        pend = self._pending_ids()
        diff = zq[:, None, :] - self.memory.z[pend]
        d2 = np.einsum("mpd,mpd->mp", diff, diff)
        cand = np.where(d2 <= radius * radius, pend[None, :], -1)
        if len(pend) > k:
            sel = np.argpartition(d2, k - 1, axis=1)[:, :k]
            cand = np.take_along_axis(cand, sel, 1)
        return cand

    def _tree_candidates(self, zq: np.ndarray, k: int, radius: float) -> np.ndarray:
        n = len(self.tree_ids)
        bound = radius * (1.0 + 1e-9) + 1e-12  # the exact test against radius is in _finish
        ids_ext = self.tree_lookup

        def ask(kq: int, rows: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
            kq = min(kq, n)
            pts = zq if rows is None else zq[rows]
            _, j = self.tree.query(pts, k=kq, distance_upper_bound=bound)
            j = j.reshape(len(pts), kq)
            return ids_ext[j], j

        cand, j = ask(k + min(self.n_dead, 4), None)
        if self.n_dead == 0 or cand.shape[1] >= n:
            return cand
        # a row that filled all kq slots but lost some to tombstones may miss live neighbours:
        # ask again with room for every tombstone (exact)
        redo = np.flatnonzero((j[:, -1] < n) & ((cand >= 0).sum(axis=1) < k))
        if len(redo):
            cand2, _ = ask(k + self.n_dead, redo)
            width = cand2.shape[1]
            cand = np.pad(cand, ((0, 0), (0, width - cand.shape[1])), constant_values=-1)
            cand[redo] = cand2
        return cand

    # ------------------------------------------------------------------ checkpoint
    def state_dict(self) -> dict:
        return {
            "tree_ids": self.tree_ids,
            "tree_live": self.tree_live,
            "tree_points": self.tree.data if self.tree is not None else np.zeros((0, 0)),
            "pending": np.array(self.pending, np.int64),
            "n_dead": self.n_dead,
        }

    def load_state_dict(self, s: dict) -> None:
        """Restore the exact snapshot (same tree => identical answers, ties included)."""
        self.tree_ids = np.array(s["tree_ids"], np.int64)
        self.tree_live = np.array(s["tree_live"], np.bool_)
        pts = np.array(s["tree_points"], float)
        self.slot_tree_pos = np.full(self.memory.capacity, -1, np.int64)
        self.slot_tree_pos[self.tree_ids[self.tree_live]] = np.flatnonzero(self.tree_live)
        self.tree = self._build(pts) if len(self.tree_ids) else None
        self._build_y()
        self._make_lookup()
        self.pending = [int(v) for v in s["pending"]]
        self._pending_arr = None
        self.n_dead = int(s["n_dead"])
        alive = np.zeros(self.memory.capacity, bool)
        alive[self.tree_ids[self.tree_live]] = True
        alive[self.pending] = True
        if not np.array_equal(alive, self.memory.alive):
            raise ValueError("index does not cover exactly the alive instances")


def make_index(memory: InstanceMemory, kind: str, rebuild_every: int, leafsize: int):
    if kind == "brute":
        return BruteIndex(memory)
    return NeighbourIndex(memory, rebuild_every, leafsize)
