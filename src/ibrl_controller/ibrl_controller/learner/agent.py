"""The learning agent: DoIBRLStep of Figure 1 (Forbes & Andre, Section 1.1).

    step(s_t, r_{t-1}) -> a_t
      (1) a_t = argsup_a Q(s_t, a) w.p. 1 - epsilon(t), else a random action
      (2) ObservedValue = r_{t-1} + gamma Q(s_t, a_t)           (r_{t-1} if s_t is terminal)
      (3) E = ObservedValue - Q(s_{t-1}, a_{t-1})               (sign as in Eq. 2)
      (5-6) Q_i += alpha(t) E w_i / sum_j w_j  for the neighbours of (s_{t-1}, a_{t-1})
      (7) store (s_{t-1}, a_{t-1}) with Q = ObservedValue, if the density / error gates pass
      (8) keep (s_t, a_t) and its neighbours for the next step

Double estimator (``value_estimator: double``): two value tables on the same instances; each
step a coin picks table X_t, which selects a_t (argsup Q_{X_t}), while the other table evaluates
Q(s_t, a_t) in the target; that target updates the table the previous step picked, X_{t-1}.
Where the coins agree this is van Hasselt's double Q-learning; where they differ the updated
table evaluates the other's argsup. Both keep selection and evaluation apart, which removes the
maximisation bias that the argsup over a noisy kernel estimate amplifies ('clipped' evaluates
with min(Q_A, Q_B) instead). Acting greedily uses the mean of the tables.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import checkpoint
from .argsup import Candidates
from .config import LearnerConfig
from .q_function import QFunction, check_array, check_scalar
from .relevance import Relevance
from .schedules import Schedule


@dataclass
class _Previous:
    """What step (8) keeps: the last state-action, its table and its neighbours."""

    x: np.ndarray
    table: int | None
    ids: np.ndarray
    d2: np.ndarray
    structure_version: int
    cand: Candidates | None = None  # the beam's candidates at s (exact refresh, argsup.py)


# the LearnerStats counters a checkpoint keeps
_SAVED_STATS = ("steps", "episodes", "updates", "stored", "explored", "last_td_error",
                "mean_abs_td_error")  # fmt: skip


@dataclass
class LearnerStats:
    steps: int = 0
    episodes: int = 0
    updates: int = 0
    stored: int = 0
    explored: int = 0
    last_td_error: float = 0.0
    mean_abs_td_error: float = 0.0  # exponential moving average (0.01)
    extra: dict = field(default_factory=dict)


class IBRLLearner:
    """Instance-based RL learner (no ROS). Raw states/actions in the environment's units."""

    def __init__(
        self,
        state_dim: int,
        action_low,
        action_high,
        config: LearnerConfig | dict | None = None,
        state_low=None,
        state_high=None,
        seed: int | np.random.Generator = 0,
    ) -> None:
        if isinstance(config, dict) or config is None:
            config = LearnerConfig.from_dict(config or {})
        self.cfg = config
        self.q = QFunction(state_dim, action_low, action_high, config, state_low, state_high)
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self.alpha_schedule = Schedule.from_config(config, "alpha")
        self.epsilon_schedule = Schedule.from_config(config, "epsilon")
        self.t = 0  # control steps taken (learning)
        self.episode = 0  # episodes begun
        self.stats = LearnerStats()
        self._prev: _Previous | None = None
        self._prev_action: np.ndarray | None = None
        self.relevance = Relevance(
            state_dim, self.q.action_dim, config.relevance_t, config.relevance_effect,
            config.relevance_warmup, config.relevance_every,
        )  # fmt: skip
        # eligibility trace: the neighbour sets of earlier steps (slots, weights, birth stamps)
        n, k = max(config.trace_length - 1, 0), config.k_neighbours
        self._trace_ids = np.full((n, k), -1, np.int64)
        self._trace_w = np.zeros((n, k))
        self._trace_birth = np.zeros((n, k), np.int64)

    # ------------------------------------------------------------------ schedules
    @property
    def alpha(self) -> float:
        return self.alpha_schedule.value(self.t, self.episode)

    @property
    def epsilon(self) -> float:
        return self.epsilon_schedule.value(self.t, self.episode)

    @property
    def state_dim(self) -> int:
        return self.q.state_dim

    @property
    def action_dim(self) -> int:
        return self.q.action_dim

    # ------------------------------------------------------------------ episodes
    def begin_episode(self) -> None:
        """Forget the previous state-action (no bootstrap across episodes)."""
        self._end_episode()
        self.episode += 1
        self.stats.episodes = self.episode

    def step(
        self,
        state,
        reward: float = 0.0,
        terminal: bool = False,
        truncated: bool = False,
        behaviour_action=None,
    ) -> np.ndarray | None:
        """DoIBRLStep(s_t, r_{t-1}, t). ``reward`` is the reward of the previous action (ignored
        on an episode's first call). terminal: s_t ends the episode (target = r, no bootstrap);
        truncated: the episode is cut (time limit): bootstrap, then end. Both return None and
        the next call starts a new episode. ``behaviour_action``: another controller acts at
        s_t (a safety supervisor's fallback): that action, clipped into the action box, is the
        one stored and returned, and the previous step's target bootstraps on the greedy
        action (off-policy). Raises ValueError, before any change, on bad input.
        """
        state = check_array("state", state, (self.state_dim,)).reshape(self.state_dim)
        reward = check_scalar("reward", reward)
        if behaviour_action is not None:
            behaviour_action = np.clip(
                check_array("behaviour_action", behaviour_action, (self.action_dim,)),
                self.q.action_low,
                self.q.action_high,
            ).reshape(self.action_dim)
        q = self.q
        q.alpha = self.alpha
        q.stamp = self.t
        if q.scaler.observe(state):  # running scale frozen now: re-index every instance
            q.reindex()
        if self._prev is not None and self.cfg.relevance:
            self._observe_transition(self._prev.x, reward, state)
        if terminal:
            if self._prev is not None:
                self._learn(reward)
            self._end_episode()
            return None
        table, other = self._pick_tables()
        explore = behaviour_action is None and self.rng.random() < self.epsilon and not truncated
        action, cand = self._policy(state, table, explore)
        ids, d2 = self._neighbours(state, action, cand)
        q_next = q.value_at(ids[0], d2[0], other)
        if behaviour_action is not None:  # bootstrap on the greedy action, store the executed
            action, cand = behaviour_action, None
            ids, d2 = self._neighbours(state, action, cand)
        x = np.concatenate([state, action])
        version = q.structure_version  # the neighbour set is valid until the next change
        if self._prev is not None:
            self._learn(reward + self.cfg.gamma * q_next)
        self.t += 1
        self.stats.steps = self.t
        self.stats.explored += int(explore)
        if truncated:
            self._end_episode()
            return None
        self._prev = _Previous(x, table, ids[0], d2[0], version, cand)
        self._prev_action = action
        return action

    def _neighbours(self, state, action, cand) -> tuple[np.ndarray, np.ndarray]:
        """Neighbours of (s, a): exact from the beam's candidate set when there is one."""
        q = self.q
        if cand is not None:
            return q.search.neighbours_at(cand, action)
        x = np.concatenate([state, action])
        return q.index.query(q.to_z(x[None]), self.cfg.k_neighbours, self.cfg.tau_k)

    def _observe_transition(self, x: np.ndarray, reward: float, state: np.ndarray) -> None:
        """Feed the transition model (relevance.py); a changed relevant set re-weights the
        metric and re-indexes every instance."""
        q, ds = self.q, self.state_dim
        u = q.scaler.transform(x)
        u_next = q.scaler.transform(np.concatenate([state, x[ds:]]))[:ds]
        if self.relevance.observe(u, u_next, reward):
            kept = np.concatenate([self.relevance.relevant, np.ones(self.action_dim, bool)])
            if q.metric.set_kept(kept):
                q.reindex()

    def _end_episode(self) -> None:
        self._prev = None
        self._prev_action = None
        self._trace_ids[:] = -1

    def _pick_tables(self) -> tuple[int | None, int | str | None]:
        """(table updated and used to select a_t, table evaluating the target)."""
        if self.q.n_tables == 1:
            return None, None
        x = int(self.rng.integers(2))
        return x, (1 - x) if self.cfg.value_estimator == "double" else "min"

    def _policy(self, state: np.ndarray, table, explore: bool):
        """Figure 1 step (1): epsilon(t)-greedy around the beam-search argsup. Returns the
        action and the beam's candidate set (None for a uniform random action)."""
        q, cfg = self.q, self.cfg
        if explore and cfg.exploration_noise == "uniform":
            return self.rng.uniform(q.action_low, q.action_high), None
        cand = q.search.candidates(state)
        action = q.search.argsup(state, table, self._prev_action, cand, acting=True)
        if explore:
            half = 0.5 * (q.action_high - q.action_low)
            noise = self.rng.normal(0.0, cfg.exploration_sigma, q.action_dim) * half
            action = np.clip(action + noise, q.action_low, q.action_high)
        return action, cand

    def _learn(self, target: float) -> None:
        """Steps (3)-(7) for the kept state-action; the size bound and metric upkeep."""
        q, cfg, prev = self.q, self.cfg, self._prev
        ids, d2 = prev.ids, prev.d2
        if prev.structure_version != q.structure_version:  # instances changed: ask again
            if prev.cand is not None:  # the kept candidates + instances born since
                ids, d2 = q.search.refresh(prev.cand, prev.x)
            else:
                ids, d2 = q.index.query(q.to_z(prev.x[None]), cfg.k_neighbours, cfg.tau_k)
            ids, d2 = ids[0], d2[0]
        # q.alpha: this step's alpha(t), set by step()
        err, _ = q.td_update_at(prev.x, ids, d2, target, q.alpha, prev.table, learn_metric=True)
        if cfg.trace_lambda > 0.0 and len(self._trace_ids):
            self._trace_step(err, prev.table)
        st = self.stats
        st.updates += 1
        st.last_td_error = err
        st.mean_abs_td_error += 0.01 * (abs(err) - st.mean_abs_td_error)
        # (7) store only where no instance lies within tau_d, and (optionally) where the
        # example could not be predicted within store_error_threshold (Section 1.3)
        far = not math.isfinite(d2[0]) or d2[0] > cfg.tau_d**2
        if far and (cfg.store_error_threshold == 0.0 or abs(err) > cfg.store_error_threshold):
            # prev.x and target are finite (checked inputs): store without re-validating
            lo, hi = q.value_bounds()
            value = min(max(target, lo), hi)
            q._store(prev.x[None], np.full((q.n_tables, 1), value), np.zeros(1), self.t, True)
            st.stored += 1
        else:  # background re-scoring on the lighter steps (bounds the worst step)
            q.size_bound.maintain()
        if q.metric.maybe_commit():
            q.reindex()

    def _trace_step(self, err: float, table) -> None:
        """TD(lambda) over instances: E also updates the neighbour sets of the last
        trace_length - 1 steps, weighted (gamma lambda)^age (an accumulating trace), then the
        current neighbour set joins the trace."""
        q, cfg = self.q, self.cfg
        decay = cfg.gamma * cfg.trace_lambda
        self._trace_w *= decay
        q.trace_update(self._trace_ids, self._trace_w, self._trace_birth, err, self.alpha, table)
        ids, p = q.last_weights
        self._trace_ids = np.roll(self._trace_ids, 1, axis=0)
        self._trace_w = np.roll(self._trace_w, 1, axis=0)
        self._trace_birth = np.roll(self._trace_birth, 1, axis=0)
        self._trace_ids[0], self._trace_w[0] = ids, p
        self._trace_birth[0] = q.memory.birth[np.maximum(ids, 0)]

    # ------------------------------------------------------------------ evaluation
    def act(self, state, greedy: bool = True, previous_action=None) -> np.ndarray:
        """Evaluate mode: the policy's action, no learning and no memory change. greedy=False
        adds epsilon(t)-exploration (uses the agent's RNG)."""
        state = check_array("state", state, (self.state_dim,)).reshape(self.state_dim)
        prev = None
        if previous_action is not None:
            prev = check_array("previous_action", previous_action, (self.action_dim,))
        if not greedy and self.rng.random() < self.epsilon:
            return self._explore_action(state, prev)
        return self.q.search.argsup(state, None, prev, acting=True)

    def _explore_action(self, state, prev) -> np.ndarray:
        q = self.q
        if self.cfg.exploration_noise == "uniform":
            return self.rng.uniform(q.action_low, q.action_high)
        half = 0.5 * (q.action_high - q.action_low)
        a = q.search.argsup(state, None, prev, acting=True)
        noise = self.rng.normal(0.0, self.cfg.exploration_sigma, q.action_dim) * half
        return np.clip(a + noise, q.action_low, q.action_high)

    def summary(self) -> dict:
        """Counters for logging (LearnerStats message, dashboards)."""
        q = self.q
        inst = q.instances()
        vals = inst.q
        return {
            "steps": self.t,
            "episodes": self.episode,
            "instances": q.count,
            "stored": self.stats.stored,
            "updates": self.stats.updates,
            "explored": self.stats.explored,
            "merges": q.size_bound.merges,
            "removals": q.size_bound.removals,
            "rebuilds": q.index.rebuilds,
            "alpha": self.alpha,
            "epsilon": self.epsilon,
            "mean_abs_td_error": self.stats.mean_abs_td_error,
            "q_mean": float(vals.mean()) if len(vals) else float("nan"),
            "q_max": float(vals.max()) if len(vals) else float("nan"),
            "sigma_diag": np.diag(q.metric.sigma).tolist(),
            "relevant": self.relevance.relevant.tolist(),
        }

    # ------------------------------------------------------------------ persistence
    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        """The agent's own state beyond its Q-function (checkpoint.py): counters, random
        generator, the previous step (step 8's bootstrap) and the eligibility traces."""
        prev = self._prev
        return {
            "t": self.t,
            "episode": self.episode,
            "rng": self.rng.bit_generator.state,
            "rng_kind": type(self.rng.bit_generator).__name__,
            "prev_table": None if prev is None else prev.table,
            "prev_x": None if prev is None else prev.x,
            "prev_action": self._prev_action,
            "trace_ids": self._trace_ids,
            "trace_w": self._trace_w,
            "trace_birth": self._trace_birth,
            "stats": {k: getattr(self.stats, k) for k in _SAVED_STATS},
        }

    def load_state_dict(self, state: dict) -> None:
        """Inverse of state_dict; the previous step's neighbours are recomputed on the next
        step (its structure version -1 never matches). A trace shape that does not match this
        configuration raises ValueError."""
        for name in ("trace_ids", "trace_w", "trace_birth"):
            arr = np.asarray(state[name])
            if arr.shape != getattr(self, f"_{name}").shape:
                raise ValueError(f"agent/{name}: shape {arr.shape} does not match the config")
        self.t, self.episode = int(state["t"]), int(state["episode"])
        bit_generator = getattr(np.random, state["rng_kind"])()
        bit_generator.state = state["rng"]
        self.rng = np.random.Generator(bit_generator)
        for k, v in state["stats"].items():
            setattr(self.stats, k, v)
        x = state["prev_x"]
        self._prev = (
            None
            if x is None
            else _Previous(
                np.asarray(x), state["prev_table"], np.zeros(0, np.int64), np.zeros(0), -1
            )
        )
        a = state["prev_action"]
        self._prev_action = None if a is None else np.asarray(a)
        self._trace_ids = np.array(state["trace_ids"], dtype=np.int64)
        self._trace_w = np.array(state["trace_w"], dtype=float)
        self._trace_birth = np.array(state["trace_birth"], dtype=np.int64)

    def save(self, path: str | Path) -> None:
        checkpoint.save_learner(self, path)

    @classmethod
    def load(cls, path: str | Path) -> IBRLLearner:
        return checkpoint.load_learner(path, lambda d, lo, hi, cfg: cls(d, lo, hi, cfg, seed=0))


def load_learner(path: str | Path) -> IBRLLearner:
    """The IBRLLearner saved at `path` (checkpoint.py); CheckpointError if it cannot be used."""
    return IBRLLearner.load(path)


save_learner = checkpoint.save_learner
