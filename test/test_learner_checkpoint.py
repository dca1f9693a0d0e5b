"""Save / load: identical predictions, actions and continuation (RNG); atomic writes; corrupt,
truncated or incompatible files are refused with a clear error."""

import json

import numpy as np
import pytest

from ibrl_controller.learner import CheckpointError, IBRLLearner, LearnerConfig
from ibrl_controller.learner import checkpoint as ckpt


def trained(policy="average", estimator="double"):
    cfg = LearnerConfig(
        max_instances=60,
        size_bound_policy=policy,
        rebuild_every=8,
        value_estimator=estimator,
        scaling="running",
        scaling_warmup=30,
        metric_commit_every=25,
        metric_commit_tol=0.0,
        sigma_lr=1.0,
    )
    ag = IBRLLearner(2, [-1.0], [1.0], cfg, seed=7)
    rng = np.random.default_rng(0)
    run(ag, rng, 150)
    return ag


def run(ag, rng, n, actions=None):
    s = rng.uniform(-1, 1, 2) if ag._prev is None else ag._prev.x[:2]
    if ag._prev is None:
        ag.begin_episode()
    out = []
    for i in range(n):
        a = ag.step(s, -float(s @ s), terminal=(i % 37 == 36))
        if a is None:
            ag.begin_episode()
            a = ag.step(s, 0.0)
        out.append(a.copy())
        s = np.clip(0.9 * s + 0.2 * a[0] + rng.normal(0, 0.1, 2), -1, 1)
    return np.array(out)


@pytest.mark.parametrize(
    "policy,estimator", [("average", "double"), ("fifo", "single"), ("lru", "clipped")]
)
def test_save_load_identical_and_continues_identically(tmp_path, policy, estimator):
    ag = trained(policy, estimator)
    assert ag.q.count == 60 and ag.q.index.rebuilds > 0
    path = tmp_path / "learner.npz"
    ag.save(path)
    bg = IBRLLearner.load(path)
    x = np.random.default_rng(1).uniform(-1, 1, (40, 3))
    assert np.array_equal(ag.q.predict(x), bg.q.predict(x))
    states = x[:10, :2]
    assert np.array_equal(ag.q.greedy(states)[1], bg.q.greedy(states)[1])
    assert np.array_equal(ag.act(states[0]), bg.act(states[0]))
    # continuing (exploration RNG, schedules, averaging, pending rebuilds) gives the same run
    a1 = run(ag, np.random.default_rng(5), 120)
    a2 = run(bg, np.random.default_rng(5), 120)
    assert np.array_equal(a1, a2)
    assert np.array_equal(ag.q.predict(x), bg.q.predict(x))
    bg.q.check_consistency()


@pytest.mark.parametrize("steps", [0, 1, 40])
def test_save_load_before_the_first_index_snapshot(tmp_path, steps):
    """A young learner (fewer changes than rebuild_every: the kd-tree snapshot is still empty,
    every instance is pending) round-trips too; the controller node checkpoints such ones."""
    ag = IBRLLearner(2, [-1.0], [1.0], LearnerConfig(rebuild_every=512), seed=3)
    run(ag, np.random.default_rng(2), steps)
    assert len(ag.q.index.tree_ids) == 0
    ag.save(tmp_path / "young.npz")
    bg = IBRLLearner.load(tmp_path / "young.npz")
    x = np.random.default_rng(1).uniform(-1, 1, (40, 3))
    assert bg.q.count == ag.q.count and np.array_equal(ag.q.predict(x), bg.q.predict(x))
    a1, a2 = (run(g, np.random.default_rng(5), 30) for g in (ag, bg))
    assert np.array_equal(a1, a2)


def test_atomic_save_keeps_previous_file_on_failure(tmp_path, monkeypatch):
    ag = trained()
    path = tmp_path / "learner.npz"
    ag.save(path)
    before = path.read_bytes()

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(ckpt.np, "savez", boom)
    with pytest.raises(OSError):
        ag.save(path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["learner.npz"]  # no temp file left


def test_corrupt_truncated_and_wrong_version_are_refused(tmp_path):
    ag = trained()
    good = tmp_path / "good.npz"
    ag.save(good)
    data = good.read_bytes()
    trunc = tmp_path / "trunc.npz"
    trunc.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match=r"trunc\.npz"):
        IBRLLearner.load(trunc)
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a zip file at all" * 10)
    with pytest.raises(CheckpointError, match=r"garbage\.npz.*corrupt"):
        IBRLLearner.load(garbage)
    with pytest.raises(CheckpointError, match="no such file"):
        IBRLLearner.load(tmp_path / "missing.npz")
    # wrong version / foreign file / inconsistent contents
    with np.load(good) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["meta"]))
    for name, change, reason in [
        ("v99", lambda m, a: m.update(format_version=99), "version 99"),
        ("foreign", lambda m, a: m.update(format="other"), "format"),
        ("badcfg", lambda m, a: m["config"].update(tau_k=-1.0), "tau_k"),
        ("badcount", lambda m, a: m["values"].update({"memory/count": 3}), "count"),
        ("badtree", lambda m, a: a.update({"index/pending": np.array([0, 1])}), "index"),
    ]:
        m2 = json.loads(json.dumps(meta))
        a2 = dict(arrays)
        change(m2, a2)
        a2["meta"] = np.array(json.dumps(m2))
        p = tmp_path / f"{name}.npz"
        np.savez(p, **a2)
        with pytest.raises(CheckpointError, match=reason):
            IBRLLearner.load(p)


def test_loaded_full_sigma_learner_has_complete_candidate_sets(tmp_path):
    """The candidate projection follows the loaded Sigma, or after a load with a learned full
    Sigma the beam search would miss real neighbours."""
    cfg = LearnerConfig(
        max_instances=300, tau_d=0.05, bandwidth=0.2, sigma_mode="full",
        metric_commit_every=150, metric_commit_tol=0.0, sigma_lr=1.0,
    )  # fmt: skip
    ag = IBRLLearner(2, [-1.0], [1.0], cfg, -np.ones(2), np.ones(2), seed=3)
    rng = np.random.default_rng(0)
    s = np.zeros(2)
    ag.begin_episode()
    for _ in range(600):
        a = ag.step(s, -float(s @ s))
        s = np.clip(0.9 * s + 0.3 * a[0] + rng.normal(0, 0.2, 2), -1, 1)
    assert np.any(ag.q.metric.L[:2, 2:])  # Sigma couples state and action: a rotated y
    ag.save(tmp_path / "full.npz")
    bg = IBRLLearner.load(tmp_path / "full.npz")
    for _ in range(50):
        st = rng.uniform(-1, 1, 2)
        cand = bg.q.search.candidates(st)
        for act in np.linspace(-1, 1, 5):
            ids, _ = bg.q.neighbours(np.array([[*st, act]]))
            assert set(ids[0][ids[0] >= 0]) <= set(cand.ids)
