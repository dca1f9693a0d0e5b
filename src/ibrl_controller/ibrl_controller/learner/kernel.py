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
# as fast as across actions, the states the neighbours sit at decide the argsup, not the
# actions. The local-linear estimator (Fan & Gijbels 1996) fits a slope along the state in
# every average instead: with r_c the offset of instance c from the query's action line
# (r_c = d_c - la M^-1 la^T d_c, d_c = z_c - zs, M = la^T la: the state part of z_c - z(s, a)
# for every a), x_c = (1, r_c) and the kernel weights w_c of the query (s, a),
#
#     min_{b, g} sum_c w_c (Q_c - b - g.r_c)^2 + w0 (Q0 - b)^2 + ridge W |g|^2,  W = w0 + sum w_c
#
# and Q(s, a) = b (plain kernel regression: ridge -> inf). With A = sum_c w_c x_c x_c^T (+ the
# prior in A_00, ridge W on the slope block), beta = (b, g) and eta = A^-1 e_0,
# dQ/dw_c = (eta.x_c)(Q_c - x_c.beta) - ridge eta_g.g (the ridge grows with W), which gives
# dQ/da through dw_c/da = -w_c dd2_c/da.


def action_line_offsets(zs: np.ndarray, zc: np.ndarray, la: np.ndarray) -> np.ndarray:
    """r_c (rows of zc): each instance's offset from the line {z(s, a)} through zs."""
    d = zc - zs
    return d - np.linalg.solve(la.T @ la, la.T @ d.T).T @ la.T


def local_linear(
    w: np.ndarray, values: np.ndarray, r: np.ndarray, w0: float, q0: float, ridge: float
) -> tuple[np.ndarray, np.ndarray]:
    """Local-linear Q (rows,) and dQ/dw_c (rows, C) for rows of kernel weights ``w`` over
    instances with ``values`` at offsets ``r`` (C, dz); Q0 and zero where no weight."""
    x = np.column_stack([np.ones(len(values)), r])
    p = x.shape[1]
    a = np.einsum("nc,ci,cj->nij", w, x, x)
    a[:, 0, 0] += w0
    total = a[:, 0, 0].copy()
    empty = total <= 0.0
    a[empty] = np.eye(p)
    a[:, np.arange(1, p), np.arange(1, p)] += ridge * total[:, None]
    rhs = w @ (x * values[:, None])
    rhs[:, 0] += w0 * q0
    beta = np.linalg.solve(a, rhs[..., None])[..., 0]
    eta = np.linalg.solve(a, np.broadcast_to(np.eye(p)[0], (len(w), p))[..., None])[..., 0]
    ridge_term = ridge * np.einsum("ni,ni->n", eta[:, 1:], beta[:, 1:])  # dW/dw_c = 1
    coef = (eta @ x.T) * (values[None, :] - beta @ x.T) - ridge_term[:, None]
    q = np.where(empty, q0, beta[:, 0])
    return q, np.where(empty[:, None], 0.0, coef)


@njit(inline=True)
def cholesky(a):
    """In place: the lower Cholesky factor of a small symmetric positive definite ``a``."""
    n = a.shape[0]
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


@njit(inline=True)
def cholesky_solve(f, b):
    """In place: b <- A^-1 b from A's lower Cholesky factor ``f`` (cholesky)."""
    n = len(b)
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= f[i, k] * b[k]
        b[i] = s / f[i, i]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for k in range(i + 1, n):
            s -= f[k, i] * b[k]
        b[i] = s / f[i, i]
