"""The learned vehicle model: a dynamic Bayesian network with linear-Gaussian nodes (Section 2).

Each next-state variable s'_j is a node whose parents are a configured set of *basis terms* of
the current state and action (prior knowledge of the structure; Russell et al. 1994), and

    s'_j = theta_j . phi_j(s, a) + noise_j,     noise_j ~ N(0, sigma_j^2)

so learning the DBN's parameters is multivariate linear regression (the paper: "for our linear
models, learning is then an application of multivariate linear regression"), done online by
recursive least squares, one estimator per node. The reward is a node too (the agent is given
no reward model): r = theta_r . phi_r(s, a, s') with parents that may be next-state variables
(written with a prime, e.g. sq(lateral_offset')), plus a separately learned terminal reward (the
off-road penalty) used when the terminal predicate holds for the predicted s'.

Structure lines (config/planner.yaml): ``"heading_error' <- heading_error, steering, curvature"``.
Terms: ``x``, ``sq(x)``, ``abs(x)``, ``x*y``; a constant (bias) term is always added.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

_NAME = r"[A-Za-z_][A-Za-z0-9_]*'?"
_FN = re.compile(rf"^(sq|abs)\(\s*({_NAME})\s*\)$")
_PROD = re.compile(rf"^({_NAME})\s*\*\s*({_NAME})$")
_COND = re.compile(r"^(.+?)\s*(>=|<=|>|<)\s*([-+0-9.eE]+)$")


# ---------------------------------------------------------------------------- basis terms
@dataclass(frozen=True)
class Term:
    """One basis function of a node's parents: op over (source, index) arguments.
    source: 's' current state, 'a' action, 'n' next state (reward node only)."""

    text: str
    op: str  # id | sq | abs | prod
    args: tuple[tuple[str, int], ...]

    def __call__(self, S: np.ndarray, A: np.ndarray, N: np.ndarray | None = None) -> np.ndarray:
        src = {"s": S, "a": A, "n": N}
        vals = [src[k][:, i] for k, i in self.args]
        if self.op == "sq":
            return vals[0] ** 2
        if self.op == "abs":
            return np.abs(vals[0])
        if self.op == "prod":
            return vals[0] * vals[1]
        return vals[0]


def _variable(name: str, state_names, action_names, allow_next: bool) -> tuple[str, int]:
    if name.endswith("'"):
        base = name[:-1]
        if not allow_next:
            raise ValueError(f"term {name!r}: next-state parents are allowed for reward only")
        if base not in state_names:
            raise ValueError(f"term {name!r}: unknown state variable {base!r}")
        return "n", state_names.index(base)
    if name in state_names:
        return "s", state_names.index(name)
    if name in action_names:
        return "a", action_names.index(name)
    raise ValueError(
        f"term {name!r}: unknown variable; state: {list(state_names)}, action: {list(action_names)}"
    )


def parse_term(text: str, state_names, action_names, allow_next: bool = False) -> Term:
    t = text.strip()

    def var(name):
        return _variable(name, state_names, action_names, allow_next)

    if m := _FN.match(t):
        return Term(t, m.group(1), (var(m.group(2)),))
    if m := _PROD.match(t):
        return Term(t, "prod", (var(m.group(1)), var(m.group(2))))
    if re.fullmatch(_NAME, t):
        return Term(t, "id", (var(t),))
    raise ValueError(f"term {text!r}: expected x, sq(x), abs(x) or x*y")


def parse_structure(lines, state_names, action_names) -> dict[str, list[str]]:
    """``["y' <- y, e", "reward <- sq(y')"]`` or a mapping -> {node: [term texts]}."""
    if isinstance(lines, dict):
        items = [(str(k), list(v)) for k, v in lines.items()]
    else:
        items = []
        for line in lines:
            if "<-" not in line:
                raise ValueError(f'structure line {line!r}: expected "node\' <- term, term"')
            head, tail = line.split("<-", 1)
            items.append((head.strip(), [p for p in (s.strip() for s in tail.split(",")) if p]))
    out: dict[str, list[str]] = {}
    for node, parents in items:
        node = node.rstrip("'")
        if node != "reward" and node not in state_names:
            raise ValueError(f"structure: unknown node {node!r}; state: {list(state_names)}")
        if node in out:
            raise ValueError(f"structure: node {node!r} given twice")
        for p in parents:  # validates every term now, naming the bad one
            parse_term(p, state_names, action_names, allow_next=node == "reward")
        out[node] = parents
    return out


def parse_terminal(text: str, state_names) -> list[tuple[Term, str, float]]:
    """``"abs(lateral_offset) > 2.0 or ..."``: conditions on the predicted next state."""
    conds = []
    for part in (p.strip() for p in text.split(" or ")) if text.strip() else []:
        m = _COND.match(part)
        if not m:
            raise ValueError(f"terminal condition {part!r}: expected '<term> > <number>'")
        term = parse_term(m.group(1).replace("'", ""), state_names, ())
        conds.append((term, m.group(2), float(m.group(3))))
    return conds


# ---------------------------------------------------------------------------- estimator
@dataclass
class RLS:
    """Recursive least squares with forgetting factor lam and ridge prior P0 = I / ridge:
    theta minimises sum_t lam^(T-t) (y_t - theta . phi_t)^2 + ridge lam^T |theta|^2, so a parent
    that never varies leaves P bounded by 1/ridge instead of a singular normal matrix."""

    p: int
    ridge: float = 1e-3
    lam: float = 1.0
    theta: np.ndarray = field(init=False)
    P: np.ndarray = field(init=False)
    n: int = 0
    var: float = 0.0  # running residual variance sigma^2 (a-priori errors)

    def __post_init__(self) -> None:
        self.theta = np.zeros(self.p)
        self.P = np.eye(self.p) / self.ridge
        self._p_max = 1.0 / self.ridge  # wind-up guard under forgetting

    def update(self, phi: np.ndarray, y: float, rate: float) -> tuple[float, np.ndarray]:
        """One observation; returns (a-priori error, delta theta)."""
        err = y - float(self.theta @ phi)
        Pphi = self.P @ phi
        k = Pphi / (self.lam + float(phi @ Pphi))
        dtheta = k * err
        self.theta = self.theta + dtheta
        self.P = (self.P - np.outer(k, Pphi)) / self.lam
        self.P = 0.5 * (self.P + self.P.T)
        if self.lam < 1.0 and np.max(np.diag(self.P)) > self._p_max:  # no excitation: cap
            self.P *= self._p_max / np.max(np.diag(self.P))
        self.n += 1
        self.var = err * err if self.n == 1 else self.var + rate * (err * err - self.var)
        return err, dtheta


# ---------------------------------------------------------------------------- the model
@dataclass
class ModelUpdate:
    """What one observation changed: per-node delta theta (Figure 2 step (3): Delta_Theta_M)."""

    errors: np.ndarray  # a-priori one-step errors of the next-state nodes (raw units)
    reward_error: float
    dtheta: list[np.ndarray]
    dtheta_reward: np.ndarray
    relative_change: float  # max_j |dtheta_j| / (|theta_j| + eps)


class DBNModel:
    """Linear-Gaussian DBN over (s, a) -> (s', r); batch prediction of the mean."""

    def __init__(
        self,
        state_names,
        action_names,
        structure=None,
        terminal: str = "",
        ridge: float = 1e-3,
        forgetting: float = 1.0,
        error_rate: float = 0.01,
        state_scale=None,
        reward_max: float = np.inf,
    ) -> None:
        self.state_names, self.action_names = tuple(state_names), tuple(action_names)
        ds, da = len(self.state_names), len(self.action_names)
        if not 0.0 < forgetting <= 1.0:
            raise ValueError(f"forgetting={forgetting}: must be in (0, 1]")
        if ridge <= 0.0:
            raise ValueError(f"ridge={ridge}: must be > 0 (the RLS prior P0 = I / ridge)")
        spec = parse_structure(structure or {}, self.state_names, self.action_names)
        default = list(self.state_names) + list(self.action_names)  # unlisted: full linear
        self.parents = {n: spec.get(n, default) for n in self.state_names}
        self.parents["reward"] = spec.get("reward", default)
        self.terms = {
            n: [parse_term(t, self.state_names, self.action_names, n == "reward") for t in ps]
            for n, ps in self.parents.items()
        }
        self.reward_uses_next = any(k == "n" for t in self.terms["reward"] for k, _ in t.args)
        self.terminal_conditions = parse_terminal(terminal, self.state_names)
        self.nodes = [RLS(len(self.terms[n]) + 1, ridge, forgetting) for n in self.state_names]
        self.reward_node = RLS(len(self.terms["reward"]) + 1, ridge, forgetting)
        self.terminal_reward: float | None = None  # running mean of observed terminal rewards
        self.terminal_count = 0
        self.error_rate = error_rate
        scale = np.ones(ds) if state_scale is None else np.asarray(state_scale, float)
        if scale.shape != (ds,) or not np.all(scale > 0):
            raise ValueError(f"state_scale: need {ds} positive values, got {state_scale}")
        self.state_scale = scale
        if np.isnan(reward_max):
            raise ValueError("reward_max: must be a number (inf: no bound)")
        self.reward_max = float(reward_max)  # the task's reward bound: no prediction above it
        self.ms_error = 0.0  # running mean squared one-step error, scaled units
        self.transitions = 0
        self.version = 0
        self.reward_low = np.inf  # observed reward range (value bounds for planning)
        self.reward_high = -np.inf
        self.last_update: ModelUpdate | None = None
        self.state_dim, self.action_dim = ds, da

    # ------------------------------------------------------------------ features
    def _design(self, node: str, S, A, N=None) -> np.ndarray:
        cols = [t(S, A, N) for t in self.terms[node]]
        return np.column_stack([np.ones(len(S)), *cols]) if cols else np.ones((len(S), 1))

    # ------------------------------------------------------------------ learning
    def observe(self, s, a, r: float, s2, terminal: bool) -> ModelUpdate:
        """Figure 2 step (3): update the model with one real transition."""
        S, A, N = s[None], a[None], s2[None]
        errs, dth = np.zeros(self.state_dim), []
        rel = 0.0
        for j, (name, node) in enumerate(zip(self.state_names, self.nodes, strict=True)):
            phi = self._design(name, S, A)[0]
            errs[j], d = node.update(phi, float(s2[j]), self.error_rate)
            dth.append(d)
            rel = max(rel, float(np.linalg.norm(d) / (np.linalg.norm(node.theta) + 1e-9)))
        self.reward_low, self.reward_high = min(self.reward_low, r), max(self.reward_high, r)
        if terminal:  # the off-road penalty: learned as its own (constant) node
            self.terminal_count += 1
            if self.terminal_reward is None:
                self.terminal_reward = float(r)
            else:
                self.terminal_reward += (r - self.terminal_reward) / min(self.terminal_count, 100)
            r_err, d_r = 0.0, np.zeros(self.reward_node.p)
        else:
            r_err, d_r = self.reward_node.update(
                self._design("reward", S, A, N)[0], float(r), self.error_rate
            )
        e2 = float(np.mean((errs / self.state_scale) ** 2))
        self.ms_error = (
            e2 if self.transitions == 0 else self.ms_error + self.error_rate * (e2 - self.ms_error)
        )
        self.transitions += 1
        self.version += 1
        self.last_update = ModelUpdate(errs, r_err, dth, d_r, rel)
        return self.last_update

    # ------------------------------------------------------------------ prediction
    def predict(self, S, A) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Mean next states (m, ds), rewards (m,) and predicted-terminal flags (m,) for rows
        of S (m, ds), A (m, da). The paper plans with the model's mean (Section 3)."""
        S = np.atleast_2d(np.asarray(S, float))
        A = np.atleast_2d(np.asarray(A, float))
        N = np.column_stack(
            [self._design(n, S, A) @ node.theta for n, node in zip(self.state_names, self.nodes)]
        )
        R = self._design("reward", S, A, N) @ self.reward_node.theta
        T = self.is_terminal(N)
        if self.terminal_reward is not None:
            R = np.where(T, self.terminal_reward, R)
        return N, np.minimum(R, self.reward_max), T

    def is_terminal(self, N: np.ndarray) -> np.ndarray:
        out = np.zeros(len(N), bool)
        empty = np.zeros((len(N), 0))
        for term, op, v in self.terminal_conditions:
            x = term(N, empty)
            out |= {">": x > v, ">=": x >= v, "<": x < v, "<=": x <= v}[op]
        return out

    def outcome_change(self, S, A, update: ModelUpdate | None = None):
        """Effect of a parameter change (`update`, default the last) on the predicted outcome
        of rows (S, A): |phi_j . dtheta_j| per next-state node (m, ds), scaled, and |delta r|
        (m,). The model-change term of generalized prioritized sweeping (Andre et al. 1997)."""
        u = self.last_update if update is None else update
        if u is None:
            return np.zeros((len(S), self.state_dim)), np.zeros(len(S))
        dS = np.column_stack(
            [np.abs(self._design(n, S, A) @ d) for n, d in zip(self.state_names, u.dtheta)]
        )
        N, _, _ = self.predict(S, A)
        dR = np.abs(self._design("reward", S, A, N) @ u.dtheta_reward)
        return dS / self.state_scale, dR

    # ------------------------------------------------------------------ diagnostics
    @property
    def residual_std(self) -> np.ndarray:
        return np.sqrt([node.var for node in self.nodes])

    @property
    def reward_std(self) -> float:
        return float(np.sqrt(self.reward_node.var))

    @property
    def error(self) -> float:
        """Running RMS one-step prediction error of s', in scaled units (PlannerStats)."""
        return float(np.sqrt(self.ms_error))

    def coefficients(self) -> dict[str, dict[str, float]]:
        """{node: {term: theta}} (docs, inspection)."""
        out = {}
        for name, node in [*zip(self.state_names, self.nodes), ("reward", self.reward_node)]:
            out[name] = dict(zip(["1", *self.parents[name]], node.theta.tolist()))
        return out
