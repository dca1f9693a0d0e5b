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

import numpy as np

from ._jit import njit
from .instances import InstanceMemory
from .kdtree import EMPTY, KDTree, TreeBuild, heap_push, knn_many, sorted_out, sqdist


def _sqdist_rows(diff: np.ndarray) -> np.ndarray:
    """|diff|^2 over the last axis, summed in coordinate order like kdtree.sqdist (so the
    reference and the compiled search give bit-identical distances)."""
    d2 = diff[..., 0] * diff[..., 0]
    for j in range(1, diff.shape[-1]):
        d2 += diff[..., j] * diff[..., j]
    return d2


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
        d2 = _sqdist_rows(zq[0] - z[c])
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
    d2 = _sqdist_rows(zq[:, None, :] - z[np.maximum(cand, 0)])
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


def finish_one(
    zq: np.ndarray, cand: np.ndarray, z: np.ndarray, k: int, radius: float
) -> tuple[np.ndarray, np.ndarray]:
    """_finish for one query row and a 1-D candidate array, compiled: ids (1, k), d2 (1, k)."""
    ids, d2 = _finish_kernel(zq, cand, z, k, radius * radius)
    return ids[None], d2[None]


@njit
def _finish_kernel(zq, cand, z, k, r2):
    """The k nearest candidates within r2 (exact |zq - z_c|^2), sorted; -1 / inf padded."""
    hd = np.empty(k)
    hs = np.empty(k, np.int64)
    cnt = 0
    for c in cand:
        if c >= 0:
            d = sqdist(zq, z[c])
            if d <= r2:
                cnt = heap_push(hd, hs, cnt, k, d, c)
    ids = np.empty(k, np.int64)
    d2 = np.empty(k)
    sorted_out(hd, hs, cnt, k, ids, d2)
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
    """kd-tree snapshot + brute-force pending list + tombstones; exact k-NN within a radius.

    Two trees over the same snapshot: over z (neighbour queries) and over y = z @ projection
    (candidate queries, policy.py). When ``rebuild_every`` insertions or tombstones have
    accumulated, a new snapshot is taken and its trees are built *incrementally*: every add or
    remove call advances the build by a fixed number of work units (kdtree.TreeBuild), sized
    so that the build completes within rebuild_every / 2 calls; meanwhile the old trees plus
    the pending scan answer every query exactly. At completion the new trees are swapped in:
    snapshot points removed since (slot dead, or reused: birth stamp differs) become
    tombstones, and pending keeps only the instances added after the snapshot."""

    def __init__(self, memory: InstanceMemory, rebuild_every: int, leafsize: int = 16) -> None:
        self.memory = memory
        self.rebuild_every = int(rebuild_every)
        self.leafsize = int(leafsize)
        self.tree: KDTree | None = None  # over z
        self.tree_y: KDTree | None = None  # over y = z @ projection
        self.tree_ids = np.zeros(0, np.int64)  # snapshot: slot of each snapshot row
        self.tree_points = np.zeros((0, memory.dim))  # snapshot rows (z)
        self.slot_tree_pos = np.full(memory.capacity, -1, np.int64)  # slot -> tree point
        self.slot_tree_pos_y = np.full(memory.capacity, -1, np.int64)
        self.pending: list[int] = []
        self._pend: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # slots, z, y
        self.n_dead = 0
        self.rebuilds = 0
        self.projection: np.ndarray | None = None
        self._build: _Rebuild | None = None

    def set_projection(self, projection: np.ndarray | None) -> None:
        """Set the candidate projection (d, d_y); takes effect at the next rebuild."""
        self.projection = projection

    @property
    def nbytes(self) -> int:
        """Memory held by the index: trees, snapshot, slot maps, a build in progress."""
        n = self.tree_ids.nbytes + self.tree_points.nbytes
        n += self.slot_tree_pos.nbytes + self.slot_tree_pos_y.nbytes
        n += sum(t.nbytes for t in (self.tree, self.tree_y) if t is not None)
        if self._build is not None:
            n += sum(b.nbytes for b in self._build.builds) + self._build.points.nbytes
        return n

    @property
    def tree_live(self) -> np.ndarray:
        """Per snapshot row: still an alive instance (not a tombstone)."""
        live = np.zeros(len(self.tree_ids), np.bool_)
        if self.tree is not None:
            live[self.tree.perm] = self.tree.live
        return live

    # ------------------------------------------------------------------ maintenance
    def _ensure(self) -> None:
        cap = self.memory.capacity
        for name in ("slot_tree_pos", "slot_tree_pos_y"):
            arr = getattr(self, name)
            if len(arr) < cap:
                setattr(self, name, np.concatenate([arr, np.full(cap - len(arr), -1, np.int64)]))

    def add(self, slots: np.ndarray) -> None:
        self._ensure()
        self.pending.extend(int(s) for s in slots)
        self._pend = None
        self._changed()

    def remove(self, slots: np.ndarray) -> None:
        self._ensure()
        for s in np.asarray(slots).tolist():
            pos = self.slot_tree_pos[s]
            if pos >= 0:  # tombstone in the trees
                self.tree.slots[pos] = -1
                self.tree_y.slots[self.slot_tree_pos_y[s]] = -1
                self.slot_tree_pos[s] = self.slot_tree_pos_y[s] = -1
                self.n_dead += 1
            else:
                self.pending.remove(s)
                self._pend = None
        self._changed()

    def _changed(self) -> None:
        """One change: advance a running build (bounded work), or start one when due."""
        if self._build is not None:
            if self._build.advance():
                self._swap(self._build)
        elif len(self.pending) > self.rebuild_every or self.n_dead > self.rebuild_every:
            self._build = _Rebuild.start(self, max(self.rebuild_every // 2, 1))

    def rebuild(self) -> None:
        """New snapshot of all alive instances, built now (after z changed, or on demand)."""
        self._ensure()
        self._build = None
        self._swap(_Rebuild.start(self, 1))

    def _swap(self, b: _Rebuild) -> None:
        tree, tree_y = b.finish()
        mem = self.memory
        ids = b.ids
        self.tree_ids, self.tree_points = ids, b.points
        self.slot_tree_pos[:] = -1
        self.slot_tree_pos_y[:] = -1
        self.tree, self.tree_y = (tree, tree_y) if len(ids) else (None, None)
        if len(ids):
            # snapshot rows removed since the snapshot: tombstones (slot dead or reused)
            ok = mem.alive[ids] & (mem.birth[ids] == b.births)
            tree.set_slots(ids, ok)
            tree_y.set_slots(ids, ok)
            self.slot_tree_pos[tree.slots[tree.live]] = np.flatnonzero(tree.live)
            self.slot_tree_pos_y[tree_y.slots[tree_y.live]] = np.flatnonzero(tree_y.live)
            self.n_dead = int(len(ids) - ok.sum())
        else:
            self.n_dead = 0
        self.pending = [s for s in self.pending if self.slot_tree_pos[s] < 0]
        self._pend = None
        self._build = None
        self.rebuilds += 1

    def _pending(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pending slots with their z and y (cached until the pending list changes)."""
        if self._pend is None:
            slots = np.asarray(self.pending, np.int64)
            z = self.memory.z[slots]
            y = z @ self.projection if self.projection is not None else z
            self._pend = (slots, z, np.ascontiguousarray(y))
        return self._pend

    # ------------------------------------------------------------------ query
    def query(self, zq: np.ndarray, k: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact: the k nearest alive instances within ``radius`` of each row of zq."""
        slots, pz, _ = self._pending()
        return knn_many(self.tree, np.atleast_2d(zq), k, radius * radius, slots, pz)

    def ball(self, zq: np.ndarray, radius: float) -> np.ndarray:
        """All alive instances within ``radius`` of any row of zq (unique slot ids)."""
        zq = np.atleast_2d(zq)
        k = max(self.memory.count, 1)
        ids, _ = self.query(zq, k, radius)
        return np.unique(ids[ids >= 0])

    def candidates(self, yq: np.ndarray, radius: float, cap: int) -> tuple[np.ndarray, bool]:
        """Alive instances within ``radius`` of yq in the projected coordinates y (the ``cap``
        nearest if more, then complete is False), nearest first; returns (slots, complete)."""
        if self.projection is None:
            raise RuntimeError("candidates need set_projection() and a rebuild")
        slots, _, py = self._pending()
        t = self.tree_y if self.tree_y is not None else EMPTY
        ids, _, n = t.knn(np.asarray(yq, np.float64), cap + 1, radius * radius, slots, py)
        if n > cap:
            return ids[:cap], False
        return ids[:n], True

    # ------------------------------------------------------------------ checkpoint
    def state_dict(self) -> dict:
        s = {
            "tree_ids": self.tree_ids,
            "tree_live": self.tree_live,
            "tree_points": self.tree_points,
            "pending": np.array(self.pending, np.int64),
            "n_dead": self.n_dead,
        }
        if self._build is not None:  # the build in progress: snapshot and work done so far
            b = self._build
            s.update(
                build_ids=b.ids, build_births=b.births, build_points=b.points, build_work=b.work
            )
        return s

    def load_state_dict(self, s: dict) -> None:
        """Restore the exact snapshot (same trees => identical answers, ties included),
        and a build in progress at the same point of its work."""
        self._ensure()
        self.tree_ids = np.array(s["tree_ids"], np.int64)
        self.tree_points = np.array(s["tree_points"], float).reshape(len(self.tree_ids), -1)
        live = np.array(s["tree_live"], np.bool_)
        b = _Rebuild(self, self.tree_ids, self.memory.birth[self.tree_ids], self.tree_points, 1)
        self.pending = []  # _swap keeps the pending instances not in the snapshot
        self._swap(b)
        self.rebuilds -= 1
        if self.tree is not None:  # the saved tombstones (births may have been reused)
            for t, pos in ((self.tree, self.slot_tree_pos), (self.tree_y, self.slot_tree_pos_y)):
                t.set_slots(self.tree_ids, live)
                pos[:] = -1
                pos[t.slots[t.live]] = np.flatnonzero(t.live)
        self.pending = [int(v) for v in s["pending"]]
        self._pend = None
        self.n_dead = int(s["n_dead"])
        if "build_ids" in s:
            self._build = _Rebuild(
                self, np.array(s["build_ids"], np.int64), np.array(s["build_births"], np.int64),
                np.array(s["build_points"], float), max(self.rebuild_every // 2, 1),
            )  # fmt: skip
            self._build.replay(np.array(s["build_work"], np.int64))
        alive = np.zeros(self.memory.capacity, bool)
        alive[self.tree_ids[self.tree_live]] = True
        alive[self.pending] = True
        if not np.array_equal(alive, self.memory.alive):
            raise ValueError("index does not cover exactly the alive instances")


class _Rebuild:
    """A snapshot being indexed: both trees' builds, advanced a fixed budget per change."""

    def __init__(self, index, ids, births, points, spread: int) -> None:
        self.ids, self.births = ids, births
        self.points = np.ascontiguousarray(points, dtype=np.float64)
        proj = index.projection
        y = self.points @ proj if proj is not None else self.points
        self.builds = (TreeBuild(self.points, index.leafsize), TreeBuild(y, index.leafsize))
        # units per change: the build completes within ``spread`` changes
        total = TreeBuild.total_work(len(ids), index.leafsize)
        self.budget = -(-total // spread) if spread > 1 else np.inf

    @classmethod
    def start(cls, index: NeighbourIndex, spread: int) -> _Rebuild:
        mem = index.memory
        ids = mem.alive_ids()
        return cls(index, ids, mem.birth[ids].copy(), mem.z[ids], spread)

    @property
    def work(self) -> np.ndarray:
        return np.array([b.work for b in self.builds], np.int64)

    def advance(self) -> bool:
        done = [b.run(self.budget) for b in self.builds]
        return all(done)

    def replay(self, work: np.ndarray) -> None:
        for b, w in zip(self.builds, work.tolist(), strict=True):
            b.run(w)

    def finish(self) -> tuple[KDTree, KDTree]:
        return self.builds[0].finish(), self.builds[1].finish()


def make_index(memory: InstanceMemory, kind: str, rebuild_every: int, leafsize: int):
    if kind == "brute":
        return BruteIndex(memory)
    return NeighbourIndex(memory, rebuild_every, leafsize)
