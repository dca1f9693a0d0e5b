"""A kd-tree (Moore 1991; Section 1.4) compiled with numba, built incrementally.

The tree splits a node at the median of a small strided sample along the sample's widest
dimension (among the first ``split_dims``), down to ``leafsize`` points per leaf. Building is
a resumable state machine whose unit of work is one point scanned by a partition pass or one
node taken off the queue: ``TreeBuild.run(units)`` does exactly that many units, so a rebuild
can be spread over many control steps with a bounded cost per step (neighbours.py), and the
tree after W units is the same however the units were sliced (deterministic; a checkpoint
re-runs W units). Queries are exact: the k nearest live points within a radius (bounded
max-heap, split-plane pruning), or all of them (ball, sorted by distance), merged with a
brute-force scan of the points added since the snapshot ("pending").
"""

from __future__ import annotations

import numpy as np

from ._jit import njit

_SAMPLE = 31  # points sampled per node to choose the split dimension and value


class TreeBuild:
    """An in-progress build over a fixed snapshot of points (rows of ``points``)."""

    def __init__(
        self, points: np.ndarray, leafsize: int, split_dims: int | None = None, perm=None
    ) -> None:
        n = len(points)
        # split only along the first split_dims axes (default all): a tree over z = (state,
        # action) split along the state axes prunes a state-only (candidate) ball query in
        # every node, and a full (state, action) query about as well as a tree split on all
        self.split_dims = points.shape[1] if split_dims is None else int(split_dims)
        # ``points`` (C-contiguous float64, owned by the build) are permuted in place, for
        # sequential scans; perm[p] = the snapshot row now at position p
        self.points = points
        self.leafsize = max(int(leafsize), 1)
        # perm: 0..n-1 (given: filled by the caller beforehand, spreading the page faults)
        self.perm = np.arange(n, dtype=np.int64) if perm is None else perm
        size = 2 * n + 1  # splits leave both sides non-empty: at most 2n - 1 nodes
        # np.empty: the pages are touched only as nodes are made (no O(n) start-up cost)
        self.nodes = np.empty((size, 5), np.int64)  # start, end, dim (-1: leaf), left, depth
        self.nodes[0] = (0, n, -1, -1, 0)
        self.split = np.empty(size, np.float64)
        self.split[0] = 0.0
        self.queue = np.empty(size, np.int64)
        self.queue[0] = 0
        # n_nodes, queue head, queue tail, node being scanned, scan index, store index, work,
        # deepest node
        self.ctr = np.array([1, 0, 1, -1, 0, 0, 0, 0], np.int64)
        self.done = n == 0

    @property
    def nbytes(self) -> int:
        arrays = (self.points, self.perm, self.nodes, self.split, self.queue)
        return sum(a.nbytes for a in arrays)

    @property
    def work(self) -> int:
        return int(self.ctr[6])

    @staticmethod
    def total_work(n: int, leafsize: int) -> int:
        """About how many units a build of n points takes (n per tree level, and a unit per
        node: about 4 n / leafsize of them)."""
        levels = max(int(np.ceil(np.log2(max(n, 1) / max(leafsize, 1)))), 0) + 1
        return n * levels + 4 * n // max(leafsize, 1)

    def run(self, units: float) -> bool:
        """Do up to ``units`` more units of work (np.inf: finish); True when complete."""
        if not self.done:
            target = self.work + units if np.isfinite(units) else np.iinfo(np.int64).max
            self.done = _build_run(
                self.points, self.perm, self.nodes, self.split, self.queue, self.ctr,
                self.leafsize, int(target), self.split_dims,
            )  # fmt: skip
        return self.done

    def finish(self, slots: np.ndarray | None = None) -> KDTree:
        """The finished tree; ``slots``: its slot array (filled by the caller), else -1s."""
        self.run(np.inf)
        m = int(self.ctr[0])
        # views of the used rows, no copy (a copy's fresh pages cost ~100 us at 50k; the
        # buffer's untouched rows were never backed by memory). Column 4 (depth) is unused.
        return KDTree(self.points, self.perm, self.nodes[:m], self.split[:m], int(self.ctr[7]),
                      slots)  # fmt: skip


