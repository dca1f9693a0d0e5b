"""Input scaling and the learned metric Sigma of the weighting function (Section 1.4).

w(x, y) = exp(-(x - y)^T Sigma (x - y)) is evaluated in scaled units u = (x - offset) / scale.
Sigma = L^T L, so in whitened coordinates z = L u the kernel distance is Euclidean and the
kd-tree can index z directly. Sigma's TD updates are accumulated in ``pending`` and folded into
the committed (L, tree) every ``metric_commit_every`` steps, after projecting the eigenvalues to
[sigma_min_eig, sigma_max_eig] (keeps Sigma symmetric positive definite). State variables found
irrelevant (relevance.py) are held at sigma_min_eig in the committed Sigma; their learned entries
stay in ``pending``.
"""

from __future__ import annotations

import numpy as np

from ._jit import njit
from .config import LearnerConfig


class InputScaler:
    """u = (x - offset) / scale per dimension. Actions always use their box (scaled to [-1, 1]).
    States use configured ranges where finite ('ranges'), else running Welford statistics
    ('running': u = (x - mean) / (2 std)), frozen after ``scaling_warmup`` samples."""

    def __init__(
        self,
        state_low: np.ndarray | None,
        state_high: np.ndarray | None,
        action_low: np.ndarray,
        action_high: np.ndarray,
        mode: str,
        warmup: int,
        warp: str = "none",
    ) -> None:
        ds, da = _dim(state_low, state_high), len(action_low)
        self.state_dim, self.action_dim = ds, da
        self.warp = warp  # none | signed_sqrt (state part only: the argsup needs actions linear)
        finite = (
            state_low is not None
            and state_high is not None
            and bool(np.all(np.isfinite(state_low)) and np.all(np.isfinite(state_high)))
        )
        if mode == "auto":
            mode = "ranges" if finite else "running"
        if mode == "ranges" and not finite:
            raise ValueError("scaling='ranges' needs finite state_low and state_high")
        self.mode = mode
        self.warmup = int(warmup)
        a_lo, a_hi = np.asarray(action_low, float), np.asarray(action_high, float)
        self.offset = np.zeros(ds + da)
        self.scale = np.ones(ds + da)
        self.offset[ds:] = 0.5 * (a_lo + a_hi)
        self.scale[ds:] = np.maximum(0.5 * (a_hi - a_lo), 1e-12)
        if mode == "ranges":
            lo, hi = np.asarray(state_low, float), np.asarray(state_high, float)
            self.offset[:ds] = 0.5 * (lo + hi)
            self.scale[:ds] = np.maximum(0.5 * (hi - lo), 1e-12)
        # Welford running statistics of the state part
        self.count = 0
        self.mean = np.zeros(ds)
        self.m2 = np.zeros(ds)
        self.frozen = mode != "running"

    def observe(self, state: np.ndarray) -> bool:
        """Feed one state; returns True when the scale changed (the caller re-indexes)."""
        if self.frozen:
            return False
        self.count += 1
        delta = state - self.mean
        self.mean += delta / self.count
        self.m2 += delta * (state - self.mean)
        if self.count < self.warmup:
            return False
        std = np.sqrt(self.m2 / max(self.count - 1, 1))
        ds = self.state_dim
        self.offset[:ds] = self.mean
        self.scale[:ds] = np.where(std > 1e-9, 2.0 * std, 1.0)
        self.frozen = True
        return True

    def transform(self, x: np.ndarray) -> np.ndarray:
        """Scaled coordinates u of inputs x = [s, a] (rows or one vector)."""
        u = (x - self.offset) / self.scale
        if self.warp == "none":
            return u
        u[..., : self.state_dim] = self._warp(u[..., : self.state_dim])
        return u

    def transform_states(self, states: np.ndarray) -> np.ndarray:
        """The state part of `transform` for states alone (rows or one vector)."""
        ds = self.state_dim
        u = (states - self.offset[:ds]) / self.scale[:ds]
        return u if self.warp == "none" else self._warp(u)

    @staticmethod
    def _warp(u: np.ndarray) -> np.ndarray:
        """sign(u) sqrt(|u|): equal kernel widths in u are finer in x near 0, coarser far out."""
        return np.sign(u) * np.sqrt(np.abs(u))

    def state_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("offset", "scale", "count", "mean", "m2", "frozen")}

    def load_state_dict(self, s: dict) -> None:
        self.offset, self.scale = np.array(s["offset"], float), np.array(s["scale"], float)
        self.mean, self.m2 = np.array(s["mean"], float), np.array(s["m2"], float)
        self.count, self.frozen = int(s["count"]), bool(s["frozen"])


