"""The kd-tree index stays exact (equals brute force) under any add/remove/average/rebuild
sequence; candidate sets for the beam search contain every possible neighbour."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from ibrl_controller.learner import IBRLLearner, LearnerConfig


def brute(q, zq, k, radius):
    alive = q.memory.alive_ids()
    diff = zq[:, None, :] - q.memory.z[alive][None]
    d2 = np.zeros(diff.shape[:2])
    for j in range(diff.shape[2]):  # summed in coordinate order, the learner's definition
        d2 += diff[..., j] * diff[..., j]
    out = []
    for row in d2:
        sel = np.flatnonzero(row <= radius * radius)
        sel = sel[np.argsort(row[sel], kind="stable")][:k]
        out.append((alive[sel], row[sel]))
    return out


def assert_exact(q, zq, k, radius):
    ids, d2 = q.index.query(zq, k, radius)
    for (bid, bd2), rid, rd2 in zip(brute(q, zq, k, radius), ids, d2):
        n = len(bid)
        assert (rid >= 0).sum() == n
        assert np.array_equal(rd2[:n], bd2)  # identical distances, nearest first
        # same instances (ties at the k-th distance may swap equal-distance members)
        strict = bd2 < (bd2[-1] if n else 0)
        assert set(rid[:n][rd2[:n] < (bd2[-1] if n else 0)]) == set(bid[strict])
        assert np.all(np.isinf(rd2[n:]))


OPS = st.lists(
    st.tuples(
        st.sampled_from(["add", "add", "remove", "average", "rebuild", "sigma"]),
        st.integers(1, 12),
        st.integers(0, 2**31 - 1),
    ),
    min_size=1,
    max_size=25,
)


@settings(max_examples=40, deadline=None)
@given(ops=OPS, k=st.integers(1, 9), rebuild_every=st.integers(1, 20))
def test_index_equals_brute_force_after_any_op_sequence(ops, k, rebuild_every):
    cfg = LearnerConfig(
        value_estimator="single",
        rebuild_every=rebuild_every,
        k_neighbours=k,
        candidate_cap=max(k, 40),
        max_instances=10_000,
        bandwidth=0.5,
        tau_k=2.5,
        sigma_mode="full",
    )
    ag = IBRLLearner(2, [-1.0], [1.0], cfg, -np.ones(2), np.ones(2))
    q = ag.q
    for op, n, seed in ops:
        rng = np.random.default_rng(seed)
        if op == "add":
            q.add_instances(rng.uniform(-1, 1, (n, 3)), rng.normal(size=n))
        elif op == "remove" and q.count:
            alive = q.memory.alive_ids()
            q.remove_instances(rng.choice(alive, min(n, len(alive)), replace=False))
        elif op == "average" and q.count >= 2:
            q.size_bound.max_instances = max(1, q.count - n)
            q.size_bound.enforce()
            q.size_bound.max_instances = 10_000
        elif op == "rebuild":
            q.index.rebuild()
        elif op == "sigma":  # a metric change re-indexes everything
            a = rng.normal(size=(3, 3))
            q.metric.pending = 4.0 * np.eye(3) + 0.5 * (a @ a.T)
            if q.metric.maybe_commit(force=True):
                q.reindex()
        q.check_consistency()
        zq = np.random.default_rng(seed + 1).uniform(-3, 3, (4, 3))
        if q.count:
            zq[0] = q.memory.z[q.memory.alive_ids()[0]]  # a query exactly on an instance
        assert_exact(q, zq, k, cfg.tau_k)
        assert_exact(q, zq, k + 3, np.inf)
        # candidates of a state contain every neighbour of (s, a) for any action a
        s = np.random.default_rng(seed + 2).uniform(-1, 1, 2)
        cand = q.search.candidates(s)
        for a in np.linspace(-1, 1, 5):
            ids, _ = q.neighbours(np.array([[*s, a]]))
            assert set(ids[0][ids[0] >= 0]) <= set(cand.ids)
            if cand.complete:  # the exact neighbours also come from the candidate set
                _, d22 = q.search.neighbours_at(cand, np.array([a]))
                _, d2 = q.neighbours(np.array([[*s, a]]))
                assert np.allclose(d22, d2, rtol=1e-12, atol=1e-12)


def test_brute_index_matches_kdtree():
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (500, 3))
    v = rng.normal(size=500)
    preds = []
    for search in ("kdtree", "brute"):
        cfg = LearnerConfig(value_estimator="single", neighbour_search=search, rebuild_every=64)
        ag = IBRLLearner(2, [-1.0], [1.0], cfg, -np.ones(2), np.ones(2))
        ag.q.add_instances(x, v)
        ag.q.remove_instances(np.arange(0, 500, 7))
        preds.append(ag.q.predict(rng.uniform(-1, 1, (50, 3))))
        rng = np.random.default_rng(0)
        rng.uniform(-1, 1, (500, 3)), rng.normal(size=500)
    assert np.allclose(preds[0], preds[1], rtol=0, atol=1e-12)
