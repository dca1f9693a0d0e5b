"""The instance-based Q function (Section 1): memory + neighbour index + metric + kernel.

This is the object the planner works with (``agent.q``): batch prediction, greedy values
max_a Q(s, a), TD updates toward arbitrary targets (Eq. 2), instance listing and change
notification. Raw inputs x = [state, action] in the environment's units.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ._jit import njit
from .argsup import BeamSearch, SearchSettings
from .config import LearnerConfig
from .coordinates import Coordinates
from .instances import InstanceMemory
from .kernel import (
    neighbour_weights,
    normalised_value,
    normalised_weights,
    regress,
    table_code,
    weighted_value,
)
from .metric import InputScaler, Metric
from .neighbours import BruteIndex, NeighbourIndex, make_index
from .schedules import per_instance_alpha
from .size_bound import BoundSettings, SizeBound

# listener(kind, slots, delta): kind in {"update", "add", "remove", "reindex"}; delta is the
# (n_tables, len(slots)) value change for "update", else None.
Listener = Callable[[str, np.ndarray, np.ndarray | None], None]


# Inputs beyond this magnitude are refused: no state, action, reward or value of a control task
# comes near it, and sums and squares of such numbers would overflow to inf.
ABSURD = 1e9


def check_array(name: str, value, shape_tail: tuple[int, ...]) -> np.ndarray:
    """Float array with the given trailing shape and only finite entries within +-ABSURD,
    else ValueError."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: not numeric ({exc})") from None
    if arr.shape[arr.ndim - len(shape_tail) :] != shape_tail or arr.ndim < len(shape_tail):
        raise ValueError(
            f"{name}: expected shape (..., {', '.join(map(str, shape_tail))}), got {arr.shape}"
        )
    if not np.isfinite(arr).all():
        raise ValueError(f"{name}: contains non-finite values (NaN or inf)")
    if arr.size and np.abs(arr).max() > ABSURD:
        raise ValueError(f"{name}: contains values beyond +-{ABSURD:g} ({np.abs(arr).max():g})")
    return arr


