"""The DoIBRLStep agent (Figure 1): episodes, terminal/truncated transitions, evaluate mode,
input validation that never corrupts the memory, the over-estimation remedy, Gymnasium."""

import numpy as np
import pytest

from ibrl_controller.learner import IBRLAgent, IBRLLearner, LearnerConfig


def make(**kw):
    cfg = LearnerConfig(
        **{
            "value_estimator": "single",
            "epsilon_initial": 0.0,
            "epsilon_floor": 0.0,
            "bandwidth": 0.3,
            **kw,
        }
    )
    return IBRLLearner(2, [-1.0], [1.0], cfg, -np.ones(2), np.ones(2), seed=0)


def test_step_stores_observed_value_and_terminal_does_not_bootstrap():
    ag = make(gamma=0.5)
    ag.begin_episode()
    a0 = ag.step([0.0, 0.0], 123.0)  # the first reward of an episode is ignored
    assert a0.shape == (1,) and ag.q.count == 0
    assert ag.step([0.9, 0.9], -1.0, terminal=True) is None
    inst = ag.q.instances()
    assert ag.q.count == 1 and inst.q[0] == pytest.approx(-1.0)  # r, no bootstrap
    assert np.allclose(inst.states[0], [0, 0]) and np.allclose(inst.actions[0], a0)
    # a new episode starts: no update across the boundary
    ag.begin_episode()
    ag.step([0.9, -0.9], 5.0)
    assert ag.q.count == 1 and ag.q.instances().q[0] == pytest.approx(-1.0)
    # truncation bootstraps: target = r + gamma * Q(s', a')
    ag.q.add_instances(np.array([[0.5, 0.5, 0.0]]), np.array([4.0]))
    ag.begin_episode()
    ag.step([-0.9, 0.9], 0.0)
    assert ag.step([0.5, 0.5], 1.0, truncated=True) is None
    inst = ag.q.instances()
    stored = inst.q[np.all(np.isclose(inst.states, [-0.9, 0.9]), axis=1)]
    assert stored[0] == pytest.approx(1.0 + 0.5 * 4.0, rel=1e-6)


def test_act_is_pure():
    ag = make()
    rng = np.random.default_rng(0)
    ag.q.add_instances(rng.uniform(-1, 1, (50, 3)), rng.normal(size=50))
    before = (ag.q.memory.q.copy(), ag.q.count, ag.q.version, ag.rng.bit_generator.state)
    a = ag.act([0.1, 0.2])
    assert np.array_equal(a, ag.act([0.1, 0.2]))
    assert np.array_equal(before[0], ag.q.memory.q) and before[1:3] == (ag.q.count, ag.q.version)
    assert before[3] == ag.rng.bit_generator.state


@pytest.mark.parametrize(
    "bad",
    [
        dict(state=[np.nan, 0.0]),
        dict(state=[np.inf, 0.0]),
        dict(state=[0.0]),
        dict(state="x"),
        dict(reward=np.nan),
        dict(reward=float("inf")),
        dict(reward=None),
    ],
)
def test_bad_input_is_refused_before_touching_memory(bad):
    ag = make(max_instances=30, rebuild_every=4, size_bound_policy="average")
    rng = np.random.default_rng(0)
    ag.begin_episode()
    s = np.zeros(2)
    for _ in range(60):
        a = ag.step(s, -float(s @ s))
        s = np.clip(s + 0.3 * a[0] + rng.normal(0, 0.3, 2), -1, 1)
    snap = (ag.q.count, ag.q.memory.q.copy(), ag.q.version, ag.t, ag._prev.x.copy())
    args = {"state": s, "reward": -1.0, **bad}
    with pytest.raises(ValueError, match=r"state|reward"):
        ag.step(args["state"], args["reward"])
    assert (ag.q.count, ag.q.version, ag.t) == (snap[0], snap[2], snap[3])
    assert np.array_equal(ag.q.memory.q, snap[1]) and np.array_equal(ag._prev.x, snap[4])
    ag.q.check_consistency()
    # the planner API validates too
    with pytest.raises(ValueError, match="target"):
        ag.q.update([0.0, 0.0, 0.0], np.nan)
    with pytest.raises(ValueError, match="x"):
        ag.q.update([0.0, np.inf, 0.0], 1.0)
    with pytest.raises(ValueError, match="x"):
        ag.q.predict(np.zeros((2, 4)))
    assert np.array_equal(ag.q.memory.q, snap[1])
    ag.step(s, -1.0)  # still usable
    ag.q.check_consistency()


