"""Kernel regression over instances and its analytic gradients (Sections 1.2 and 1.4).

With weights w_i = exp(-D_i^2), D_i^2 = (x - x_i)^T Sigma (x - x_i) = |z - z_i|^2 and an
optional prior pseudo-instance (weight w0, value Q0):

    Q(x) = (w0 Q0 + sum_i w_i Q_i) / (w0 + sum_i w_i)               (kernel regression)
    dQ/dQ_i = w_i / (w0 + sum_j w_j) = p_i                           (Section 1.2)
    dQ/dz = -2 sum_i p_i (Q_i - Q) (z - z_i)                         (for the argsup)
    dQ/dSigma = -sum_i p_i (Q_i - Q) du_i du_i^T,  du_i = u - u_i    (Section 1.4)

The last follows from dw_i/dSigma = -w_i du_i du_i^T and the quotient rule:
dQ/dSigma = sum_i (dw_i/dSigma)(Q_i - Q) / (w0 + sum_j w_j). An empty neighbourhood (and
w0 = 0) predicts Q0 with all gradients zero.
"""

from __future__ import annotations

import numpy as np

from ._jit import njit


def regress(
    d2: np.ndarray, values: np.ndarray, q0: float, w0: float
) -> tuple[np.ndarray, np.ndarray]:
    """Kernel regression for rows of squared distances ``d2`` (inf = no neighbour) and the
    matching instance ``values``; returns Q (rows,) and the normalised weights p (rows, k)."""
    w = np.exp(-d2)  # exp(-inf) = 0 masks missing neighbours
    total = w.sum(axis=-1) + w0
    empty = total <= 0.0
    safe = np.where(empty, 1.0, total)
    p = w / safe[..., None]
    q = (p * np.where(w > 0.0, values, 0.0)).sum(axis=-1) + (w0 / safe) * q0
    return np.where(empty, q0, q), p


def grad_z(p: np.ndarray, values: np.ndarray, q: np.ndarray, dz: np.ndarray) -> np.ndarray:
    """dQ/dz for rows: p (rows, k), values (rows, k), q (rows,), dz = z - z_i (rows, k, d)."""
    vals = np.where(p > 0.0, values, 0.0)
    coef = p * (vals - q[..., None])
    return -2.0 * np.einsum("...k,...kd->...d", coef, dz)


def grad_sigma(p: np.ndarray, values: np.ndarray, q: float, du: np.ndarray) -> np.ndarray:
    """dQ/dSigma (d, d) at one query: p (k,), values (k,), du = u - u_i (k, d)."""
    vals = np.where(p > 0.0, values, 0.0)
    coef = p * (vals - q)
    return -np.einsum("k,ki,kj->ij", coef, du, du)


_TABLE_CODE = {None: -1, "min": -2}  # table_code: an index, the mean (-1), the min (-2)


def table_code(table: int | str | None, n_tables: int) -> int:
    """table_value's ``code`` for a table as InstanceMemory.values names it: an index, the
    mean (None: -1) or the min ('min': -2) of the tables; 0 when there is one table."""
    return int(_TABLE_CODE.get(table, table)) if n_tables > 1 else 0


@njit(inline=True)
def table_value(qtab, code, s):
    """Q_s from value table ``code`` (>= 0), the mean of the tables (-1) or their min (-2)
    (InstanceMemory.values, compiled)."""
    if code >= 0:
        return qtab[code, s]
    if code == -1:
        v = 0.0
        for t in range(qtab.shape[0]):
            v += qtab[t, s]
        return v / qtab.shape[0]
    v = qtab[0, s]
    for t in range(1, qtab.shape[0]):
        v = min(v, qtab[t, s])
    return v


