"""Growth control (tau_d, epsilon gates), the size bound (averaging by score, FIFO, LRU) and
memory growth (Section 1.3)."""

import numpy as np
import pytest

from ibrl_controller.learner import IBRLLearner, LearnerConfig
from ibrl_controller.learner.kernel import regress


def make(**kw):
    cfg = LearnerConfig(
        **{"value_estimator": "single", "epsilon_initial": 0.0, "epsilon_floor": 0.0, **kw}
    )
    return IBRLLearner(1, [-1.0], [1.0], cfg, [-1.0], [1.0], seed=0)


def test_density_threshold_gates_storage():
    # bandwidth 0.5 -> kernel distance = 2 * scaled distance; tau_d = 0.5 -> 0.25 in x units.
    # Positive rewards make the stored instance attractive, so the argsup stays near a = 0.
    ag = make(bandwidth=0.5, tau_d=0.5, tau_k=2.0)
    ag.begin_episode()
    a0 = ag.step([0.0], 0.0)
    assert a0[0] == 0.0  # empty Q: a tie, broken toward the centre
    ag.step([0.1], 1.0)  # learns at (0.0, a0): memory empty -> stored
    assert ag.q.count == 1
    ag.step([0.9], 1.0)  # learns at (0.1, ~0): kernel distance ~0.2 < tau_d -> not stored
    assert ag.q.count == 1
    ag.step([0.0], 1.0)  # learns at (0.9, a): far from everything -> stored
    assert ag.q.count == 2
    # the same sequence with tau_d = 0 stores every example
    ag = make(bandwidth=0.5, tau_d=0.0, tau_k=2.0)
    ag.begin_episode()
    for s in ([0.0], [0.1], [0.9], [0.0]):
        ag.step(s, 1.0)
    assert ag.q.count == 3


def test_error_threshold_gates_storage():
    ag = make(bandwidth=0.5, tau_d=0.1, store_error_threshold=5.0)
    ag.q.add_instances(np.array([[0.0, 0.0]]), np.array([-1.0]))
    x = np.array([0.3, 0.0])  # beyond tau_d but predicted from the instance (Q = -1)
    ag.begin_episode()
    ag.step(x[:1], 0.0)
    ag.step([0.5], -1.5)  # target ~ -1.5 + gamma*Q: error small -> not stored
    assert ag.q.count == 1
    ag2 = make(bandwidth=0.5, tau_d=0.1, store_error_threshold=5.0)
    ag2.q.add_instances(np.array([[0.0, 0.0]]), np.array([-1.0]))
    ag2.begin_episode()
    ag2.step(x[:1], 0.0)
    ag2.step([0.5], -50.0)  # error 49 > 5: stored
    assert ag2.q.count == 2


def direct_score(q, i):
    """score_i from its definition (Section 1.3), evaluated with full queries."""
    mem = q.memory
    # Q^{-i}: the k nearest instances other than i (hence k + 1 including i itself)
    ids, d2 = q.index.query(q.to_z(mem.x[i][None]), q.cfg.k_neighbours + 1, q.cfg.tau_k)
    keep = ids != i
    q_minus, _ = regress(np.where(keep, d2, np.inf), q.values_of(ids), 0.0, 0.0)
    term1 = abs(mem.q[0, i] - q_minus[0])
    nb = ids[0][(ids[0] >= 0) & (ids[0] != i)]
    total = 0.0
    for j in nb:
        # Q(x_j) over the local set {i} + N(i), with and without i
        loc = np.concatenate([[i], nb])
        dd = ((mem.z[loc] - mem.z[j]) ** 2).sum(axis=1)
        w = np.exp(-dd) * (dd <= q.cfg.tau_k**2)
        v = mem.q[0, loc]
        full = (w * v).sum() / w.sum()
        minus = (w[1:] * v[1:]).sum() / w[1:].sum()
        total += abs(full - minus)
    return term1 + total / max(len(nb), 1)


def test_scores_match_definition():
    rng = np.random.default_rng(1)
    ag = make(bandwidth=0.3, tau_k=2.5, k_neighbours=6)
    x = rng.uniform(-1, 1, (40, 2))
    ag.q.add_instances(x, np.sin(3 * x[:, 0]) + rng.normal(0, 0.1, 40))
    slots = ag.q.memory.alive_ids()[:10]
    got = ag.q.size_bound.scores(slots)
    want = [direct_score(ag.q, i) for i in slots]
    assert np.allclose(got, want, rtol=1e-9)