def test_planner_api_backup_and_listener():
    ag = make(gamma=0.9, value_estimator="double")
    rng = np.random.default_rng(1)
    ag.q.add_instances(rng.uniform(-1, 1, (80, 3)), rng.normal(size=80))
    events = []
    ag.q.subscribe(lambda kind, slots, delta: events.append((kind, len(slots))))
    v0 = ag.q.version
    x = np.array([0.1, 0.1, 0.0])
    q_before = ag.q.predict(x[None])[0]
    err = ag.q.backup(x, -1.0, np.array([0.2, 0.1]))
    assert ag.q.version != v0 and events and events[-1][0] == "update"
    assert err != 0.0 and ag.q.predict(x[None])[0] != q_before
    view = ag.q.instances()
    assert view.values.shape == (2, ag.q.count) and len(ag.q) == ag.q.count


def greedy_value_bias(estimator, seed, steps=1200):
    """One state, 21 actions whose true value is -1/(1-gamma) = -10 (instances start there);
    rewards are -1 + N(0, 1). The argsup over the noisy estimates biases max_a Q upward."""
    cfg = LearnerConfig(
        value_estimator=estimator,
        gamma=0.9,
        bandwidth=0.1,
        tau_d=1.9,
        tau_k=2.0,
        epsilon_initial=0.1,
        epsilon_floor=0.1,
        exploration_noise="uniform",
        alpha_initial=0.2,
        alpha_floor=0.2,
        sigma_mode="off",
    )
    ag = IBRLLearner(1, [-1.0], [1.0], cfg, [-1.0], [1.0], seed=seed)
    a = np.linspace(-1, 1, 21)
    ag.q.add_instances(np.column_stack([np.zeros(21), a]), np.full(21, -10.0))
    rng = np.random.default_rng(seed)
    ag.begin_episode()
    for _ in range(steps):
        ag.step([0.0], -1.0 + rng.normal(0, 1.0))
    vals, _ = ag.q.greedy(np.array([[0.0]]))
    return vals[0] + 10.0


def test_double_estimator_removes_upward_bias():
    single = np.mean([greedy_value_bias("single", s) for s in range(2)])
    double = np.mean([greedy_value_bias("double", s) for s in range(2)])
    assert double < single  # selecting with one table and evaluating with the other ...
    assert double < 0.1  # ... leaves no upward bias


def test_gym_agent_on_pendulum_smoke():
    gym = pytest.importorskip("gymnasium")
    env = gym.make("Pendulum-v1", max_episode_steps=40)
    agent = IBRLAgent.from_env(env, {"value_estimator": "double"}, seed=0)
    rets = agent.train(env, 3, seed=0)
    assert len(rets) == 3 and all(np.isfinite(rets)) and agent.learner.q.count > 0
    assert agent.learner.q.scaler.mode == "ranges"
    count = agent.learner.q.count
    ev = agent.evaluate(env, 1)
    assert np.isfinite(ev[0]) and agent.learner.q.count == count


def test_eligibility_trace_credits_earlier_neighbour_sets():
    cfg = LearnerConfig(
        value_estimator="single",
        trace_lambda=0.5,
        trace_length=4,
        gamma=0.8,
        epsilon_initial=0.0,
        epsilon_floor=0.0,
        bandwidth=0.1,
        tau_d=0.1,
        visit_exponent=0.0,
        alpha_initial=0.5,
        sigma_mode="off",
    )
    ag = IBRLLearner(1, [-1.0], [1.0], cfg, [-1.0], [1.0], seed=0)
    xs = np.array([[-0.6, 0.0], [-0.2, 0.0], [0.2, 0.0], [0.6, 0.0]])
    ag.q.add_instances(xs, np.zeros(4))  # isolated instances: each step touches one
    ag.begin_episode()
    for s in (-0.6, -0.2, 0.2):
        ag.step([s], 0.0)
    before = ag.q.memory.q[0].copy()
    ag.step([0.6], -10.0)  # E = -10 at (0.2, 0); the trace carries it back
    delta = ag.q.memory.q[0, :4] - before[:4]
    e = -10.0 + 0.8 * 0.0 - 0.0
    decay = 0.8 * 0.5
    assert delta[2] == pytest.approx(0.5 * e)
    assert delta[1] == pytest.approx(0.5 * e * decay)
    assert delta[0] == pytest.approx(0.5 * e * decay**2)
    assert delta[3] == 0.0
