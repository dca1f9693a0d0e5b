"""Continuous action selection: argsup_a Q(s, a) by beam search (Section 1.2).

Several gradient ascents on Q(s, .) run in parallel from actions spread over the box (plus the
preferred action), vectorised over beams, with the analytic gradient dQ/da of the kernel
regression. ONE neighbour query per state collects the candidate instances: every instance
within tau_k of {(s, a): a any action}, found as a ball query in the projected coordinates
y = P^T z, P an orthonormal basis of the directions an action change cannot move z along (for a
diagonal Sigma: the state part of z); capped at ``candidate_cap``. Every beam iteration then works
on that small dense matrix, and the exact neighbours of the chosen (s, a) come from it too.
Steps are normalised-gradient moves accepted only if Q rises, halved otherwise, down to
``beam_resolution`` (lane keeping needs ~0.002 rad of resolution). Ties (within
``tie_tolerance``, e.g. an empty or flat Q) go to the beam closest to the preferred action (the
box centre or the previous action), never to full lock, which an empty Q would otherwise pick.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass

import numpy as np

from ._jit import njit
from .coordinates import Coordinates
from .instances import InstanceMemory
from .kdtree import heap_push, kth_smallest, sorted_out, sqdist
from .kernel import (
    action_line_offsets,
    cholesky,
    cholesky_solve,
    kernel_weight,
    local_linear,
    table_code,
    table_value,
    weighted_mean,
)


@dataclass(frozen=True, eq=False)
class SearchSettings:
    """What the beam search reads of the configuration (LearnerConfig) and the action box."""

    state_dim: int
    action_low: np.ndarray
    action_high: np.ndarray
    k_neighbours: int
    tau_k: float
    prior_weight: float
    prior_q: float
    candidate_cap: int
    screen_points: int
    n_beams: int
    beam_iters: int
    beam_resolution: float
    tie_tolerance: float
    tie_preference: str
    local_linear_ridge: float
    local_linear_scope: str

    @property
    def action_dim(self) -> int:
        return len(self.action_low)

    @classmethod
    def from_config(cls, cfg, state_dim: int, action_low, action_high) -> SearchSettings:
        box = {"state_dim": state_dim, "action_low": action_low, "action_high": action_high}
        names = [f.name for f in dataclasses.fields(cls) if f.name not in box]
        return cls(**box, **{name: getattr(cfg, name) for name in names})


@dataclass
class Candidates:
    """The instances that can be neighbours of (s, a) for some a in the box."""

    zs: np.ndarray  # z of (s, centre action): z(s, a) = zs + la @ unit(a)
    la: np.ndarray  # (d, action_dim) action columns of L, per unit action
    ids: np.ndarray  # candidate slots (their z: memory.z[ids], unchanged within the step)
    complete: bool  # False if capped (then exact neighbours need an index query)
    birth_cut: int = 0  # memory.next_birth when collected: instances born later are not in ids
    epoch: int = 0  # Coordinates.epoch when collected (a re-index invalidates zs and the z)


class BeamSearch:
    """argsup_a Q(s, a) over the shared instance memory, in the shared coordinates."""

    def __init__(self, cfg: SearchSettings, memory: InstanceMemory, coords: Coordinates) -> None:
        self.cfg, self.memory, self.coords = cfg, memory, coords
        da = cfg.action_dim
        per_dim = cfg.screen_points if da == 1 else max(3, round(cfg.screen_points ** (1 / da)))
        axis = np.linspace(-1.0, 1.0, per_dim)
        self.grid = np.array(list(itertools.product(axis, repeat=da)), float)  # spread starts
        self.h0 = 1.0 / (per_dim - 1)  # half a grid spacing... doubled on the first success
        self.half = 0.5 * (cfg.action_high - cfg.action_low)
        self.centre = 0.5 * (cfg.action_high + cfg.action_low)
        self.last_candidates = 0  # diagnostics: candidate-set size of the last call
        self.capped = 0  # how often the candidate cap was hit
        self._cache, self._cache_epoch = None, -1

    # ---------------------------------------------------------------- coordinates
    def to_unit(self, action: np.ndarray) -> np.ndarray:
        return np.minimum(np.maximum((action - self.centre) / self.half, -1.0), 1.0)  # clip

    def from_unit(self, ua: np.ndarray) -> np.ndarray:
        a = np.maximum(self.centre + self.half * ua, self.cfg.action_low)
        return np.minimum(a, self.cfg.action_high)

    def _action_part(self) -> tuple[np.ndarray, np.ndarray]:
        """(la, z offset of the centre action), fixed between re-indexes (cached per epoch)."""
        co, ds = self.coords, self.cfg.state_dim
        if self._cache_epoch != co.epoch or self._cache is None:
            L, sc = co.metric.L, co.scaler
            u_c = (self.centre - sc.offset[ds:]) / sc.scale[ds:]
            self._cache = (L[:, ds:] * (self.half / sc.scale[ds:]), L[:, ds:] @ u_c)
            self._cache_epoch = co.epoch
        return self._cache

    # ---------------------------------------------------------------- candidates
    def state_part(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(zs, la): z(s, a) = zs + la @ unit(a) for this state."""
        co, ds = self.coords, self.cfg.state_dim
        u_s = co.scaler.transform_states(state)
        la, z_centre = self._action_part()
        return co.metric.L[:, :ds] @ u_s + z_centre, la

    def state_part_batch(self, states: np.ndarray) -> np.ndarray:
        """state_part's zs for rows of states (m, state_dim) -> (m, dim)."""
        co, ds = self.coords, self.cfg.state_dim
        u_s = co.scaler.transform_states(states)
        _, z_centre = self._action_part()
        return u_s @ co.metric.L[:, :ds].T + z_centre

    def candidates(self, state: np.ndarray) -> Candidates:
        co, cfg = self.coords, self.cfg
        zs, la = self.state_part(state)
        ids, complete = co.index.candidates(zs, cfg.tau_k, cfg.candidate_cap)
        if not complete:
            self.capped += 1
        self.last_candidates = len(ids)
        return Candidates(zs, la, ids, complete, self.memory.next_birth, co.epoch)

    def neighbours_at(self, cand: Candidates, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exact neighbours (ids (1, k), d2 (1, k)) of (s, action), from the candidates."""
        cfg = self.cfg
        if not cand.complete:
            z = cand.zs + cand.la @ self.to_unit(action)
            return self.coords.index.query(z[None], cfg.k_neighbours, cfg.tau_k)
        return self._finish(cand, action, _NO_IDS, False)

    def refresh(self, cand: Candidates, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exact neighbours of x = (s, a) (s the candidates' state) after instances were
        added / removed since ``cand`` was collected: the candidates still alive plus every
        instance born since, no index query (an index query if the candidates were capped,
        re-indexed since or too old)."""
        co, cfg, mem = self.coords, self.cfg, self.memory
        new = mem.born_since(cand.birth_cut) if cand.epoch == co.epoch else None
        if new is None or not cand.complete:
            return co.index.query(co.to_z(x[None]), cfg.k_neighbours, cfg.tau_k)
        return self._finish(cand, x[cfg.state_dim :], new, True)

    def _finish(self, cand, action, new, only_kept) -> tuple[np.ndarray, np.ndarray]:
        """The k nearest within tau_k of (s, action) among the candidates (only_kept: those
        still alive and born before the cut) and then ``new``; one compiled call."""
        cfg, mem = self.cfg, self.memory
        ids, d2 = _finish_at_kernel(
            cand.zs, cand.la, np.asarray(action, np.float64), self.centre, self.half, cand.ids,
            new, mem.z, mem.alive, mem.birth, cand.birth_cut, only_kept, cfg.k_neighbours,
            cfg.tau_k**2,
        )  # fmt: skip
        return ids[None], d2[None]

    # ---------------------------------------------------------------- search
    def _start(self, state, previous, cand) -> tuple[np.ndarray, Candidates]:
        """The preferred action (unit box; ties go to it) and the state's candidates."""
        pref = np.zeros(self.cfg.action_dim)
        if self.cfg.tie_preference == "previous" and previous is not None:
            pref = self.to_unit(np.asarray(previous, float))
        return pref, (self.candidates(state) if cand is None else cand)

    def argsup(
        self,
        state: np.ndarray,
        table=None,
        previous: np.ndarray | None = None,
        cand: Candidates | None = None,
        acting: bool = False,
    ) -> np.ndarray:
        """Greedy action (raw units) for one state; ``table`` as in InstanceMemory.values;
        ``acting``: the action is driven (not a backup's max), where local_linear_scope
        'acting' applies the locally linear correction.

        Stage 1 evaluates Q at a grid of actions spread over the box (one batched evaluation);
        the ``n_beams`` best of them, plus the preferred action, start parallel gradient
        ascents. Each ascent iteration is a vectorised line search along every active beam's
        gradient: steps h * (1, 1/2, ..., 1/32) in one batched evaluation; the best improving
        trial is accepted (h doubles if the full step won) and h shrinks 64x when none improves
        (the maximum along the gradient is then within h/32), until h < beam_resolution."""
        cfg, mem = self.cfg, self.memory
        pref, cand = self._start(state, previous, cand)
        if len(cand.ids) == 0:  # empty neighbourhood: Q = Q0 everywhere, a tie
            return self.from_unit(pref)
        ua = _argsup_kernel(
            cand.zs, mem.z, cand.ids, mem.q, table_code(table, mem.n_tables), cand.la, self.grid,
            pref, cfg.n_beams, cfg.beam_iters, cfg.beam_resolution, cfg.tie_tolerance,
            cfg.tau_k**2, cfg.k_neighbours, cfg.prior_weight, cfg.prior_q, self.h0, _FRACTIONS,
            self._ridge(acting),
        )  # fmt: skip
        return self.from_unit(ua)

    def _ridge(self, acting: bool) -> float:
        """The locally linear correction's ridge for this call (0: plain kernel regression)."""
        cfg = self.cfg
        return cfg.local_linear_ridge if acting or cfg.local_linear_scope == "everywhere" else 0.0

    def argsup_reference(
        self, state, table=None, previous=None, cand=None, acting=False
    ) -> np.ndarray:
        """argsup in plain numpy (_BeamEvaluator): the reference the kernel is tested against."""
        cfg, mem = self.cfg, self.memory
        pref, cand = self._start(state, previous, cand)
        if len(cand.ids) == 0:
            return self.from_unit(pref)
        ev = _BeamEvaluator(
            cand, mem.z[cand.ids], mem.values(cand.ids, table), cfg, self._ridge(acting)
        )
        grid = np.vstack([pref[None], self.grid])
        qg, gg = ev(grid)
        keep = np.concatenate([[0], 1 + np.argsort(-qg[1:], kind="stable")[: cfg.n_beams]])
        ua, qv, g = grid[keep], qg[keep], gg[keep]
        da, nf = ua.shape[1], len(_FRACTIONS)
        h = np.full(len(ua), 2.0 * self.h0)
        for _ in range(cfg.beam_iters):
            gn = np.abs(g[:, 0]) if da == 1 else np.sqrt(np.einsum("ba,ba->b", g, g))
            act = np.flatnonzero((h >= cfg.beam_resolution) & (gn > 0))
            if len(act) == 0:
                break
            steps = (h[act] / gn[act])[:, None] * _FRACTIONS  # (active, nf) per unit gradient
            trials = (ua[act, None, :] + steps[..., None] * g[act, None, :]).reshape(-1, da)
            np.clip(trials, -1.0, 1.0, out=trials)
            qt, gt = ev(trials)
            best = qt.reshape(len(act), nf).argmax(axis=1)
            pick = nf * np.arange(len(act)) + best
            better = qt[pick] > qv[act] + cfg.tie_tolerance  # flat: stay (ties, mode 1)
            won, pw = act[better], pick[better]
            ua[won], qv[won], g[won] = trials[pw], qt[pw], gt[pw]
            h[act] = np.where(better, (2.0 * _FRACTIONS[best]) * h[act], h[act] / 64.0)
        ties = qv >= qv.max() - cfg.tie_tolerance
        dist = np.where(ties, np.einsum("ba,ba->b", ua - pref, ua - pref), np.inf)
        return self.from_unit(ua[int(np.argmin(dist))])


_NO_IDS = np.zeros(0, np.int64)
_FRACTIONS = 0.5 ** np.arange(6)  # line-search step fractions 1, 1/2, ..., 1/32
SCREEN_BLOCK = 4  # screened actions per candidate pruning (one action dimension)


class _BeamEvaluator:
    """Q(s, a) and dQ/d(unit action) over one state's candidate matrix (exact kernel regression:
    the k nearest within tau_k). With z(a) = zs + la @ a, the squared distance to candidate c is
    d2 = A_c + 2 a . B_c + a^T M a, A_c = |zs - z_c|^2, B_c = la^T (zs - z_c), M = la^T la, and
    from dQ/dz = -2 sum_c p_c (Q_c - Q)(z - z_c):

        dQ/da = -2 [ sum_c p_c Q_c B_c - Q sum_c p_c B_c + (sum_c p_c Q_c - Q sum_c p_c) M a ]

    so one (rows x C) @ (C x (2 + 2 da)) product gives Q and the gradient for every row.
    ridge > 0: the local-linear estimate instead (kernel.local_linear), with
    dQ/da = -sum_c dQ/dw_c w_c (2 B_c + 2 M a)."""

    def __init__(
        self, cand: Candidates, zc: np.ndarray, values: np.ndarray, cfg, ridge: float = 0.0
    ) -> None:
        rel = cand.zs - zc  # zc: the candidates' z
        self.a = np.einsum("cd,cd->c", rel, rel)
        b = rel @ cand.la  # (C, da)
        self.b2 = (2.0 * b).T.copy()  # (da, C)
        self.m = cand.la.T @ cand.la
        self.v = values
        self.da = b.shape[1]
        # columns: 1, Q_c, B_c (da), Q_c B_c (da)
        self.basis = np.column_stack([np.ones(len(values)), values, b, values[:, None] * b])
        self.tau2, self.k = cfg.tau_k**2, cfg.k_neighbours
        self.w0, self.q0 = cfg.prior_weight, cfg.prior_q
        self.ridge = ridge
        self.r = action_line_offsets(cand.zs, zc, cand.la) if ridge > 0.0 else None

    def __call__(self, ua: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        da = self.da
        if da == 1:
            u = ua[:, :1]
            uam = u * self.m[0, 0]
            d2 = u * self.b2[0]  # explicit outer product: tiny inner dims are slow in BLAS
            d2 += self.a
            d2 += uam * u
        else:
            uam = ua @ self.m
            d2 = ua @ self.b2
            d2 += self.a
            d2 += (uam * ua).sum(axis=1)[:, None]
        within = d2 <= self.tau2
        if d2.shape[1] > self.k and np.count_nonzero(within) > self.k:  # the k nearest only
            kth = np.partition(d2, self.k - 1, axis=1)[:, self.k - 1 : self.k]
            within &= d2 <= kth
        np.negative(d2, out=d2)
        np.exp(d2, out=d2)
        d2 *= within  # d2 now holds the weights w
        if self.ridge > 0.0:
            qv, coef = local_linear(d2, self.v, self.r, self.w0, self.q0, self.ridge)
            cw = coef * d2
            return qv, -(cw @ self.b2.T) - 2.0 * cw.sum(axis=1)[:, None] * uam
        s = d2 @ self.basis  # sum w, sum w Q, sum w B, sum w Q B
        total = s[:, 0] + self.w0
        empty = total <= 0.0  # no neighbour (and no prior weight): Q0, flat
        if empty.any():
            total[empty] = 1.0
        qv = (s[:, 1] + self.w0 * self.q0) / total
        lin = s[:, 2 + da :] - qv[:, None] * s[:, 2 : 2 + da]
        lin += (s[:, 1] - qv * s[:, 0])[:, None] * uam
        lin *= (-2.0 / total)[:, None]
        if empty.any():
            qv[empty], lin[empty] = self.q0, 0.0
        return qv, lin


# ---------------------------------------------------------------- compiled kernels (numba)
# The same arithmetic as _BeamEvaluator / argsup_reference, per row instead of per matrix:
# results equal the reference up to floating-point summation order.


@njit(inline=True)
def _d2(ua, c, rel_a, b2, quad):
    """d2_c(a) = 2 a.B_c + A_c + a^T M a, in the reference's order of operations."""
    d = ua[0] * b2[0, c]
    for i in range(1, ua.shape[0]):
        d += ua[i] * b2[i, c]
    return d + rel_a[c] + quad


@njit(inline=True)
def _quad(ua, m, uam):
    """a^T M a; writes uam = a^T M."""
    da = ua.shape[0]
    for j in range(da):
        acc = 0.0
        for i in range(da):
            acc += ua[i] * m[i, j]
        uam[j] = acc
    quad = 0.0
    for i in range(da):
        quad += uam[i] * ua[i]
    return quad


@njit(inline=True)
def _beam_q(n_in, sel, win, b2, vals, k, w0, q0, tmp, uam, grad, sums):
    """Q(s, a) at one unit action from its candidates within tau_k: sel[:n_in] their d2_c(a),
    win[:n_in] their indices (ascending); writes dQ/da into ``grad``. w_c = exp(-d2_c) over
    the k nearest (kernel.py), B_c = b2[:, c] / 2, uam = a^T M (see _BeamEvaluator):
    dQ/da = -2 [sum_c w_c Q_c B_c - Q sum_c w_c B_c + (sum_c w_c Q_c - Q sum_c w_c) M a] / W.
    ``sums``: (2, da) scratch (no allocation per evaluation)."""
    da = b2.shape[0]
    cut = np.inf
    if n_in > k:  # the k nearest only (ties at the k-th included, as np.partition)
        cut = kth_smallest(sel, n_in, k - 1, tmp)
    s0 = 0.0
    s1 = 0.0
    for i in range(da):
        sums[0, i] = 0.0
        sums[1, i] = 0.0
    for t in range(n_in):
        d = sel[t]
        if d <= cut:
            c = win[t]
            w = kernel_weight(d)
            s0 += w
            s1 += w * vals[c]
            for i in range(da):
                bc = 0.5 * b2[i, c]
                sums[0, i] += w * bc
                sums[1, i] += w * (vals[c] * bc)
    total = s0 + w0
    q = weighted_mean(s1, total, w0, q0)
    if total <= 0.0:  # no neighbour (and no prior weight): Q0, flat
        for i in range(da):
            grad[i] = 0.0
        return q
    for i in range(da):
        grad[i] = (sums[1, i] - q * sums[0, i] + (s1 - q * s0) * uam[i]) * (-2.0 / total)
    return q


@njit  # not inlined: the default (ridge 0) path keeps the kernel's code as it was
def _beam_q_local(n_in, sel, win, b2, vals, k, w0, q0, tmp, uam, grad, rr, ridge, a, v):
    """_beam_q with the local-linear estimate (kernel.py; _BeamEvaluator with a ridge): the
    weighted normal equations over the k nearest, solved by Cholesky, then a second pass for
    dQ/da = -sum_c dQ/dw_c w_c (2 B_c + 2 M a) (kernel.py's dQ/dw_c). rr: the candidates' offsets
    from the action line; scratch a (p, p), v (3, p): beta, eta, x_c."""
    da, p = b2.shape[0], a.shape[0]
    cut = np.inf
    if n_in > k:
        cut = kth_smallest(sel, n_in, k - 1, tmp)
    beta, eta, x = v[0], v[1], v[2]
    a[:] = 0.0
    beta[:] = 0.0
    x[0] = 1.0
    for t in range(n_in):
        if sel[t] <= cut:
            c = win[t]
            w = kernel_weight(sel[t])
            x[1:] = rr[c]
            for i in range(p):
                beta[i] += w * x[i] * vals[c]
                for j in range(i + 1):
                    a[i, j] += w * x[i] * x[j]
    a[0, 0] += w0
    beta[0] += w0 * q0
    total = a[0, 0]
    for i in range(da):
        grad[i] = 0.0
    if total <= 0.0:  # no neighbour (and no prior weight): Q0, flat
        return q0
    for i in range(1, p):
        a[i, i] += ridge * total
    cholesky(a)  # reads the lower triangle only
    cholesky_solve(a, beta)
    eta[:] = 0.0
    eta[0] = 1.0
    cholesky_solve(a, eta)
    ridge_term = 0.0  # the ridge grows with W: dW/dw_c = 1
    for j in range(1, p):
        ridge_term += ridge * eta[j] * beta[j]
    for t in range(n_in):
        if sel[t] <= cut:
            c = win[t]
            lev, fit = eta[0], beta[0]
            for j in range(1, p):
                lev += eta[j] * rr[c, j - 1]
                fit += beta[j] * rr[c, j - 1]
            coef = kernel_weight(sel[t]) * (lev * (vals[c] - fit) - ridge_term)
            for i in range(da):
                grad[i] -= coef * (b2[i, c] + 2.0 * uam[i])
    return beta[0]


@njit
def _line_offsets(zs, z, ids, la, m, b2):
    """kernel.action_line_offsets for the candidate slots ``ids``: r_c = d_c - la alpha_c,
    alpha_c = M^-1 la^T d_c, d_c = z_c - zs (la^T d_c = -b2[:, c] / 2)."""
    nc, dz, da = len(ids), len(zs), la.shape[1]
    f = m.copy()
    cholesky(f)
    alpha = np.empty(da)
    rr = np.empty((nc, dz))
    for c in range(nc):
        for i in range(da):
            alpha[i] = -0.5 * b2[i, c]
        cholesky_solve(f, alpha)
        for j in range(dz):
            acc = z[ids[c], j] - zs[j]
            for i in range(da):
                acc -= la[j, i] * alpha[i]
            rr[c, j] = acc
    return rr


@njit
def _argsup_kernel(
    zs, z, ids, qtab, code, la, grid, pref, n_beams, beam_iters, resolution, tie_tol, tau2, k,
    w0, q0, h0, fractions, ridge,
):  # fmt: skip
    """Beam-search argsup over one state's candidate matrix (BeamSearch.argsup_reference):
    screen pref + grid, refine the n_beams best by normalised-gradient line searches
    (step fractions), ties to the beam nearest pref. Candidates: slots ``ids`` (their z from
    the memory's z, values from table ``code`` of qtab as kernel.table_code); rel_c = zs -
    z_c. Unit action.

    Each batch of actions (the screened ones; one line search's trials) is evaluated in one
    pass over the candidates that can reach it: the d2 of every (action, candidate) pair
    within tau_k goes to the action's row of (sel, win), in ascending candidate order, then
    _beam_q finishes each row (the k nearest, the weights, Q and dQ/da); ridge > 0:
    _beam_q_local (the local-linear estimate, kernel.py)."""
    nc, dz = len(ids), len(zs)
    da = la.shape[1]
    rel = np.empty(dz)  # zs - z_c of the candidate at hand
    vals = np.empty(nc)
    rel_a = np.empty(nc)
    b2 = np.empty((da, nc))
    for c in range(nc):
        vals[c] = table_value(qtab, code, ids[c])
        acc = 0.0
        for j in range(dz):
            rel[j] = zs[j] - z[ids[c], j]
            acc += rel[j] * rel[j]
        rel_a[c] = acc
        for i in range(da):
            acc = 0.0
            for j in range(dz):
                acc += rel[j] * la[j, i]
            b2[i, c] = 2.0 * acc
    m = la.T @ la
    p_ll = dz + 1 if ridge > 0.0 else 0  # local-linear scratch (none when off)
    rr = _line_offsets(zs, z, ids, la, m, b2) if ridge > 0.0 else np.empty((0, dz))
    ll_a = np.empty((p_ll, p_ll))  # normal equations
    ll_v = np.empty((3, p_ll))  # beta, eta, x
    ng = grid.shape[0] + 1
    nf = len(fractions)
    rows = max(ng, nf)
    sel = np.empty((rows, nc))  # per action of a batch: d2 of its candidates within tau_k
    win = np.empty((rows, nc), np.int64)  # ... and their indices
    n_in = np.zeros(rows, np.int64)
    quads = np.empty(rows)
    uams = np.empty((rows, da))
    tmp = np.empty(nc)  # scratch: the k-th smallest's heap, _prune_k's maxima
    heap = np.empty(max(k, 1))  # _prune_k's k-th smallest
    dmin = np.empty(nc)
    sub = np.empty(nc, np.int64)
    sums = np.empty((2, da))
    # |z(a) - z_c| changes by at most |la|_F |a - a'|: bounds which candidates a line search
    # of length h from a can bring within tau_k (the others are skipped, exactly)
    lnorm = np.sqrt(np.trace(m))
    tau = np.sqrt(tau2)
    pts = np.empty((ng, da))
    qg = np.empty(ng)
    gg = np.empty((ng, da))
    # one action dimension: candidate c is within tau_k only for a in [lo_c, hi_c] (the roots
    # of the quadratic d2_c(a) = tau_k^2, widened: a superset; the exact test is d2 <= tau2)
    lo = np.full(nc, -np.inf)
    hi = np.full(nc, np.inf)
    vert = np.empty(nc)  # the action nearest each candidate (the quadratic's vertex)
    if da == 1 and m[0, 0] > 0.0:
        t2 = tau2 * (1.0 + 1e-9) + 1e-12
        for c in range(nc):
            vert[c] = -b2[0, c] / (2.0 * m[0, 0])
            disc = b2[0, c] * b2[0, c] - 4.0 * m[0, 0] * (rel_a[c] - t2)
            if disc < 0.0:
                lo[c], hi[c] = np.inf, -np.inf  # never within
            else:
                root = np.sqrt(disc)
                lo[c] = (-b2[0, c] - root) / (2.0 * m[0, 0]) - 1e-9 * (1.0 + abs(b2[0, c]))
                hi[c] = (-b2[0, c] + root) / (2.0 * m[0, 0]) + 1e-9 * (1.0 + abs(b2[0, c]))
    for r in range(ng):
        pts[r] = pref if r == 0 else grid[r - 1]
        quads[r] = _quad(pts[r], m, uams[r])
    # screening, one action dimension: the rows in blocks of SCREEN_BLOCK adjacent grid
    # actions (the grid is ascending), each block over the candidates that can be among the
    # k nearest somewhere in [its first action, the next block's first] (_prune_k); the
    # preferred action is a block alone. The blocks' lists cover [-1, 1]: a line search
    # whose interval lies in one block starts from that block's list
    n_blk = (ng - 1 + SCREEN_BLOCK - 1) // SCREEN_BLOCK
    blk_ids = np.empty((n_blk, nc), np.int64)
    blk_n = np.zeros(n_blk, np.int64)
    blk_lo = np.empty(n_blk)
    blk_hi = np.empty(n_blk)
    blk_ub = np.empty(n_blk)
    if da == 1:
        r0 = 0
        while r0 < ng:
            r1 = 0 if r0 == 0 else min(r0 + SCREEN_BLOCK, ng) - 1  # rows r0..r1
            a_lo, a_hi = pts[r0, 0], pts[min(r1 + 1, ng - 1) if r0 > 0 else 0, 0]
            n_sub = 0
            for c in range(nc):  # branch-free: write always, keep if the intervals meet
                sub[n_sub] = c
                n_sub += (lo[c] <= a_hi) & (hi[c] >= a_lo)
            ub = np.inf
            if n_sub > k and m[0, 0] > 0.0:
                n_sub, ub = _prune_k(
                    sub, n_sub, a_lo, a_hi, rel_a, b2, vert, m[0, 0], k, tau2, tmp, dmin, heap
                )
            for t in range(n_sub):
                for r in range(r0, r1 + 1):
                    _keep(r, sub[t], pts, rel_a, b2, quads, tau2, ub, sel, win, n_in)
            if r0 > 0:
                j = (r0 - 1) // SCREEN_BLOCK
                blk_lo[j], blk_hi[j], blk_n[j], blk_ub[j] = a_lo, a_hi, n_sub, ub
                blk_ids[j, :n_sub] = sub[:n_sub]
            r0 = r1 + 1
    else:
        for c in range(nc):
            for r in range(ng):
                _keep(r, c, pts, rel_a, b2, quads, tau2, np.inf, sel, win, n_in)
    for r in range(ng):
        if ridge > 0.0:
            qg[r] = _beam_q_local(
                n_in[r], sel[r], win[r], b2, vals, k, w0, q0, tmp, uams[r], gg[r], rr, ridge,
                ll_a, ll_v,
            )  # fmt: skip
        else:
            qg[r] = _beam_q(n_in[r], sel[r], win[r], b2, vals, k, w0, q0, tmp, uams[r], gg[r], sums)
    order = np.argsort(-qg[1:], kind="mergesort")[:n_beams]  # stable, as the reference
    nb = len(order) + 1
    ua = np.empty((nb, da))
    qv = np.empty(nb)
    g = np.empty((nb, da))
    ua[0], qv[0], g[0] = pts[0], qg[0], gg[0]
    for b in range(1, nb):
        ua[b], qv[b], g[b] = pts[1 + order[b - 1]], qg[1 + order[b - 1]], gg[1 + order[b - 1]]
    h = np.full(nb, 2.0 * h0)
    trials = np.empty((nf, da))
    gt = np.empty((nf, da))
    for _ in range(beam_iters):
        any_active = False
        for b in range(nb):
            if da == 1:
                gn = abs(g[b, 0])
            else:
                gn = np.sqrt(np.sum(g[b] * g[b]))
            if not (h[b] >= resolution and gn > 0):
                continue
            any_active = True
            n_sub = 0
            ub = np.inf  # no candidate beyond it is among the k nearest (_prune_k)
            if da == 1:  # trials lie in [a, a + h] (or [a - h, a], by the gradient's sign):
                # the candidates whose interval meets it
                a_lo, a_hi = ua[b, 0], ua[b, 0]
                if g[b, 0] > 0.0:
                    a_hi = min(a_hi + h[b], 1.0)  # the trials are clipped to the box
                else:
                    a_lo = max(a_lo - h[b], -1.0)
                j = 0
                while j < n_blk and not (blk_lo[j] <= a_lo and a_hi <= blk_hi[j]):
                    j += 1
                if j < n_blk:  # within a screening block: its list (a superset) and bound
                    n_sub, ub = blk_n[j], blk_ub[j]
                    sub[:n_sub] = blk_ids[j, :n_sub]
                else:
                    for c in range(nc):  # branch-free, as in the screening
                        sub[n_sub] = c
                        n_sub += (lo[c] <= a_hi) & (hi[c] >= a_lo)
                if n_sub > k and m[0, 0] > 0.0:
                    n_sub, ub = _prune_k(
                        sub,
                        n_sub,
                        a_lo,
                        a_hi,
                        rel_a,
                        b2,
                        vert,
                        m[0, 0],
                        k,
                        tau2,
                        tmp,
                        dmin,
                        heap,
                    )
            else:
                quad = 0.0
                for i in range(da):
                    for j in range(da):
                        quad += ua[b, i] * m[i, j] * ua[b, j]
                reach = (tau * (1.0 + 1e-9) + lnorm * h[b]) ** 2 + 1e-9
                for c in range(nc):
                    if _d2(ua[b], c, rel_a, b2, quad) <= reach:
                        sub[n_sub] = c
                        n_sub += 1
            # the line search's trials h * fractions along the gradient, in one pass
            for f in range(nf):
                step = (h[b] / gn) * fractions[f]
                for i in range(da):
                    trials[f, i] = min(max(ua[b, i] + step * g[b, i], -1.0), 1.0)
                quads[f] = _quad(trials[f], m, uams[f])
                n_in[f] = 0
            for t in range(n_sub):
                for f in range(nf):
                    _keep(f, sub[t], trials, rel_a, b2, quads, tau2, ub, sel, win, n_in)
            best_q = -np.inf
            best_f = 0
            for f in range(nf):
                if ridge > 0.0:
                    qt = _beam_q_local(
                        n_in[f], sel[f], win[f], b2, vals, k, w0, q0, tmp, uams[f], gt[f], rr,
                        ridge, ll_a, ll_v,
                    )  # fmt: skip
                else:
                    qt = _beam_q(
                        n_in[f], sel[f], win[f], b2, vals, k, w0, q0, tmp, uams[f], gt[f], sums
                    )
                if qt > best_q or f == 0:  # first maximum, as argmax
                    best_q, best_f = qt, f
            if best_q > qv[b] + tie_tol:  # flat: stay (ties, mode 1)
                ua[b], qv[b], g[b] = trials[best_f], best_q, gt[best_f]
                h[b] = (2.0 * fractions[best_f]) * h[b]
            else:
                h[b] = h[b] / 64.0
        if not any_active:
            break
    top = qv.max()
    pick, best_d = 0, np.inf
    for b in range(nb):
        if qv[b] >= top - tie_tol:
            d = 0.0
            for i in range(da):
                d += (ua[b, i] - pref[i]) ** 2
            if d < best_d:
                pick, best_d = b, d
    return ua[pick].copy()


@njit
def _prune_k(sub, n_sub, a_lo, a_hi, rel_a, b2, vert, m00, k, tau2, tmp, dmin, heap):
    """Drop from sub[:n_sub] (n_sub > k) the candidates that cannot be among the k nearest
    (or within tau_k) at any action in [a_lo, a_hi] (one action dimension); returns the new
    count, the order kept. d2_c(a) = A_c + 2 B_c a + M a^2 is convex in a, so over the
    interval it is at most its larger endpoint value and at least its value at the clipped
    vertex. With U the k-th smallest of those maxima, every action of the interval has k
    candidates at d2 <= U, so a candidate whose minimum exceeds min(U, tau_k^2) is never
    used: every evaluation in the interval gives exactly the same result on the rest (slack
    1e-9: rounding never drops a used one). vert: each candidate's vertex -B_c / M. Returns
    (count, U with the slack): in the interval only candidates at d2 <= U can be used."""
    wid = 1e-9 * (1.0 + abs(a_lo) + abs(a_hi))
    a_lo, a_hi = a_lo - wid, a_hi + wid
    for t in range(n_sub):
        c = sub[t]
        f_lo = a_lo * b2[0, c] + rel_a[c] + m00 * a_lo * a_lo
        f_hi = a_hi * b2[0, c] + rel_a[c] + m00 * a_hi * a_hi
        v = min(max(vert[c], a_lo), a_hi)
        tmp[t] = max(f_lo, f_hi)
        dmin[t] = v * b2[0, c] + rel_a[c] + m00 * v * v
    u = kth_smallest(tmp, n_sub, k - 1, heap)
    ub = u + 1e-9 * (1.0 + abs(u))
    bound = min(tau2, u)
    bound += 1e-9 * (1.0 + abs(bound))
    n = 0
    for t in range(n_sub):  # branch-free: write always, keep if it can be used
        sub[n] = sub[t]
        n += dmin[t] <= bound
    return n, ub


@njit(inline=True)
def _keep(r, c, pts, rel_a, b2, quads, tau2, ub, sel, win, n_in):
    """Append candidate c to action r's row if d2_c(pts[r]) <= tau2 and <= ub (_prune_k's
    bound: beyond it c is not among the k nearest). Branch-free (whether a candidate is kept
    is unpredictable; a mispredicted branch costs more than the write): the entry is always
    written and the count grows only if kept; a row has room for every candidate."""
    d = _d2(pts[r], c, rel_a, b2, quads[r])
    i = n_in[r]
    sel[r, i], win[r, i] = d, c
    n_in[r] = i + ((d <= tau2) & (d <= ub))


@njit
def _finish_at_kernel(zs, la, action, centre, half, cand, new, z, alive, birth, cut, kept, k, r2):
    """BeamSearch._finish: z = zs + la @ unit(action), then the k nearest within r2 among the
    candidates (kept: only alive ones born before ``cut``), then ``new``, pushed in that order
    (as neighbours._finish over their concatenation, compiled)."""
    dz, da = la.shape
    u = np.empty(da)
    for i in range(da):
        u[i] = min(max((action[i] - centre[i]) / half[i], -1.0), 1.0)  # to_unit
    zq = np.empty(dz)
    for j in range(dz):
        acc = 0.0
        for i in range(da):
            acc += la[j, i] * u[i]
        zq[j] = zs[j] + acc
    hd = np.empty(k)
    hs = np.empty(k, np.int64)
    cnt = 0
    for c in cand:
        if c < 0 or (kept and not (alive[c] and birth[c] < cut)):
            continue
        d = sqdist(zq, z[c])
        if d <= r2:
            cnt = heap_push(hd, hs, cnt, k, d, c)
    for c in new:
        d = sqdist(zq, z[c])
        if d <= r2:
            cnt = heap_push(hd, hs, cnt, k, d, c)
    ids = np.empty(k, np.int64)
    d2 = np.empty(k)
    sorted_out(hd, hs, cnt, k, ids, d2)
    return ids, d2
