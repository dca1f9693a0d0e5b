"""The compiled (numba) kernels against their plain-numpy references: beam-search argsup,
exact neighbours from a candidate set, the kd-tree and its incremental build, averaging
scores, the TD update and dirty marking; and a checkpoint taken in the middle of an
incremental rebuild continues identically."""

import copy

import numpy as np
import pytest

from ibrl_controller.learner import IBRLLearner, LearnerConfig
from ibrl_controller.learner.argsup import _finish_at_kernel, _prune_k
from ibrl_controller.learner.kdtree import KDTree, TreeBuild, kth_smallest, select
from ibrl_controller.learner.neighbours import BUILD_SPREAD, _finish
from ibrl_controller.learner.size_bound import _mark_dirty


def filled(n=400, state_dim=2, action_low=(-1.0,), action_high=(1.0,), seed=0, **kw):
    cfg = LearnerConfig(bandwidth=0.3, max_instances=10_000, **kw)
    ones = np.ones(state_dim)
    ag = IBRLLearner(state_dim, list(action_low), list(action_high), cfg, -ones, ones, seed=seed)
    rng = np.random.default_rng(seed)
    da = len(action_low)
    x = rng.uniform(-1, 1, (n, state_dim + da)) * np.r_[ones, action_high]
    v = np.sin(3 * x[:, -1]) * np.cos(2 * x[:, 0]) + 0.3 * x[:, 1] + rng.normal(0, 0.05, n)
    ag.q.add_instances(x, np.vstack([v, v + rng.normal(0, 0.1, n)]))
    return ag


@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"prior_weight": 0.3, "prior_q": -1.0, "k_neighbours": 5},
        {"action_low": (-1.0, -2.0), "action_high": (1.0, 2.0), "sigma_mode": "full"},
        {"local_linear_ridge": 0.05},
        {"local_linear_ridge": 0.05, "action_low": (-1.0, -2.0), "action_high": (1.0, 2.0)},
    ],
)
def test_argsup_kernel_matches_numpy_reference(kw):
    ag = filled(**kw)
    rng = np.random.default_rng(1)
    same, n = 0, 40
    for _ in range(n):
        s = rng.uniform(-1, 1, 2)
        cand = ag.q.search.candidates(s)
        for table in (0, 1, None):
            a = ag.q.search.argsup(s, table, None, cand)
            r = ag.q.search.argsup_reference(s, table, None, cand)
            same += np.allclose(a, r, rtol=0, atol=1e-9)  # equal up to float order
            # where they differ it is a float-order tie: the same value, up to rounding
            qa, qr = ag.q.predict(np.array([[*s, *a], [*s, *r]]), table)
            assert qa == pytest.approx(qr, rel=1e-9, abs=1e-9)
    assert same >= 0.9 * 3 * n


def test_argsup_kernel_matches_reference_on_crowded_candidates():
    """Candidate sets crowded around one state-action (as a trajectory's own instances are):
    hundreds within tau_k of the greedy action, so the k-nearest pruning of the screening
    blocks and line searches (policy._prune_k) decides most evaluations."""
    cfg = LearnerConfig(bandwidth=0.15, max_instances=10_000, value_estimator="single")
    ag = IBRLLearner(2, [-1.0], [1.0], cfg, -np.ones(2), np.ones(2), seed=0)
    rng = np.random.default_rng(5)
    x = np.clip(rng.normal(0.0, 0.12, (3000, 3)), -1, 1)
    v = np.sin(4 * x[:, 2]) - x[:, 0] ** 2 + rng.normal(0, 0.05, 3000)
    ag.q.add_instances(x, v)
    crowded = 0
    for _ in range(30):
        s = rng.normal(0.0, 0.05, 2)
        cand = ag.q.search.candidates(s)
        z0 = cand.zs + cand.la[:, 0] * 0.0  # the centre action
        zc = ag.q.memory.z[cand.ids]
        crowded += np.sum(((z0 - zc) ** 2).sum(axis=1) <= cfg.tau_k**2) > 4 * cfg.k_neighbours
        a = ag.q.search.argsup(s, None, None, cand)
        r = ag.q.search.argsup_reference(s, None, None, cand)
        qa, qr = ag.q.predict(np.array([[*s, *a], [*s, *r]]))
        assert np.allclose(a, r, rtol=0, atol=1e-9) or qa == pytest.approx(qr, rel=1e-9)
    assert crowded >= 25  # the case this test is about


