"""Planning strategies on the real instance-based Q (planning/): a 1-D chain, budgets, guards,
bad input, and the headless PlanningController."""

from __future__ import annotations

import numpy as np
import pytest

from ibrl_controller.learner import IBRLLearner, LearnerConfig
from ibrl_controller.planning import (
    Budget,
    BudgetConfig,
    DBNModel,
    Planner,
    PlannerConfig,
    PlanningController,
)

N = 20  # chain states 0 .. N-1; moving right from N-2 ends the episode with reward 1


def chain(strategy: str, seed: int = 0, updates: int = 5, learner_kw=None, **kw):
    """Instances (i, +1) for i = 0..N-2 with Q = 0, and a DBN that has learned the chain:
    pos' = pos + 1, reward 0, terminal (reward 1) past N - 1.5. Prioritized sweeping is the
    per-pair path unless kw says backup="batched"."""
    kw = {"backup": "single", **kw}
    cfg = LearnerConfig(value_estimator="single", alpha_initial=1.0, alpha_floor=1.0,
                        visit_exponent=0.0, bandwidth=0.07, scaling="ranges", sigma_mode="off",
                        epsilon_initial=0.0, epsilon_floor=0.0, **(learner_kw or {}))  # fmt: skip
    learner = IBRLLearner(1, [-1.0], [1.0], cfg, [0.0], [N - 1.0], seed=seed)
    x = np.column_stack([np.arange(N - 1.0), np.ones(N - 1)])
    slots = learner.q.add_instances(x, np.zeros(N - 1))
    learner.q.index.rebuild()
    model = DBNModel(("pos",), ("move",), ["pos' <- pos, move", "reward <- pos"],
                     terminal=f"pos > {N - 1.5}", ridge=1e-6)  # fmt: skip
    for _ in range(3):
        for i in range(N - 1):
            end = i == N - 2
            model.observe(np.array([i]), np.array([1.0]), 1.0 if end else 0.0,
                          np.array([i + 1.0]), end)  # fmt: skip
    pc = PlannerConfig(strategy=strategy, budget_updates=updates, alpha_scale=1.0,
                       alpha_max=1.0, seed=seed, **kw)  # fmt: skip
    planner = Planner(learner, model, strategy, pc.budget(), pc)
    return learner, planner, slots, x


def q_at(learner, x, i):
    return float(learner.q.predict(x[i][None])[0])


def updates_to_reach_start(strategy: str, seed: int, limit: int = 3000) -> int:
    learner, planner, _slots, x = chain(strategy, seed, updates=1)
    learner.q.update(x[N - 2], 1.0)  # the real step meets the new reward at the end
    n = 0
    while q_at(learner, x, 0) < 0.3 * learner.cfg.gamma ** (N - 2) and n < limit:
        planner.observe(x[N - 2][:1], x[N - 2][1:], 1.0, [N - 1.0], True)
        planner.plan()
        n = planner.stats.updates + planner.stats.skipped
    return n


def test_priorities_order_on_the_chain():
    learner, planner, slots, x = chain("prioritized_sweeping")
    ps = planner.strategy
    learner.q.update(x[N - 2], 1.0)  # value change at the end of the chain
    planner.successors.refresh(force=True)
    ps.sweep_value_changes()
    pr = [ps.priority(s) for s in slots]
    assert pr[N - 3] > 0
    assert pr[N - 3] > pr[N - 4] >= pr[N - 5]  # nearer the change, higher
    assert all(p == 0 for p in pr[: N - 6])  # far away: nothing queued
    assert ps.pop() == slots[N - 3]  # the highest priority is simulated first


def test_sweeping_propagates_a_new_reward_faster_than_dyna():
    n_ps = updates_to_reach_start("prioritized_sweeping", 0)
    n_dyna = [updates_to_reach_start("dyna", seed) for seed in range(3)]
    assert n_ps < 3 * N  # about one sweep back along the chain
    assert n_ps < min(n_dyna) / 2, (n_ps, n_dyna)


@pytest.mark.parametrize("strategy", ["dyna", "forward", "backward", "prioritized_sweeping"])
def test_every_strategy_updates_q_and_keeps_memory_consistent(strategy):
    learner, planner, _slots, x = chain(strategy, updates=8)
    learner.q.update(x[N - 2], 1.0)
    before = learner.q.instances().q.copy()
    for i in range(N - 1):  # drive along the chain: current pair (i, +1)
        planner.observe(x[i][:1], x[i][1:], 1.0 if i == N - 2 else 0.0, [i + 1.0], i == N - 2)
        planner.plan()
    after = learner.q.instances().q
    assert planner.stats.updates > 0
    assert not np.allclose(before, after)
    assert np.all(after <= 1.05)  # targets are bounded by the observed rewards
    learner.q.check_consistency()