# ---------------------------------------------------------------- compiled kernel regression
# The formulas above in compiled form, written once and inlined into every kernel that
# predicts Q (q_function.py, argsup.py, size_bound.py). There are two summation forms: the TD
# update needs every p_i anyway and sums p_i Q_i (normalised_weights, normalised_value), a
# prediction divides once at the end (weighted_value, weighted_mean). They agree up to
# rounding; each kernel keeps the form it has, so that no result changes by a bit.


@njit(inline=True)
def kernel_weight(d2):
    """The weighting function w = exp(-D^2) of a squared kernel distance (Section 1.2)."""
    return np.exp(-d2)


@njit(inline=True)
def neighbour_weights(ids, d2, w0, w):
    """w_i into ``w`` for each neighbour column (0 where ids < 0: no neighbour); returns the
    total weight W = w0 + sum_i w_i, summed in column order."""
    total = w0
    for c in range(len(ids)):
        w[c] = kernel_weight(d2[c]) if ids[c] >= 0 else 0.0
        total += w[c]
    return total


@njit(inline=True)
def weighted_mean(acc, total, w0, q0):
    """Q = (sum_i w_i Q_i + w0 Q0) / W from acc = sum_i w_i Q_i and the total weight W; Q0
    where W = 0 (no neighbour and no prior weight)."""
    if total <= 0.0:
        return q0
    return (acc + w0 * q0) / total


@njit(inline=True)
def weighted_value(qtab, code, ids, d2, w0, q0):
    """Q at one query from its neighbour row (ids, d2; ids < 0: none), Q_i from value table
    ``code`` (table_value), in the divide-once form, without temporary arrays."""
    total = w0
    acc = 0.0
    for c in range(len(ids)):
        if ids[c] < 0:
            continue
        w = kernel_weight(d2[c])
        if w > 0.0:
            total += w
            acc += w * table_value(qtab, code, ids[c])
    return weighted_mean(acc, total, w0, q0)


@njit(inline=True)
def normalised_weights(w, total, w0, p):
    """p_i = dQ/dQ_i = w_i / W into ``p`` (all 0 where W = 0, Section 1.2); returns the
    prior's share p_0 = w0 / W (1 where W = 0, so that Q = Q0)."""
    if total > 0.0:
        for c in range(len(w)):
            p[c] = w[c] / total
        return w0 / total
    for c in range(len(w)):
        p[c] = w[c]
    return 1.0


@njit(inline=True)
def normalised_value(qtab, code, ids, p, p0, q0):
    """Q = sum_i p_i Q_i + p_0 Q0 from the normalised weights of slots ``ids``
    (normalised_weights), Q_i from value table ``code``."""
    q = 0.0
    for c in range(len(ids)):
        if p[c] > 0.0:  # ids[c] >= 0
            q += p[c] * table_value(qtab, code, ids[c])
    return q + p0 * q0


# ---------------------------------------------------------------- locally linear in the state
# Kernel regression averages instances from nearby states, so where Q changes along the state
# faster than across actions, the state the neighbours sit at decides the argsup, not the
# action. The correction carries each candidate's value to the query state along a slope
# fitted once per state (the local-linear estimator's bias correction, Fan & Gijbels 1996,
# with the slope shared by every action of that state): with d_c = z_c - zs (zs the query
# state at the centre action), alpha_c = M^-1 la^T d_c (M = la^T la) the candidate's action
# coordinate and r_c = d_c - la alpha_c its offset from the state's action line,
#
#     min_{b, g, h} sum_c w_c (Q_c - b - g.r_c - h.alpha_c)^2 + ridge W (|g|^2 + |h|^2),
#     w_c = exp(-|r_c|^2),  W = sum_c w_c,
#
# and the argsup regresses over Q_c - g.r_c. The action term h keeps a policy that acts
# differently in different states from looking like a slope along the state.


