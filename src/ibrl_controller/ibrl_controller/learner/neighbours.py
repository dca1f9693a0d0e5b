"""Exact neighbour search over the changing instance set (Section 1.4: kd-trees, Moore 1991).

Neighbours of a query z are the instances within the kernel width tau_k, capped at the k
nearest, in whitened coordinates (Euclidean = kernel metric). The index is a compiled kd-tree
(kdtree.py) over a snapshot of the instances, plus

* a brute-force scan of the few instances added since the snapshot ("pending"), and
* tombstones: removed/merged instances stay in the tree but are skipped (slot -1),

re-indexed after ``rebuild_every`` insertions or tombstones by an incremental build spread
over the following changes, so the cost per step is bounded (not just amortised) and answers
equal a brute-force scan exactly. Values Q_i live outside the index: TD updates never touch
it. ``BruteIndex`` is the reference / baseline (numpy scan of everything).
"""

from __future__ import annotations

import numpy as np

from ._jit import njit
from .instances import InstanceMemory
from .kdtree import EMPTY, KDTree, TreeBuild, knn_many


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


# a snapshot row copied (or a slot-map entry filled) counts as ROW_UNITS work units: per unit
# it costs ~2x a partition step (a gather from the memory, fresh pages), so that its steps
# cost about what a build step costs
ROW_UNITS = 2.0
# an incremental rebuild is done within BUILD_SPREAD * rebuild_every changes. A longer spread
# means less build work per change (it sets the p99 step time: ~2,900 units per change at 50k
# with 0.5) but a longer pending list, which every query scans (~8 ns per point); 1.0 halves
# the work per change for at most 1,024 pending at the default rebuild_every (docs/learner.md)
BUILD_SPREAD = 1.0


class BruteIndex:
    """Reference: scan every alive instance for every query."""

    def __init__(self, memory: InstanceMemory) -> None:
        self.memory = memory
        self.rebuilds = 0
        self.projection: np.ndarray | None = None

    def set_projection(self, projection: np.ndarray | None, state_dims: int | None = None):
        self.projection = projection

    def candidates(self, zs: np.ndarray, radius: float, cap: int) -> tuple[np.ndarray, bool]:
        alive = self.memory.alive_ids()
        y = self.memory.z[alive] @ self.projection
        rel = y - zs @ self.projection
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


def _grown(a: np.ndarray, n: int) -> np.ndarray:
    """a slot map extended to n entries with -1 (the memory grew)."""
    return np.concatenate([a, np.full(n - len(a), -1, np.int64)])