def test_update_budget_is_exact():
    _learner, planner, _, _ = chain("dyna", updates=7)
    for _ in range(3):
        skipped = planner.stats.skipped
        st = planner.plan()
        assert st.updates_last_step + st.skipped - skipped == 7 and st.budget_used == 1.0
    assert planner.stats.updates + planner.stats.skipped == 21


class FakeClock:
    """Advances 1 ms per reading: the budget sees updates of known cost."""

    def __init__(self):
        self.t = 0.0

    def __call__(self):
        self.t += 1e-3
        return self.t


def test_time_budget_is_respected_with_a_fake_clock():
    clock = FakeClock()
    _learner, planner, _, _ = chain("dyna")
    planner.budget = Budget(BudgetConfig("time", time=0.010), clock)
    for _ in range(5):
        skipped = planner.stats.skipped
        st = planner.plan()
        assert st.last_slice_time <= 0.010 + 1e-12
        assert 1 <= st.updates_last_step + st.skipped - skipped <= 10
        assert 0.5 <= st.budget_used <= 1.0


def test_time_budget_is_respected_on_the_real_clock():
    _learner, planner, _, _ = chain("dyna")
    planner.budget = Budget(BudgetConfig("time", time=0.02))
    over = []
    for _ in range(20):
        st = planner.plan()
        over.append(st.last_slice_time - 0.02)
        assert 0.0 <= st.budget_used <= 1.0
    # the slice stops before an update that would not fit (a loaded machine can still
    # stretch one update: the typical slice, not the worst, is checked)
    assert np.median(over) <= planner.budget.update_cost + 1e-3


def test_budget_config_rejects_bad_values():
    with pytest.raises(ValueError, match="budget_mode"):
        BudgetConfig("sometimes")
    with pytest.raises(ValueError, match="budget_updates"):
        BudgetConfig("updates", updates=-1)
    with pytest.raises(ValueError, match="strategy"):
        PlannerConfig(strategy="magic")


@pytest.mark.parametrize(
    "s, a, r, s2, why",
    [
        ([0.0, 1.0], [1.0], 0.0, [1.0], "state"),
        ([0.0], [1.0, 2.0], 0.0, [1.0], "action"),
        ([0.0], [1.0], 0.0, [np.nan], "next_state"),
        ([0.0], [np.inf], 0.0, [1.0], "action"),
        ([0.0], [1.0], float("nan"), [1.0], "reward"),
        ("abc", [1.0], 0.0, [1.0], "state"),
    ],
)
def test_bad_transitions_are_dropped_and_counted(s, a, r, s2, why):
    learner, planner, _, _ = chain("prioritized_sweeping")
    theta = [n.theta.copy() for n in planner.model.nodes]
    version, n_tr = planner.model.version, planner.stats.transitions
    assert planner.observe(s, a, r, s2, False) is False
    assert planner.stats.rejected == 1 and why in planner.last_rejection
    assert planner.model.version == version and planner.stats.transitions == n_tr
    assert all(np.array_equal(t, n.theta) for t, n in zip(theta, planner.model.nodes))
    learner.q.check_consistency()


@pytest.mark.parametrize("strategy,backup", [("dyna", "single"),
                                             ("prioritized_sweeping", "single"),
                                             ("prioritized_sweeping", "batched")])  # fmt: skip
def test_planning_never_drives_values_above_the_reward_bound(strategy, backup):
    """With rewards <= 0 (the task's bound, reward_max 0, given to the learner and the model)
    every stored value ends at or below 0 from an over-estimated start (0.5 everywhere), every
    planned target is at most the observed reward bound, and the reward model never predicts
    above 0. Without the learner's bound the per-pair paths leave it (Eq. 2 on a neighbourhood
    overshoots its target)."""
    learner, _, _, x = chain("dyna", learner_kw={"reward_max": 0.0})
    model = DBNModel(("pos",), ("move",), ["pos' <- pos, move", "reward <- pos"], ridge=1e-6,
                     reward_max=0.0)  # fmt: skip
    cfg = PlannerConfig(strategy=strategy, backup=backup, budget_updates=20, alpha_scale=1.0,
                        alpha_max=1.0, reward_max=0.0)  # fmt: skip
    planner = Planner(learner, model, strategy, cfg.budget(), cfg)
    for i in range(N - 1):  # rewards all negative this time
        planner.observe(x[i][:1], x[i][1:], -0.01, [i + 1.0], False)
    S = np.linspace(-5.0, 30.0, 50)[:, None]
    assert np.all(model.predict(S, np.ones((50, 1)))[1] <= 0.0)  # extrapolation included
    learner.q.memory.q[:, learner.q.memory.alive_ids()] = 0.5  # an over-estimated start
    for _ in range(200):
        planner.plan()
    _lo, hi = planner.propagate.bounds()
    assert hi <= -0.01 + 1e-12  # targets: the largest observed reward's return
    assert np.max(learner.q.instances().values) <= 0.0  # the bound itself, not just "lower"


