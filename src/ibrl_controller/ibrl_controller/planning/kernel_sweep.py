"""Batched prioritized sweeping: value propagation for every stored instance at once, through
a cached kernel matrix to its predicted successor (Section 2; Ormoneit & Sen's kernel-based RL
for the matrix, Moore & Atkeson / Andre et al. for the priorities).

Every stored instance x_i = (s_i, a_i) is a row. The DBN gives its successor s'_i, reward r_i
and terminal flag (re-predicted in one batch every ``refresh_every`` observations). For value
table t the row keeps the greedy action a*_{t,i} = argsup_a Q_t(s'_i, a) (the beam search) and
the neighbour set of (s'_i, a*_{t,i}) with its kernel weights w_ij, so that

    V_{t,i} = (w0 Q0 + sum_j w_ij Q_{u,j}) / (w0 + sum_j w_ij)      u: the evaluating table
    target_{t,i} = clip(r_i + gamma V_{t,i}, value bounds)           (r_i alone if terminal)
    delta_{t,i} = target_{t,i} - Q_{t,i}

is a sparse row-times-vector product. A backup of row i moves its stored value,
Q_{t,i} += alpha delta_{t,i}: kernel regression is an averager (Gordon 1995), so these backups
contract to one fixed point. One batch computes every row's delta (the priorities, exact for
the cached matrix), backs up the ``batch_size`` rows of largest |delta| (priorities decide what
is backed up first; ``selection: uniform`` draws them at random instead, which is Dyna on the
same backups), and alternates the tables. A batch is batch_size rows, or 1 % of them in a
larger memory (the pass over every row then costs as much as the backups it chooses). The
double estimator is van Hasselt's pairing:
table t selects a*_t, the other table evaluates it ("clipped": the min of the tables evaluates).

Where a row's outcome comes from (``outcomes``): ``model`` (the paper: the DBN predicts
s'_i, r_i and the terminal flag), ``observed_reward`` (the DBN predicts s'_i; r_i and the
terminal flag are the ones observed on the real transition that stored the instance) or
``observed`` (s'_i too: Ormoneit & Sen's sample transitions). An instance without a recorded
real transition (one made by instance averaging, or stored before a checkpoint was loaded)
falls back to the model's prediction.

The expensive part is the argsup. It is cached per row and re-searched by priority
(``refreshes`` rows per slice): rows never searched first, then rows whose cache went stale
(a neighbour was removed, the model moved s'_i by more than ``stale_distance`` kernel units,
the metric was re-indexed), then the rows of largest |delta| weighted by the cache's age. A
cached action is a feasible action, so a stale cache under-estimates max_a Q(s', a): it errs
toward pessimism, never toward the over-estimation planning amplifies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ibrl_controller.learner.planning_api import (
    PlanningLearner,
    njit,
    table_value,
    weighted_mean,
)

from .propagation import target_bounds

# per-slot arrays: (name, one per value table, trailing shape "k" | "ds" | none, dtype, fill)
_SLOT_ARRAYS = (
    ("row_birth", False, None, np.int64, -1),  # the instance the row was predicted for
    ("next_state", False, "ds", np.float64, 0.0),
    ("reward", False, None, np.float64, 0.0),  # NaN: a non-finite prediction, never backed up
    ("term", False, None, bool, False),
    ("nb_ids", True, "k", np.int64, -1),  # the cached neighbours of (s'_i, a*_{t,i})
    ("nb_w", True, "k", np.float64, 0.0),
    ("nb_birth", True, "k", np.int64, 0),
    ("searched", True, None, bool, False),  # a cached argsup exists
    ("stale", True, None, bool, False),
    ("searched_at", True, None, np.int64, 0),  # batch count of the last search
    ("searched_state", True, "ds", np.float64, 0.0),  # s'_i the cache was searched at
    ("last_delta", True, None, np.float64, 0.0),
    ("seen_birth", False, None, np.int64, -1),  # the instance its real outcome was seen for
    ("seen_next", False, "ds", np.float64, 0.0),
    ("seen_reward", False, None, np.float64, 0.0),
    ("seen_term", False, None, bool, False),
)

OUTCOMES = ("model", "observed_reward", "observed")
SELECTIONS = ("priority", "uniform")


@dataclass
class SweepStats:
    """What the batched sweep did (cumulative)."""

    backups: int = 0
    batches: int = 0
    refreshes: int = 0  # argsup re-searches
    rows: int = 0  # rows with a valid successor (last batch)
    unsupported: int = 0  # rows skipped: no instance near the successor (last batch)
    observed: int = 0  # alive rows whose outcome is a recorded real transition
    mean_abs_delta: float = 0.0  # over the rows of the last batch
    max_abs_delta: float = 0.0


@njit
def _deltas_kernel(rows, reward, term, nb_ids, nb_w, nb_birth, qtab, t, code, alive, birth,
                   w0, q0, gamma, lo, hi, require_support, out, stale):  # fmt: skip
    """delta_{t,i} for every row (see the module docstring); NaN where a row is skipped (no
    valid neighbour and require_support, or a NaN reward: a non-finite model prediction);
    stale[r] set where a cached neighbour has died."""
    k = nb_ids.shape[2]
    for r in range(len(rows)):
        i = rows[r]
        target = reward[i]
        if not np.isfinite(target):
            out[r] = np.nan
            continue
        if not term[i]:
            acc, tot, n = 0.0, w0, 0
            for c in range(k):
                j = nb_ids[t, i, c]
                if j < 0:
                    break
                if not alive[j] or birth[j] != nb_birth[t, i, c]:
                    stale[r] = True
                    continue
                w = nb_w[t, i, c]
                acc += w * table_value(qtab, code, j)
                tot += w
                n += 1
            if n == 0 and (require_support or tot <= 0.0):
                out[r] = np.nan
                continue
            target += gamma * weighted_mean(acc, tot, w0, q0)  # the learner's regression
        target = min(max(target, lo), hi)
        out[r] = target - qtab[t, i]
    return out


def deltas_reference(rows, reward, term, nb_ids, nb_w, nb_birth, qtab, t, code, alive, birth,
                     w0, q0, gamma, lo, hi, require_support):  # fmt: skip
    """_deltas_kernel in plain numpy (the reference the tests compare it with)."""
    ids = nb_ids[t, rows]
    valid = ids >= 0
    safe = np.maximum(ids, 0)
    live = valid & alive[safe] & (birth[safe] == nb_birth[t, rows])
    q = qtab[code, safe] if code >= 0 else (qtab.mean(0) if code == -1 else qtab.min(0))[safe]
    w = np.where(live, nb_w[t, rows], 0.0)
    tot = w0 + w.sum(1)
    v = np.where(tot > 0, (np.sum(w * q, 1) + w0 * q0) / np.where(tot > 0, tot, 1.0), q0)
    target = np.where(term[rows], reward[rows], reward[rows] + gamma * v)
    out = np.clip(target, lo, hi) - qtab[t, rows]
    skip = ~term[rows] & (live.sum(1) == 0) & (require_support | (tot <= 0))
    out[skip] = np.nan
    stale = (valid & ~live).any(1) & ~term[rows] & np.isfinite(reward[rows])
    return out, stale


class KernelSweep:
    """The batched sweep over a QFunction `q`, its DBN `model` and the learner (alpha, gamma)."""

    def __init__(self, learner: PlanningLearner, model, batch_size: int = 256, refreshes: int = 8,
                 refresh_every: int = 20, stale_distance: float = 0.25,
                 require_support: bool = True, alpha_scale: float = 1.0,
                 alpha_max: float = 0.5, outcomes: str = "model", selection: str = "priority",
                 rng: np.random.Generator | None = None) -> None:  # fmt: skip
        if outcomes not in OUTCOMES:
            raise ValueError(f"outcomes={outcomes!r}: must be one of {list(OUTCOMES)}")
        if selection not in SELECTIONS:
            raise ValueError(f"selection={selection!r}: must be one of {list(SELECTIONS)}")
        # priority: prioritized sweeping (largest |delta| first); uniform: Dyna (Sutton 1990),
        # rows drawn uniformly at random, so the two strategies differ only in what they choose
        self.selection = selection
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.learner, self.q, self.model = learner, learner.q, model
        self.outcomes = outcomes
        self.batch_size, self.refreshes = max(1, int(batch_size)), max(0, int(refreshes))
        self.refresh_every, self.stale_distance = max(1, int(refresh_every)), stale_distance
        self.require_support = require_support
        self.alpha_scale, self.alpha_max = alpha_scale, alpha_max
        self.stats = SweepStats()
        self._observations = 0
        self._unseen_from = 0  # births before this were matched against a real transition
        self._predicted_at = -1  # observation count of the last batch prediction
        self._epoch = self.q.z_epoch
        self._parity = 0
        self._cap = 0
        self._alloc(max(self.q.memory.capacity, 1))

    # ------------------------------------------------------------------ storage by slot
    def _alloc(self, cap: int) -> None:
        """The per-slot arrays (_SLOT_ARRAYS) for `cap` slots, keeping what the old ones held."""
        T, k, ds = self.q.n_tables, self.q.cfg.k_neighbours, self.q.state_dim
        tail = {None: (), "k": (k,), "ds": (ds,)}
        for name, per_table, trailing, dtype, fill in _SLOT_ARRAYS:
            new = np.full(((T,) if per_table else ()) + (cap,) + tail[trailing], fill, dtype)
            if self._cap:
                old = getattr(self, name)
                keep = (slice(None), slice(0, self._cap)) if per_table else slice(0, self._cap)
                new[keep] = old
            setattr(self, name, new)
        self._cap = cap

    # ------------------------------------------------------------------ model side
    def tick(self) -> None:
        """A real transition updated the model."""
        self._observations += 1

    def record(self, s, a, r: float, s2, terminal: bool) -> None:
        """Keep a real transition's outcome for the instance it stored, if the learner stored
        one at (s, a) since the last call (outcomes other than ``model``)."""
        mem = self.q.memory
        slots = mem.born_since(self._unseen_from)
        self._unseen_from = mem.next_birth
        if self.outcomes == "model" or slots is None or len(slots) == 0:
            return
        if mem.capacity > self._cap:
            self._alloc(mem.capacity)
        x = np.concatenate([s, a])
        slots = slots[np.all(mem.x[slots] == x, axis=1)]
        self.seen_birth[slots] = mem.birth[slots]
        self.seen_next[slots], self.seen_reward[slots], self.seen_term[slots] = s2, r, terminal
        self.row_birth[slots] = -1  # predicted again with the outcome

    def sync(self) -> np.ndarray:
        """Rows for the alive instances: new ones predicted, all re-predicted when due, caches
        marked stale after a re-index or a large successor move. Returns the alive slots."""
        q, mem = self.q, self.q.memory
        if mem.capacity > self._cap:
            self._alloc(mem.capacity)
        ids = mem.alive_ids()
        if q.z_epoch != self._epoch:  # every z changed: every cached neighbour set is stale
            self._epoch = q.z_epoch
            self.stale[:] = True
        due = self._observations - self._predicted_at >= self.refresh_every
        todo = ids if due else ids[self.row_birth[ids] != mem.birth[ids]]
        if len(todo):
            self._predict(todo)
        if due:
            self._predicted_at = self._observations
        if self.outcomes != "model":
            self.stats.observed = int(np.sum(self.seen_birth[ids] == mem.birth[ids]))
        return ids

    def _predict(self, slots: np.ndarray) -> None:
        q, mem, ds = self.q, self.q.memory, self.q.state_dim
        x = mem.x[slots]
        S2, R, T = self.model.predict(x[:, :ds], x[:, ds:])
        if self.outcomes != "model":
            seen = self.seen_birth[slots] == mem.birth[slots]
            R[seen], T[seen] = self.seen_reward[slots[seen]], self.seen_term[slots[seen]]
            if self.outcomes == "observed":
                S2[seen] = self.seen_next[slots[seen]]
        bad = ~np.all(np.isfinite(S2), axis=1) | ~np.isfinite(R)
        S2[bad], R[bad], T[bad] = x[bad, :ds], np.nan, True  # skipped by every batch
        new = self.row_birth[slots] != mem.birth[slots]
        self.row_birth[slots] = mem.birth[slots]
        self.next_state[slots], self.term[slots] = S2, T
        self.reward[slots] = R  # the model keeps it at most the task's reward bound
        self.searched[:, slots[new]] = False
        old = self.searched[:, slots]
        if old.any() and np.isfinite(self.stale_distance):
            moved = np.empty((q.n_tables, len(slots)), bool)
            z_new = q.search.state_part_batch(S2)  # kernel units: the staleness is a distance
            for t in range(q.n_tables):
                z_old = q.search.state_part_batch(self.searched_state[t, slots])
                moved[t] = np.sum((z_new - z_old) ** 2, axis=1) > self.stale_distance**2
            self.stale[:, slots] |= moved & old

    # ------------------------------------------------------------------ the argsup cache
    def refresh(self, slots: np.ndarray, clock=None, deadline: float | None = None) -> int:
        """Re-search the greedy successor action of each row (every table) and cache its
        neighbour set; terminal rows need none. With a deadline: stop when clock() reaches it.
        Returns the rows re-searched."""
        q, mem = self.q, self.q.memory
        search = q.search
        done = 0
        for i in np.asarray(slots, np.int64).tolist():
            if deadline is not None and clock() >= deadline:
                return done
            done += 1
            s2 = self.next_state[i]
            cand = search.candidates(s2)
            for t in range(q.n_tables):
                a = search.argsup(s2, t if q.n_tables > 1 else None, None, cand)
                ids, d2 = search.neighbours_at(cand, a)
                ids, d2 = ids[0], d2[0]
                w = np.where(ids >= 0, np.exp(-np.where(ids >= 0, d2, 0.0)), 0.0)
                self.nb_ids[t, i] = ids
                self.nb_w[t, i] = w
                self.nb_birth[t, i] = np.where(ids >= 0, mem.birth[np.maximum(ids, 0)], 0)
                self.searched[t, i], self.stale[t, i] = True, False
                self.searched_at[t, i] = self.stats.batches
                self.searched_state[t, i] = s2
            self.stats.refreshes += 1
        return done

    def refresh_order(self, ids: np.ndarray, n: int) -> np.ndarray:
        """The n rows whose argsup cache most needs a re-search: never searched, then stale,
        then largest |delta| x (1 + age in batches / 64); terminal rows never."""
        if n <= 0 or len(ids) == 0:
            return ids[:0]
        live = ids[~self.term[ids]]
        if len(live) == 0:
            return live
        never = ~self.searched[:, live].all(0)
        stale = self.stale[:, live].any(0)
        age = self.stats.batches - self.searched_at[:, live].min(0)
        if self.selection == "uniform":  # Dyna: never searched and stale first, then at random
            key = self.rng.random(len(live))
        else:
            key = np.abs(self.last_delta[:, live]).max(0) * (1.0 + age / 64.0) + 1e-12 * age
        key = np.where(stale, 1e6 + key, key)
        key = np.where(never, np.inf, key)
        n = min(n, len(live))
        top = np.argpartition(-key, n - 1)[:n]
        return live[top[np.argsort(-key[top], kind="stable")]]

    # ------------------------------------------------------------------ backups
    def _tables(self) -> tuple[int, int]:
        """(updated table, evaluating table code) for the next batch, alternating."""
        q = self.q
        if q.n_tables == 1:
            return 0, 0
        self._parity ^= 1
        t = self._parity
        return t, (1 - t) if self.learner.cfg.value_estimator == "double" else -2

    def bounds(self) -> tuple[float, float]:
        """The values planned targets are clipped to (propagation.target_bounds)."""
        return target_bounds(self.model, self.learner.cfg.gamma)

    @property
    def alpha(self) -> float:
        return min(self.alpha_max, self.alpha_scale * float(self.learner.alpha))

    def deltas(self, ids: np.ndarray, t: int, code: int) -> tuple[np.ndarray, np.ndarray]:
        mem, cfg = self.q.memory, self.q.cfg
        lo, hi = self.bounds()
        out = np.empty(len(ids))
        stale = np.zeros(len(ids), bool)
        _deltas_kernel(ids, self.reward, self.term, self.nb_ids, self.nb_w, self.nb_birth,
                       mem.q, t, code, mem.alive, mem.birth, cfg.prior_weight, cfg.prior_q,
                       self.learner.cfg.gamma, lo, hi, self.require_support, out,
                       stale)  # fmt: skip
        return out, stale

    def batch(self, ids: np.ndarray, limit: int | None = None) -> int:
        """One batch: every row's delta for the next table, the largest backed up: at most
        `limit`, else max(batch_size, 1 % of the rows) (a pass over every row costs O(rows),
        so larger memories back up more rows per pass). Rows not yet searched (non-terminal)
        are not backed up. Returns the backups done."""
        t, code = self._tables()
        d, stale = self.deltas(ids, t, code)
        ready = self.term[ids] | self.searched[t, ids]
        d = np.where(ready, d, np.nan)
        self.stale[t, ids[stale]] = True
        ok = np.isfinite(d)
        rows, d = ids[ok], d[ok]
        st = self.stats
        st.batches += 1
        st.rows, st.unsupported = len(rows), int(len(ids) - len(rows))
        self.last_delta[t, rows] = d
        if len(rows) == 0:
            return 0
        mag = np.abs(d)
        st.mean_abs_delta, st.max_abs_delta = float(mag.mean()), float(mag.max())
        n = max(self.batch_size, len(rows) // 100)
        n = min(n if limit is None else min(n, limit), len(rows))
        if n >= len(rows):
            top = np.arange(len(rows))
        elif self.selection == "uniform":
            top = self.rng.choice(len(rows), n, replace=False)
        else:
            top = np.argpartition(-mag, n - 1)[:n]
        top = top[mag[top] > 0.0]
        if len(top) == 0:
            return 0
        self.q.apply_value_deltas(rows[top], t, self.alpha * d[top])
        st.backups += len(top)
        return len(top)

    def plan(self, backups: int, clock=None, deadline: float | None = None) -> int:
        """One planning slice. Without a deadline: `refreshes` argsup re-searches, then batches
        until `backups` backups are done. With one (time mode): `refreshes` re-searches and a
        batch in turn until clock() reaches it. Returns the backups done."""
        ids = self.sync()
        if len(ids) == 0:
            return 0
        done = 0
        if deadline is None:
            self.refresh(self.refresh_order(ids, self.refreshes))
            while done < backups and (n := self.batch(ids, backups - done)) > 0:
                done += n
            return done
        batch_cost = 0.0
        while clock() < deadline:
            searched = self.refresh(self.refresh_order(ids, self.refreshes), clock, deadline)
            t0 = clock()
            if t0 + batch_cost >= deadline:  # a batch would overrun the slice
                break
            n = self.batch(ids)
            batch_cost = clock() - t0
            done += n
            if n == 0 and searched == 0:  # nothing left to do in this slice
                break
        return done

    def queue_length(self, min_priority: float) -> int:
        """Rows whose last |delta| is at least min_priority (what a queue would hold)."""
        return int(np.sum(np.abs(self.last_delta[:, : self._cap]).max(0) >= min_priority))