class KDTree:
    """A finished tree. ``points`` are in tree order; ``perm[p]`` is tree point p's row in the
    snapshot; ``slots[p]`` its instance slot, -1 for a tombstone (skipped by queries). Node c
    has points [start, end) = nodes[c, :2], split dimension nodes[c, 2] (-1: leaf) at value
    split[c], children nodes[c, 3] (below the split) and nodes[c, 3] + 1 (further columns,
    if any, are the build's)."""

    def __init__(self, points, perm, nodes, split, max_depth, slots=None) -> None:
        self.points, self.perm, self.nodes, self.split = points, perm, nodes, split
        self.max_depth = max_depth
        self.n = len(points)
        self.slots = np.full(self.n, -1, np.int64) if slots is None else slots

    @classmethod
    def build(cls, points: np.ndarray, leafsize: int, split_dims: int | None = None) -> KDTree:
        return TreeBuild(np.array(points, np.float64, order="C"), leafsize, split_dims).finish()

    def snapshot_points(self) -> np.ndarray:
        """The points in snapshot order (rows as given to the build)."""
        out = np.empty_like(self.points)
        out[self.perm] = self.points
        return out

    def set_slots(self, ids: np.ndarray, live: np.ndarray) -> None:
        """Slots of the snapshot rows (ids) and which rows are still alive (live)."""
        self.slots = np.where(live[self.perm], ids[self.perm], -1)

    @property
    def live(self) -> np.ndarray:
        return self.slots >= 0

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.points, self.perm, self.nodes, self.split, self.slots))

    def knn(self, q, k, r2, pend_slots, pend_pts, nd=None) -> tuple[np.ndarray, np.ndarray, int]:
        """The k nearest live points within squared radius r2 of q, pending points included:
        (slots (k,) -1 padded, d2 (k,) inf padded, nearest first; number found). nd: measure
        distances over the first nd coordinates only (default all)."""
        nd = len(q) if nd is None else nd
        return _knn(self.points, self.slots, self.nodes, self.split, self.max_depth, q, nd, k,
                    r2, pend_slots, pend_pts)  # fmt: skip

    def ball(self, q, cap, r2, pend_slots, pend_pts, nd=None) -> tuple[np.ndarray, int]:
        """The live points within squared radius r2 of q, pending points included, nearest
        first (as knn orders them): (slots, n). Stops at ``cap`` + 1 points: n == cap + 1
        then means "more than cap" (the caller asks knn for the cap nearest). Cheaper than
        knn with a large k: no heap, one sort of what was found."""
        nd = len(q) if nd is None else nd
        out = np.empty(cap + 1, np.int64)
        n = _ball(self.points, self.slots, self.nodes, self.split, self.max_depth, q, nd, r2,
                  pend_slots, pend_pts, out, np.empty(cap + 1))  # fmt: skip
        return out[: min(n, cap)], n


def _empty() -> KDTree:
    i0 = np.zeros(0, np.int64)
    return KDTree(np.zeros((0, 1)), i0, np.zeros((0, 4), np.int64), np.zeros(0), 0)


EMPTY = _empty()


def knn_many(tree: KDTree | None, zq, k, r2, pend_slots, pend_pts):
    """knn for each row of zq: (ids (m, k), d2 (m, k))."""
    t = EMPTY if tree is None else tree
    zq = np.ascontiguousarray(zq, dtype=np.float64)
    return _knn_many(t.points, t.slots, t.nodes, t.split, t.max_depth, zq, zq.shape[1], k, r2,
                     pend_slots, pend_pts)  # fmt: skip


# ---------------------------------------------------------------- compiled kernels