def test_batched_sweep_propagates_a_new_reward_back_along_the_chain():
    """The batched sweep carries the terminal reward to the chain's start within ten slices of
    64 backups and the stored values reach the fixed point gamma^(N-2-i)."""
    learner, planner, slots, x = chain("prioritized_sweeping", updates=64, backup="batched",
                                       refreshes=N, batch_size=4)  # fmt: skip
    g = learner.cfg.gamma
    planner.observe(x[N - 2][:1], x[N - 2][1:], 1.0, [N - 1.0], True)
    for _ in range(10):
        planner.plan()
    v = learner.q.memory.q[0, slots]
    want = g ** (N - 2 - np.arange(N - 1))
    # the kernel fixed point: gamma^(N-2-i) up to the small weight of the next instance along
    np.testing.assert_allclose(v, want, rtol=2e-3)
    assert np.all(np.diff(v) > 0)
    sw = planner.sweep
    assert sw.stats.backups == planner.stats.updates > 0
    d, _ = sw.deltas(slots, 0, 0)
    assert np.nanmax(np.abs(d)) < 0.3  # residuals fall as the sweep converges
    learner.q.check_consistency()


def test_batched_sweep_backs_up_the_largest_residuals_first():
    learner, planner, slots, x = chain("prioritized_sweeping", updates=1, backup="batched",
                                       refreshes=N, batch_size=1)  # fmt: skip
    planner.observe(x[N - 2][:1], x[N - 2][1:], 1.0, [N - 1.0], True)
    before = learner.q.memory.q[0, slots].copy()
    planner.plan()  # one backup: the terminal pair has the only non-zero residual
    changed = np.flatnonzero(learner.q.memory.q[0, slots] != before)
    assert changed.tolist() == [N - 2]


def test_batched_sweep_kernel_equals_its_reference():
    from ibrl_controller.planning.kernel_sweep import _deltas_kernel, deltas_reference

    rng = np.random.default_rng(3)
    n, k, T = 40, 6, 2
    nb_ids = rng.integers(-1, n, (T, n, k))
    nb_ids = np.sort(nb_ids, axis=2)[:, :, ::-1].copy()  # valid ids first, -1 pads last
    nb_w = rng.uniform(0.0, 1.0, (T, n, k))
    birth = rng.integers(0, 5, n)
    nb_birth = np.where(rng.random((T, n, k)) < 0.9, birth[np.maximum(nb_ids, 0)], -7)
    alive = rng.random(n) < 0.85
    qtab = rng.normal(-1.0, 1.0, (T, n))
    reward, term = rng.uniform(-1.0, 0.0, n), rng.random(n) < 0.2
    reward[:3] = np.nan  # non-finite model predictions: skipped
    rows = np.flatnonzero(alive)
    for t, code in ((0, 1), (1, 0), (0, -2), (1, -1)):
        for w0, support in ((0.0, True), (0.3, False)):
            args = (rows, reward, term, nb_ids, nb_w, nb_birth, qtab, t, code, alive, birth,
                    w0, -2.0, 0.9, -5.0, 0.0)  # fmt: skip
            want, want_stale = deltas_reference(*args, support)
            out, stale = np.empty(len(rows)), np.zeros(len(rows), bool)
            _deltas_kernel(*args, support, out, stale)
            np.testing.assert_allclose(out, want, rtol=1e-12, atol=1e-12)
            assert np.array_equal(stale, want_stale)


