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


@njit(inline=True)
def table_value(qtab, code, s):
    """Q_s from value table ``code`` (>= 0), the mean of the tables (-1) or their min (-2)
    (QFunction.values_of, compiled)."""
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
