"""Likely predecessors: which stored instances x_i = (s_i, a_i) lead, under the model, to a
state near s? (backward search and the value-change term of prioritized sweeping).

Every instance's predicted successor s'_i = model mean is indexed in a kd-tree, in the state
part of the learner's kernel coordinates z = L . scale([s, a_c]) (a fixed action a_c, so that
distances are the state part of the kernel distance D). The transition weight of instance i
towards a state s is exp(-|z(s'_i) - z(s)|^2) (an upper bound of the kernel weight s'_i gives
an instance at s: the action part of D is left out). The index is rebuilt lazily, at most every
``refresh_every`` observations, when the instances, the metric or the model have changed;
instances stored since the last rebuild are not found until the next one.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


class SuccessorIndex:
    def __init__(self, q, model, refresh_every: int = 20) -> None:
        self.q, self.model = q, model
        self.refresh_every = max(1, int(refresh_every))
        self.tree: cKDTree | None = None
        self.slots = np.zeros(0, np.int64)
        self.x = np.zeros((0, q.dim))
        self._built_at = (-1, -1, -1)  # (structure_version, model.version, observation)
        self._observations = 0
        self.rebuilds = 0

    def state_z(self, S: np.ndarray) -> np.ndarray:
        q = self.q
        centre = 0.5 * (q.action_low + q.action_high)
        X = np.hstack([S, np.broadcast_to(centre, (len(S), q.action_dim))])
        return q.to_z(X)

    def tick(self) -> None:
        self._observations += 1

    def refresh(self, force: bool = False) -> None:
        q, m = self.q, self.model
        sv, mv, n = self._built_at
        changed = sv != q.structure_version or mv != m.version
        due = self.tree is None or self._observations - n >= self.refresh_every
        if not (force or (changed and due)):
            return
        ids = q.memory.alive_ids()
        self.slots = ids
        self.x = q.memory.x[ids].copy()
        if len(ids):
            ds = q.state_dim
            S2, _, _ = m.predict(self.x[:, :ds], self.x[:, ds:])
            ok = np.all(np.isfinite(S2), axis=1)
            self.slots, self.x, S2 = ids[ok], self.x[ok], S2[ok]
            self.tree = cKDTree(self.state_z(S2)) if len(self.slots) else None
        else:
            self.tree = None
        self._built_at = (q.structure_version, m.version, self._observations)
        self.rebuilds += 1

    def predecessors(self, S: np.ndarray, k: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """For rows of S: slots of the (at most k) instances whose predicted successor lies
        within `radius` kernel units, and their transition weights exp(-d^2); (m, k), slot -1
        and weight 0 where none. Stale entries (instance removed or replaced) are masked."""
        m = len(S)
        if self.tree is None or m == 0:
            return np.full((m, k), -1, np.int64), np.zeros((m, k))
        k_eff = min(k, len(self.slots))
        d, j = self.tree.query(self.state_z(S), k=k_eff, distance_upper_bound=radius)
        d, j = d.reshape(m, k_eff), j.reshape(m, k_eff)
        hit = j < len(self.slots)
        jj = np.where(hit, j, 0)
        slots = self.slots[jj]
        mem = self.q.memory
        fresh = mem.alive[slots] & np.all(mem.x[slots] == self.x[jj], axis=-1)
        ok = hit & fresh
        w = np.where(ok, np.exp(-(np.where(ok, d, 0.0) ** 2)), 0.0)
        out_s = np.full((m, k), -1, np.int64)
        out_w = np.zeros((m, k))
        out_s[:, :k_eff] = np.where(ok, slots, -1)
        out_w[:, :k_eff] = w
        return out_s, out_w