def _slope_design(d: np.ndarray, la: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(r, alpha, w) of the candidates' offsets d = z_c - zs (rows)."""
    alpha = np.linalg.solve(la.T @ la, la.T @ d.T).T
    r = d - alpha @ la.T
    return r, alpha, np.exp(-np.einsum("cd,cd->c", r, r))


def state_slope_shift_reference(
    zs: np.ndarray, zc: np.ndarray, values: np.ndarray, la: np.ndarray, ridge: float
) -> np.ndarray:
    """g.r_c for candidates at z ``zc`` (rows) with ``values``: what the locally linear
    correction subtracts (plain numpy; state_slope_shift is the compiled form)."""
    r, alpha, w = _slope_design(zc - zs, la)
    total = w.sum()
    if total <= 0.0:
        return np.zeros(len(values))
    x = np.column_stack([np.ones(len(values)), r, alpha])
    a = (x * w[:, None]).T @ x + ridge * total * np.diag(np.r_[0.0, np.ones(x.shape[1] - 1)])
    beta = np.linalg.solve(a, (x * w[:, None]).T @ values)
    return r @ beta[1 : 1 + r.shape[1]]


@njit(inline=True)
def _cholesky_solve(a, b):
    """Solve a x = b for a symmetric positive definite ``a`` (small: the slope fit's normal
    equations); overwrites ``a`` with its Cholesky factor and ``b`` with x."""
    n = len(b)
    for j in range(n):
        s = a[j, j]
        for k in range(j):
            s -= a[j, k] * a[j, k]
        a[j, j] = np.sqrt(s)
        for i in range(j + 1, n):
            s = a[i, j]
            for k in range(j):
                s -= a[i, k] * a[j, k]
            a[i, j] = s / a[j, j]
    for i in range(n):  # L y = b
        s = b[i]
        for k in range(i):
            s -= a[i, k] * b[k]
        b[i] = s / a[i, i]
    for i in range(n - 1, -1, -1):  # L^T x = y
        s = b[i]
        for k in range(i + 1, n):
            s -= a[k, i] * b[k]
        b[i] = s / a[i, i]


@njit
def state_slope_shift(zs, z, ids, values, la, ridge, shift):
    """state_slope_shift_reference, compiled: g.r_c into ``shift`` for the candidates in slots
    ``ids`` (their z from the memory's z) with ``values``; zeros where no weight."""
    nc, dz = len(ids), len(zs)
    da = la.shape[1]
    p = 1 + dz + da
    m = la.T @ la
    minv = np.empty((da, da))
    for i in range(da):  # M^-1 column by column (M is da x da, SPD: la has full rank)
        e = np.zeros(da)
        e[i] = 1.0
        mc = m.copy()
        _cholesky_solve(mc, e)
        minv[:, i] = e
    r = np.empty((nc, dz))
    row = np.empty(p)
    lat = np.empty(da)
    alpha = np.empty(da)
    a = np.zeros((p, p))
    b = np.zeros(p)
    for c in range(nc):
        for i in range(da):
            acc = 0.0
            for j in range(dz):
                acc += la[j, i] * (z[ids[c], j] - zs[j])
            lat[i] = acc
        for i in range(da):
            acc = 0.0
            for j in range(da):
                acc += minv[i, j] * lat[j]
            alpha[i] = acc
        d2 = 0.0
        for j in range(dz):
            acc = z[ids[c], j] - zs[j]
            for i in range(da):
                acc -= la[j, i] * alpha[i]
            r[c, j] = acc
            d2 += acc * acc
        w = kernel_weight(d2)
        row[0] = 1.0
        row[1 : 1 + dz] = r[c]
        row[1 + dz :] = alpha
        for i in range(p):
            b[i] += w * row[i] * values[c]
            for j in range(p):
                a[i, j] += w * row[i] * row[j]
    total = a[0, 0]
    if total <= 0.0:
        shift[:nc] = 0.0
        return
    for i in range(1, p):
        a[i, i] += ridge * total
    _cholesky_solve(a, b)
    for c in range(nc):
        acc = 0.0
        for j in range(dz):
            acc += b[1 + j] * r[c, j]
        shift[c] = acc