def check_scalar(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: not a number ({value!r})") from None
    if not math.isfinite(v) or abs(v) > ABSURD:
        raise ValueError(f"{name}: must be finite and within +-{ABSURD:g}, got {v}")
    return v


def return_range(reward_low: float, reward_high: float, gamma: float) -> tuple[float, float]:
    """The returns of episodes whose every reward lies in [reward_low, reward_high], ending at
    any step: [min(lo, lo / (1 - gamma)), max(hi, hi / (1 - gamma))]; an infinite end stays."""
    lo = min(reward_low, reward_low / (1.0 - gamma)) if np.isfinite(reward_low) else -np.inf
    hi = max(reward_high, reward_high / (1.0 - gamma)) if np.isfinite(reward_high) else np.inf
    return lo, hi


@dataclass(frozen=True)
class InstanceView:
    """A copy of the stored instances: slot ids, inputs x = [s, a], values (n_tables, n)."""

    ids: np.ndarray
    x: np.ndarray
    values: np.ndarray
    visits: np.ndarray
    state_dim: int

    @property
    def states(self) -> np.ndarray:
        return self.x[:, : self.state_dim]

    @property
    def actions(self) -> np.ndarray:
        return self.x[:, self.state_dim :]

    @property
    def q(self) -> np.ndarray:
        """Mean over the value tables: the estimate the policy acts on."""
        return self.values.mean(axis=0)


class QFunction:
    def __init__(
        self,
        state_dim: int,
        action_low,
        action_high,
        cfg: LearnerConfig,
        state_low=None,
        state_high=None,
    ) -> None:
        self.cfg = cfg
        self.action_low = check_array("action_low", action_low, (len(np.atleast_1d(action_low)),))
        self.action_high = check_array("action_high", action_high, self.action_low.shape)
        if not np.all(self.action_high > self.action_low):
            raise ValueError("action_high must exceed action_low in every dimension")
        self.state_dim, self.action_dim = int(state_dim), len(self.action_low)
        self.dim = self.state_dim + self.action_dim
        s_lo = None if state_low is None else np.asarray(state_low, float).reshape(state_dim)
        s_hi = None if state_high is None else np.asarray(state_high, float).reshape(state_dim)
        if s_lo is None and s_hi is None:
            s_lo = np.full(state_dim, -np.inf)
            s_hi = np.full(state_dim, np.inf)
        self.n_tables = 1 if cfg.value_estimator == "single" else 2
        self.memory = InstanceMemory(
            self.dim, self.n_tables, cfg.initial_capacity, cfg.max_instances + 2
        )
        # the coordinates (scale, L, index) are shared with the components and changed in place
        self.coords = Coordinates(
            InputScaler(
                s_lo,
                s_hi,
                self.action_low,
                self.action_high,
                cfg.scaling,
                cfg.scaling_warmup,
                cfg.state_warp,
            ),
            Metric(self.dim, cfg, self.action_dim),
            make_index(self.memory, cfg.neighbour_search, cfg.rebuild_every, cfg.leafsize),
        )
        self.size_bound = SizeBound(
            BoundSettings.from_config(cfg),
            self.memory,
            self.coords,
            remove=self.remove_instances,
            store=self._store,
        )
        self.search = BeamSearch(
            SearchSettings.from_config(cfg, self.state_dim, self.action_low, self.action_high),
            self.memory,
            self.coords,
        )
        self.index.set_projection(self._projection(), self._state_block())
        self.stamp = 0  # the agent's step counter (LRU stamps)
        self.alpha = cfg.alpha_initial  # default step size for planner updates (agent sets it)
        self.value_version = 0  # bumped on every value change
        self.structure_version = 0  # bumped on every add/remove/re-index
        self._listeners: list[Listener] = []
        self._backup_parity = 0
        self._value_bounds = (
            return_range(cfg.reward_min, cfg.reward_max, cfg.gamma)
            if cfg.clip_values else (-np.inf, np.inf)
        )  # fmt: skip

    # ------------------------------------------------------------------ coordinates
    @property
    def scaler(self) -> InputScaler:
        return self.coords.scaler

    @property
    def metric(self) -> Metric:
        return self.coords.metric

    @property
    def index(self) -> NeighbourIndex | BruteIndex:
        return self.coords.index

    @property
    def z_epoch(self) -> int:
        """Bumped when every z changes (re-index): cached candidates expire."""
        return self.coords.epoch

    # ------------------------------------------------------------------ value bounds
    def value_bounds(self) -> tuple[float, float]:
        """The returns the task's reward bounds allow (cfg.reward_min, cfg.reward_max, given:
        bounds estimated from the rewards seen so far would be too tight early and clip
        values the wrong way); (-inf, inf) where unbounded or with cfg.clip_values off."""
        return self._value_bounds

    def _clip_values(self, slots: np.ndarray) -> None:
        """Keep the values of `slots` inside value_bounds (every table)."""
        lo, hi = self._value_bounds
        if (lo > -np.inf or hi < np.inf) and len(slots):
            q = self.memory.q
            q[:, slots] = np.minimum(np.maximum(q[:, slots], lo), hi)

    def apply_value_deltas(self, slots: np.ndarray, table: int, delta: np.ndarray) -> None:
        """Planner API (batched sweeps): Q_table[slots] += delta, kept within value_bounds,
        with the bookkeeping of a TD update (averaging scores dirty, version, listeners)."""
        slots = np.asarray(slots, np.int64)
        before = self.memory.q[:, slots].copy()
        self.memory.q[int(table), slots] += delta
        self._clip_values(slots)
        self.size_bound.mark_dirty(slots)
        self.value_version += 1
        self._notify("update", slots, self.memory.q[:, slots] - before)

    def to_z(self, x: np.ndarray) -> np.ndarray:
        """Whitened coordinates z = L . scale(x): Euclidean distance = kernel metric."""
        return self.coords.to_z(x)

    def __len__(self) -> int:
        return self.memory.count

    @property
    def count(self) -> int:
        return self.memory.count

    @property
    def version(self) -> tuple[int, int]:
        """(value_version, structure_version): changes whenever Q can have changed."""
        return self.value_version, self.structure_version

    def subscribe(self, listener: Listener) -> None:
        """Call ``listener(kind, slots, delta)`` after every change (planner priorities)."""
        self._listeners.append(listener)

    def _notify(self, kind: str, slots: np.ndarray, delta: np.ndarray | None = None) -> None:
        for fn in self._listeners:
            fn(kind, slots, delta)

    # ------------------------------------------------------------------ evaluation
    def neighbours(self, x) -> tuple[np.ndarray, np.ndarray]:
        """Exact neighbours of rows of x: slot ids (m, k; -1 = none) and squared kernel
        distances (m, k; inf = none), nearest first."""
        x = check_array("x", x, (self.dim,)).reshape(-1, self.dim)
        return self.index.query(self.to_z(x), self.cfg.k_neighbours, self.cfg.tau_k)

    def values_of(self, ids: np.ndarray, table: int | str | None = None) -> np.ndarray:
        """Instance values: one table (int), 'min' over tables, or None = mean."""
        return self.memory.values(ids, table)

    def table_code(self, table: int | str | None) -> int:
        """values_of's ``table`` for the compiled kernels (kernel.table_code)."""
        return table_code(table, self.n_tables)

    def regress_at(self, ids, d2, table=None) -> tuple[np.ndarray, np.ndarray]:
        return regress(d2, self.values_of(ids, table), self.cfg.prior_q, self.cfg.prior_weight)

    def value_at(self, ids: np.ndarray, d2: np.ndarray, table=None) -> float:
        """Q of one query from its neighbour row (ids, d2), as regress_at(...)[0][0], compiled
        (the per-step bootstrap value; no temporary arrays)."""
        return _value_kernel(
            np.ascontiguousarray(ids, np.int64).reshape(-1),
            np.ascontiguousarray(d2, np.float64).reshape(-1),
            self.memory.q, self.table_code(table), self.cfg.prior_q, self.cfg.prior_weight,
        )  # fmt: skip

    def predict(self, x, table: int | str | None = None) -> np.ndarray:
        """Q(x) for rows of x = [s, a] (batch); table None = mean of the value tables."""
        ids, d2 = self.neighbours(x)
        return self.regress_at(ids, d2, table)[0]

    def greedy(
        self, states, table: int | str | None = None, previous_actions=None
    ) -> tuple[np.ndarray, np.ndarray]:
        """max_a Q(s, a) and argsup_a for rows of states (beam search, Section 1.2).
        Returns (values (m,), actions (m, action_dim)); values are exact predictions."""
        states = check_array("states", states, (self.state_dim,)).reshape(-1, self.state_dim)
        prev = None
        if previous_actions is not None:
            prev = check_array("previous_actions", previous_actions, (self.action_dim,))
            prev = prev.reshape(-1, self.action_dim)
        acts = (
            np.stack(
                [
                    self.search.argsup(s, table, None if prev is None else prev[i])
                    for i, s in enumerate(states)
                ]
            )
            if len(states)
            else np.zeros((0, self.action_dim))
        )
        vals = self.predict(np.hstack([states, acts]), table) if len(states) else np.zeros(0)
        return vals, acts

    # ------------------------------------------------------------------ learning (Eq. 2)
    def td_update_at(
        self,
        x: np.ndarray,
        ids: np.ndarray,
        d2: np.ndarray,
        target: float,
        alpha: float,
        table: int | None = None,
        learn_metric: bool = False,
    ) -> tuple[float, float]:
        """Q_i += alpha_i * E * w_i / sum_j w_j for the neighbours (ids, d2) of x, with
        E = target - Q(x) (Eq. 2; Figure 1's E has the opposite sign, a typo). ``table``
        None updates every table toward the same target. Returns (E, Q(x) before)."""
        cfg, mem = self.cfg, self.memory
        ids = np.ascontiguousarray(ids, np.int64)
        gram = learn_metric and self.metric.mode != "off"
        err0, q0, slots, p_full, deltas, g = _td_update_kernel(
            ids, np.ascontiguousarray(d2, np.float64), mem.q, mem.visits, mem.last_used,
            -1 if table is None else int(table), float(target), float(alpha), cfg.prior_weight,
            cfg.prior_q, cfg.visit_exponent, cfg.alpha_instance_floor, int(self.stamp),
            np.ascontiguousarray(x, np.float64), mem.x, self.scaler.scale, gram,
        )  # fmt: skip
        if gram and len(slots):
            self.metric.td_step_gram(alpha, err0, g)
        self.last_weights = (ids, p_full)  # for the agent's eligibility trace
        if len(slots):
            self._clip_values(slots)
            self.size_bound.mark_dirty(slots)
            self.value_version += 1
            self._notify("update", slots, deltas)
        return err0, q0

    def td_update_reference(
        self, x, ids, d2, target, alpha, table=None, learn_metric=False
    ) -> tuple[float, float]:
        """td_update_at in plain numpy: the reference the compiled kernel is tested against."""
        valid = ids >= 0
        slots = ids[valid]
        cfg, mem = self.cfg, self.memory
        tables = range(self.n_tables) if table is None else (int(table),)
        w = np.exp(-d2[valid])  # Section 1.2 weights of the neighbours (kernel.regress)
        total = w.sum() + cfg.prior_weight
        p = w / total if total > 0.0 else w
        a_i = per_instance_alpha(
            alpha, mem.visits[slots], cfg.visit_exponent, cfg.alpha_instance_floor
        )
        deltas = np.zeros((self.n_tables, len(slots)))
        prior = (cfg.prior_weight / total) * cfg.prior_q if total > 0.0 else cfg.prior_q
        err0 = q0 = 0.0
        v_used = None
        for n, t in enumerate(tables):
            vals = mem.q[t, slots]
            q = float(p @ vals) + prior  # Q(x), kernel.regress
            err = target - q
            if n == 0:
                err0, q0, v_used = err, q, vals
            deltas[t] = (a_i * err) * p
        if learn_metric and len(slots) and self.metric.mode != "off":
            du = (x - mem.x[slots]) / self.scaler.scale
            self.metric.td_step_terms(alpha, err0, p * (v_used - q0), du)
        p_full = np.zeros(len(ids))
        p_full[valid] = p
        self.last_weights = (ids, p_full)  # for the agent's eligibility trace
        if len(slots):
            mem.q[:, slots] += deltas
            mem.visits[slots] += p
            mem.last_used[slots] = self.stamp
            self.size_bound.mark_dirty(slots)
            self.value_version += 1
            self._notify("update", slots, deltas)
        return err0, q0

    def trace_update(
        self,
        ids: np.ndarray,
        weights: np.ndarray,
        births: np.ndarray,
        error: float,
        alpha: float,
        table: int | None,
    ) -> None:
        """Eligibility-trace part of a TD update: Q_i += alpha_i * E * weights (rows of earlier
        neighbour sets, weights = (gamma lambda)^age * w_i / sum_j w_j). Entries whose instance
        was removed since (slot dead or reused: birth stamp differs) are skipped."""
        ok = (ids >= 0) & self.memory.alive[np.maximum(ids, 0)]
        ok &= self.memory.birth[np.maximum(ids, 0)] == births
        if not ok.any():
            return
        slots, wts = ids[ok], weights[ok]
        # replacing trace: an instance's trace weight is its largest (gamma lambda)^age w/W over
        # the earlier steps, less the credit it just got at age 0 (td_update_at), so no instance
        # moves by more than alpha_i * E per step (accumulating traces overshoot here)
        order = np.lexsort((-wts, slots))
        slots, wts = slots[order], wts[order]
        first = np.ones(len(slots), bool)
        first[1:] = slots[1:] != slots[:-1]
        slots, wts = slots[first], wts[first]
        now_ids, now_p = self.last_weights
        valid = now_ids >= 0
        srt = np.argsort(now_ids[valid])
        n_ids, n_p = now_ids[valid][srt], now_p[valid][srt]
        pos = np.minimum(np.searchsorted(n_ids, slots), max(len(n_ids) - 1, 0))
        if len(n_ids):
            wts = np.maximum(wts - np.where(n_ids[pos] == slots, n_p[pos], 0.0), 0.0)
        a_i = per_instance_alpha(
            alpha, self.memory.visits[slots], self.cfg.visit_exponent, self.cfg.alpha_instance_floor
        )
        delta = a_i * error * wts
        tables = range(self.n_tables) if table is None else [int(table)]
        deltas = np.zeros((self.n_tables, len(slots)))
        for t in tables:
            self.memory.q[t, slots] += delta
            deltas[t] = delta
        self._clip_values(slots)
        self.size_bound.mark_dirty(slots)
        self.value_version += 1
        self._notify("update", slots, deltas)

    def update(self, x, target, alpha: float | None = None, table: int | None = None) -> float:
        """Planner API: one TD update (Eq. 2) of the neighbours of the state-action x toward
        ``target``; alpha defaults to the agent's current alpha(t). Returns E = target - Q(x).
        Stores nothing. Raises ValueError (before any change) on non-finite input."""
        x = check_array("x", x, (self.dim,)).reshape(self.dim)
        target = check_scalar("target", target)
        a = self.alpha if alpha is None else check_scalar("alpha", alpha)
        if table is not None and not 0 <= int(table) < self.n_tables:
            raise ValueError(f"table: must be in [0, {self.n_tables}), got {table}")
        ids, d2 = self.index.query(self.to_z(x[None]), self.cfg.k_neighbours, self.cfg.tau_k)
        return self.td_update_at(x, ids[0], d2[0], target, a, table)[0]

    def backup(
        self,
        x,
        reward,
        next_state,
        terminal: bool = False,
        gamma: float | None = None,
        alpha: float | None = None,
    ) -> float:
        """Planner API: value propagation for a (simulated) transition x=(s, a) -> r, s'.
        target = r + gamma * max_a' Q(s', a') (0 if terminal); with the double estimator the
        tables alternate: select a' with one, evaluate with the other, update the first.
        Returns E."""
        x = check_array("x", x, (self.dim,)).reshape(self.dim)
        reward = check_scalar("reward", reward)
        g = self.cfg.gamma if gamma is None else check_scalar("gamma", gamma)
        s2 = check_array("next_state", next_state, (self.state_dim,)).reshape(self.state_dim)
        table, other = self._tables_for_backup()
        target = reward
        if not terminal:
            a2 = self.search.argsup(s2, table, None)
            target += g * float(self.predict(np.concatenate([s2, a2])[None], other)[0])
        return self.update(x, target, alpha, table)

    def _tables_for_backup(self) -> tuple[int | None, int | str | None]:
        if self.n_tables == 1:
            return None, None
        self._backup_parity ^= 1
        x = self._backup_parity
        return x, (1 - x) if self.cfg.value_estimator == "double" else "min"

    # ------------------------------------------------------------------ storage
    def add_instances(
        self, x, values, visits=None, stamp: int | None = None, enforce: bool = True
    ) -> np.ndarray:
        """Store instances (rows of x) with values ((m,) for every table, or
        (n_tables, m)); no density gate (demonstrations, tests, benchmarks). Returns slots."""
        x = check_array("x", x, (self.dim,)).reshape(-1, self.dim)
        m = len(x)
        values = (
            check_array("values", values, (m,))
            if np.ndim(values) == 1
            else check_array("values", values, (self.n_tables, m))
        )
        qv = np.broadcast_to(values, (self.n_tables, m))
        visits = np.zeros(m) if visits is None else check_array("visits", visits, (m,))
        if self.memory.count + m > self.memory.max_capacity:
            raise ValueError(
                f"cannot add {m} instances: at most {self.cfg.max_instances} kept "
                f"(+1 transient); add fewer"
            )
        return self._store(x, qv, visits, self.stamp if stamp is None else stamp, enforce)

    def _store(
        self, x: np.ndarray, qv: np.ndarray, visits: np.ndarray, stamp: int, enforce: bool
    ) -> np.ndarray:
        """add_instances after validation (also the size bound's merge)."""
        slots = self.memory.add(x, self.to_z(x), qv, visits, stamp)
        self.index.add(slots)
        self.size_bound.on_added(slots)
        self.structure_version += 1
        self._notify("add", slots)
        if enforce:
            self.size_bound.enforce()
        return slots

    def remove_instances(self, slots) -> None:
        slots = np.asarray(slots, np.int64)
        self.memory.remove(slots)
        self.index.remove(slots)
        self.structure_version += 1
        self._notify("remove", slots)

    def counters_state(self) -> dict:
        """The Q-function's counters (checkpoint.py): LRU stamp, step size, versions and the
        double estimator's alternation."""
        return {
            "stamp": self.stamp,
            "alpha": self.alpha,
            "value_version": self.value_version,
            "structure_version": self.structure_version,
            "backup_parity": self._backup_parity,
        }

    def load_counters_state(self, state: dict) -> None:
        self.stamp, self.alpha = int(state["stamp"]), float(state["alpha"])
        self.value_version = int(state["value_version"])
        # one past the saved version: cached neighbour sets are recomputed (exactly)
        self.structure_version = int(state["structure_version"]) + 1
        self._backup_parity = int(state["backup_parity"])

    def refresh_projection(self) -> None:
        """The candidate index's projection follows the current Sigma (after loading one)."""
        self.index.set_projection(self._projection(), self._state_block())

    def _projection(self) -> np.ndarray:
        """Orthonormal basis (d, d - action_dim) of the complement of the action columns of L:
        y = z @ P does not depend on the action (candidate search, argsup.py)."""
        u, _, _ = np.linalg.svd(self.metric.L[:, self.state_dim :], full_matrices=True)
        return u[:, self.action_dim :]

    def _state_block(self) -> int | None:
        """state_dim if an action change moves z only along its last action_dim axes (L's
        action columns are zero in the state rows, e.g. a diagonal Sigma): y-distances are
        then z-distances over the leading state_dim coordinates (one tree serves both)."""
        ds = self.state_dim
        return None if np.any(self.metric.L[:ds, ds:]) else ds

    def reindex(self) -> None:
        """Recompute z for every instance (after Sigma or the scale changed) and rebuild."""
        ids = self.memory.alive_ids()
        self.memory.z[ids] = self.to_z(self.memory.x[ids])
        self.coords.epoch += 1
        self.index.set_projection(self._projection(), self._state_block())
        self.index.rebuild()
        self.size_bound.mark_dirty(ids)
        self.structure_version += 1
        self._notify("reindex", ids)

    def instances(self) -> InstanceView:
        """Copy of all stored instances (for the planner / inspection)."""
        ids = self.memory.alive_ids()
        return InstanceView(
            ids,
            self.memory.x[ids].copy(),
            self.memory.q[:, ids].copy(),
            self.memory.visits[ids].copy(),
            self.state_dim,
        )

    def value_problem(self) -> str:
        """'' when every stored instance and value is finite and within +-ABSURD, else what is
        wrong (save and load refuse such a learner)."""
        ids = self.memory.alive_ids()
        x, q = self.memory.x[ids], self.memory.q[:, ids]
        for name, arr in (("instance", x), ("Q value", q)):
            bad = int(np.count_nonzero(~np.isfinite(arr) | (np.abs(arr) > ABSURD)))
            if bad:
                return f"{bad} non-finite or absurd {name} entries (of {arr.size})"
        return ""

    def check_consistency(self) -> None:
        """Raise AssertionError if memory, index and counters disagree (tests, debugging)."""
        mem = self.memory
        ids = mem.alive_ids()
        assert mem.count == len(ids), "count != alive"
        assert not self.value_problem(), self.value_problem()
        assert np.allclose(mem.z[ids], self.to_z(mem.x[ids])), "stale z"
        assert not set(mem.free) & set(ids.tolist()), "alive slot in free list"
        if hasattr(self.index, "tree_ids"):
            covered = set(self.index.tree_ids[self.index.tree_live].tolist())
            covered |= set(self.index.pending)
            assert covered == set(ids.tolist()), "index does not cover the alive instances"


# ---------------------------------------------------------------- compiled kernels (numba)


@njit
def _value_kernel(ids, d2, qtab, code, q0, w0):
    """kernel.regress for one row: Q = (w0 Q0 + sum_i w_i Q_i) / (w0 + sum_i w_i) over the
    valid neighbours, Q_i from table ``code`` (-1: mean of the tables, -2: their min)."""
    return weighted_value(qtab, code, ids, d2, w0, q0)


@njit
def _td_update_kernel(ids, d2, qtab, visits, last_used, table, target, alpha, w0, prior_q,
                      vexp, afloor, stamp, x, xs, scale, want_gram):  # fmt: skip
    """Eq. 2 for one neighbour set, in place: Q_i += alpha_i E w_i / (w0 + sum_j w_j) with
    E = target - Q(x) per updated table (table -1: every table), alpha_i as
    schedules.per_instance_alpha; visits += p; last_used = stamp. Returns (E and Q(x) of the
    first updated table, slots, p per neighbour column (0 where ids < 0), deltas (n_tables,
    n), and if want_gram the Sigma-gradient Gram matrix G = sum_i p_i (Q_i - Q) du_i du_i^T,
    du_i = (x - x_i) / scale, of that table before the update: dQ/dSigma = -G, kernel.py)."""
    n_tab = qtab.shape[0]
    w = np.empty(len(ids))  # per column, 0 where ids < 0
    p_full = np.empty(len(ids))
    p_prior = normalised_weights(w, neighbour_weights(ids, d2, w0, w), w0, p_full)
    n = 0
    for c in range(len(ids)):
        if ids[c] >= 0:
            n += 1
    slots = np.empty(n, np.int64)
    p = np.empty(n)
    j = 0
    for c in range(len(ids)):
        if ids[c] >= 0:
            slots[j], p[j] = ids[c], p_full[c]
            j += 1
    a_i = np.empty(n)
    for j in range(n):
        if vexp == 0.0:
            a_i[j] = alpha
        else:
            a_i[j] = max(min(afloor, alpha), alpha / (1.0 + visits[slots[j]]) ** vexp)
    deltas = np.zeros((n_tab, n))
    first = table if table >= 0 else 0
    v_used = np.empty(n)
    for j in range(n):
        v_used[j] = qtab[first, slots[j]]
    err0 = 0.0
    q0 = 0.0
    for t in range(n_tab):
        if table >= 0 and t != table:
            continue
        q = normalised_value(qtab, t, ids, p_full, p_prior, prior_q)
        err = target - q
        if t == first:
            err0, q0 = err, q
        for j in range(n):
            deltas[t, j] = (a_i[j] * err) * p[j]
    d = xs.shape[1]
    gram = np.zeros((d, d))
    if want_gram:
        du = np.empty(d)
        for j in range(n):
            coef = p[j] * (v_used[j] - q0)
            for a in range(d):
                du[a] = (x[a] - xs[slots[j], a]) / scale[a]
            for a in range(d):
                for b in range(d):
                    gram[a, b] += coef * du[a] * du[b]
    for j in range(n):
        s = slots[j]
        for t in range(n_tab):
            qtab[t, s] += deltas[t, j]
        visits[s] += p[j]
        last_used[s] = stamp
    return err0, q0, slots, p_full, deltas, gram
