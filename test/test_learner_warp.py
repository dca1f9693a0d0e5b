"""state_warp: the scaled state coordinates pass through sign(u) sqrt(|u|) before the kernel,
consistently everywhere the learner turns inputs into kernel coordinates."""

from __future__ import annotations

import numpy as np
import pytest

from ibrl_controller.learner import ConfigError, IBRLLearner, LearnerConfig


def _learner(warp: str, steps: int = 300) -> IBRLLearner:
    cfg = LearnerConfig(state_warp=warp, sigma_mode="off", bandwidth=0.1, scaling="ranges")
    agent = IBRLLearner(2, [-1.0], [1.0], cfg, [-2.0, -1.0], [2.0, 1.0], seed=3)
    rng = np.random.default_rng(0)
    s = rng.uniform(-1, 1, 2)
    for t in range(steps):
        a = agent.step(s, -float(s @ s))
        s = np.clip(s + 0.1 * np.array([s[1], a[0]]) + rng.normal(0, 0.05, 2), -2, 2)
        if t % 50 == 49:
            agent.step(s, -float(s @ s), terminal=True)
            agent.begin_episode()
    return agent


def test_the_warp_is_signed_sqrt_of_the_state_part_only():
    agent = _learner("signed_sqrt", steps=0)
    sc = agent.q.scaler
    x = np.array([[1.0, -0.25, 0.5], [-0.5, 0.04, -1.0]])
    u = sc.transform(x.copy())
    lin = (x - sc.offset) / sc.scale
    np.testing.assert_allclose(u[:, :2], np.sign(lin[:, :2]) * np.sqrt(np.abs(lin[:, :2])))
    np.testing.assert_array_equal(u[:, 2:], lin[:, 2:])  # actions stay linear (the argsup)
    np.testing.assert_array_equal(sc.transform_states(x[:, :2]), u[:, :2])


def test_every_path_to_kernel_coordinates_agrees_under_the_warp():
    agent = _learner("signed_sqrt")
    q = agent.q
    s = np.array([0.3, -0.2])
    zs, la = q.search.state_part(s)
    for a in (-1.0, 0.0, 0.7):
        x = np.concatenate([s, [a]])
        np.testing.assert_allclose(zs + la @ q.search.to_unit(np.array([a])), q.to_z(x[None])[0])
    np.testing.assert_allclose(q.search.state_part_batch(s[None])[0], zs)
    q.check_consistency()  # stored z = to_z(x) for every instance, the index agrees


def test_the_warp_changes_the_kernel_and_none_is_the_default():
    assert LearnerConfig().state_warp == "none"
    plain, warped = _learner("none"), _learner("signed_sqrt")
    s = np.array([0.05, 0.0])
    near = [len(q.search.candidates(s).ids) for q in (plain.q, warped.q)]
    assert near[0] != near[1]  # the same data, another neighbourhood near the centre


def test_the_warp_needs_the_metric_off():
    with pytest.raises(ConfigError, match="state_warp"):
        LearnerConfig(state_warp="signed_sqrt", sigma_mode="diagonal")
    with pytest.raises(ConfigError, match="state_warp"):
        LearnerConfig(state_warp="cube")
