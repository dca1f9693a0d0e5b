"""The planner: DoModelBasedRL of Figure 2 around the learner's instance-based Q.

    (2) the controller acts; the learner's own step is the value propagation of the real pair (4)
    observe(s, a, r, s', terminal)    (3) update the DBN model; the strategy updates its queues
    plan()                            (5) while the budget allows: (6) the strategy chooses x_i,
                                      (7) value propagation for x_i (propagation.py)

One interface, strategies chosen by name: none | dyna | forward | backward |
prioritized_sweeping. No ROS here: the planner node and the headless PlanningController both
call observe() + plan() between control steps, never concurrently with the learner's step.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from highway_sim.validation import param, refuse_unknown, validate

from ..learner.planning_api import ABSURD, PlanningLearner
from .action_fan import ActionFan
from .budget import BUDGET_MODES, Budget, BudgetConfig
from .dbn import DBNModel
from .kernel_sweep import OUTCOMES, KernelSweep
from .propagation import ValuePropagation
from .samples import TransitionSamples
from .strategies import BackwardSearch, Dyna, ForwardSearch, NoPlanning, Strategy
from .successors import SuccessorIndex
from .sweeping import PrioritizedSweeping

STRATEGIES: dict[str, type[Strategy]] = {
    "none": NoPlanning,
    "dyna": Dyna,
    "forward": ForwardSearch,
    "backward": BackwardSearch,
    "prioritized_sweeping": PrioritizedSweeping,
}
# strategies with a batched form (kernel_sweep.KernelSweep: the same backups, chosen by
# priority or uniformly at random)
BATCHED_STRATEGIES = ("prioritized_sweeping", "dyna")

# The lane-following structure (config/planner.yaml has the same, documented): which parents
# each next-state variable and the reward depend on. Unlisted nodes get all state and action
# variables (a full linear model).
LANE_STRUCTURE = (
    "lateral_offset' <- lateral_offset, heading_error, steering, curvature",
    "heading_error' <- heading_error, steering, curvature, preview_curvature_2",
    "curvature' <- curvature, preview_curvature_2",
    "preview_curvature_2' <- preview_curvature_2",
    "reward <- sq(lateral_offset'), sq(heading_error')",
)

_log = logging.getLogger(__name__)


@dataclass
class PlannerConfig:
    """Planner parameters (config/planner.yaml, planner_node's ROS parameters)."""

    strategy: str = param(
        "prioritized_sweeping",
        "none | dyna | forward | backward | prioritized_sweeping",
        choices=tuple(STRATEGIES),
    )
    budget_mode: str = param("updates", "time | updates", choices=BUDGET_MODES)
    budget_time: float = param(
        0.005, "[s] per control step (budget_mode time)", ge=0.0, finite=False
    )
    budget_updates: int = param(500, "backups per control step (budget_mode updates)", ge=0)
    backup: str = param(
        "batched",
        "prioritized_sweeping and dyna: batched (kernel_sweep.py; dyna draws its rows at random) "
        "| single (per pair)",
        choices=("batched", "single"),
    )
    batch_size: int = param(256, "batched: backups per batch (the largest priorities)", ge=1)
    refreshes: int = param(
        8, "batched: successor argsups re-searched per slice (time mode: per batch)", ge=0
    )
    stale_distance: float = param(
        0.25,
        "batched: successor move [kernel units] that stales its argsup (inf: never)",
        ge=0.0,
        finite=False,
    )
    outcomes: str = param(
        "model",
        "batched, dyna: (s', r, term) from model | observed_reward | observed",
        choices=OUTCOMES,
    )
    samples_capacity: int = param(
        50_000, "dyna with observed outcomes: real transitions kept", ge=1
    )
    reward_max: float = param(
        math.inf,
        "the task's reward bound: the reward model never above it (inf: none)",
        finite=False,
    )
    horizon: int = param(5, "forward: simulated steps per rollout", ge=1)
    rollout_noise: float = param(
        0.3, "forward: first-action noise of later rollouts (half-range)", ge=0.0
    )
    predecessors: int = param(8, "backward / sweeping: predecessors looked up per state", ge=1)
    min_priority: float = param(1e-5, "sweeping: smaller priorities are not queued", ge=0.0)
    model_change_tol: float = param(
        1e-3, "sweeping: relative model change that raises priorities", ge=0.0
    )
    model_push_cap: int = param(32, "sweeping: most instances queued per model change", ge=1)
    refresh_every: int = param(
        20, "[observations] successor index rebuilt at most this often", ge=1
    )
    index_shard: int = param(4096, "[instances] successor-index shard (two budgeted pieces)", ge=1)
    maintenance_batch: int = param(2048, "[instances] sweeping model-change pass: one piece", ge=1)
    maintenance_share: float = param(
        0.5, "time mode: share of a slice deferred work may use first", ge=0.0, le=1.0
    )
    alpha_scale: float = param(
        0.5, "planning step size = alpha_scale * alpha(t) ...", gt=0.0, le=1.0
    )
    alpha_max: float = param(0.5, "... at most this", gt=0.0, le=1.0)
    require_support: bool = param(True, "skip pairs whose predicted s' has no instance near it")
    action_fan: int = param(
        0, "model-valued instances per action dimension beside each new real one (0: off)", ge=0
    )
    structure: tuple[str, ...] = param(LANE_STRUCTURE, "DBN parents (dbn.py syntax)")
    terminal: str = param(
        "abs(lateral_offset) > 2.0", "predicted-terminal predicate on s' ('' none)"
    )
    ridge: float = param(1e-3, "RLS prior P0 = I / ridge", gt=0.0)
    forgetting: float = param(1.0, "RLS forgetting factor in (0, 1] (1: none)", gt=0.0, le=1.0)
    error_rate: float = param(0.01, "rate of the running residual / error averages", ge=0.0, le=1.0)
    seed: int = param(0, "seeds the planner's random numbers", ge=0)

    def __post_init__(self) -> None:
        validate(self)
        batched = self.strategy in BATCHED_STRATEGIES and self.backup == "batched"
        if self.outcomes != "model" and not (batched or self.strategy == "dyna"):
            raise ValueError(f"outcomes={self.outcomes!r}: only dyna and batched prioritized "
                             f"sweeping use it (strategy {self.strategy!r}, backup "
                             f"{self.backup!r})")  # fmt: skip
        if self.action_fan == 1:
            raise ValueError("action_fan=1: 0 (off) or >= 2 (a grid with both ends of the range)")

    @classmethod
    def from_yaml(cls, path, overrides: dict | None = None) -> PlannerConfig:
        """The planner_node section of a ROS parameter file (config/planner.yaml)."""
        return cls.from_dict(cls.yaml_params(path, overrides))

    @classmethod
    def yaml_params(cls, path, overrides: dict | None = None) -> dict:
        """from_yaml's parameters as a plain dict (overrides applied, not yet validated); the
        node-only keys (features, stats_period, load_checkpoint) are left out."""
        import dataclasses

        import yaml

        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh) or {}
        try:
            params = dict(data["planner_node"]["ros__parameters"])
        except (KeyError, TypeError):
            raise ValueError(f"{path}: expected 'planner_node: ros__parameters: ...'") from None
        known = {f.name for f in dataclasses.fields(cls)}
        return {**{k: v for k, v in params.items() if k in known}, **(overrides or {})}

    @classmethod
    def from_dict(cls, data: dict) -> PlannerConfig:
        return cls(**refuse_unknown(cls, data, "planner parameter"))

    def budget(self) -> BudgetConfig:
        return BudgetConfig(self.budget_mode, self.budget_time, self.budget_updates)


