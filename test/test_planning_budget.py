"""Time budgets hold for every slice, not just on average (planning/budget.py, successors.py,
sweeping.py): the successor-index refresh and the model-change pass over all instances run as
budgeted pieces inside the slices; the update-count mode stays deterministic."""

from __future__ import annotations

import numpy as np
import pytest

from ibrl_controller.learner import IBRLLearner, LearnerConfig
from ibrl_controller.planning import Budget, BudgetConfig, Planner, PlannerConfig
from ibrl_controller.planning import successors as successors_module

DS = 4
NAMES = ("s0", "s1", "s2", "s3")
STRUCTURE = ("s0' <- s0, s1", "s1' <- s1, steering", "s2' <- s2", "s3' <- s3",
             "reward <- sq(s0'), sq(s1')")  # fmt: skip


def filled(n: int, strategy: str, clock=None, **kw) -> tuple[IBRLLearner, Planner, object]:
    """n instances over a 4-D state + 1-D action box, a DBN that has seen 100 transitions.
    Prioritized sweeping is the per-pair path (its deferred work is what these tests budget)
    unless kw says backup="batched"."""
    kw = {"backup": "single", "budget_updates": 5, **kw}
    rng = np.random.default_rng(0)
    cfg = LearnerConfig(max_instances=n, initial_capacity=n + 2)
    ones = np.ones(DS)
    learner = IBRLLearner(DS, [-1.0], [1.0], cfg, -ones, ones, seed=0)
    x = rng.uniform(-1.0, 1.0, (n, DS + 1))
    learner.q.add_instances(x, -np.sum(x**2, axis=1))
    learner.q.index.rebuild()
    pc = PlannerConfig(strategy=strategy, structure=STRUCTURE, terminal="abs(s0) > 1.0", **kw)
    extra = {} if clock is None else {"clock": clock}
    planner = Planner.build(learner, pc, state_names=NAMES, action_names=("steering",), **extra)
    for _ in range(100):
        observe(planner, rng)
    return learner, planner, rng


def observe(planner: Planner, rng) -> None:
    s = rng.uniform(-0.5, 0.5, DS)
    a = rng.uniform(-1.0, 1.0, 1)
    s2 = s.copy()
    s2[0] += 0.2 * s[1]
    s2[1] = 0.95 * s[1] + 0.3 * a[0]
    s2 = s2 + rng.normal(0.0, 0.02, DS)
    planner.observe(s, a, -float(s2[0] ** 2 + s2[1] ** 2), s2, False)


class CostClock:
    """A fake clock that only the (wrapped) work advances: every row predicted, every model-
    change row and every kd-tree point costs `per_row`, a value propagation `update`."""

    def __init__(self, per_row: float = 1e-6, update: float = 1e-3):
        self.t, self.per_row, self.update = 0.0, per_row, update

    def __call__(self) -> float:
        self.t += 1e-7  # reading the clock is almost free
        return self.t

    def charge(self, rows: int) -> None:
        self.t += rows * self.per_row


class CostedPropagation:
    def __init__(self, inner, clock: CostClock):
        self.inner, self.clock = inner, clock

    def __call__(self, x):
        self.clock.t += self.clock.update
        return self.inner(x)

    def __getattr__(self, name):
        return getattr(self.inner, name)


def costed(planner: Planner, clock: CostClock, monkeypatch, search: float = 0.0) -> None:
    """Charge the work to the fake clock (`search`: per argsup beam search of the learner)."""
    model = planner.model
    predict, change = model.predict, model.outcome_change

    def predict_(S, A):
        clock.charge(len(S))
        return predict(S, A)

    def change_(S, A, update=None):
        clock.charge(len(S))
        return change(S, A, update)

    monkeypatch.setattr(model, "predict", predict_)
    monkeypatch.setattr(model, "outcome_change", change_)
    real_tree = successors_module.cKDTree

    def tree_(data, *a, **kw):
        clock.charge(len(data))
        return real_tree(data, *a, **kw)

    monkeypatch.setattr(successors_module, "cKDTree", tree_)
    planner.propagate = CostedPropagation(planner.propagate, clock)
    if search:
        argsup = planner.q.search.argsup

        def argsup_(*a, **kw):
            clock.t += search
            return argsup(*a, **kw)

        monkeypatch.setattr(planner.q.search, "argsup", argsup_)