def _dim(lo: np.ndarray | None, hi: np.ndarray | None) -> int:
    arr = lo if lo is not None else hi
    if arr is None:
        raise ValueError("state bounds give no dimension")
    return len(arr)


class Metric:
    """The shared Sigma (Section 1.4): committed (used by the kernel and the tree) and pending
    (accumulating TD gradient steps until the next commit)."""

    def __init__(self, dim: int, cfg: LearnerConfig, action_dim: int = 0) -> None:
        self.dim = dim
        self.mode = cfg.sigma_mode
        self.lr = cfg.sigma_lr
        self.log_step = cfg.sigma_step == "log"
        self.max_step = cfg.sigma_max_step
        self.lo, self.hi = cfg.sigma_min_eig, cfg.sigma_max_eig
        self.commit_every, self.commit_tol = cfg.metric_commit_every, cfg.metric_commit_tol
        bw = np.full(dim, cfg.bandwidth)
        if action_dim and cfg.action_bandwidth > 0.0:
            bw[dim - action_dim :] = cfg.action_bandwidth
        sigma0 = np.diag(1.0 / bw**2)
        self.sigma = self._project(sigma0)
        self.L = self._factor(self.sigma, self.mode)
        self.pending = self.sigma.copy()
        self.steps_since_commit = 0
        self.kept = np.ones(dim, bool)  # False: held at sigma_min_eig (an irrelevant variable)

    def set_kept(self, kept: np.ndarray) -> bool:
        """Hold the dimensions where ``kept`` is False at sigma_min_eig (no cross terms) and
        commit; True if L changed (the caller re-indexes)."""
        kept = np.asarray(kept, bool).reshape(self.dim)
        if np.array_equal(kept, self.kept):
            return False
        self.kept = kept.copy()
        self.sigma = self._masked(self._project(self.pending))
        self.L = self._factor(self.sigma, self.mode)
        return True

    def _masked(self, s: np.ndarray) -> np.ndarray:
        """A copy of s with the dropped dimensions held at sigma_min_eig."""
        drop = ~self.kept
        s = s.copy()
        s[drop, :] = 0.0
        s[:, drop] = 0.0
        s[drop, drop] = self.lo
        return s

    def td_step(self, alpha: float, error: float, grad: np.ndarray) -> None:
        """Sigma += lr * alpha * E * dQ/dSigma (paper's Sigma update, E = target - Q),
        bounded to ``sigma_max_step`` * ||Sigma|| per step."""
        if self.mode == "off" or self.lr == 0.0:
            return
        step = self.lr * alpha * error * grad
        if self.mode == "diagonal":
            step = np.diag(np.diag(step))
        norm, cap = np.linalg.norm(step), self.max_step * np.linalg.norm(self.pending)
        if norm > cap:
            step *= cap / norm
        self.pending += 0.5 * (step + step.T)
        self.steps_since_commit += 1

    def td_step_terms(self, alpha: float, error: float, coef: np.ndarray, du: np.ndarray) -> None:
        """td_step with dQ/dSigma = -sum_i coef_i du_i du_i^T (kernel.grad_sigma, coef_i =
        p_i (Q_i - Q)): the numpy form of td_step_gram."""
        self.td_step_gram(alpha, error, np.einsum("k,ki,kj->ij", coef, du, du))

    def td_step_gram(self, alpha: float, error: float, gram: np.ndarray) -> None:
        """td_step with dQ/dSigma = -gram (gram = sum_i coef_i du_i du_i^T, from the compiled
        TD update); the diagonal mode uses only its diagonal."""
        if self.mode == "off" or self.lr == 0.0:
            return
        if self.mode != "diagonal":
            self.td_step(alpha, error, -gram)
            return
        if self.log_step:
            _diagonal_log_step(self.pending, gram, self.lr * alpha * error, self.max_step)
        else:
            _diagonal_step(self.pending, gram, self.lr * alpha * error, self.max_step)
        self.steps_since_commit += 1

    def maybe_commit(self, force: bool = False) -> bool:
        """Fold pending into committed when due and changed enough; True if L changed."""
        if self.mode == "off" and not force:
            return False
        if not force and self.steps_since_commit < self.commit_every:
            return False
        self.steps_since_commit = 0
        self.pending = self._project(self.pending)
        new = self._masked(self.pending)
        change = np.linalg.norm(new - self.sigma) / np.linalg.norm(self.sigma)
        if change <= self.commit_tol and not force:
            return False
        self.sigma, self.L = new, self._factor(new, self.mode)
        return True

    def _project(self, s: np.ndarray) -> np.ndarray:
        s = 0.5 * (s + s.T)
        if self.mode != "full":
            return np.diag(np.clip(np.diag(s), self.lo, self.hi))
        vals, vecs = np.linalg.eigh(s)
        return (vecs * np.clip(vals, self.lo, self.hi)) @ vecs.T

    @staticmethod
    def _factor(s: np.ndarray, mode: str) -> np.ndarray:
        if mode != "full":  # diagonal Sigma: z keeps the input's axes
            return np.diag(np.sqrt(np.diag(s)))
        vals, vecs = np.linalg.eigh(s)
        return (vecs * np.sqrt(np.maximum(vals, 0.0))).T  # L^T L = Sigma

    def state_dict(self) -> dict:
        return {
            "sigma": self.sigma,
            "L": self.L,
            "pending": self.pending,
            "steps_since_commit": self.steps_since_commit,
            "kept": self.kept,
        }

    def load_state_dict(self, s: dict) -> None:
        self.sigma, self.L = np.array(s["sigma"], float), np.array(s["L"], float)
        self.pending = np.array(s["pending"], float)
        self.steps_since_commit = int(s["steps_since_commit"])
        self.kept = np.array(s.get("kept", np.ones(self.dim, bool)), bool).reshape(self.dim)


