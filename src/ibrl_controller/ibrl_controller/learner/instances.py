"""The instance memory (Section 1.1): stored state-action vectors x_i with values Q_i.

Preallocated numpy arrays indexed by *slot*; the capacity grows by doubling up to
``max_capacity``. Removed instances free their slot (reused later). ``z`` caches the whitened
coordinates L . scale(x) that the kd-tree indexes. ``q`` holds one row per value table (two for
the double estimator, on the same instances). The score/dirty arrays are the averaging
bookkeeping of Section 1.3 (see size_bound.py).
"""

from __future__ import annotations

import numpy as np

_FIELDS_2D = ("x", "z")
_RECENT = 1024  # births remembered by slot (InstanceMemory.born_since)
_FIELDS_1D = {
    "visits": np.float64,  # accumulated credit n_i = sum of w_i / sum_j w_j
    "birth": np.int64,  # insertion stamp (FIFO)
    "last_used": np.int64,  # last step it was a neighbour in an update (LRU)
    "alive": np.bool_,
    "score": np.float64,  # averaging score (Section 1.3)
    "score_version": np.int64,
    "dirty": np.bool_,  # score needs recomputing
}


class InstanceMemory:
    def __init__(self, dim: int, n_tables: int, capacity: int, max_capacity: int) -> None:
        self.dim, self.n_tables = dim, n_tables
        self.max_capacity = int(max_capacity)
        cap = max(1, min(int(capacity), self.max_capacity))
        self.x = np.zeros((cap, dim))
        self.z = np.zeros((cap, dim))
        self.q = np.zeros((n_tables, cap))
        for name, dt in _FIELDS_1D.items():
            setattr(self, name, np.zeros(cap, dtype=dt))
        self.high = 0  # slots [0, high) have been used at least once
        self.free: list[int] = []
        self.count = 0
        self.next_birth = 0
        # slot of each of the last _RECENT births (birth % _RECENT): "what was added since
        # birth b" without a scan (the agent's cached neighbour sets, argsup.py refresh)
        self.recent = np.full(_RECENT, -1, np.int64)
        self.recent_from = 0  # births before this are not in the ring (e.g. after a load)

    @property
    def capacity(self) -> int:
        return len(self.alive)

    def alive_ids(self) -> np.ndarray:
        return np.flatnonzero(self.alive[: self.high])

    def values(self, ids: np.ndarray, table: int | str | None = None) -> np.ndarray:
        """Values of slots ``ids`` (< 0 reads slot 0): one table (int), 'min' over the tables,
        or None = their mean."""
        q, ids = self.q, np.maximum(ids, 0)
        if isinstance(table, int | np.integer):
            return q[table, ids]
        if self.n_tables == 1:
            return q[0, ids]
        if table is None:
            return 0.5 * (q[0, ids] + q[1, ids])
        return np.minimum(q[0, ids], q[1, ids])  # "min"

    def reserve(self, n: int) -> None:
        """Make room for n more instances (doubling), before any state is touched."""
        need = self.high + max(0, n - len(self.free))
        if need <= self.capacity:
            return
        if need > self.max_capacity:
            raise MemoryError(f"instance memory full ({self.max_capacity} slots)")
        new_cap = self.capacity
        while new_cap < need:
            new_cap = min(2 * new_cap, self.max_capacity)
        self._resize(new_cap)

    def _resize(self, cap: int) -> None:
        def grown(a: np.ndarray, axis: int) -> np.ndarray:
            shape = list(a.shape)
            shape[axis] = cap
            b = np.zeros(shape, dtype=a.dtype)
            sl = [slice(None)] * a.ndim
            sl[axis] = slice(0, a.shape[axis])
            b[tuple(sl)] = a
            return b

        for name in _FIELDS_2D:
            setattr(self, name, grown(getattr(self, name), 0))
        self.q = grown(self.q, 1)
        for name in _FIELDS_1D:
            setattr(self, name, grown(getattr(self, name), 0))

    def add(
        self, x: np.ndarray, z: np.ndarray, q: np.ndarray, visits: np.ndarray, stamp: int
    ) -> np.ndarray:
        """Store m instances (rows of x, z; q is (n_tables, m)); returns their slots."""
        m = len(x)
        if m == 1:
            return self._add_one(x[0], z[0], q[:, 0], visits[0], stamp)
        self.reserve(m)
        n_free = min(m, len(self.free))
        slots = [self.free.pop() for _ in range(n_free)]
        slots = np.array(slots + list(range(self.high, self.high + m - n_free)), dtype=np.int64)
        self.high += m - n_free
        self.x[slots], self.z[slots] = x, z
        self.q[:, slots] = q
        self.visits[slots] = visits
        births = np.arange(self.next_birth, self.next_birth + m)
        self.birth[slots] = births
        self.recent[births % _RECENT] = slots
        self.next_birth += m
        self.last_used[slots] = stamp
        self.alive[slots] = True
        self.score[slots], self.dirty[slots] = np.inf, True
        self.score_version[slots] += 1
        self.count += m
        return slots

    def _add_one(self, x, z, q, visits, stamp: int) -> np.ndarray:
        """add for one instance, with scalar indexing (the per-step case)."""
        self.reserve(1)
        if self.free:
            s = self.free.pop()
        else:
            s = self.high
            self.high += 1
        self.x[s], self.z[s] = x, z
        self.q[:, s] = q
        self.visits[s] = visits
        birth = self.next_birth
        self.birth[s] = birth
        self.recent[birth % _RECENT] = s
        self.next_birth += 1
        self.last_used[s] = stamp
        self.alive[s] = True
        self.score[s], self.dirty[s] = np.inf, True
        self.score_version[s] += 1
        self.count += 1
        return np.array([s], np.int64)

    def born_since(self, cut: int) -> np.ndarray | None:
        """Alive slots whose instance was born at or after birth stamp ``cut`` (None if the
        ring no longer covers ``cut``)."""
        if cut < self.recent_from or self.next_birth - cut > _RECENT:
            return None
        births = np.arange(cut, self.next_birth)
        slots = self.recent[births % _RECENT]
        return slots[self.alive[slots] & (self.birth[slots] == births)]

    def remove(self, slots: np.ndarray) -> None:
        slots = np.asarray(slots, dtype=np.int64)
        if len(slots) <= 2:  # the merge's pair: scalar indexing, no sort
            ids = slots.tolist()
            if len(set(ids)) != len(ids) or not all(self.alive[s] for s in ids):
                raise ValueError("remove: slot is not an alive instance (or repeated)")
            for s in ids:
                self.alive[s] = self.dirty[s] = False
                self.score_version[s] += 1
            self.free.extend(ids)
            self.count -= len(ids)
            return
        if len(np.unique(slots)) != len(slots) or not np.all(self.alive[slots]):
            raise ValueError("remove: slot is not an alive instance (or repeated)")
        self.alive[slots] = False
        self.dirty[slots] = False
        self.score_version[slots] += 1
        self.free.extend(slots.tolist())
        self.count -= len(slots)

    def nbytes_per_instance(self) -> float:
        total = self.x.nbytes + self.z.nbytes + self.q.nbytes
        total += sum(getattr(self, n).nbytes for n in _FIELDS_1D)
        return total / self.capacity

    # ---------------------------------------------------------------- checkpoint
    def state_dict(self) -> dict:
        h = self.high
        s = {"x": self.x[:h], "z": self.z[:h], "q": self.q[:, :h]}
        s.update({n: getattr(self, n)[:h] for n in _FIELDS_1D})
        s.update(
            capacity=self.capacity,
            high=h,
            free=np.array(self.free, np.int64),
            count=self.count,
            next_birth=self.next_birth,
        )
        return s

    def load_state_dict(self, s: dict) -> None:
        cap, h = int(s["capacity"]), int(s["high"])
        if not (0 <= h <= cap <= self.max_capacity):
            raise ValueError(f"memory size {h}/{cap} exceeds max capacity {self.max_capacity}")
        self.__init__(self.dim, self.n_tables, cap, self.max_capacity)
        for name in _FIELDS_2D:
            getattr(self, name)[:h] = s[name]
        self.q[:, :h] = s["q"]
        for name in _FIELDS_1D:
            getattr(self, name)[:h] = s[name]
        self.high, self.free = h, [int(v) for v in s["free"]]
        self.count, self.next_birth = int(s["count"]), int(s["next_birth"])
        self.recent_from = self.next_birth
        if self.count != int(self.alive.sum()):
            raise ValueError("instance count does not match the alive flags")
