"""The compiled learner pinned to the plain-numpy reference of the Figure 1 step
(learner/reference.py) on seeded random memories: prediction, neighbours, the TD update and the
Sigma step, the argsup, the averaging scores and merges, and whole steps, one after another.
Each comparison is also shown to fail on a small perturbation."""

import copy

import numpy as np
import pytest

from ibrl_controller.learner import IBRLLearner, LearnerConfig
from ibrl_controller.learner import reference as ref

STATE_DIM = 2
# numpy and the compiled kernels sum in different orders: a few ulp per operation, far below
# any change of a value that matters (the perturbation checks move values by 1e-6)
RTOL = 1e-10


def learner(n=300, da=1, seed=0, noise=0.05, enforce=True, **kw) -> IBRLLearner:
    """A learner whose memory holds n random instances of a smooth value function + noise."""
    cfg = LearnerConfig(**{"bandwidth": 0.3, "max_instances": 10_000, **kw})
    ones = np.ones(STATE_DIM)
    ag = IBRLLearner(STATE_DIM, [-1.0] * da, [1.0] * da, cfg, -ones, ones, seed=seed)
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, (n, STATE_DIM + da))
    v = np.sin(3 * x[:, 2]) * np.cos(2 * x[:, 0]) + 0.3 * x[:, 1] - (x[:, -1] - 0.3) ** 2 * (da > 1)
    v = v + noise * rng.normal(size=n)
    values = np.vstack([v, v + noise * rng.normal(size=n)])[: ag.q.n_tables]
    ag.q.add_instances(x, values, enforce=enforce)
    ag.q.index.rebuild()  # into the kd-tree (instances added later wait in its pending list)
    return ag


def snapshot(ag: IBRLLearner) -> ref.Learner:
    """The reference's copy of a learner's state (instances in slot order)."""
    q, mem, state = ag.q, ag.q.memory, ag.state_dict()
    ids = mem.alive_ids()
    memory = ref.Memory(
        mem.x[ids].copy(), mem.q[:, ids].copy(), mem.visits[ids].copy(), mem.last_used[ids].copy()
    )
    metric = ref.Metric(
        q.scaler.offset.copy(), q.scaler.scale.copy(), q.metric.sigma.copy(),
        q.metric.pending.copy(), q.metric.steps_since_commit,
    )  # fmt: skip
    prev_x, prev_action = state["prev_x"], state["prev_action"]
    return ref.Learner(
        ag.cfg, memory, metric, q.action_low.copy(), q.action_high.copy(), copy.deepcopy(ag.rng),
        ag.t, ag.episode, None if prev_x is None else np.array(prev_x), state["prev_table"],
        None if prev_action is None else np.array(prev_action),
    )  # fmt: skip


def rows(memory_x, memory_q, visits, last_used) -> np.ndarray:
    """Instances as rows [x, Q per table, visits, last_used], sorted: slot order aside."""
    table = np.column_stack([memory_x, memory_q.T, visits, last_used])
    return table[np.lexsort(table.T[::-1])]


def compiled_rows(ag: IBRLLearner) -> np.ndarray:
    mem = ag.q.memory
    ids = mem.alive_ids()
    return rows(mem.x[ids], mem.q[:, ids], mem.visits[ids], mem.last_used[ids])


def reference_rows(r: ref.Learner) -> np.ndarray:
    m = r.memory
    return rows(m.x, m.q, m.visits, m.last_used)


def assert_pinned(got, want, rtol=RTOL, atol=1e-12) -> None:
    """got == want to rounding, and a change of 1e-6 in want would be seen."""
    got, want = np.asarray(got, float), np.asarray(want, float)
    assert np.allclose(got, want, rtol=rtol, atol=atol)
    assert not np.allclose(got, want + 1e-6 * (1.0 + np.abs(want)), rtol=rtol, atol=atol)


TABLES = (None, 0, 1, "min")


# ---------------------------------------------------------------- kernel regression


