"""The action fan (planning/action_fan.py): model-valued instances across the action range
beside each newly stored real instance, on a 1-D task whose model is exact."""

from __future__ import annotations

import numpy as np
import pytest

from ibrl_controller.learner import IBRLLearner, LearnerConfig
from ibrl_controller.planning import DBNModel, Planner, PlannerConfig
from ibrl_controller.planning.action_fan import action_grid

GAIN = 0.3  # pos' = pos + GAIN move, reward -(pos')^2


def exact_model() -> DBNModel:
    model = DBNModel(("pos",), ("move",), ["pos' <- pos, move", "reward <- sq(pos')"],
                     ridge=1e-9, reward_max=0.0)  # fmt: skip
    rng = np.random.default_rng(0)
    for _ in range(50):
        s, a = rng.uniform(-2, 2, 1), rng.uniform(-1, 1, 1)
        s2 = s + GAIN * a
        model.observe(s, a, float(-(s2[0] ** 2)), s2, False)
    return model


def setup(fan: int):
    # Q0 below every return the rewards allow: an action without instances is never chosen
    cfg = LearnerConfig(value_estimator="single", bandwidth=0.1, scaling="ranges",
                        sigma_mode="off", tau_d=0.3, prior_q=-1000.0, reward_max=0.0,
                        epsilon_initial=0.0, epsilon_floor=0.0)  # fmt: skip
    learner = IBRLLearner(1, [-1.0], [1.0], cfg, [-2.0], [2.0], seed=0)
    pc = PlannerConfig(budget_updates=200, action_fan=fan, reward_max=0.0)
    return learner, Planner(learner, exact_model(), pc.strategy, pc.budget(), pc)


def store_real(learner, planner, s: float, a: float = 0.0) -> int:
    """A real step that stored (s, a), as the learner's density-gated store does."""
    learner.q.add_instances(np.array([[s, a]]), np.array([-(s**2)]))
    s2 = s + GAIN * a
    before = learner.q.count
    planner.observe(np.array([s]), np.array([a]), -(s2**2), np.array([s2]), False)
    return learner.q.count - before


def test_action_grid_spans_the_range_with_both_ends():
    g = action_grid(np.array([-1.0, 0.0]), np.array([1.0, 2.0]), 3)
    assert g.shape == (9, 2)
    assert set(g[:, 0]) == {-1.0, 0.0, 1.0} and set(g[:, 1]) == {0.0, 1.0, 2.0}


def test_a_stored_real_instance_gets_its_fan_valued_by_the_model():
    learner, planner = setup(fan=5)
    added = store_real(learner, planner, 1.0, a=0.0)
    view = learner.q.instances()
    fan = view.x[np.abs(view.actions[:, 0]) > 1e-12]  # the real instance has action 0
    assert added == 4 == len(fan)  # the grid's 0 lies within tau_d of the real instance
    assert np.allclose(fan[:, 0], 1.0)
    assert np.allclose(sorted(fan[:, 1]), [-1.0, -0.5, 0.5, 1.0])
    s2 = 1.0 + GAIN * fan[:, 1]
    v2, _ = learner.q.greedy(s2[:, None])
    expected = np.clip(-(s2**2) + learner.cfg.gamma * v2, *learner.q.value_bounds())
    got = view.q[np.abs(view.actions[:, 0]) > 1e-12]
    assert np.allclose(got, expected, atol=1e-6)
    assert planner.stats.fan_instances == 4


def test_a_transition_that_stored_nothing_gets_no_fan():
    learner, planner = setup(fan=5)
    store_real(learner, planner, 1.0)
    before = learner.q.count
    planner.observe(np.array([1.0]), np.array([0.0]), -1.0, np.array([1.0]), False)
    assert learner.q.count == before
    assert store_real(learner, planner, -1.5) == 4  # a new state does


@pytest.mark.parametrize("fan", [0, 9])
def test_the_fan_lets_the_argsup_choose_an_action_never_tried(fan):
    """Every real step tried move = 0 only; the best move at pos = 1 is -1 (toward 0).
    Without the fan the argsup can only return the tried action; with it, the model's."""
    learner, planner = setup(fan)
    for s in np.linspace(-2, 2, 41):
        store_real(learner, planner, float(s))
    for _ in range(20):
        planner.plan()
    _, a = learner.q.greedy(np.array([[1.0]]))
    if fan:
        assert a[0, 0] < -0.7
    else:
        assert abs(a[0, 0]) < 0.2


def test_a_fan_of_one_action_is_refused():
    with pytest.raises(ValueError, match="action_fan=1"):
        PlannerConfig(action_fan=1)
