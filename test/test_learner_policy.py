"""argsup by beam search (Section 1.2): global maximum of a multimodal Q, ties, 2-D actions."""

import numpy as np
import pytest

from ibrl_controller.learner import IBRLLearner, LearnerConfig


def multimodal(a):
    """Three peaks on [-1, 1]; the global one is narrow, at a = 0.62."""
    return (
        0.8 * np.exp(-(((a + 0.6) / 0.15) ** 2))
        + 0.7 * np.exp(-(((a - 0.0) / 0.2) ** 2))
        + 1.0 * np.exp(-(((a - 0.62) / 0.06) ** 2))
    )


def make(action_low=(-1.0,), action_high=(1.0,), **kw):
    cfg = LearnerConfig(
        **{"value_estimator": "single", "bandwidth": 0.05, "tau_k": 3.0, "k_neighbours": 16, **kw}
    )
    return IBRLLearner(1, list(action_low), list(action_high), cfg, [-1.0], [1.0], seed=0)


def test_beam_search_finds_global_maximum_of_multimodal_q():
    ag = make()
    a = np.linspace(-1, 1, 161)
    for s in (-0.5, 0.0, 0.5):
        ag.q.add_instances(np.column_stack([np.full_like(a, s), a]), multimodal(a))
    for s in (0.0, 0.02):
        act = ag.q.search.argsup(np.array([s]))
        grid = np.linspace(-1, 1, 4001)
        q = ag.q.predict(np.column_stack([np.full_like(grid, s), grid]))
        q_act = ag.q.predict(np.array([[s, act[0]]]))[0]
        assert abs(act[0] - grid[np.argmax(q)]) < 0.01  # the narrow global peak, not a local one
        assert q_act >= q.max() - 1e-4
    # greedy() returns the value max_a Q(s, a) and the argsup, for a batch of states
    vals, acts = ag.q.greedy(np.array([[0.0], [0.5]]))
    assert acts.shape == (2, 1) and np.allclose(acts[:, 0], 0.62, atol=0.01)
    assert np.allclose(vals, ag.q.predict(np.column_stack([[0.0, 0.5], acts[:, 0]])))


def test_fine_resolution_near_optimum():
    # steering-like box +-0.1 rad; the optimum at 0.0123 must be found to ~0.002 rad
    ag = make(action_low=(-0.1,), action_high=(0.1,), bandwidth=0.2, tau_k=3.0)
    a = np.linspace(-0.1, 0.1, 41)
    ag.q.add_instances(np.column_stack([np.zeros_like(a), a]), -(((a - 0.0123) / 0.1) ** 2))
    act = ag.q.search.argsup(np.array([0.0]))
    assert abs(act[0] - 0.0123) < 0.002


@pytest.mark.parametrize("pref", ["centre", "previous"])
def test_ties_on_empty_or_flat_q_never_pick_full_lock(pref):
    ag = make(tie_preference=pref)
    assert ag.q.search.argsup(np.array([0.3]), previous=np.array([0.4]))[0] == (
        0.0 if pref == "centre" else 0.4
    )
    # a flat Q (all instances equal) is a tie too
    a = np.linspace(-1, 1, 21)
    ag.q.add_instances(np.column_stack([np.zeros_like(a), a]), np.full_like(a, -3.0))
    act = ag.q.search.argsup(np.array([0.0]), previous=np.array([0.4]))[0]
    assert act == pytest.approx(0.0 if pref == "centre" else 0.4, abs=1e-9)
    assert abs(act) < 1.0