def test_learner_values_stay_inside_the_reward_bounds():
    """A property of the learner itself (no planner): with every reward in [-10, -0.001] (the
    task's bounds, given) no stored value leaves [-10 / (1 - gamma), -0.001]; the same run with
    clip_values off does leave it (kernel-regression TD steps overshoot), so the check can fail."""

    def run(clip: bool) -> tuple[float, float, tuple[float, float]]:
        cfg = LearnerConfig(gamma=0.9, clip_values=clip, bandwidth=0.3, alpha_initial=1.0,
                            alpha_floor=1.0, visit_exponent=0.0, tau_d=0.3, reward_min=-10.0,
                            reward_max=-0.001)  # fmt: skip
        agent = IBRLLearner(2, [-1.0], [1.0], cfg, [-1.0, -1.0], [1.0, 1.0], seed=0)
        rng = np.random.default_rng(0)
        for _episode in range(30):
            agent.begin_episode()
            s, r = rng.uniform(-1, 1, 2), 0.0
            for _step in range(30):
                a = agent.step(s, r)
                s = np.clip(s + 0.2 * np.array([a[0], rng.normal()]), -1, 1)
                r = -0.001 - 3.0 * abs(s[1]) ** 3 * rng.random()
            agent.step(s, -10.0, terminal=True)
        v = agent.q.instances().values
        return float(v.min()), float(v.max()), agent.q.value_bounds()

    lo_v, hi_v, (lo, hi) = run(True)
    assert lo <= lo_v and hi_v <= hi <= -0.001 + 1e-12
    lo_v, hi_v, _ = run(False)
    assert hi_v > hi or lo_v < lo, (lo_v, hi_v, lo, hi)


def test_closed_planner_detaches_from_the_learner():
    learner, planner, _slots, x = chain("prioritized_sweeping")
    planner.close()
    learner.q.update(x[N - 2], 1.0)  # the listener must be a no-op now
    assert planner.strategy._changed == []
    assert planner.plan().updates_last_step == 0
    assert planner.observe(x[0][:1], x[0][1:], 0.0, [1.0]) is False
    learner.q.check_consistency()


@pytest.mark.parametrize("strategy", ["dyna", "prioritized_sweeping"])
def test_planning_controller_trains_headless(strategy):
    from highway_sim.schedule import TrialSchedule
    from highway_sim.simulator import SimConfig, Simulator
    from ibrl_controller.controller import ControllerConfig, ControllerCore
    from ibrl_controller.training import train

    def run():
        sim = Simulator(SimConfig(track="oval", speed=25.0, max_trial_time=4.0), seed=0)
        # the lane state the DBN structure (LANE_STRUCTURE) is written for
        lane = ("lateral_offset", "heading_error", "curvature", "preview_curvature_2")
        # a pessimistic Q0, as config/ibrl_lane.yaml: greedy successor actions have support
        learner = LearnerConfig(bandwidth=0.05, prior_q=-10.0)
        core = ControllerCore(ControllerConfig(seed=0, features=lane, learner=learner))
        ctl = PlanningController.build(core, PlannerConfig(strategy=strategy, budget_updates=3))
        planner = ctl.planner
        recs = train(sim, ctl, TrialSchedule.single("oval", 25), 4)
        steps = sum(r.summary.steps for r in recs)
        return [r.summary.total_reward for r in recs], planner, core, steps

    rewards, planner, core, steps = run()
    assert planner.stats.transitions == steps  # one per simulated step
    assert planner.stats.updates > 0 and planner.model.error < 0.5
    core.learner.q.check_consistency()
    assert run()[0] == rewards  # same seed, same result


def sweep_on_a_quadratic_reward(outcomes: str, steps: int = 300, strategy="prioritized_sweeping",
                                backup="batched"):  # fmt: skip
    """Real learner steps on pos' = clip(pos + 0.3 move), reward -pos'^2, with a DBN whose
    reward node is linear in pos (it cannot fit the reward) and the batched sweep planning."""
    cfg = LearnerConfig(value_estimator="single", bandwidth=0.1, scaling="ranges",
                        sigma_mode="off", tau_d=0.05, epsilon_initial=0.5)  # fmt: skip
    learner = IBRLLearner(1, [-1.0], [1.0], cfg, [-2.0], [2.0], seed=0)
    model = DBNModel(("pos",), ("move",), ["pos' <- pos, move", "reward <- pos"], ridge=1e-6)
    pc = PlannerConfig(strategy=strategy, outcomes=outcomes, budget_updates=8, samples_capacity=200,
                       backup=backup)  # fmt: skip
    planner = Planner(learner, model, pc.strategy, pc.budget(), pc)
    rng = np.random.default_rng(1)
    for t in range(steps):  # the controller's order: act on s', then observe (s, a, r, s')
        if t % 30 == 0:
            learner.begin_episode()
            s = rng.uniform(-2, 2, 1)
            a = learner.step(s, 0.0)
        s2 = np.clip(s + 0.3 * a, -2.0, 2.0)
        r = float(-(s2[0] ** 2))
        a2 = learner.step(s2, r)
        planner.observe(s, a, r, s2, False)
        planner.plan()
        s, a = s2, a2
    return learner, planner