@njit
def _build_run(pts, perm, nodes, split, queue, ctr, leafsize, target, split_dims):
    """Advance the build until ctr[6] (work) reaches target or the tree is complete; nodes
    split along the widest of the first split_dims axes."""
    d = pts.shape[1]
    vals = np.empty(_SAMPLE)  # the sampled values along the split dimension (scratch)
    while ctr[6] < target:
        node = ctr[3]
        if node < 0:  # take the next node off the queue and choose its split
            if ctr[1] == ctr[2]:
                return True
            node = queue[ctr[1]]
            ctr[1] += 1
            ctr[6] += 1  # a unit per node taken (leaves too: thousands at the end)
            s, e = nodes[node, 0], nodes[node, 1]
            m = e - s
            if m <= leafsize:
                continue
            ns = min(m, _SAMPLE)
            stride = m // ns
            best_dim, best_spread = 0, -1.0
            for j in range(split_dims):
                lo, hi = np.inf, -np.inf
                for t in range(ns):
                    v = pts[s + t * stride, j]
                    lo, hi = min(lo, v), max(hi, v)
                if hi - lo > best_spread:
                    best_dim, best_spread = j, hi - lo
            if not best_spread > 0.0:  # the sample is one point repeated: keep a big leaf
                continue
            low = np.inf
            for t in range(ns):
                vals[t] = pts[s + t * stride, best_dim]
                low = min(low, vals[t])
            v = select(vals, ns, ns // 2)  # the sample's median
            if v == low:  # at least one sampled point must go left (value < split): the
                v = np.inf  # smallest sampled value above the minimum
                for t in range(ns):
                    if low < vals[t] < v:
                        v = vals[t]
            nodes[node, 2], split[node] = best_dim, v
            ctr[3], ctr[4], ctr[5] = node, s, s
        # one partition pass over [start, end): points with x[dim] < split to the front.
        # Branch-free (Lomuto): row i always swaps with row ``store``, which advances only
        # if row i goes left; rows in [store, i) are all right-side, so a swap of two of them
        # changes nothing that matters (~2x faster than a branch taken half the time)
        e = nodes[node, 1]
        j, v = nodes[node, 2], split[node]
        store = ctr[5]
        stop = min(e, ctr[4] + (target - ctr[6]))
        for i in range(ctr[4], stop):
            left = pts[i, j] < v
            for c in range(d):
                t = pts[i, c]
                pts[i, c] = pts[store, c]
                pts[store, c] = t
            p = perm[i]
            perm[i] = perm[store]
            perm[store] = p
            store += left
        ctr[6] += stop - ctr[4]
        ctr[4], ctr[5] = stop, store
        if stop == e:  # node split: queue both children (non-empty by the choice of split)
            c = ctr[0]
            ctr[0] += 2
            nodes[node, 3] = c
            nodes[c, 0], nodes[c, 1] = nodes[node, 0], store
            nodes[c + 1, 0], nodes[c + 1, 1] = store, e
            nodes[c, 2] = nodes[c + 1, 2] = -1  # a leaf until split
            split[c] = split[c + 1] = 0.0
            nodes[c, 3] = nodes[c + 1, 3] = -1
            nodes[c, 4] = nodes[c + 1, 4] = nodes[node, 4] + 1
            ctr[7] = max(ctr[7], nodes[node, 4] + 1)
            queue[ctr[2]], queue[ctr[2] + 1] = c, c + 1
            ctr[2] += 2
            ctr[3] = -1
    return ctr[3] < 0 and ctr[1] == ctr[2]


@njit(inline=True)
def select(a, n, kth):
    """The kth smallest (0-based) of a[:n], by in-place quickselect (reorders a[:n])."""
    lo, hi = 0, n - 1
    while lo < hi:
        pivot = a[(lo + hi) // 2]
        i, j = lo, hi
        while i <= j:
            while a[i] < pivot:
                i += 1
            while a[j] > pivot:
                j -= 1
            if i <= j:
                a[i], a[j] = a[j], a[i]
                i += 1
                j -= 1
        if kth <= j:
            hi = j
        elif kth >= i:
            lo = i
        else:
            return a[kth]
    return a[kth]


@njit(inline=True)
def kth_smallest(a, n, kth, h):
    """The kth smallest (0-based) of a[:n] without reordering a: the root of a heap of the
    n - kth largest values (scanned from the end), or of the kth + 1 smallest (from the
    start), whichever is smaller; h: scratch for it. The same value as select, at ~2/3 of
    its cost on the beam search's short rows (a few dozen values, nearly sorted: the
    candidates come nearest first, so few values enter the heap after it is full)."""
    m = n - kth
    sign = 1.0  # a min-heap of the m largest: its root is the answer
    if m > kth + 1:  # a max-heap (negated) of the kth + 1 smallest instead
        m, sign = kth + 1, -1.0
    start, stop, step = (n - 1, -1, -1) if sign > 0.0 else (0, n, 1)
    t = start
    for i in range(m):
        h[i] = sign * a[t]
        t += step
    for i in range(m // 2 - 1, -1, -1):
        _sift_down(h, m, i)
    while t != stop:
        v = sign * a[t]
        if v > h[0]:
            h[0] = v
            _sift_down(h, m, 0)
        t += step
    return sign * h[0]


@njit(inline=True)
def _sift_down(h, m, i):
    """Restore the min-heap h[:m] below position i."""
    v = h[i]
    while True:
        c = 2 * i + 1
        if c >= m:
            break
        if c + 1 < m and h[c + 1] < h[c]:
            c += 1
        if h[c] >= v:
            break
        h[i] = h[c]
        i = c
    h[i] = v


@njit(inline=True)
def sqdist(a, b):
    """|a - b|^2, summed in coordinate order (every exact distance in the learner)."""
    return sqdist_n(a, b, a.shape[0])


@njit(inline=True)
def sqdist_n(a, b, nd):
    """sqdist over the first nd coordinates (a partial sum of sqdist: never larger)."""
    acc = 0.0
    for j in range(nd):
        t = a[j] - b[j]
        acc += t * t
    return acc


@njit(inline=True)
def heap_push(hd, hs, cnt, k, d, s):
    """Bounded max-heap of the k smallest d (hd[0] the largest kept); returns the count."""
    if cnt < k:
        i = cnt
        cnt += 1
        while i > 0:
            par = (i - 1) // 2
            if hd[par] >= d:
                break
            hd[i], hs[i] = hd[par], hs[par]
            i = par
        hd[i], hs[i] = d, s
        return cnt
    if d >= hd[0]:
        return cnt
    i = 0
    while True:
        c = 2 * i + 1
        if c >= k:
            break
        if c + 1 < k and hd[c + 1] > hd[c]:
            c += 1
        if hd[c] <= d:
            break
        hd[i], hs[i] = hd[c], hs[c]
        i = c
    hd[i], hs[i] = d, s
    return cnt


@njit(inline=True)
def _new_stack(max_depth, d):
    """The depth-first traversal's stack (root on it): nodes, their cells' lower bounds, and
    per entry the cell's per-dimension offsets from q, so lb = the sum of squared offsets is a
    lower bound on any distance inside the cell (Arya & Mount's incremental distance)."""
    stack = np.empty(max_depth + 2, np.int64)
    lbs = np.empty(max_depth + 2)
    offs = np.zeros((max_depth + 2, d))
    stack[0], lbs[0] = 0, 0.0
    return stack, lbs, offs


@njit(inline=True)
def _push_children(nodes, split, q, nd, node, j, lb, stack, lbs, offs, sp):
    """Push inner node's children (split dimension j), the near side on top; returns sp."""
    lo = nodes[node, 3]
    if j >= nd:  # a dimension the distance ignores: both sides, no bound gained
        offs[sp + 1] = offs[sp]
        stack[sp], lbs[sp] = lo + 1, lb
        stack[sp + 1], lbs[sp + 1] = lo, lb
        return sp + 2
    off = q[j] - split[node]
    near, far = (lo, lo + 1) if off < 0.0 else (lo + 1, lo)
    old = offs[sp, j]
    far_lb = lb - old * old + off * off  # the far cell lies beyond the split plane
    offs[sp + 1] = offs[sp]
    stack[sp], lbs[sp] = far, far_lb
    offs[sp, j] = off
    stack[sp + 1], lbs[sp + 1] = near, lb  # offs[sp + 1] = the parent's offsets
    return sp + 2


@njit
def _knn_into(pts, slots, nodes, split, max_depth, q, nd, k, r2, pend_slots, pend_pts, hd, hs):
    """Distances over the first nd coordinates (nd < d: a projection onto leading axes)."""
    cnt = 0
    for t in range(len(pend_slots)):  # the pending scan first: it tightens the bound early
        d = sqdist_n(q, pend_pts[t], nd)
        if d <= r2:
            cnt = heap_push(hd, hs, cnt, k, d, pend_slots[t])
    if len(pts) == 0:
        return cnt
    stack, lbs, offs = _new_stack(max_depth, q.shape[0])
    sp = 1
    while sp > 0:
        sp -= 1
        node, lb = stack[sp], lbs[sp]
        bound = r2 if cnt < k else min(r2, hd[0])
        if lb > bound * (1.0 + 1e-9):  # slack: lb's rounding never prunes a point at bound
            continue
        j = nodes[node, 2]
        if j < 0:  # leaf: exact distances to its live points
            for p in range(nodes[node, 0], nodes[node, 1]):
                if slots[p] >= 0:
                    dd = sqdist_n(q, pts[p], nd)
                    if dd <= r2:
                        cnt = heap_push(hd, hs, cnt, k, dd, slots[p])
            continue
        sp = _push_children(nodes, split, q, nd, node, j, lb, stack, lbs, offs, sp)
    return cnt


@njit
def _ball(pts, slots, nodes, split, max_depth, q, nd, r2, pend_slots, pend_pts, out, d2):
    """KDTree.ball: the same traversal as _knn_into with the bound fixed at r2, then the
    points found sorted by distance (stable: knn's order, ties aside)."""
    n = _ball_scan(pts, slots, nodes, split, max_depth, q, nd, r2, pend_slots, pend_pts, out, d2)
    if n < len(out):
        _sort_by_distance(out, d2, n, r2)
    return n


@njit(inline=True)
def _sort_by_distance(ids, d2, n, r2):
    """ids[:n] (and d2[:n]) in ascending d2, all in [0, r2]: a bucket sort (n buckets, then
    insertion sort within each; ~5x faster than argsort for a few hundred), stable."""
    if n < 2:
        return
    if not np.isfinite(r2) or r2 <= 0.0:
        order = np.argsort(d2[:n], kind="mergesort")
        ids[:n], d2[:n] = ids[:n][order], d2[:n][order]
        return
    start = np.zeros(n + 1, np.int64)
    scale = n / r2
    for i in range(n):
        start[min(int(d2[i] * scale), n - 1) + 1] += 1
    for b in range(n):
        start[b + 1] += start[b]
    fill = start[:n].copy()
    ids2 = np.empty(n, np.int64)
    d22 = np.empty(n)
    for i in range(n):  # scatter by bucket, in scan order
        b = min(int(d2[i] * scale), n - 1)
        ids2[fill[b]], d22[fill[b]] = ids[i], d2[i]
        fill[b] += 1
    for i in range(1, n):  # insertion sort: buckets are short and already in bucket order
        v, s = d22[i], ids2[i]
        j = i - 1
        while j >= 0 and d22[j] > v:
            d22[j + 1], ids2[j + 1] = d22[j], ids2[j]
            j -= 1
        d22[j + 1], ids2[j + 1] = v, s
    ids[:n], d2[:n] = ids2, d22


@njit(inline=True)
def _ball_scan(pts, slots, nodes, split, max_depth, q, nd, r2, pend_slots, pend_pts, out, d2):
    cap = len(out)
    n = 0
    for t in range(len(pend_slots)):  # branch-free: write always (n < cap), keep if within
        d = sqdist_n(q, pend_pts[t], nd)
        out[n], d2[n] = pend_slots[t], d
        n += d <= r2
        if n == cap:
            return n
    if len(pts) == 0:
        return n
    stack, lbs, offs = _new_stack(max_depth, q.shape[0])
    sp = 1
    while sp > 0:
        sp -= 1
        node, lb = stack[sp], lbs[sp]
        if lb > r2 * (1.0 + 1e-9):  # slack, as in _knn_into
            continue
        j = nodes[node, 2]
        if j < 0:
            for p in range(nodes[node, 0], nodes[node, 1]):  # branch-free, as above
                d = sqdist_n(q, pts[p], nd)
                out[n], d2[n] = slots[p], d
                n += (d <= r2) & (slots[p] >= 0)  # tombstones (slot -1) never kept
                if n == cap:
                    return n
            continue
        sp = _push_children(nodes, split, q, nd, node, j, lb, stack, lbs, offs, sp)
    return n


@njit
def sorted_out(hd, hs, cnt, k, ids_out, d2_out):
    order = np.argsort(hd[:cnt], kind="mergesort")
    for t in range(k):
        if t < cnt:
            ids_out[t], d2_out[t] = hs[order[t]], hd[order[t]]
        else:
            ids_out[t], d2_out[t] = -1, np.inf


@njit
def _knn(pts, slots, nodes, split, max_depth, q, nd, k, r2, pend_slots, pend_pts):
    hd = np.empty(k)
    hs = np.empty(k, np.int64)
    cnt = _knn_into(pts, slots, nodes, split, max_depth, q, nd, k, r2, pend_slots, pend_pts, hd, hs)
    ids = np.empty(k, np.int64)
    d2 = np.empty(k)
    sorted_out(hd, hs, cnt, k, ids, d2)
    return ids, d2, cnt


@njit
def _knn_many(pts, slots, nodes, split, max_depth, zq, nd, k, r2, pend_slots, pend_pts):
    m = zq.shape[0]
    ids = np.empty((m, k), np.int64)
    d2 = np.empty((m, k))
    hd = np.empty(k)
    hs = np.empty(k, np.int64)
    for r in range(m):
        cnt = _knn_into(
            pts, slots, nodes, split, max_depth, zq[r], nd, k, r2, pend_slots, pend_pts, hd, hs
        )
        sorted_out(hd, hs, cnt, k, ids[r], d2[r])
    return ids, d2