def test_two_dimensional_action_box():
    cfg = LearnerConfig(
        value_estimator="single", bandwidth=0.1, tau_k=3.0, k_neighbours=16, screen_points=81
    )
    ag = IBRLLearner(1, [-0.1, -3.0], [0.1, 2.0], cfg, [-1.0], [1.0])
    g1, g2 = np.meshgrid(np.linspace(-0.1, 0.1, 31), np.linspace(-3, 2, 31))
    st, ac = np.zeros(g1.size), np.column_stack([g1.ravel(), g2.ravel()])
    peak = np.array([0.03, -1.0])
    v = -(((ac - peak) / [0.1, 2.5]) ** 2).sum(axis=1)
    ag.q.add_instances(np.column_stack([st, ac]), v)
    act = ag.q.search.argsup(np.array([0.0]))
    assert np.allclose(act, peak, atol=[0.004, 0.1])
    assert np.all(act >= [-0.1, -3.0]) and np.all(act <= [0.1, 2.0])


def test_textbook_step_of_the_benchmark_selects_the_same_actions():
    """bench_learner_step's baseline (every Q evaluation over all instances, no candidate set,
    no pruning) learns along the same trajectory as the learner: the speed-up it reports
    compares two implementations of the same step."""
    import argparse

    import bench_learner_step as bench

    args = argparse.Namespace(k=24, beams=4, rebuild_every=64)
    fast, naive = bench.make_learner(1500, "kdtree", args), bench.make_naive(1500, args)
    for ag in (fast, naive):
        bench.fill(ag, 1500, np.random.default_rng(3))
        ag.begin_episode()
    rng = np.random.default_rng(1)
    s, r = rng.uniform(-0.5, 0.5, 4), 0.0
    for _ in range(40):
        a, b = fast.step(s, r), naive.step(s, r)
        assert np.allclose(a, b, rtol=0, atol=1e-9)
        s = np.clip(0.97 * s + 0.05 * rng.normal(size=4) + 0.02 * a[0], -1, 1)
        r = -float(s @ s)
    assert fast.q.count == naive.q.count and fast.q.size_bound.merges > 0


def test_benchmark_replays_take_the_same_actions():
    """bench_learner_step times the per-step minimum over replays of one seeded run: that is
    only the step's own cost if every replay takes exactly the same steps (it checks)."""
    import argparse

    import bench_learner_step as bench

    args = argparse.Namespace(k=24, beams=4, rebuild_every=16, replays=2, steps=40, warmup=5)
    times, step_min, ag, rebuilds = bench.replayed(600, args)
    assert times.shape == (2, 40) and np.array_equal(step_min, times.min(axis=0))
    assert ag.q.size_bound.merges > 0 and rebuilds > 0  # the bound and the index at work
    assert "shared with replay 1" in bench.replay_agreement(times)


def confounded(ridge, scope="everywhere"):
    """Q(s, a) = 6 s - (a - 0.3)^2 seen through instances whose actions fall as their state
    rises (a policy that acts by state): nearby states' values swamp the action's effect."""
    ag = make(bandwidth=0.1, k_neighbours=32, local_linear_ridge=ridge, local_linear_scope=scope)
    rng = np.random.default_rng(3)
    a = rng.uniform(-1, 1, 400)
    s = -0.15 * a + rng.normal(0, 0.05, 400)
    ag.q.add_instances(np.column_stack([s, a]), 6.0 * s - (a - 0.3) ** 2)
    return ag


def test_local_linear_argsup_undoes_a_slope_along_the_state():
    states = np.linspace(-0.08, 0.08, 9)
    plain, local = confounded(0.0), confounded(0.001)
    a_plain = np.array([plain.q.search.argsup(np.array([s]))[0] for s in states])
    a_local = np.array([local.q.search.argsup(np.array([s]))[0] for s in states])
    assert np.all(np.abs(a_plain - 0.3) > 0.2)  # plain kernel regression: the state's bias
    assert np.all(np.abs(a_local - 0.3) < 0.06)  # a slope in every average: the true argmax


def test_local_linear_scope_acting_corrects_only_the_driven_action():
    plain, acting = confounded(0.0), confounded(0.001, "acting")
    for s in (-0.05, 0.05):
        state = np.array([s])
        assert acting.q.search.argsup(state)[0] == plain.q.search.argsup(state)[0]  # backups
        assert abs(acting.act(state)[0] - 0.3) < 0.06  # the driven action: corrected