@pytest.mark.parametrize("kw", [{}, {"prior_weight": 0.3, "prior_q": -1.5, "k_neighbours": 5}])
def test_neighbours_and_prediction_equal_the_reference(kw):
    """The neighbour index's answers (kd-tree and pending list) are the brute-force scan's,
    and value_at (_value_kernel) and predict are the reference's kernel regression, for every
    table choice and an empty neighbourhood (Q0)."""
    ag = learner(**kw)
    rng = np.random.default_rng(1)
    ag.q.add_instances(rng.uniform(-1, 1, (30, 3)), rng.normal(size=30))  # not in the tree yet
    r = snapshot(ag)
    xs = np.vstack([rng.uniform(-1, 1, (40, 3)), [[50.0, 50.0, 0.0]]])  # the last: no neighbour
    ids, d2 = ag.q.neighbours(xs)
    for row, x in enumerate(xs):
        want_ids, want_d2 = ref.neighbours(r, x)
        n = len(want_ids)
        assert np.array_equal(ids[row, :n], want_ids) and np.all(ids[row, n:] == -1)
        assert np.allclose(d2[row, :n], want_d2, rtol=RTOL, atol=0)
    for table in TABLES:
        got = [ag.q.value_at(ids[row], d2[row], table) for row in range(len(xs))]
        want = [ref.predict(r, x, table) for x in xs]
        assert_pinned(got, want)
        assert_pinned(ag.q.predict(xs, table), want)
    assert got[-1] == pytest.approx(ag.cfg.prior_q)  # only the prior weighs, or nothing: Q0
    r.memory.q[0, ids[0, 0]] += 1e-4  # the comparison sees one value changed
    assert not np.isclose(ag.q.value_at(ids[0], d2[0], 0), ref.predict(r, xs[0], 0), rtol=RTOL)


# ---------------------------------------------------------------- TD update and Sigma


@pytest.mark.parametrize(
    "kw",
    [
        {"sigma_mode": "diagonal", "sigma_lr": 1.0, "prior_weight": 0.2, "prior_q": 0.5},
        {"sigma_mode": "diagonal", "sigma_step": "log", "sigma_lr": 1.0, "visit_exponent": 0.0},
        {"sigma_mode": "full", "sigma_lr": 1.0, "sigma_max_step": 1e-5},  # the step is capped
        {"sigma_mode": "off", "reward_min": -0.004, "reward_max": 0.004},  # Q within +-0.4
    ],
)
@pytest.mark.parametrize("table", [None, 0, 1])
def test_td_update_and_sigma_step_equal_the_reference(kw, table):
    """Eq. 2 (_td_update_kernel): E, the value deltas alpha_i E p_i of every updated table, the
    credit n_i, the stamps, clipping, and the Sigma gradient step (Section 1.4; the compiled
    Gram matrix and metric._diagonal_step / _diagonal_log_step / Metric.td_step)."""
    ag = learner(**kw)
    ag.q.memory.visits[:] = np.random.default_rng(2).uniform(0, 3, len(ag.q.memory.visits))
    ag.q.stamp = ag.t = 7
    rng = np.random.default_rng(3)
    for _ in range(15):
        r = snapshot(ag)
        x, target = rng.uniform(-1, 1, 3), float(rng.normal())
        ids, d2 = ag.q.neighbours(x[None])
        alpha = ref.schedule(ag.cfg, "alpha", r.t, r.episode)
        err, _ = ag.q.td_update_at(x, ids[0], d2[0], target, alpha, table, learn_metric=True)
        want_ids, want_d2 = ref.neighbours(r, x)
        want_err = ref.td_update(r, x, want_ids, want_d2, target, table)
        assert_pinned(err, want_err)
        assert np.allclose(compiled_rows(ag), reference_rows(r), rtol=RTOL, atol=1e-13)
        assert np.allclose(ag.q.metric.pending, r.metric.pending, rtol=RTOL, atol=0)
        assert ag.q.metric.steps_since_commit == r.metric.steps_since_commit
    assert (r.metric.pending != r.metric.sigma).any() == (ag.cfg.sigma_mode != "off")
    if ag.cfg.reward_max < np.inf:  # some updated values were clipped
        assert np.isin(ag.q.memory.q, ref.value_bounds(ag.cfg)).any()
    ref.td_update(r, x, want_ids, want_d2, target + 1e-4, table)  # another target: seen
    assert not np.allclose(compiled_rows(ag), reference_rows(r), rtol=RTOL, atol=1e-13)


# ---------------------------------------------------------------- argsup