@dataclass
class PlannerStats:
    """What ibrl_msgs/PlannerStats carries (plus a few diagnostics)."""

    strategy: str = "none"
    transitions: int = 0
    rejected: int = 0
    updates: int = 0
    updates_last_step: int = 0
    queue_length: int = 0
    model_error: float = 0.0
    budget_used: float = 0.0
    skipped: int = 0  # per-pair path: simulated pairs without support (the batched sweep: 0)
    slices: int = 0
    last_slice_time: float = 0.0  # [s]
    maintenance_pieces: int = 0  # deferred-work pieces run (index shards, model batches)
    fan_instances: int = 0  # model-valued instances the action fan stored (action_fan.py)


def default_action_names(action_dim: int) -> tuple[str, ...]:
    return (
        ("steering", "acceleration")[:action_dim]
        if action_dim <= 2
        else tuple(f"a{i}" for i in range(action_dim))
    )


def make_model(cfg: PlannerConfig, state_names, action_names, state_scale=None) -> DBNModel:
    """The DBN of `cfg` for these variables. A different feature set than the configured
    structure's: lines naming unknown variables are dropped (such nodes fall back to full
    linear nodes; the reward then to a quadratic in every next-state variable, x' and
    sq(x')), and a terminal predicate naming unknown variables is dropped (with a warning)."""
    from .dbn import parse_structure, parse_terminal

    lines = []
    for ln in cfg.structure:
        try:
            parse_structure([ln], state_names, action_names)
            lines.append(ln)
        except ValueError as exc:
            _log.warning("planner: structure line %r dropped (%s)", ln, exc)
    if not any(ln.split("<-")[0].strip() == "reward" for ln in lines):
        terms = [t for v in state_names for t in (f"{v}'", f"sq({v}')")]
        lines.append("reward <- " + ", ".join(terms))
    terminal = cfg.terminal
    try:
        parse_terminal(terminal, state_names)
    except ValueError as exc:
        _log.warning("planner: terminal predicate %r dropped (%s)", terminal, exc)
        terminal = ""
    return DBNModel(state_names, action_names, lines, terminal, cfg.ridge, cfg.forgetting,
                    cfg.error_rate, state_scale, cfg.reward_max)  # fmt: skip