def test_kth_smallest_equals_the_sorted_value_and_leaves_its_input():
    """kdtree.kth_smallest (the beam search's k-th nearest cut) against a sort and against
    quickselect: rows in any order (random, sorted, reversed), ties, every kth."""
    rng = np.random.default_rng(0)
    for _ in range(300):
        n = int(rng.integers(1, 80))
        a = rng.uniform(0, 4, n)
        if rng.random() < 0.3:
            a = np.round(a, 1)  # ties
        a = (np.sort(a), np.sort(a)[::-1].copy(), a)[int(rng.integers(3))]
        row = np.concatenate([a, rng.uniform(-5, 10, 3)])  # values past n are not read
        before = row.copy()
        for kth in {0, n - 1, int(rng.integers(n))}:
            got = kth_smallest(row, n, kth, np.empty(n))
            assert got == np.sort(a)[kth] == select(a.copy(), n, kth)
            assert np.array_equal(row, before)


def test_prune_k_keeps_every_candidate_among_the_k_nearest():
    """_prune_k's bound: at any action of the interval, every candidate among the k nearest
    within tau_k (ties at the k-th included) survives the pruning."""
    rng = np.random.default_rng(7)
    for trial in range(200):
        k, tau2, m00 = int(rng.integers(1, 30)), 4.0, 40.0
        nc = int(rng.integers(k + 1, 300))  # the kernel prunes only more than k candidates
        rel_a = rng.uniform(0.0, 6.0, nc)
        b2 = rng.normal(0.0, 8.0, (1, nc))
        if trial % 10 == 0:
            rel_a[: nc // 2] = rel_a[0]  # ties
            b2[0, : nc // 2] = b2[0, 0]
        a_lo = rng.uniform(-1.0, 0.9)
        a_hi = min(a_lo + rng.uniform(0.0, 0.3), 1.0)
        sub, vert = np.arange(nc), -b2[0] / (2.0 * m00)
        n, ub = _prune_k(
            sub,
            nc,
            a_lo,
            a_hi,
            rel_a,
            b2,
            vert,
            m00,
            k,
            tau2,
            np.empty(nc),
            np.empty(nc),
            np.empty(k),
        )
        kept = set(sub[:n].tolist())
        assert list(sub[:n]) == sorted(kept)  # the order is kept
        for a in np.r_[a_lo, a_hi, rng.uniform(a_lo, a_hi, 20)]:
            d2 = a * b2[0] + rel_a + m00 * a * a
            within = np.flatnonzero(d2 <= tau2)
            if len(within) > k:
                cut = np.partition(d2[within], k - 1)[k - 1]
                within = within[d2[within] <= cut]
            assert set(within.tolist()) <= kept
            assert np.all(d2[within] <= ub)  # the bound on the k nearest


def test_kdtree_ball_equals_brute_force():
    """KDTree.ball (the candidate query): every live point within r2, pending included,
    nearest first; n = cap + 1 when there are more than cap."""
    rng = np.random.default_rng(4)
    pts = rng.normal(size=(600, 5))
    tree = KDTree.build(pts, 8, 4)
    alive = rng.random(600) > 0.2
    tree.set_slots(np.arange(600) + 1000, alive)
    pend_pts = rng.normal(size=(40, 5))
    pend_slots = np.arange(40) + 5000
    for _ in range(40):
        q = rng.normal(size=5)
        for r2, nd, cap in ((1.0, 4, 1000), (3.0, 4, 1000), (2.0, 5, 1000), (3.0, 4, 10)):
            got, n = tree.ball(q, cap, r2, pend_slots, pend_pts, nd)
            want = {i + 1000 for i in np.flatnonzero(((pts[:, :nd] - q[:nd]) ** 2).sum(1) <= r2)}
            want = {s for s in want if alive[s - 1000]}
            near = ((pend_pts - q)[:, :nd] ** 2).sum(axis=1) <= r2
            want |= set(pend_slots[near].tolist())
            if len(want) > cap:
                assert n == cap + 1 and len(got) == cap and set(got) <= want
            else:
                assert n == len(want) and set(got) == want and len(got) == n
                pend = got >= 5000
                pz = np.where(pend[:, None], pend_pts[np.where(pend, got - 5000, 0)],
                              pts[np.where(pend, 0, got - 1000)])  # fmt: skip
                d2 = ((pz - q)[:, :nd] ** 2).sum(axis=1)
                assert np.all(np.diff(d2) >= -1e-12)  # nearest first


def test_finish_kernel_equals_numpy_finish():
    """The compiled neighbours-from-candidates (policy._finish_at_kernel: z of (s, action)
    from the candidates' state part, the still-valid candidates, then the instances born
    since) against neighbours._finish over the same ids."""
    rng = np.random.default_rng(2)
    z = rng.normal(size=(300, 5))
    z[7] = z[3]  # an exact duplicate (tie)
    alive, birth = rng.random(300) < 0.9, rng.integers(0, 100, 300)
    centre, half = np.array([0.5]), np.array([2.0])
    for _ in range(50):
        zs, la, a = rng.normal(size=5), rng.normal(size=(5, 1)), rng.uniform(-2.0, 3.0, 1)
        perm = rng.permutation(300)
        cand, new = perm[: rng.integers(0, 120)], perm[200 : 200 + rng.integers(0, 10)]
        cut = int(rng.integers(0, 100))
        zq = zs + la @ np.clip((a - centre) / half, -1.0, 1.0)
        for kept in (False, True):
            ref = cand[alive[cand] & (birth[cand] < cut)] if kept else cand
            ref = np.concatenate([ref, new])
            for k, radius in ((1, 2.0), (24, 2.5), (200, np.inf)):
                ids, d2 = _finish_at_kernel(
                    zs, la, a, centre, half, cand, new, z, alive, birth, cut, kept, k, radius**2
                )
                rid, rd2 = _finish(zq[None], ref[None], z, k, radius)
                assert np.array_equal(d2, rd2[0])  # bit-identical distances, nearest first
                ok = np.isfinite(rd2[0])
                assert set(ids[ok]) == set(rid[0][ok]) or np.unique(rd2[0][ok]).size < ok.sum()
                assert np.all(ids[~ok] == -1)


def brute_knn(points, alive, q, k, r2, nd):
    d2 = ((points[:, :nd] - q[:nd]) ** 2).sum(axis=1)
    d2[~alive] = np.inf
    sel = np.flatnonzero(d2 <= r2)
    sel = sel[np.argsort(d2[sel], kind="stable")][:k]
    return sel, d2[sel]


@pytest.mark.parametrize("leafsize, split_dims", [(1, None), (4, None), (16, None), (4, 3)])
def test_kdtree_knn_equals_brute_force_with_tombstones_and_projection(leafsize, split_dims):
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(500, 5))
    pts[10:20] = pts[0]  # duplicates: a big leaf must still be exact
    tree = KDTree.build(pts, leafsize, split_dims)
    if split_dims is not None:  # splits along the leading axes only
        assert set(tree.nodes[tree.nodes[:, 2] >= 0, 2]) <= set(range(split_dims))
    alive = rng.random(500) > 0.2
    ids = np.arange(500) + 1000  # slots differ from rows
    tree.set_slots(ids, alive)
    none = np.zeros(0, np.int64), np.zeros((0, 5))
    for _ in range(40):
        q = rng.normal(size=5)
        for k, r2, nd in ((1, 1.0, 5), (7, 2.0, 5), (30, np.inf, 5), (25, 1.5, 3)):
            got, gd2, n = tree.knn(q, k, r2, *none, nd)
            sel, sd2 = brute_knn(pts, alive, q, k, r2, nd)
            assert n == len(sel)
            assert np.allclose(gd2[:n], sd2, rtol=1e-14, atol=0)
            far = sd2 < (sd2[-1] if n else 0)  # ties at the k-th may swap
            assert set(got[:n][gd2[:n] < (sd2[-1] if n else 0)]) == set(ids[sel[far]])
            assert np.all(got[n:] == -1)


def test_incremental_build_is_independent_of_slicing():
    rng = np.random.default_rng(4)
    pts = rng.normal(size=(2000, 4))
    whole = TreeBuild(pts.copy(), 8)
    whole.run(np.inf)
    sliced = TreeBuild(pts.copy(), 8)
    steps = 0
    while not sliced.run(int(rng.integers(1, 900))):
        steps += 1
    assert steps > 10  # really built in many slices
    a, b = whole.finish(), sliced.finish()
    for name in ("points", "perm", "nodes", "split"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
    assert np.array_equal(a.snapshot_points(), pts)
    assert whole.work <= TreeBuild.total_work(2000, 8) * 1.5  # the budget estimate is honest


def test_scores_kernel_matches_numpy_reference():
    ag = filled(prior_weight=0.2)
    q = ag.q
    slots = q.memory.alive_ids()[::7]
    got = q.size_bound.scores(slots)
    ref = q.size_bound.scores_reference(slots)
    assert np.all(np.isfinite(got))
    assert np.allclose(got, ref, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("prior", [{}, {"prior_weight": 0.2, "prior_q": -1.5}])
def test_value_kernel_matches_kernel_regression(prior):
    """QFunction.value_at (compiled, one row) = regress_at (numpy) for every table choice,
    with and without the prior pseudo-instance, including an empty neighbourhood."""
    ag = filled(**prior)
    rng = np.random.default_rng(4)
    x = np.vstack([rng.uniform(-1, 1, (30, 3)), [[50.0, 50.0, 1.0]]])  # the last: no neighbour
    ids, d2 = ag.q.neighbours(x)
    assert np.all(ids[-1] < 0)
    for table in (None, 0, 1, "min", np.int64(1)):
        ref = ag.q.regress_at(ids, d2, table)[0]
        got = [ag.q.value_at(ids[r], d2[r], table) for r in range(len(x))]
        assert np.allclose(got, ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("table", [None, 0, 1])
def test_td_update_kernel_matches_numpy_reference(table):
    ag = filled(visit_exponent=0.5, prior_weight=0.1)
    rng = np.random.default_rng(5)
    for _ in range(20):
        x = rng.uniform(-1, 1, 3)
        ids, d2 = ag.q.neighbours(x[None])
        target = float(rng.normal())
        a, b = copy.deepcopy(ag.q), copy.deepcopy(ag.q)
        e1 = a.td_update_at(x, ids[0], d2[0], target, 0.3, table, learn_metric=True)
        e2 = b.td_update_reference(x, ids[0], d2[0], target, 0.3, table, learn_metric=True)
        assert np.allclose(e1, e2, rtol=1e-12, atol=1e-14)
        for name in ("q", "visits", "last_used", "dirty"):
            assert np.allclose(getattr(a.memory, name), getattr(b.memory, name), rtol=1e-12)
        assert np.allclose(a.metric.pending, b.metric.pending, rtol=1e-12)
        assert list(a.size_bound.dirty_queue) == list(b.size_bound.dirty_queue)
        ag.q = a


def test_mark_dirty_kernel_equals_unique_of_clean_alive_slots():
    rng = np.random.default_rng(6)
    alive = rng.random(50) > 0.3
    dirty = rng.random(50) > 0.6
    slots = rng.integers(-1, 50, 40)
    expect = np.unique([s for s in slots if s >= 0 and alive[s] and not dirty[s]])
    d = dirty.copy()
    got = _mark_dirty(slots, alive, d)
    assert np.array_equal(got, expect)
    assert np.array_equal(d, dirty | np.isin(np.arange(50), expect))


@pytest.mark.parametrize("phase,sigma_mode", [("copy", "diagonal"), ("build", "diagonal"),
                                              ("build", "full")])  # fmt: skip
def test_checkpoint_mid_rebuild_continues_identically(tmp_path, phase, sigma_mode):
    # full: Sigma commits make L non-diagonal, so candidates need the second tree (over y)
    metric = {"metric_commit_every": 150, "metric_commit_tol": 0.0, "sigma_lr": 1.0}
    cfg = LearnerConfig(
        max_instances=300,
        rebuild_every=64,
        tau_d=0.05,
        bandwidth=0.2,
        sigma_mode=sigma_mode,
        **(metric if sigma_mode == "full" else {}),
    )
    ag = IBRLLearner(2, [-1.0], [1.0], cfg, -np.ones(2), np.ones(2), seed=3)
    rng = np.random.default_rng(0)

    def walk(agent, s, n, rng):
        out = []
        for _ in range(n):
            a = agent.step(s, -float(s @ s))
            out.append(a.copy())
            s = np.clip(0.9 * s + 0.3 * a[0] + rng.normal(0, 0.2, 2), -1, 1)
        return np.array(out), s

    ag.begin_episode()
    s = np.zeros(2)
    for _ in range(3000):  # until a rebuild is in that phase, past the bound (averaging on)
        _, s = walk(ag, s, 1, rng)
        b = ag.q.index._build
        ready = b is not None and ag.q.count >= 300 and ag.q.index.rebuilds >= 2
        copying = ready and 0 < b.filled < len(b.ids)
        building = ready and b.filled == len(b.ids) and b.work.sum() > 0
        if copying if phase == "copy" else building:
            break
    b = ag.q.index._build
    assert b is not None  # in the middle of copying the snapshot / building the tree
    assert (b.points_y is not None) == (sigma_mode == "full")  # full: a second tree (over y)
    assert (0 < b.filled < len(b.ids)) if phase == "copy" else (b.work.sum() > 0)
    path = tmp_path / "mid.npz"
    ag.save(path)
    bg = IBRLLearner.load(path)
    assert bg.q.index._build is not None
    assert np.array_equal(bg.q.index._build.work, b.work)
    a1, _ = walk(ag, s.copy(), 150, np.random.default_rng(9))
    a2, _ = walk(bg, s.copy(), 150, np.random.default_rng(9))
    assert np.array_equal(a1, a2)
    assert ag.q.index.rebuilds > 0
    ag.q.check_consistency()
    bg.q.check_consistency()


def test_incremental_rebuild_work_per_change_is_bounded():
    cfg = LearnerConfig(value_estimator="single", rebuild_every=40, max_instances=10_000)
    ag = IBRLLearner(2, [-1.0], [1.0], cfg, -np.ones(2), np.ones(2))
    rng = np.random.default_rng(7)
    ag.q.add_instances(rng.uniform(-1, 1, (3000, 3)), rng.normal(size=3000))
    ag.q.index.rebuild()
    idx = ag.q.index
    changes, seen = 0, False
    while not seen or idx._build is not None:
        b = idx._build
        before = b.work.sum() + b.filled if b is not None else None
        ag.q.add_instances(rng.uniform(-1, 1, (1, 3)), rng.normal(size=1))
        if b is not None and idx._build is b:
            assert b.work.sum() + b.filled - before <= b.budget  # bounded work per change
        seen |= idx._build is not None
        changes += 1
        zq = rng.uniform(-3, 3, (2, 3))
        _, d2 = idx.query(zq, 5, 2.0)  # exact during the build (vs the numpy scan)
        z = ag.q.memory.z[ag.q.memory.alive_ids()]
        ref = np.sort(((z[None] - zq[:, None]) ** 2).sum(-1), axis=1)[:, :5]
        ref[ref > 4.0] = np.inf
        assert np.allclose(d2, ref, rtol=1e-12)
    # started after rebuild_every changes, done within BUILD_SPREAD * rebuild_every more
    assert changes <= 40 + 1 + int(40 * BUILD_SPREAD) + 5


def test_njit_falls_back_to_in_memory_compilation_without_a_cache_location(monkeypatch):
    import numba

    from ibrl_controller.learner import _jit

    real = numba.njit

    def no_locator(*args, cache=False, **kw):  # what numba raises with no writable location
        if cache:
            raise RuntimeError("cannot cache function 'add_one': no locator available for file")
        return real(*args, cache=cache, **kw)

    monkeypatch.setattr(numba, "njit", no_locator)
    with pytest.warns(UserWarning, match="numba cache unavailable"):
        add_one = _jit.njit(lambda x: x + 1)
    assert add_one(41) == 42
    monkeypatch.setenv("IBRL_NO_NUMBA_CACHE", "1")  # forced: no attempt, no warning
    assert _jit.njit(lambda x: 2 * x)(21) == 42
