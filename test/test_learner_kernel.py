"""Kernel regression, its gradients (action, Sigma) and the TD update (Eq. 2)."""

import numpy as np
import pytest

from ibrl_controller.learner import IBRLLearner, LearnerConfig
from ibrl_controller.learner.argsup import _BeamEvaluator
from ibrl_controller.learner.kernel import grad_sigma, local_linear, regress


def make(cfg=None, state_dim=2, **kw):
    cfg = cfg or LearnerConfig(value_estimator="single", **kw)
    ones = np.ones(state_dim)
    return IBRLLearner(state_dim, [-1.0], [1.0], cfg, -ones, ones, seed=0)


def test_kernel_regression_equals_hand_computation():
    ag = make(bandwidth=0.5, tau_k=3.0, k_neighbours=8)  # Sigma = 4 I in scaled units
    xs = np.array([[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.0, -0.3, 0.4]])
    vals = np.array([1.0, -2.0, 5.0])
    ag.q.add_instances(xs, vals)
    x = np.array([0.1, 0.1, 0.1])
    d2 = 4.0 * ((xs - x) ** 2).sum(axis=1)  # scaled = raw here (ranges [-1, 1])
    w = np.exp(-d2)
    expected = (w * vals).sum() / w.sum()
    assert ag.q.predict(x[None])[0] == pytest.approx(expected, rel=1e-12)
    # gradient wrt Q_i is w_i / sum_j w_j
    ids, dd = ag.q.neighbours(x[None])
    _, p = regress(dd, ag.q.values_of(ids), 0.0, 0.0)
    order = np.argsort(d2)
    assert np.allclose(p[0][:3], (w / w.sum())[order])


def test_kernel_width_and_k_cap_and_empty_prior():
    ag = make(bandwidth=0.5, tau_k=1.0, k_neighbours=2, prior_q=-7.0)
    ag.q.add_instances(
        np.array([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [0.9, 0.9, 0.9]]),
        np.array([1.0, 2.0, 3.0, 100.0]),
    )
    x = np.zeros((1, 3))
    ids, _ = ag.q.neighbours(x)
    assert sorted(ids[0][ids[0] >= 0].tolist()) == [0, 1]  # k = 2 nearest, far one excluded
    assert ag.q.predict(np.array([[-0.9, -0.9, -0.9]]))[0] == -7.0  # empty: Q0
    # a prior pseudo-instance pulls the estimate toward Q0
    ag2 = make(bandwidth=0.5, tau_k=1.0, prior_q=-7.0, prior_weight=1.0)
    ag2.q.add_instances(np.array([[0.0, 0, 0]]), np.array([1.0]))
    assert ag2.q.predict(x)[0] == pytest.approx((1.0 - 7.0) / 2.0)


def test_action_gradient_matches_finite_differences():
    rng = np.random.default_rng(3)
    ag = make(bandwidth=0.4, tau_k=3.0, k_neighbours=50, state_dim=2)
    x = rng.uniform(-1, 1, (60, 3))
    ag.q.add_instances(x, np.sin(3 * x[:, 2]) + x[:, 0])
    s = np.array([0.1, -0.2])
    cand = ag.q.search.candidates(s)
    ev = _BeamEvaluator(cand, ag.q.memory.z[cand.ids], ag.q.values_of(cand.ids), ag.cfg)
    ua = np.array([[-0.5], [0.13], [0.7]])
    q, g = ev(ua)
    # Q from the evaluator equals the exact prediction
    X = np.column_stack([np.repeat(s[None], 3, 0), ua])
    assert np.allclose(q, ag.q.predict(X), atol=1e-10)
    eps = 1e-6
    qp, _ = ev(ua + eps)
    qm, _ = ev(ua - eps)
    assert np.allclose(g[:, 0], (qp - qm) / (2 * eps), rtol=1e-5, atol=1e-7)


def test_action_gradient_2d_actions():
    rng = np.random.default_rng(4)
    cfg = LearnerConfig(
        value_estimator="single", bandwidth=0.4, tau_k=3.0, k_neighbours=80, sigma_mode="full"
    )
    ag = IBRLLearner(2, [-1.0, -2.0], [1.0, 2.0], cfg, -np.ones(2), np.ones(2))
    x = rng.uniform(-1, 1, (80, 4)) * [1, 1, 1, 2]
    ag.q.add_instances(x, np.cos(2 * x[:, 2]) * x[:, 3])
    s = np.array([0.3, 0.1])
    cand = ag.q.search.candidates(s)
    ev = _BeamEvaluator(cand, ag.q.memory.z[cand.ids], ag.q.values_of(cand.ids), ag.cfg)
    ua = np.array([[0.2, -0.4]])
    _, g = ev(ua)
    eps = 1e-6
    fd = [(ev(ua + eps * e)[0] - ev(ua - eps * e)[0])[0] / (2 * eps) for e in np.eye(2)]
    assert np.allclose(g[0], fd, rtol=1e-5, atol=1e-7)


def test_sigma_gradient_matches_finite_differences():
    rng = np.random.default_rng(5)
    d = 3
    du = rng.normal(0, 0.3, (6, d))
    vals = rng.normal(size=6)
    a = rng.normal(size=(d, d))
    sigma = a @ a.T + np.eye(d)

    def q_of(s):
        d2 = np.einsum("ki,ij,kj->k", du, s, du)
        w = np.exp(-d2)
        return (w * vals).sum() / w.sum()

    d2 = np.einsum("ki,ij,kj->k", du, sigma, du)
    qv, p = regress(d2[None], vals[None], 0.0, 0.0)
    g = grad_sigma(p[0], vals, qv[0], du)
    eps = 1e-6
    fd = np.zeros((d, d))
    for i in range(d):
        for j in range(d):
            e = np.zeros((d, d))
            e[i, j] = eps
            fd[i, j] = (q_of(sigma + e) - q_of(sigma - e)) / (2 * eps)
    assert np.allclose(g, fd, rtol=1e-5, atol=1e-8)