@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"prior_weight": 0.3, "prior_q": -1.0},
        {"da": 2, "sigma_mode": "full", "beam_iters": 30},
    ],
)
def test_beam_search_finds_the_dense_searchs_maximum(kw):
    """argsup (_argsup_kernel) against the reference's dense grid + hill-climb, on a smooth Q
    (tau_k = 4: every instance is a neighbour, no weight jumps in or out), so that both find
    the same maximum; the beam only stops short of it by its final step."""
    ag = learner(n=500, noise=0.0, tau_k=4.0, k_neighbours=1000, **kw)
    r = snapshot(ag)
    rng = np.random.default_rng(4)
    gaps, shifted = [], []
    for _ in range(8):
        s = rng.uniform(-1, 1, STATE_DIM)
        for table in (None, 1, "min"):
            a = ag.q.search.argsup(s, table, None)
            best = ref.predict(r, np.r_[s, ref.argsup(r, s, table, None)], table)
            gaps.append(best - ref.predict(r, np.r_[s, a], table))
            away = np.clip(a + 0.05 * np.sign(-a + 1e-9), -1, 1)  # 0.05 toward the centre
            shifted.append(best - ref.predict(r, np.r_[s, away], table))
    # beam_resolution 0.005 with line-search fractions to 1/32: a step of ~1.6e-4 from the
    # maximum, where Q'' ~ 10 costs < 1e-6; 1e-5 leaves a margin for the grid's own rounding
    assert np.all(np.abs(gaps) <= 1e-5)
    assert np.median(shifted) > 1e-4  # a beam 0.05 off would be seen


def test_argsup_ties_go_to_the_preferred_action():
    """A flat Q (no instance near the state) is a tie everywhere: the box centre, or the
    previous action with tie_preference previous, in both implementations."""
    ag = learner(n=50, tie_preference="previous")
    r = snapshot(ag)
    far = np.array([40.0, -40.0])
    for previous in (None, np.array([0.37])):
        want = np.zeros(1) if previous is None else previous
        assert np.array_equal(ag.q.search.argsup(far, None, previous), want)
        assert np.array_equal(ref.argsup(r, far, None, previous), want)


# ---------------------------------------------------------------- size bound


@pytest.mark.parametrize("kw", [{}, {"prior_weight": 0.2, "prior_q": -1.0, "k_neighbours": 6}])
def test_averaging_scores_equal_the_reference(kw):
    """_scores_kernel: score_i for every instance (Section 1.3)."""
    ag = learner(**kw)
    r = snapshot(ag)
    slots = ag.q.memory.alive_ids()  # slot order = the reference's rows
    got = ag.q.size_bound.scores(slots)
    want = [ref.averaging_score(r, i) for i in range(len(slots))]
    assert_pinned(got, want, rtol=1e-9)


def test_size_bound_merges_as_the_reference():
    """One over max_instances with every score fresh, the learner merges the reference's
    lowest-score instance with its nearest neighbour, at the midpoint with the mean value
    (later merges may differ: the learner re-scores incrementally, size_bound.py)."""
    ag = learner(n=118, max_instances=117, enforce=False)
    mem = ag.q.memory
    mem.visits[:] = np.arange(len(mem.visits)) % 5  # merged credits add up
    mem.last_used[:] = np.arange(len(mem.visits)) % 7
    ag.q.size_bound._rescore(mem.alive_ids())  # every score fresh, as the reference's
    r = snapshot(ag)
    assert ag.q.size_bound.enforce() == 1
    ref.bound_size(r)
    assert ag.q.count == len(r.memory.x) == 117
    assert np.allclose(compiled_rows(ag), reference_rows(r), rtol=RTOL, atol=1e-13)
    ref.merge(r, 0, 1)  # one more merge: seen
    assert len(r.memory.x) != ag.q.count


# ---------------------------------------------------------------- whole steps


def beam_search_of(ag: IBRLLearner):
    """The learner's own argsup as the reference's ``greedy``: the reference then takes the
    learner's actions, and every other part of the step is compared."""
    return lambda _r, state, table, previous: ag.q.search.argsup(state, table, previous)