@njit
def _diagonal_step(pending, gram, scale, max_step):
    """td_step_gram's diagonal mode in place: step = scale * -diag(gram) (the diagonal of the
    full step), bounded to max_step * ||pending|| (pending stays diagonal in this mode)."""
    d = pending.shape[0]
    norm2 = 0.0
    cap2 = 0.0
    for i in range(d):
        norm2 += (scale * gram[i, i]) ** 2
        cap2 += pending[i, i] ** 2
    shrink = 1.0
    if norm2 > cap2 * max_step * max_step:
        shrink = max_step * np.sqrt(cap2) / np.sqrt(norm2)
    for i in range(d):
        pending[i, i] += (scale * -gram[i, i]) * shrink


@njit
def _diagonal_log_step(pending, gram, scale, max_step):
    """The diagonal step on log Sigma_jj, in place: dQ/dlog Sigma_jj = Sigma_jj dQ/dSigma_jj =
    -Sigma_jj gram_jj is dimensionless (a squared kernel-unit distance), so one step size suits
    every bandwidth; each entry changes by at most a factor exp(+-max_step) per step."""
    for i in range(pending.shape[0]):
        step = -scale * gram[i, i] * pending[i, i]
        step = min(max(step, -max_step), max_step)
        pending[i, i] *= np.exp(step)
