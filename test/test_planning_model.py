"""The DBN vehicle model (planning/dbn.py): recursive least squares recovers known
linear-Gaussian dynamics and reward, regularises ill-conditioned parents, parses structures."""

from __future__ import annotations

import numpy as np
import pytest

from ibrl_controller.planning import RLS, DBNModel, PlannerConfig, make_model

STATE = ("y", "e", "k")
ACTION = ("steering",)
STRUCTURE = [
    "y' <- y, e",
    "e' <- e, steering, k",
    "k' <- k",
    "reward <- sq(y'), sq(e')",
]
TRUE = {"y": [0.01, 1.0, 2.5], "e": [0.0, 0.98, 0.9, -2.5], "k": [0.0, 0.95]}


def simulate(model: DBNModel, n: int, rng, noise=(0.01, 0.002, 1e-4)) -> None:
    s = np.zeros(3)
    for _ in range(n):
        a = rng.uniform(-0.05, 0.05, 1)
        y = TRUE["y"][0] + TRUE["y"][1] * s[0] + TRUE["y"][2] * s[1] + rng.normal(0, noise[0])
        e = (TRUE["e"][1] * s[1] + TRUE["e"][2] * a[0] + TRUE["e"][3] * s[2]
             + rng.normal(0, noise[1]))  # fmt: skip
        k = TRUE["k"][1] * s[2] + rng.normal(0, noise[2]) + 0.001 * rng.normal()
        s2 = np.array([y, e, k])
        r = -0.1 * (y**2 + 25 * e**2) + rng.normal(0, 1e-4)
        model.observe(s, a, r, s2, False)
        s = s2 if abs(s2[0]) < 1.5 else rng.normal(0, [0.3, 0.02, 0.005])


def test_rls_recovers_linear_gaussian_dynamics_and_reward():
    model = DBNModel(STATE, ACTION, STRUCTURE, ridge=1e-6, state_scale=[2.0, 0.1, 0.02])
    simulate(model, 3000, np.random.default_rng(0))
    c = model.coefficients()
    assert c["y"]["1"] == pytest.approx(0.01, abs=3e-3)
    assert c["y"]["y"] == pytest.approx(1.0, abs=1e-2)
    assert c["y"]["e"] == pytest.approx(2.5, abs=0.1)
    assert c["e"]["e"] == pytest.approx(0.98, abs=0.02)
    assert c["e"]["steering"] == pytest.approx(0.9, abs=0.03)
    assert c["e"]["k"] == pytest.approx(-2.5, abs=0.3)
    assert c["reward"]["sq(y')"] == pytest.approx(-0.1, abs=5e-3)
    assert c["reward"]["sq(e')"] == pytest.approx(-2.5, abs=0.1)
    # residual std per node = the generating noise
    assert model.residual_std[0] == pytest.approx(0.01, rel=0.2)
    assert model.residual_std[1] == pytest.approx(0.002, rel=0.2)
    # the one-step error is tracked, small in scaled units
    assert 0 < model.error < 0.05
    # prediction of the mean
    N, R, T = model.predict([[0.5, 0.01, 0.0]], [[0.02]])
    assert N[0, 0] == pytest.approx(0.01 + 0.5 + 0.025, abs=0.01)
    assert N[0, 1] == pytest.approx(0.98 * 0.01 + 0.9 * 0.02, abs=2e-3)
    assert R[0] == pytest.approx(-0.1 * (N[0, 0] ** 2 + 25 * N[0, 1] ** 2), abs=2e-3)
    assert not T[0]


def test_constant_parent_is_regularised_not_singular():
    """A parent that never varies is collinear with the bias: the ridge prior keeps P
    bounded and theta finite, and predictions on the data stay right."""
    model = DBNModel(("x",), ("u",), ["x' <- x, u"], ridge=1e-3)
    rng = np.random.default_rng(1)
    for _ in range(500):
        x = rng.uniform(-1, 1, 1)
        model.observe(x, np.array([0.7]), 0.0, 0.5 * x + 0.3, False)  # u always 0.7
    node = model.nodes[0]
    assert np.all(np.isfinite(node.theta)) and np.all(np.isfinite(node.P))
    assert np.all(np.linalg.eigvalsh(node.P) > 0)
    assert np.max(np.abs(node.theta)) < 10
    N, _, _ = model.predict([[0.2]], [[0.7]])
    assert N[0, 0] == pytest.approx(0.4, abs=1e-3)


def test_forgetting_tracks_changed_dynamics():
    rls_f, rls_1 = RLS(2, 1e-3, lam=0.98), RLS(2, 1e-3, lam=1.0)
    rng = np.random.default_rng(2)
    for t in range(2000):
        x = rng.uniform(-1, 1)
        gain = 1.0 if t < 1000 else 2.0
        for r in (rls_f, rls_1):
            r.update(np.array([1.0, x]), gain * x, 0.01)
    assert rls_f.theta[1] == pytest.approx(2.0, abs=0.01)
    assert abs(rls_1.theta[1] - 2.0) > 0.3  # without forgetting: the average of both


def test_terminal_predicate_and_learned_terminal_reward():
    model = DBNModel(("y",), ("u",), ["y' <- y, u"], terminal="abs(y) > 2.0")
    rng = np.random.default_rng(3)
    for _ in range(300):
        y, u = rng.uniform(-2, 2), rng.uniform(-1, 1)
        y2 = y + 0.5 * u
        term = abs(y2) > 2.0
        model.observe(np.array([y]), np.array([u]), -10.0 if term else -0.01, np.array([y2]), term)
    _, R, T = model.predict([[1.9], [0.0]], [[1.0], [0.0]])
    assert T.tolist() == [True, False]
    assert R[0] == pytest.approx(-10.0)
    assert R[1] == pytest.approx(-0.01, abs=1e-3)


@pytest.mark.parametrize(
    "structure, match",
    [
        (["y' <- nope"], "unknown variable"),
        (["z' <- y"], "unknown node"),
        (["y' <- sq(y"], "expected x"),
        (["y' <- y'"], "next-state parents are allowed for reward only"),
        (["y' y"], "expected"),
    ],
)
def test_bad_structures_name_the_problem(structure, match):
    with pytest.raises(ValueError, match=match):
        DBNModel(("y",), ("u",), structure)


def test_lane_structure_matches_the_default_features():
    from ibrl_controller.controller import LANE_FEATURES

    model = make_model(PlannerConfig(), LANE_FEATURES, ("steering",))
    assert "steering" in model.parents["heading_error"]
    assert model.reward_uses_next
    with pytest.raises(ValueError, match="ridge"):
        DBNModel(("y",), ("u",), ridge=0.0)