STEP_CONFIGS = [
    {"value_estimator": "double", "epsilon_initial": 0.3, "epsilon_floor": 0.3,
     "sigma_lr": 1.0, "metric_commit_every": 25, "metric_commit_tol": 0.0,
     "reward_min": -2.0, "reward_max": 0.0},
    {"value_estimator": "single", "prior_weight": 0.2, "prior_q": -0.5, "sigma_mode": "full",
     "sigma_lr": 1.0, "metric_commit_every": 30, "metric_commit_tol": 0.0,
     "alpha_schedule": "harmonic", "alpha_decay": 0.01, "epsilon_initial": 0.1},
    {"value_estimator": "clipped", "da": 2, "exploration_noise": "uniform",
     "tie_preference": "previous", "sigma_step": "log", "sigma_lr": 1.0,
     "metric_commit_every": 20, "metric_commit_tol": 0.0, "store_error_threshold": 0.05,
     "visit_exponent": 0.0, "epsilon_unit": "step", "epsilon_decay": 0.01},
]  # fmt: skip


def follow(ag: IBRLLearner, r: ref.Learner, episodes: int, steps: int) -> int:
    """agent.step and reference.step side by side over seeded episodes (terminal and
    truncated ends alternate): the same actions, and after every step the same instances,
    values, credits, stamps and Sigma. Returns how often Sigma was committed."""
    rng = np.random.default_rng(5)
    commits = 0
    for episode in range(episodes):
        ag.begin_episode()
        ref.begin_episode(r)
        s = rng.uniform(-0.8, 0.8, STATE_DIM)
        for t in range(steps):
            reward = -float(s @ s)
            last = t == steps - 1
            end = {"terminal": last and episode % 2 == 0, "truncated": last and episode % 2 == 1}
            sigma_before = ag.q.metric.sigma.copy()
            want = ref.step(r, s, reward, greedy=beam_search_of(ag), **end)
            got = ag.step(s, reward, **end)
            commits += not np.array_equal(sigma_before, ag.q.metric.sigma)
            assert (got is None) == (want is None)
            if got is not None:
                assert np.array_equal(got, want)
            assert ag.t == r.t and ag.q.count == len(r.memory.x)
            assert np.allclose(compiled_rows(ag), reference_rows(r), rtol=RTOL, atol=1e-12)
            assert np.allclose(ag.q.metric.sigma, r.metric.sigma, rtol=RTOL, atol=0)
            scale = RTOL * np.abs(r.metric.pending).max()  # tiny off-diagonal entries too
            assert np.allclose(ag.q.metric.pending, r.metric.pending, rtol=RTOL, atol=scale)
            if got is None:
                break
            s = np.clip(0.9 * s + 0.2 * got.mean() + rng.normal(0, 0.1, STATE_DIM), -1, 1)
    return commits


@pytest.mark.parametrize("kw", STEP_CONFIGS)
def test_steps_follow_the_reference_step_for_step(kw):
    """Whole steps from a filled memory: exploration, the double / clipped estimators,
    storage under tau_d and store_error_threshold, value clipping, Sigma commits."""
    ag = learner(n=150, tau_d=0.2, **kw)
    r = snapshot(ag)
    stored = ag.q.count
    assert follow(ag, r, episodes=4, steps=60) >= 3  # Sigma moved
    assert ag.q.count - stored >= 20  # instances were stored
    r.memory.q[0, 0] += 1e-6  # one value changed: seen
    assert not np.allclose(compiled_rows(ag), reference_rows(r), rtol=RTOL, atol=1e-12)


def test_a_new_learner_steps_as_the_reference():
    """From an empty memory in the default configuration: the reference's new_learner (the
    input scaling of an off-centre box, the initial Sigma, the random generator) and the
    learner agree step for step."""
    cfg = LearnerConfig(epsilon_initial=0.5, tau_d=0.1)
    low, high = -2.0 * np.ones(STATE_DIM), np.ones(STATE_DIM)
    ag = IBRLLearner(STATE_DIM, [-2.0], [1.0], cfg, low, high, seed=3)
    r = ref.new_learner(cfg, low, high, [-2.0], [1.0], seed=3)
    follow(ag, r, episodes=3, steps=50)
    assert ag.q.count >= 50
    assert np.allclose(r.metric.offset, ag.q.scaler.offset) and r.metric.offset[-1] == -0.5