@pytest.mark.parametrize("outcomes", ["model", "observed_reward", "observed"])
def test_batched_sweep_rows_use_the_configured_outcomes(outcomes):
    """observed_reward: every row of an instance stored by a real step carries that step's
    reward (exactly -pos'^2 of its own x); observed: its successor too; model: the linear
    reward node's prediction, which misses the quadratic. An instance added without a real
    transition (as averaging makes them) falls back to the model."""
    learner, planner = sweep_on_a_quadratic_reward(outcomes)
    sw, mem = planner.sweep, learner.q.memory
    ids = mem.alive_ids()
    x = mem.x[ids]
    true_next = np.clip(x[:, 0] + 0.3 * x[:, 1], -2.0, 2.0)
    reward_error = np.abs(sw.reward[ids] - (-(true_next**2)))
    next_error = np.abs(sw.next_state[ids, 0] - true_next)
    if outcomes == "model":
        assert sw.stats.observed == 0 and reward_error.max() > 0.1
    else:
        assert sw.stats.observed == len(ids) > 20
        assert reward_error.max() == 0.0
        assert (next_error.max() == 0.0) == (outcomes == "observed")
    new = learner.q.add_instances(np.array([[0.5, 0.0]]), np.zeros(1))
    planner.plan()
    S2, R, _ = planner.model.predict(np.array([[0.5]]), np.array([[0.0]]))
    assert sw.reward[new[0]] == R[0] and sw.next_state[new[0], 0] == S2[0, 0]
    learner.q.check_consistency()


def test_unknown_or_unused_outcomes_are_refused():
    with pytest.raises(ValueError, match="outcomes='replay'"):
        PlannerConfig(outcomes="replay")
    for kw in ({"strategy": "forward"}, {"backup": "single"}, {"strategy": "none"}):
        with pytest.raises(ValueError, match="only dyna and batched prioritized sweeping"):
            PlannerConfig(outcomes="observed", **kw)
    PlannerConfig(outcomes="observed", strategy="dyna")  # both users accept it
    PlannerConfig(outcomes="observed_reward")


@pytest.mark.parametrize("outcomes", ["observed_reward", "observed"])
def test_dyna_with_observed_outcomes_replays_recorded_transitions(outcomes):
    """Dyna's sample model keeps the last samples_capacity real transitions and backs up their
    observed reward (and successor, with observed) instead of the model's prediction."""
    learner, planner = sweep_on_a_quadratic_reward(outcomes, 300, "dyna", backup="single")
    samples = planner.samples
    assert samples.count == 300 and len(samples) == 200  # the last 200 of 300
    true_next = np.clip(samples.x[:, 0] + 0.3 * samples.x[:, 1], -2.0, 2.0)
    np.testing.assert_array_equal(samples.next_state[:, 0], true_next)
    np.testing.assert_array_equal(samples.reward, -(true_next**2))
    x, s2, r, _ = samples.draw(np.random.default_rng(0))
    if outcomes == "observed":
        pick = (s2, r, True)  # a terminal outcome: the target is its reward alone
        backup = planner.propagate(x, pick)
        assert backup.target == r and np.array_equal(backup.next_state, s2)
    else:
        backup = planner.propagate(x, (None, r, False))
        S2, _, _ = planner.model.predict(x[None, :1], x[None, 1:])
        assert np.array_equal(backup.next_state, S2[0])
    assert planner.stats.updates > 0
    learner.q.check_consistency()


def test_model_outcomes_keep_no_samples():
    _, planner = sweep_on_a_quadratic_reward("model", steps=40, strategy="dyna", backup="single")
    assert planner.samples is None and planner.stats.transitions == 40


def test_batched_dyna_backs_up_rows_drawn_at_random():
    """Dyna on the batched sweep: the same backups as prioritized sweeping, but the rows of a
    batch are drawn uniformly, not the largest |delta| first."""
    learner, planner = sweep_on_a_quadratic_reward("model", steps=300, strategy="dyna")
    sweep = planner.sweep
    assert sweep is not None and sweep.selection == "uniform" and planner.samples is None
    assert planner.stats.updates > 0
    learner.q.check_consistency()
    ids = sweep.sync()
    before = learner.q.memory.q.copy()
    n = len(ids) // 4
    assert sweep.batch(ids, limit=n) > 0
    moved = np.flatnonzero(np.any(learner.q.memory.q != before, axis=0))
    mag = np.abs(sweep.last_delta[:, ids]).max(0)
    top = set(ids[np.argsort(-mag)[:n]].tolist())
    assert len(moved) <= n and not set(moved.tolist()) <= top  # not the priority order
    _, ps = sweep_on_a_quadratic_reward("model", steps=300)
    assert ps.sweep.selection == "priority"