@pytest.mark.parametrize("strategy", ["prioritized_sweeping", "backward"])
def test_no_slice_exceeds_its_budget_by_more_than_one_update(strategy, monkeypatch):
    """3000 instances: one whole refresh (predict + tree) costs 6 ms and one model-change pass
    3 ms of fake time, more than the 5 ms budget; in pieces of 256 every slice fits."""
    clock = CostClock()
    budget = 0.005
    _learner, planner, rng = filled(3000, strategy, clock, budget_mode="time",
                                    budget_time=budget, refresh_every=2, index_shard=256,
                                    maintenance_batch=256, model_change_tol=0.0)  # fmt: skip
    costed(planner, clock, monkeypatch)
    idx, rebuilds0 = planner.successors, planner.successors.rebuilds
    passes0 = getattr(planner.strategy, "model_passes", 0)
    times, ups = [], []
    for _ in range(200):
        t0, n0 = clock.t, planner.stats.updates + planner.stats.skipped
        observe(planner, rng)  # the observation is part of the time between two control steps
        st = planner.plan()
        times.append(clock.t - t0)
        ups.append(st.updates + st.skipped - n0)  # pairs simulated (backed up or skipped)
        assert 0.0 <= st.budget_used <= 1.0
    one_update = clock.update + 20 * clock.per_row  # an update also predicts a few rows
    assert max(times) <= budget + one_update, (max(times), np.argmax(times))
    # the deferred work was done, amortised over the slices, and left room for updates
    assert idx.rebuilds - rebuilds0 >= 10
    assert idx.shard_rebuilds >= 10 * -(-3000 // 256)
    assert {"index_predict", "index_tree"} <= set(planner.budget.piece_cost)
    if strategy == "prioritized_sweeping":
        assert planner.strategy.model_passes - passes0 >= 10
    assert np.mean(ups) >= 1.0
    assert planner.stats.maintenance_pieces > 0


def test_forward_rollouts_are_checked_against_the_budget(monkeypatch):
    """A rollout (5 beam searches of 0.5 ms) is budgeted step by step (its cost is not folded
    into the running mean cost of one update), and the slices stay in budget."""
    clock = CostClock()
    budget = 0.005
    _learner, planner, rng = filled(500, "forward", clock, budget_mode="time",
                                    budget_time=budget, require_support=False)  # fmt: skip
    costed(planner, clock, monkeypatch, search=5e-4)
    times = []
    for _ in range(100):
        t0 = clock.t
        observe(planner, rng)
        planner.plan()
        times.append(clock.t - t0)
    one_update = clock.update + 5e-4 + 20 * clock.per_row  # an update's own max_a' search
    assert max(times) <= budget + one_update, max(times)
    assert planner.strategy.rollouts > 0 and planner.stats.updates > 100
    assert "rollout_step" in planner.budget.piece_cost


def test_a_piece_that_never_fits_still_runs_eventually(monkeypatch):
    """A budget smaller than one shard's rebuild: the estimate is halved while refused, so the
    index is still refreshed (overrunning by that one piece, as for an update)."""
    clock = CostClock(per_row=1e-5)  # each piece of a 256-row shard: 2.6 ms > the 2 ms budget
    _learner, planner, rng = filled(1000, "backward", clock, budget_mode="time",
                                    budget_time=0.002, refresh_every=1,
                                    index_shard=256)  # fmt: skip
    costed(planner, clock, monkeypatch)
    before = planner.successors.shard_rebuilds
    for _ in range(60):
        observe(planner, rng)
        planner.plan()
    assert planner.successors.shard_rebuilds - before >= 4


def test_time_budget_on_the_real_clock_with_a_large_memory():
    """20k instances, the index due at every observation: the median slice (observe + plan)
    stays near the budget (before the deferred work was split, every slice paid a whole
    refresh and a model-change pass on top: 3-8 budgets). Generous: the machine is shared."""
    budget = 0.01
    _learner, planner, rng = filled(20000, "prioritized_sweeping", budget_mode="time",
                                    budget_time=budget, refresh_every=1,
                                    model_change_tol=0.0)  # fmt: skip
    import time

    times = []
    # at least 30 slices, and on until a whole refresh has completed piece by piece (how many
    # slices that takes depends on the machine's speed, not on the property checked)
    while len(times) < 30 or (planner.successors.rebuilds < 1 and len(times) < 600):
        t0 = time.perf_counter()
        observe(planner, rng)
        planner.plan()
        times.append(time.perf_counter() - t0)
    b = planner.budget
    piece = max([b.update_cost, *b.piece_cost.values()])
    assert np.median(times) <= 1.5 * budget + piece, (np.median(times), piece)
    assert planner.successors.rebuilds >= 1  # whole refreshes done, piece by piece


def _run_updates_mode(strategy: str, seed: int, **kw):
    learner, planner, rng = filled(1500, strategy, refresh_every=2, index_shard=256,
                                   maintenance_batch=256, model_change_tol=0.0,
                                   require_support=False, seed=seed, **kw)  # fmt: skip
    for _ in range(30):
        observe(planner, rng)
        planner.plan()
    return learner.q.memory.q.copy(), planner.stats


def test_batched_sweep_is_deterministic_and_counts_its_backups_exactly():
    q1, s1 = _run_updates_mode("prioritized_sweeping", 3, backup="batched", budget_updates=300)
    q2, s2 = _run_updates_mode("prioritized_sweeping", 3, backup="batched", budget_updates=300)
    assert np.array_equal(q1, q2) and s1.updates == s2.updates
    assert 0 < s1.updates <= 30 * 300 and s1.updates_last_step <= 300


@pytest.mark.parametrize("strategy", ["prioritized_sweeping", "backward", "dyna"])
def test_update_mode_is_deterministic(strategy):
    q1, s1 = _run_updates_mode(strategy, 3)
    q2, s2 = _run_updates_mode(strategy, 3)
    assert np.array_equal(q1, q2)
    assert (s1.updates, s1.skipped, s1.queue_length) == (s2.updates, s2.skipped, s2.queue_length)
    assert s1.updates > 0
    assert s1.updates + s1.skipped <= 30 * 5  # the update budget (sweeping can run dry)
    if strategy == "dyna":
        assert s1.updates + s1.skipped == 30 * 5


def test_sharded_index_answers_like_one_tree():
    learner, planner, rng = filled(3000, "backward", index_shard=10**6)
    one = planner.successors
    one.refresh(force=True)
    sharded = successors_module.SuccessorIndex(learner.q, planner.model, 20, shard_size=128)
    sharded.refresh(force=True)
    assert len(sharded.shards) == -(-3000 // 128) and len(one.shards) == 1
    S = rng.uniform(-0.8, 0.8, (50, DS))
    r = learner.q.cfg.tau_k
    s1, w1 = one.predecessors(S, 8, r)
    s2, w2 = sharded.predecessors(S, 8, r)
    assert (s1 >= 0).sum() > 50  # the query finds predecessors at all
    np.testing.assert_allclose(w1, w2)
    assert np.array_equal(np.sort(s1, axis=1), np.sort(s2, axis=1))


def test_budget_rejects_bad_planner_fields():
    for field, bad in (("index_shard", 0), ("maintenance_batch", 0), ("maintenance_share", 1.5)):
        with pytest.raises(ValueError, match=field):
            PlannerConfig(**{field: bad})


def test_budget_affords_pieces_only_within_the_limit():
    t = [0.0]
    b = Budget(BudgetConfig("time", time=0.010), lambda: t[0])
    b.start()
    assert b.affords("index")  # unknown cost: tried
    t[0] += 0.004
    b.measure("index", 0.004)
    assert b.affords("index")  # 4 + 4 <= 10 ms
    assert not b.affords("index", limit=0.005)  # the maintenance share
    t[0] += 0.004
    assert not b.affords("index")  # 8 + 4 > 10 ms
    assert Budget(BudgetConfig("updates")).affords("index")  # not budgeted there