class Planner:
    """Planner(learner, model, strategy, budget): observe() real transitions, plan() a slice."""

    def __init__(
        self,
        learner: PlanningLearner,
        model: DBNModel,
        strategy: str = "prioritized_sweeping",
        budget: Budget | BudgetConfig | None = None,
        config: PlannerConfig | None = None,
        clock=time.perf_counter,
    ) -> None:
        cfg = config or PlannerConfig(strategy=strategy)
        if strategy != cfg.strategy:
            cfg = PlannerConfig.from_dict({**cfg.__dict__, "strategy": strategy})
        self.cfg = cfg
        self.learner, self.q, self.model = learner, learner.q, model
        if model.state_dim != self.q.state_dim or model.action_dim != self.q.action_dim:
            raise ValueError(
                f"model dims {model.state_dim}/{model.action_dim} != learner dims "
                f"{self.q.state_dim}/{self.q.action_dim}"
            )
        if budget is None:
            budget = cfg.budget()
        self.budget = budget if isinstance(budget, Budget) else Budget(budget, clock)
        self.rng = np.random.default_rng(cfg.seed)
        self.propagate = ValuePropagation(learner, model, cfg.alpha_scale, cfg.alpha_max,
                                          cfg.require_support)  # fmt: skip
        self.successors = SuccessorIndex(self.q, model, cfg.refresh_every, cfg.index_shard)
        self.sweep: KernelSweep | None = None
        self.samples: TransitionSamples | None = None
        batched = cfg.strategy in BATCHED_STRATEGIES and cfg.backup == "batched"
        if cfg.strategy == "dyna" and cfg.outcomes != "model" and not batched:
            self.samples = TransitionSamples(self.q.state_dim, self.q.action_dim,
                                             cfg.samples_capacity)  # fmt: skip
        if batched:
            selection = "uniform" if cfg.strategy == "dyna" else "priority"
            self.sweep = KernelSweep(learner, model, cfg.batch_size, cfg.refreshes,
                                     cfg.refresh_every, cfg.stale_distance, cfg.require_support,
                                     cfg.alpha_scale, cfg.alpha_max, cfg.outcomes, selection,
                                     self.rng)  # fmt: skip
            self.strategy: Strategy = NoPlanning(self)
        else:
            self.strategy = STRATEGIES[cfg.strategy](self)
        self.fan = ActionFan(learner, model, cfg.action_fan) if cfg.action_fan else None
        self.stats = PlannerStats(strategy=cfg.strategy)
        self.last_rejection = ""
        self.closed = False
        self._warned_at = -np.inf

    @classmethod
    def build(cls, learner: PlanningLearner, config: PlannerConfig | None = None,
              state_names=None, action_names=None, state_scale=None,
              clock=time.perf_counter) -> Planner:  # fmt: skip
        """A planner with a fresh DBN for the learner's dims. The structure's lines name state
        variables (the controller's features: `state_names`); without names they are s0, s1,
        ..., so only the full linear model applies. Actions default to steering (and
        acceleration)."""
        cfg = config or PlannerConfig()
        q = learner.q
        if state_names is None:
            state_names = [f"s{i}" for i in range(q.state_dim)]
        action_names = action_names or default_action_names(q.action_dim)
        model = make_model(cfg, state_names, action_names, state_scale)
        return cls(learner, model, cfg.strategy, cfg.budget(), cfg, clock)

    # ------------------------------------------------------------------ experience
    def check(self, s, a, r, s2) -> str:
        """'' if the transition is usable, else why not (dims, non-finite or absurd values:
        beyond the learner's ABSURD bound the model's sums would overflow)."""
        ds, da = self.q.state_dim, self.q.action_dim
        for name, v, n in (("state", s, ds), ("action", a, da), ("next_state", s2, ds)):
            arr = np.asarray(v, dtype=float) if np.ndim(v) else None
            if arr is None or arr.shape != (n,):
                return f"{name}: expected {n} values, got shape {np.shape(v)}"
            if not np.all(np.isfinite(arr)):
                return f"{name}: non-finite values"
            if np.abs(arr).max(initial=0.0) > ABSURD:
                return f"{name}: values beyond +-{ABSURD:g}"
        if not np.isfinite(float(r)) or abs(float(r)) > ABSURD:
            return f"reward: non-finite or beyond +-{ABSURD:g} ({r})"
        return ""

    def observe(self, s, a, r: float, s2, terminal: bool = False) -> bool:
        """Figure 2 step (3): a real transition updates the model and the strategy's queues.
        A bad transition is dropped (counted in stats.rejected, throttled warning): False."""
        if self.closed:
            return False
        try:
            problem = self.check(s, a, r, s2)
        except (TypeError, ValueError) as exc:
            problem = f"not numeric ({exc})"
        if problem:
            return self.reject(problem)
        s, a, s2 = (np.asarray(v, dtype=float).copy() for v in (s, a, s2))
        self.model.observe(s, a, float(r), s2, bool(terminal))
        self.successors.tick()
        if self.sweep is not None:
            self.sweep.tick()
            self.sweep.record(s, a, float(r), s2, bool(terminal))
        if self.samples is not None:
            self.samples.add(s, a, float(r), s2, bool(terminal))
        if self.fan is not None:
            self.stats.fan_instances += self.fan.fill(s, a)
        self.strategy.on_observe(s, a, float(r), s2, bool(terminal))
        self.stats.transitions += 1
        self.stats.model_error = self.model.error
        return True

    def reject(self, problem: str) -> bool:
        """Drop a transition for ``problem`` (also one a node's message check refused): counted
        in stats.rejected, a throttled warning. Returns False (observe's answer)."""
        self.stats.rejected += 1
        self.last_rejection = problem
        now = time.monotonic()
        if now - self._warned_at > 5.0:
            self._warned_at = now
            _log.warning("planner: dropped a transition: %s", problem)
        return False

    # ------------------------------------------------------------------ planning
    def plan(self) -> PlannerStats:
        """Figure 2 steps (5)-(7): value propagation for pairs chosen by the strategy while
        the budget allows. Returns the stats (updates_last_step, budget_used, ...)."""
        st = self.stats
        if self.closed:
            st.updates_last_step = 0
            return st
        if self.sweep is not None:
            return self._plan_batched()
        b = self.budget
        b.start()
        n = 0  # pairs simulated (the budget counts skipped pairs too: they cost a search)
        skipped0 = self.propagate.skipped
        if b.cfg.mode == "updates":
            if b.cfg.updates > 0:
                self.strategy.finish_maintenance()  # deterministic: all deferred work first
                self.strategy.begin_slice()
        else:  # deferred work in budgeted pieces, at most maintenance_share of the slice
            self._maintain(self.cfg.maintenance_share * b.cfg.time)
            self.strategy.begin_slice()
        dry = False
        while b.allows(n):
            kind = self.strategy.search_kind()  # e.g. a forward rollout, one step at a time
            if kind is not None:
                if not b.affords(kind, extra=b.update_cost):  # and an update must follow
                    break
                t0 = b.clock()
                self.strategy.search()
                b.measure(kind, b.clock() - t0)
                b.mark()  # the search is not part of the next update's measured cost
                continue
            pick = self.strategy.next_pair()
            if pick is None:
                dry = True
                break
            x, slot = pick[:2]
            result = self.propagate(x, *pick[2:])  # an observed outcome, when the pair has one
            self.strategy.after_backup(x, slot, result)
            n += 1
        if dry and b.cfg.mode == "time":
            self._maintain(b.cfg.time)  # nothing left to back up: the rest of the slice
        elapsed = b.elapsed()
        done = n - (self.propagate.skipped - skipped0)
        st.updates += done
        st.updates_last_step = done
        st.skipped = self.propagate.skipped
        st.queue_length = self.strategy.queue_length()
        st.budget_used = b.used(n, elapsed)
        st.slices += 1
        st.last_slice_time = elapsed
        return st

    def _plan_batched(self) -> PlannerStats:
        """plan() for the batched sweep: a backup count, or a time budget (a deadline)."""
        st, b = self.stats, self.budget
        b.start()
        if b.cfg.mode == "updates":
            done = self.sweep.plan(b.cfg.updates) if b.cfg.updates > 0 else 0
        else:
            done = self.sweep.plan(0, b.clock, b.deadline)
        elapsed = b.elapsed()
        st.updates += done
        st.updates_last_step = done
        st.queue_length = self.sweep.queue_length(self.cfg.min_priority)
        st.budget_used = b.used(done, elapsed)
        st.slices += 1
        st.last_slice_time = elapsed
        return st

    def _maintain(self, limit: float) -> None:
        """Deferred work (successor-index shards, model-change batches), one piece at a time
        while the budget affords it within `limit` seconds of the slice; the first piece of
        a slice may use the whole budget, so deferred work always progresses."""
        b, ran = self.budget, 0
        while (piece := self.strategy.maintenance()) is not None:
            kind, work = piece
            if not b.affords(kind, limit if ran else b.cfg.time):
                break
            t0 = b.clock()
            work()
            b.measure(kind, b.clock() - t0)
            ran += 1
        self.stats.maintenance_pieces += ran

    def begin_trial(self) -> None:
        """A new trial: no current pair for forward / backward search."""
        if hasattr(self.strategy, "current"):
            self.strategy.current = None

    def close(self) -> None:
        """Stop planning and detach from the learner (the learner is left untouched)."""
        self.closed = True
        self.strategy.close()