def test_td_update_moves_by_alpha_error_weight():
    ag = make(bandwidth=0.5, tau_k=3.0, visit_exponent=0.0)
    xs = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.0, 0.3, 0.0]])
    ag.q.add_instances(xs, np.array([1.0, 2.0, 3.0]))
    x = np.array([0.1, 0.05, 0.0])
    ids, d2 = ag.q.neighbours(x[None])
    q_before, p = ag.q.regress_at(ids, d2)
    before = ag.q.memory.q[0, :3].copy()
    target, alpha = 10.0, 0.3
    err = ag.q.update(x, target, alpha=alpha)
    assert err == pytest.approx(target - q_before[0])
    delta = ag.q.memory.q[0, :3] - before
    valid = ids[0] >= 0
    assert np.allclose(delta[ids[0][valid]], alpha * err * p[0][valid])
    # the estimate at x moves toward the target by alpha * E * sum_i p_i^2
    after = ag.q.predict(x[None])[0]
    assert after - q_before[0] == pytest.approx(alpha * err * (p[0] ** 2).sum())
    assert abs(target - after) < abs(target - q_before[0])


def test_per_instance_step_size_falls_with_visits():
    ag = make(bandwidth=0.5, tau_k=3.0, visit_exponent=1.0, alpha_instance_floor=0.0)
    ag.q.add_instances(np.zeros((1, 3)), np.array([0.0]))
    x = np.zeros(3)
    steps = []
    for _ in range(4):
        before = ag.q.memory.q[0, 0]
        ag.q.update(x, 1.0 + before, alpha=0.5)  # error is always 1
        steps.append(ag.q.memory.q[0, 0] - before)
    assert steps == pytest.approx([0.5 / (1 + n) for n in range(4)])


@pytest.mark.parametrize("step", ["linear", "log"])
def test_sigma_log_step_is_the_same_relative_change_at_every_bandwidth(step):
    """The same neighbour geometry in kernel units (du = z * bandwidth) gives the log step the
    same relative change of Sigma at any bandwidth; the linear step's shrinks as bandwidth^4."""
    from ibrl_controller.learner.metric import Metric

    rng = np.random.default_rng(2)
    z, coef = rng.normal(0, 0.7, (5, 3)), rng.normal(0, 0.1, 5)
    rel = []
    for bw in (0.05, 0.5):
        cfg = LearnerConfig(bandwidth=bw, sigma_step=step, sigma_lr=1.0, sigma_max_step=1.0)
        m = Metric(3, cfg)
        s0 = np.diag(m.pending).copy()
        m.td_step_terms(0.5, 0.3, coef, z * bw)
        rel.append(np.diag(m.pending) / s0 - 1.0)
        if step == "log":  # Sigma_jj * dQ/dSigma_jj = -sum_i coef_i z_ij^2, as an exponent
            expected = np.exp(-1.0 * 0.5 * 0.3 * np.einsum("k,kj->j", coef, z**2))
            assert np.allclose(np.diag(m.pending), s0 * expected)
    if step == "log":
        assert np.allclose(rel[0], rel[1])
    else:
        assert np.allclose(rel[1], rel[0] * 10.0**4)


def test_sigma_log_step_is_refused_with_a_full_sigma():
    with pytest.raises(ValueError, match="sigma_step"):
        LearnerConfig(sigma_step="log", sigma_mode="full")


@pytest.mark.parametrize("actions", [1, 2])
def test_local_linear_gradient_matches_finite_differences(actions):
    rng = np.random.default_rng(5)
    cfg = LearnerConfig(value_estimator="single", bandwidth=0.4, tau_k=3.0, k_neighbours=40)
    lo, hi = [-1.0, -2.0][:actions], [1.0, 2.0][:actions]
    ag = IBRLLearner(2, lo, hi, cfg, -np.ones(2), np.ones(2))
    x = rng.uniform(-1, 1, (80, 2 + actions))
    ag.q.add_instances(x, np.sin(3 * x[:, 2]) + x[:, 0] - x[:, 1] ** 2)
    cand = ag.q.search.candidates(np.array([0.1, -0.2]))
    ev = _BeamEvaluator(cand, ag.q.memory.z[cand.ids], ag.q.values_of(cand.ids), cfg, 0.05)
    ua = rng.uniform(-0.8, 0.8, (3, actions))
    _, g = ev(ua)
    eps = 1e-6
    fd = np.column_stack(
        [(ev(ua + eps * e)[0] - ev(ua - eps * e)[0]) / (2 * eps) for e in np.eye(actions)]
    )
    assert np.allclose(g, fd, rtol=1e-5, atol=1e-7)


def test_local_linear_is_exact_on_linear_data_and_kernel_regression_at_a_large_ridge():
    rng = np.random.default_rng(6)
    r = rng.normal(size=(30, 3))
    w = np.exp(-rng.uniform(0, 3, (4, 30)))
    values = 2.0 + r @ np.array([0.5, -1.0, 0.3])
    q, coef = local_linear(w, values, r, 0.0, 0.0, 1e-12)
    assert np.allclose(q, 2.0, atol=1e-8)  # the intercept at the query: no averaging bias
    assert np.allclose(coef, 0.0, atol=1e-8)  # an exact fit: no residual to move
    q_big, _ = local_linear(w, values, r, 0.5, -1.0, 1e9)
    np.testing.assert_allclose(q_big, (w @ values - 0.5) / (w.sum(axis=1) + 0.5), rtol=1e-6)
