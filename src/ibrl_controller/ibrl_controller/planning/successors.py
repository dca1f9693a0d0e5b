"""Likely predecessors: which stored instances x_i = (s_i, a_i) lead, under the model, to a
state near s? (backward search and the value-change term of prioritized sweeping).

Every instance's predicted successor s'_i = model mean is indexed in a kd-tree, in the state
part of the learner's kernel coordinates z = L . scale([s, a_c]) (a fixed action a_c, so that
distances are the state part of the kernel distance D). The transition weight of instance i
towards a state s is exp(-|z(s'_i) - z(s)|^2) (an upper bound of the kernel weight s'_i gives
an instance at s: the action part of D is left out).

The index is refreshed lazily, at most every ``refresh_every`` observations, when the
instances, the metric or the model have changed; instances stored since a shard's last rebuild
are not found until its next one. Any model change moves every predicted successor, so a
refresh re-predicts everything: to keep each planning slice within its time budget the index is
split into shards of ``shard_size`` consecutive memory slots, each its own small kd-tree, and a
refresh rebuilds the shards one at a time, in two pieces each (`refresh_step`: the model's
predictions, then the kd-tree; budgeted pieces of a slice); `refresh` does all at once, as the
update-count mode does. A query asks every shard and keeps the k nearest, so
the answer is the same as one tree's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ibrl_controller.learner.planning_api import PlanningQ


@dataclass
class _Shard:
    """The predicted successors of the alive instances in slots [lo, lo + shard_size)."""

    slots: np.ndarray  # (n,) memory slots indexed
    x: np.ndarray  # (n, dim) the instances' x when indexed (stale-entry check)
    tree: cKDTree | None


class SuccessorIndex:
    def __init__(
        self, q: PlanningQ, model, refresh_every: int = 20, shard_size: int = 4096
    ) -> None:
        self.q, self.model = q, model
        self.refresh_every = max(1, int(refresh_every))
        self.shard_size = max(1, int(shard_size))
        self.shards: list[_Shard] = []
        self._todo: list[int] = []  # shards still to rebuild in the refresh under way
        self._staged: tuple | None = None  # (shard, slots, x, z) predicted, tree not built
        self._built_at = (-1, -1, -1)  # (structure_version, model.version, observation)
        self._observations = 0
        self.rebuilds = 0  # completed refreshes
        self.shard_rebuilds = 0

    def state_z(self, S: np.ndarray) -> np.ndarray:
        q = self.q
        centre = 0.5 * (q.action_low + q.action_high)
        X = np.hstack([S, np.broadcast_to(centre, (len(S), q.action_dim))])
        return q.to_z(X)

    def tick(self) -> None:
        self._observations += 1

    @property
    def empty(self) -> bool:
        return not any(sh.tree is not None for sh in self.shards)

    @property
    def pending(self) -> bool:
        """A refresh is under way (shards left to rebuild)."""
        return bool(self._todo) or self._staged is not None

    def due(self) -> bool:
        sv, mv, n = self._built_at
        changed = sv != self.q.structure_version or mv != self.model.version
        return changed and (self.empty or self._observations - n >= self.refresh_every)

    def begin_refresh(self, force: bool = False) -> bool:
        """Queue every shard for rebuilding if a refresh is due (or forced) and none is under
        way; True if one was started."""
        if self.pending or not (force or self.due()):
            return False
        n_shards = -(-int(self.q.memory.high) // self.shard_size)
        del self.shards[n_shards:]  # slots beyond the memory's high-water mark
        self._todo = list(range(n_shards))[::-1]  # popped from the end: shard 0 first
        self._built_at = (self.q.structure_version, self.model.version, self._observations)
        if not self._todo:  # an empty memory: nothing to index
            self.rebuilds += 1
        return True

    @property
    def next_stage(self) -> str:
        """The kind of the next piece: 'index_predict' (the model's prediction of one shard's
        successors) or 'index_tree' (its kd-tree), two pieces of similar cost."""
        return "index_tree" if self._staged is not None else "index_predict"

    def refresh_step(self) -> bool:
        """One piece of the refresh under way: predict the next queued shard's successors,
        or build the kd-tree of the shard predicted last; False if nothing was queued."""
        if self._staged is not None:
            k, ids, x, z = self._staged
            self._staged = None
            tree = cKDTree(z) if len(ids) else None
            while len(self.shards) <= k:
                self.shards.append(_Shard(np.zeros(0, np.int64), np.zeros((0, self.q.dim)), None))
            self.shards[k] = _Shard(ids, x, tree)
            self.shard_rebuilds += 1
            if not self._todo:
                self.rebuilds += 1
            return True
        if not self._todo:
            return False
        k = self._todo.pop()
        lo, mem = k * self.shard_size, self.q.memory
        hi = min(lo + self.shard_size, int(mem.high))
        ids = lo + np.flatnonzero(mem.alive[lo:hi])
        x = mem.x[ids].copy()
        z = np.zeros((0, self.q.dim))
        if len(ids):
            ds = self.q.state_dim
            S2, _, _ = self.model.predict(x[:, :ds], x[:, ds:])
            ok = np.all(np.isfinite(S2), axis=1)
            ids, x, z = ids[ok], x[ok], self.state_z(S2[ok])
        self._staged = (k, ids, x, z)
        return True

    def refresh(self, force: bool = False) -> None:
        """The whole refresh at once: one under way is finished, then a due (or forced) one
        is done (update-count mode, tests)."""
        while self.refresh_step():
            pass
        self.begin_refresh(force)
        while self.refresh_step():
            pass

    def predecessors(self, S: np.ndarray, k: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """For rows of S: slots of the (at most k) instances whose predicted successor lies
        within `radius` kernel units, nearest first, and their transition weights exp(-d^2);
        (m, k), slot -1 and weight 0 where none. Stale entries (instance removed or replaced
        since its shard was built) are masked."""
        m = len(S)
        out_s, out_w = np.full((m, k), -1, np.int64), np.zeros((m, k))
        shards = [sh for sh in self.shards if sh.tree is not None]
        if not shards or m == 0:
            return out_s, out_w
        z = self.state_z(S)
        D, SL, FR = [], [], []
        mem = self.q.memory
        for sh in shards:
            k_eff = min(k, len(sh.slots))
            d, j = sh.tree.query(z, k=k_eff, distance_upper_bound=radius)
            d, j = d.reshape(m, k_eff), j.reshape(m, k_eff)
            hit = j < len(sh.slots)
            jj = np.where(hit, j, 0)
            slots = sh.slots[jj]
            fresh = mem.alive[slots] & np.all(mem.x[slots] == sh.x[jj], axis=-1)
            D.append(np.where(hit, d, np.inf))
            SL.append(slots)
            FR.append(hit & fresh)
        D, SL, FR = np.hstack(D), np.hstack(SL), np.hstack(FR)
        k_all = min(k, D.shape[1])
        order = np.argsort(D, axis=1, kind="stable")[:, :k_all]  # the k nearest over shards
        d = np.take_along_axis(D, order, 1)
        ok = np.take_along_axis(FR, order, 1) & np.isfinite(d)
        out_s[:, :k_all] = np.where(ok, np.take_along_axis(SL, order, 1), -1)
        out_w[:, :k_all] = np.where(ok, np.exp(-(np.where(ok, d, 0.0) ** 2)), 0.0)
        return out_s, out_w
