"""Automatic dimension weighting from the transition model (learner/relevance.py): the reward's
ancestors are kept, pure noise and variables that only predict themselves are dropped, the metric
holds dropped dimensions at sigma_min_eig, and a checkpoint keeps it all."""

import numpy as np
import pytest

from ibrl_controller.learner import IBRLLearner, LearnerConfig
from ibrl_controller.learner.metric import Metric
from ibrl_controller.learner.relevance import Relevance


def factored_step(s, a, rng):
    """a' = a + 0.1 act (its own dynamics), b' = 0.9 b + 0.3 a (a is b's parent), reward -b^2
    (b is the reward's parent); c' = c (persistent, no child); d: noise."""
    a_, b_, c_, _ = s
    nxt = np.array([
        np.clip(a_ + 0.1 * a[0] + rng.normal(0, 0.02), -1, 1),
        np.clip(0.9 * b_ + 0.3 * a_ + rng.normal(0, 0.02), -1, 1),
        c_,
        rng.uniform(-1, 1),
    ])  # fmt: skip
    return nxt, -(b_**2)


def fed(rel: Relevance, n: int, seed: int = 0) -> Relevance:
    rng = np.random.default_rng(seed)
    s = rng.uniform(-1, 1, 4)
    for i in range(n):
        if i % 50 == 0:  # a new episode: c differs between episodes
            s = rng.uniform(-1, 1, 4)
        a = rng.uniform(-1, 1, 1)
        nxt, r = factored_step(s, a, rng)
        rel.observe(np.concatenate([s, a]), nxt, r)
        s = nxt
    return rel


def test_reward_ancestors_kept_noise_and_self_predicting_variables_dropped():
    rel = fed(Relevance(4, 1, t_threshold=5.0, min_effect=0.02, warmup=200, every=50), 2000)
    edges = rel.edges()
    assert edges[1, -1] and not edges[0, -1]  # b -> reward only
    assert edges[0, 1] and edges[2, 2]  # a -> b; c -> c (it predicts itself)
    assert rel.relevant.tolist() == [True, True, False, False]


def test_nothing_is_dropped_before_the_warmup():
    rel = fed(Relevance(4, 1, t_threshold=5.0, min_effect=0.02, warmup=500, every=50), 499)
    assert rel.relevant.all()


class CountingRelevance(Relevance):
    """Relevance that records the transition count of every estimate."""

    def edges(self) -> np.ndarray:
        self.estimates = [*getattr(self, "estimates", []), self.count]
        return super().edges()


@pytest.mark.parametrize("warmup,every,first,second", [(100, 250, 100, 350), (500, 250, 500, 750)])
def test_first_estimate_comes_at_the_warmup_then_every_n(warmup, every, first, second):
    """A warm-up shorter than the period still gives the first estimate at the warm-up."""
    rel = fed(CountingRelevance(4, 1, 5.0, 0.02, warmup=warmup, every=every), second)
    assert rel.estimates == [first, second]


def test_closure_follows_paths_to_the_reward():
    # 3 -> 2 -> 1 -> reward; 0 -> 0 only
    e = np.zeros((4, 5), bool)
    e[1, 4] = e[2, 1] = e[3, 2] = e[0, 0] = True
    assert Relevance.closure(e).tolist() == [False, True, True, True]


def test_metric_holds_dropped_dimensions_and_keeps_their_learned_entry():
    cfg = LearnerConfig(bandwidth=0.5)
    m = Metric(3, cfg, action_dim=1)
    m.pending[0, 0] = 7.0  # a learned, uncommitted entry
    assert m.set_kept(np.array([False, True, True]))
    assert m.sigma[0, 0] == cfg.sigma_min_eig and m.sigma[1, 1] == 4.0
    assert not m.set_kept(np.array([False, True, True]))  # unchanged: no re-index
    assert m.set_kept(np.ones(3, bool))
    assert m.sigma[0, 0] == 7.0


def noisy_task(ag: IBRLLearner, steps: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    s = rng.uniform(-1, 1, 4)
    ag.begin_episode()
    r = 0.0
    for i in range(steps):
        a = ag.step(s, r, terminal=(i % 100 == 99))
        if a is None:
            ag.begin_episode()
            s = rng.uniform(-1, 1, 4)
            r = 0.0
            continue
        s, r = factored_step(s, a, rng)


def learner(relevance: bool) -> IBRLLearner:
    cfg = LearnerConfig(
        relevance=relevance, relevance_warmup=300, relevance_every=100, bandwidth=0.2,
        rebuild_every=64, reward_max=0.0,
    )  # fmt: skip
    return IBRLLearner(4, [-1.0], [1.0], cfg, -np.ones(4), np.ones(4), seed=3)


def test_learner_ignores_the_irrelevant_dimensions():
    ag = learner(True)
    noisy_task(ag, 1500, seed=1)
    sigma = np.diag(ag.q.metric.sigma)
    assert ag.relevance.relevant.tolist() == [True, True, False, False]
    assert sigma[2] == sigma[3] == ag.cfg.sigma_min_eig and sigma[0] > 1.0
    ag.q.check_consistency()  # re-indexed: every z follows the new metric
    off = learner(False)
    noisy_task(off, 1500, seed=1)
    assert np.all(np.diag(off.q.metric.sigma)[2:] > 1.0)  # without it nothing is dropped


def test_checkpoint_keeps_the_relevance_model(tmp_path):
    ag = learner(True)
    noisy_task(ag, 900, seed=2)
    ag.save(tmp_path / "l.npz")
    bg = IBRLLearner.load(tmp_path / "l.npz")
    assert np.array_equal(bg.q.metric.kept, ag.q.metric.kept)
    assert np.array_equal(bg.relevance.xtx, ag.relevance.xtx)
    noisy_task(ag, 400, seed=5)
    noisy_task(bg, 400, seed=5)
    x = np.random.default_rng(0).uniform(-1, 1, (20, 5))
    assert np.array_equal(ag.q.predict(x), bg.q.predict(x))