class NeighbourIndex:
    """kd-tree snapshot + brute-force pending list + tombstones; exact k-NN within a radius.

    The tree indexes z (neighbour queries). Candidate queries (argsup.py) measure distances in
    y = z @ projection: when the action directions of z are its last axes (a diagonal Sigma)
    y-distances are z-distances over the leading state coordinates and the same tree answers
    them; otherwise a second tree indexes y. When ``rebuild_every`` insertions or tombstones
    have accumulated, a new snapshot is taken and indexed *incrementally*: every add or remove
    call advances the copy + build by a fixed number of work units (kdtree.TreeBuild), sized
    so that it completes within BUILD_SPREAD * rebuild_every calls; meanwhile the old tree plus the
    pending scan answer every query exactly. At completion the new tree is swapped in:
    snapshot points removed since (slot dead, or reused: birth stamp differs) become
    tombstones, and pending keeps only the instances added after the snapshot."""

    def __init__(self, memory: InstanceMemory, rebuild_every: int, leafsize: int = 16) -> None:
        self.memory = memory
        self.rebuild_every = int(rebuild_every)
        self.leafsize = int(leafsize)
        self.tree: KDTree | None = None  # over z
        self.tree_y: KDTree | None = None  # over y = z @ projection (if not axis-aligned)
        self.tree_ids = np.zeros(0, np.int64)  # snapshot: slot of each snapshot row
        self.slot_tree_pos = np.full(memory.capacity, -1, np.int64)  # slot -> tree point
        self.slot_tree_pos_y = np.full(memory.capacity, -1, np.int64)
        self._pend = _Pending(memory.dim, memory.dim)  # instances added since the snapshot
        self.n_dead = 0
        self.rebuilds = 0
        self.projection: np.ndarray | None = None
        self.state_dims: int | None = None  # y-distance = z-distance over z[:state_dims]
        self._build: _Rebuild | None = None
        # two buffers for the snapshots' slots, alternating between builds (the tree in use
        # keeps its snapshot's slots): no fresh 8 bytes per instance per build
        self._snap_bufs: list[np.ndarray | None] = [None, None]
        self._snap_turn = 0

    def _spread(self) -> int:
        """Changes over which an incremental rebuild is spread."""
        return max(int(self.rebuild_every * BUILD_SPREAD), 1)

    def set_projection(self, projection: np.ndarray | None, state_dims: int | None = None):
        """Set the candidate projection (d, d_y); ``state_dims``: the projection keeps exactly
        z's first state_dims axes (then no second tree). Takes effect at the next rebuild."""
        self.projection = projection
        self.state_dims = state_dims
        old = self._pend  # re-project the pending instances
        y_dim = self.memory.dim if projection is None or state_dims else projection.shape[1]
        self._pend = _Pending(self.memory.dim, y_dim)
        self._pend.append(old.slots[: old.n], old.z[: old.n], self._y_of, old.birth[: old.n])

    @property
    def tree_points(self) -> np.ndarray:
        """The snapshot rows (z) in snapshot order."""
        if self.tree is None:
            return np.zeros((0, self.memory.dim))
        return self.tree.snapshot_points()

    @property
    def tree_live(self) -> np.ndarray:
        """Per snapshot row: still an alive instance (not a tombstone)."""
        live = np.zeros(len(self.tree_ids), np.bool_)
        if self.tree is not None:
            live[self.tree.perm] = self.tree.live
        return live

    @property
    def nbytes(self) -> int:
        """Memory held by the index: trees, snapshot ids (both buffers), slot maps, a build
        in progress."""
        snaps = sum(b.nbytes for b in self._snap_bufs if b is not None)
        n = (snaps or self.tree_ids.nbytes) + self.slot_tree_pos.nbytes
        n += self.slot_tree_pos_y.nbytes
        n += sum(t.nbytes for t in (self.tree, self.tree_y) if t is not None)
        if self._build is not None:
            n += self._build.nbytes
        return n

    # ------------------------------------------------------------------ maintenance
    def _ensure(self) -> None:
        cap = self.memory.capacity
        if len(self.slot_tree_pos) < cap:
            self.slot_tree_pos = _grown(self.slot_tree_pos, cap)
        if len(self.slot_tree_pos_y) < cap:
            self.slot_tree_pos_y = _grown(self.slot_tree_pos_y, cap)

    def add(self, slots: np.ndarray) -> None:
        self._ensure()
        self._pend.append(slots, self.memory.z[slots], self._y_of, self.memory.birth[slots])
        self._changed()

    def remove(self, slots: np.ndarray) -> None:
        self._ensure()
        b, birth = self._build, self.memory.birth
        for s in np.asarray(slots).tolist():
            if b is not None and birth[s] < b.cut:  # a snapshot row of the build: note it
                b.removed.append(s)
            pos = self.slot_tree_pos[s]
            if pos >= 0:  # tombstone in the tree(s)
                self.tree.slots[pos] = -1
                if self.tree_y is not None:
                    self.tree_y.slots[self.slot_tree_pos_y[s]] = -1
                self.slot_tree_pos[s] = self.slot_tree_pos_y[s] = -1
                self.n_dead += 1
            else:
                self._pend.remove(s)
        self._changed()

    def snapshot(self) -> np.ndarray:
        """The alive slots now (ascending), in the buffer the tree in use does not hold."""
        mem, t = self.memory, self._snap_turn
        buf = self._snap_bufs[t]
        if buf is None or len(buf) < mem.high:
            buf = self._snap_bufs[t] = np.empty(mem.capacity, np.int64)
        return buf[: _alive_slots(mem.alive, mem.high, buf)]

    def _changed(self) -> None:
        """One change: advance a running build (bounded work), or start one when due."""
        if self._build is not None:
            if self._build.advance():
                self._swap(self._build)
        elif self._pend.n > self.rebuild_every or self.n_dead > self.rebuild_every:
            self._build = _Rebuild.start(self, self._spread())

    def rebuild(self) -> None:
        """New snapshot of all alive instances, built now (after z changed, or on demand)."""
        self._ensure()
        self._build = None
        b = _Rebuild.start(self, 1)
        while not b.advance():
            pass
        self._swap(b)

    def _swap(self, b: _Rebuild) -> None:
        """Put a completed build in place: O(changes since its snapshot), not O(n)."""
        tree, tree_y = b.trees
        self.tree_ids = b.ids
        had_y = self.tree_y is not None
        self.tree, self.tree_y = (tree, tree_y) if len(b.ids) else (None, None)
        cap = self.memory.capacity
        pos = [p if len(p) == cap else _grown(p, cap) for p in b.pos]
        self.slot_tree_pos = pos[0]
        if len(pos) > 1:
            self.slot_tree_pos_y = pos[1]
        elif had_y or len(self.slot_tree_pos_y) != cap:  # else it is still all -1
            self.slot_tree_pos_y = np.full(cap, -1, np.int64)
        # snapshot rows removed since the snapshot (slot dead, or reused): tombstones (each
        # removed once: a reused slot's new instance is born after the cut, never noted)
        rem = np.array(b.removed, np.int64)
        for t, p in ((tree, self.slot_tree_pos), (tree_y, self.slot_tree_pos_y)):
            if t is not None and len(rem):
                at = p[rem]
                hit = at >= 0
                t.slots[at[hit]] = -1
                p[rem[hit]] = -1
        self.n_dead = len(b.removed)
        # pending keeps the instances born after the snapshot
        self._pend.keep_born_from(b.cut)
        self._build = None
        self._snap_turn ^= 1  # the next snapshot goes to the other buffer
        self.rebuilds += 1

    def _set_live(self, live: np.ndarray) -> None:
        """Slots of the tree points from the snapshot ids and the per-row live flags."""
        for t, pos in ((self.tree, self.slot_tree_pos), (self.tree_y, self.slot_tree_pos_y)):
            if t is not None:
                t.set_slots(self.tree_ids, live)
                pos[:] = -1
                pos[t.slots[t.live]] = np.flatnonzero(t.live)

    @property
    def pending(self) -> list[int]:
        """Slots added since the snapshot (scanned by every query), oldest first."""
        return self._pend.slots[: self._pend.n].tolist()

    def _y_of(self, z: np.ndarray) -> np.ndarray:
        if self.state_dims is None and self.projection is not None:
            return z @ self.projection
        return z

    def _pending(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pending slots with their z and y (views, no copy)."""
        p = self._pend
        y = p.y[: p.n] if self.state_dims is None and self.projection is not None else p.z[: p.n]
        return p.slots[: p.n], p.z[: p.n], y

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

    def candidates(self, zs: np.ndarray, radius: float, cap: int) -> tuple[np.ndarray, bool]:
        """Alive instances within ``radius`` of y = zs @ projection in the projected
        coordinates (the ``cap`` nearest if more, then complete is False), nearest first;
        returns (slots, complete)."""
        if self.projection is None:
            raise RuntimeError("candidates need set_projection() and a rebuild")
        slots, _, py = self._pending()
        zs = np.asarray(zs, np.float64)
        if self.state_dims is not None:
            t, q, nd = self.tree, zs, self.state_dims
        else:
            t, q, nd = self.tree_y, np.ascontiguousarray(zs @ self.projection), None
        t = t if t is not None else EMPTY
        ids, n = t.ball(q, cap, radius * radius, slots, py, nd)
        if n <= cap:
            return ids, True
        ids, _, _ = t.knn(q, cap, radius * radius, slots, py, nd)  # the cap nearest
        return ids, False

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
            s.update(self._build.state_dict())
        return s

    def load_state_dict(self, s: dict) -> None:
        """Restore the exact snapshot (same tree => identical answers, ties included), and a
        build in progress at the same point of its work."""
        self._ensure()
        ids = np.array(s["tree_ids"], np.int64)
        pts = np.array(s["tree_points"], float).reshape(len(ids), self.memory.dim)
        b = _Rebuild(self, ids, 1)
        b.fill_from(pts)
        while not b.advance():
            pass
        self._pend = _Pending(self.memory.dim, self._pend.y.shape[1])  # restored below
        self._swap(b)
        self.rebuilds -= 1
        if self.tree is not None:  # the saved tombstones
            self._set_live(np.array(s["tree_live"], np.bool_))
        pend = np.array(s["pending"], np.int64)
        self._pend.append(pend, self.memory.z[pend], self._y_of, self.memory.birth[pend])
        self.n_dead = int(s["n_dead"])
        if "build_ids" in s:
            self._build = _Rebuild.from_state(self, s, self._spread())
        alive = np.zeros(self.memory.capacity, bool)
        alive[self.tree_ids[self.tree_live]] = True
        alive[self.pending] = True
        if not np.array_equal(alive, self.memory.alive):
            raise ValueError("index does not cover exactly the alive instances")


class _Pending:
    """The pending instances as growable arrays (slots, z, y, birth stamps) in insertion
    order, so a query scans them without building arrays per call. Insertion order is birth
    order (stamps only grow), so the instances born after a cut are a suffix."""

    _FIELDS = ("slots", "z", "y", "birth")

    def __init__(self, dim: int, y_dim: int) -> None:
        self.n = 0
        self.slots = np.zeros(64, np.int64)
        self.z = np.zeros((64, dim))
        self.y = np.zeros((64, y_dim))
        self.birth = np.zeros(64, np.int64)

    def append(self, slots: np.ndarray, z: np.ndarray, y_of, birth: np.ndarray) -> None:
        m = len(slots)
        if self.n + m > len(self.slots):
            cap = max(2 * len(self.slots), self.n + m)
            for name in self._FIELDS:
                old = getattr(self, name)
                new = np.zeros((cap, *old.shape[1:]), old.dtype)
                new[: self.n] = old[: self.n]
                setattr(self, name, new)
        self.slots[self.n : self.n + m] = slots
        self.z[self.n : self.n + m] = z
        self.y[self.n : self.n + m] = y_of(z)
        self.birth[self.n : self.n + m] = birth
        self.n += m

    def remove(self, slot: int) -> None:
        i = int(np.flatnonzero(self.slots[: self.n] == slot)[0])
        for name in self._FIELDS:
            a = getattr(self, name)
            a[i : self.n - 1] = a[i + 1 : self.n]  # keep the order
        self.n -= 1

    def keep_born_from(self, cut: int) -> None:
        """Keep only the instances born at or after ``cut`` (a suffix: no gather)."""
        i = int(np.searchsorted(self.birth[: self.n], cut))
        for name in self._FIELDS:
            a = getattr(self, name)
            a[: self.n - i] = a[i : self.n]
        self.n -= i


class _Rebuild:
    """A snapshot being indexed, advanced a fixed budget of work units per change, in three
    phases: copy the snapshot rows from memory (ROW_UNITS per row), build the tree(s)
    (kdtree.TreeBuild units), then fill the new trees' slot ids and slot -> point maps
    (ROW_UNITS per row). Removals of snapshot instances meanwhile are noted and applied at
    the swap."""

    def __init__(self, index: NeighbourIndex, ids, spread: int, cut=None) -> None:
        self.index, self.ids = index, ids
        # instances born before ``cut`` were alive at the snapshot: exactly the rows of ids
        self.cut = int(cut) if cut is not None else index.memory.next_birth
        self.removed: list[int] = []  # snapshot slots removed since
        n, d = len(ids), index.memory.dim
        self.points = np.empty((n, d))
        proj = index.projection if index.state_dims is None else None
        self.proj = proj
        self.points_y = np.empty((n, proj.shape[1])) if proj is not None else None
        self.filled = 0  # snapshot rows copied so far
        self.builds: tuple[TreeBuild, ...] = ()
        self.trees: tuple[KDTree, KDTree | None] | None = None
        n_trees = 1 if proj is None else 2
        # arrays of the new tree(s) filled step by step in the copy phase, so that no step
        # touches a large fresh allocation at once (~1 us per 4 KiB page on first touch):
        # the point permutations (0..n-1), the slot -> point maps (-1 = none)
        self.perms = [np.empty(n, np.int64) for _ in range(n_trees)]
        cap = index.memory.capacity
        self.pos: list[np.ndarray] = [np.empty(cap, np.int64) for _ in range(n_trees)]
        self.pos_filled = 0  # leading entries of the maps set to -1
        self.final = 0  # rows whose slot and map entries are filled
        rows = ROW_UNITS * n  # the copy phase; as much again for the finalise phase
        total = rows + TreeBuild.total_work(n, index.leafsize) * n_trees + rows
        self.budget = -(-total // spread) if spread > 1 else np.inf  # done within spread

    @classmethod
    def start(cls, index: NeighbourIndex, spread: int) -> _Rebuild:
        return cls(index, index.snapshot(), spread)

    @property
    def work(self) -> np.ndarray:
        """Build work done so far, per tree (empty while rows are being copied)."""
        return np.array([b.work for b in self.builds], np.int64)

    @property
    def nbytes(self) -> int:
        n = self.points.nbytes + (self.points_y.nbytes if self.points_y is not None else 0)
        n += sum(p.nbytes for p in self.pos)
        return n + sum(b.nbytes - b.points.nbytes for b in self.builds)

    def _copy(self, rows: float) -> None:
        """Copy the next snapshot rows (z, and y if a second tree is needed)."""
        a = self.filled
        e = len(self.ids) if not np.isfinite(rows) else min(len(self.ids), a + int(rows))
        self.points[a:e] = self.index.memory.z[self.ids[a:e]]
        if self.points_y is not None:
            self.points_y[a:e] = self.points[a:e] @ self.proj
        self._prefill(a, e)
        self.filled = e
        if e == len(self.ids) and not self.builds:
            leaf = self.index.leafsize
            # a diagonal Sigma: the z tree also answers the candidate (state-only) queries, so
            # it splits along the state axes only
            self.builds = (TreeBuild(self.points, leaf, self.index.state_dims, self.perms[0]),)
            if self.points_y is not None:
                self.builds += (TreeBuild(self.points_y, leaf, None, self.perms[1]),)

    def _prefill(self, a: int, e: int) -> None:
        """perms[a:e] = a..e-1 and the maps' matching share of -1s (all of them at the end)."""
        n, cap = len(self.ids), len(self.pos[0])
        for perm in self.perms:
            perm[a:e] = np.arange(a, e)
        upto = cap if e == n else (cap * e) // n
        for pos in self.pos:
            pos[self.pos_filled : upto] = -1
        self.pos_filled = max(self.pos_filled, upto)

    def fill_from(self, points: np.ndarray) -> None:
        """The snapshot rows given (a checkpoint), instead of copying them from memory."""
        self.points[: len(points)] = points
        if self.points_y is not None:
            self.points_y[: len(points)] = points @ self.proj
        self._prefill(0, len(points))
        self.filled = len(points)
        self._copy(0)

    def _make_trees(self) -> None:
        # slots: every entry is written by _finalise before the swap
        trees = [b.finish(np.empty(len(self.ids), np.int64)) for b in self.builds]
        self.trees = (trees[0], trees[1] if len(trees) > 1 else None)

    def _finalise(self, rows: float) -> None:
        a = self.final
        e = len(self.ids) if not np.isfinite(rows) else min(len(self.ids), a + int(rows))
        for t, pos in zip(self.trees, self.pos, strict=False):
            slots = self.ids[t.perm[a:e]]
            t.slots[a:e] = slots
            pos[slots] = np.arange(a, e)
        self.final = e

    def advance(self, units: float | None = None) -> bool:
        """One change's budget of work (or ``units``), in the current phase; True when the
        new tree(s) can be swapped in."""
        units = self.budget if units is None else units
        if self.filled < len(self.ids) or not self.builds:
            self._copy(min(max(units / ROW_UNITS, 1), len(self.ids) - self.filled))
            return False
        if self.trees is None:
            if all([b.run(units) for b in self.builds]):
                self._make_trees()
            return False
        self._finalise(max(units / ROW_UNITS, 1))
        return self.final == len(self.ids)

    def state_dict(self) -> dict:
        pts = self.points[: self.filled]
        if self.builds:  # rows permuted by the build so far: back to snapshot order
            pts = np.empty_like(self.points)
            pts[self.builds[0].perm] = self.points
        return {
            "build_ids": self.ids,
            "build_points": pts,
            "build_work": self.work,
            "build_cut": self.cut,
            "build_removed": np.array(self.removed, np.int64),
            "build_final": self.final if self.trees is not None else -1,
        }

    @classmethod
    def from_state(cls, index: NeighbourIndex, s: dict, spread: int) -> _Rebuild:
        ids = np.array(s["build_ids"], np.int64)  # (files before 2026-12-13 also hold births)
        b = cls(index, ids, spread, cut=int(s["build_cut"]))
        b.removed = [int(v) for v in s["build_removed"]]
        pts = np.array(s["build_points"], float).reshape(-1, index.memory.dim)
        b.points[: len(pts)] = pts
        if b.points_y is not None:
            b.points_y[: len(pts)] = pts @ b.proj
        b._prefill(0, len(pts))
        b.filled = len(pts)
        if b.filled == len(b.ids):
            b._copy(0)  # make the builds
            for t, w in zip(b.builds, np.asarray(s["build_work"]).tolist(), strict=True):
                t.run(w)
            if int(s["build_final"]) >= 0:
                b._make_trees()
                b._finalise(int(s["build_final"]))
        return b


@njit
def _alive_slots(alive, high, out):
    """out[:n] = the alive slots below ``high`` (ascending); returns n (InstanceMemory.alive_ids
    without a fresh array)."""
    n = 0
    for s in range(high):  # branch-free: write always, keep if alive
        out[n] = s
        n += alive[s]
    return n


def make_index(memory: InstanceMemory, kind: str, rebuild_every: int, leafsize: int):
    if kind == "brute":
        return BruteIndex(memory)
    return NeighbourIndex(memory, rebuild_every, leafsize)