def test_averaging_merges_lowest_score_pair_at_midpoint():
    rng = np.random.default_rng(2)
    ag = make(bandwidth=0.3, max_instances=30, size_bound_policy="average")
    x = rng.uniform(-1, 1, (30, 2))
    ag.q.add_instances(x, rng.normal(size=30))
    q, mem = ag.q, ag.q.memory
    q.size_bound._rescore(mem.alive_ids())
    lowest = int(np.argmin(np.where(mem.alive, mem.score, np.inf)))
    ids, _ = q.index.query(mem.z[lowest][None], 2, np.inf)
    partner = int(ids[0][ids[0] != lowest][0])
    xi, xj = mem.x[lowest].copy(), mem.x[partner].copy()
    vi, vj = mem.q[0, lowest], mem.q[0, partner]
    total_before = mem.q[0, mem.alive_ids()].sum()
    q.add_instances(np.array([[5.0, 5.0]]) * 0 + 0.99, np.array([0.0]))  # 31 > bound
    assert q.count == 30
    inst = q.instances()
    mid = np.where(np.all(np.isclose(inst.x, 0.5 * (xi + xj)), axis=1))[0]
    assert len(mid) == 1 and inst.values[0, mid[0]] == pytest.approx(0.5 * (vi + vj))
    assert not np.any(np.all(np.isclose(inst.x, xi), axis=1))
    # the mean value is preserved: sum changes by -(vi+vj)/2 (+0 for the new instance)
    assert inst.values[0].sum() == pytest.approx(total_before - 0.5 * (vi + vj))
    q.check_consistency()


@pytest.mark.parametrize("policy", ["average", "fifo", "lru"])
def test_size_bound_policies_keep_count_and_tree(policy):
    rng = np.random.default_rng(3)
    ag = make(max_instances=50, size_bound_policy=policy, rebuild_every=16, tau_d=0.05)
    ag.begin_episode()
    s = np.zeros(1)
    for _ in range(400):
        a = ag.step(s, -float(s @ s))
        s = np.clip(s + 0.1 * a + rng.normal(0, 0.2, 1), -1, 1)
    assert ag.q.count == 50
    ag.q.check_consistency()
    z = rng.uniform(-5, 5, (20, 2))
    _, d2 = ag.q.index.query(z, 5, 3.0)
    alive = ag.q.memory.alive_ids()
    for zi, row in zip(z, d2):
        bd = np.sort(((ag.q.memory.z[alive] - zi) ** 2).sum(axis=1))
        bd = bd[bd <= 9.0][:5]
        assert np.allclose(row[: len(bd)], bd) and np.all(np.isinf(row[len(bd) :]))


def test_fifo_removes_oldest_and_lru_least_recently_used():
    ag = make(max_instances=3, size_bound_policy="fifo")
    xs = np.array([[-0.9, 0], [-0.3, 0], [0.3, 0], [0.9, 0]])
    for i, x in enumerate(xs):
        ag.q.add_instances(x[None], np.array([float(i)]))
    assert sorted(ag.q.instances().q.tolist()) == [1.0, 2.0, 3.0]
    ag = make(max_instances=3, size_bound_policy="lru", bandwidth=0.2)
    for i, x in enumerate(xs[:3]):
        ag.q.add_instances(x[None], np.array([float(i)]))
    ag.q.stamp = 10
    ag.q.update(xs[0], 0.0)  # instance 0 used recently
    ag.q.stamp = 11
    ag.q.add_instances(xs[3][None], np.array([3.0]))
    assert sorted(ag.q.instances().q.tolist()) == [0.0, 2.0, 3.0]


def test_memory_grows_by_doubling():
    ag = make(initial_capacity=4, max_instances=100)
    rng = np.random.default_rng(0)
    for _ in range(9):
        ag.q.add_instances(rng.uniform(-1, 1, (1, 2)), np.zeros(1))
    assert ag.q.memory.capacity == 16 and ag.q.count == 9
    ag.q.check_consistency()
