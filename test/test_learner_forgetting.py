"""The forgetting property (paper, Section 1): after fitting region A and then many samples only
in region B, the instance-based Q keeps its error on A, while a global linear approximator and a
small MLP trained the same way (online SGD) degrade."""

import numpy as np

from ibrl_controller.learner import IBRLLearner, LearnerConfig


def target(x):
    return np.sin(2.5 * x[:, 0]) * np.cos(1.5 * x[:, 1])


class LinearRBF:
    """Global linear approximator on fixed random Fourier features (online SGD)."""

    def __init__(self, rng, n=60):
        self.w_in = rng.normal(0, 2.0, (2, n))
        self.b_in = rng.uniform(0, 2 * np.pi, n)
        self.w = np.zeros(n)

    def features(self, x):
        return np.cos(x @ self.w_in + self.b_in) / np.sqrt(len(self.w))

    def predict(self, x):
        return self.features(x) @ self.w

    def update(self, x, y, lr=0.5):
        f = self.features(x)
        self.w += lr * (y - f @ self.w) * f


class TinyMLP:
    """One hidden layer (32 tanh units), online SGD."""

    def __init__(self, rng, n=32):
        self.w1 = rng.normal(0, 1.0, (2, n))
        self.b1 = np.zeros(n)
        self.w2 = rng.normal(0, 0.1, n)
        self.b2 = 0.0

    def predict(self, x):
        return np.tanh(x @ self.w1 + self.b1) @ self.w2 + self.b2

    def update(self, x, y, lr=0.05):
        h = np.tanh(x @ self.w1 + self.b1)
        err = y - (h @ self.w2 + self.b2)
        gh = err * self.w2 * (1 - h**2)
        self.w2 += lr * err * h
        self.b2 += lr * err
        self.w1 += lr * np.outer(x, gh)
        self.b1 += lr * gh


def ibrl_model():
    cfg = LearnerConfig(
        value_estimator="single",
        bandwidth=0.15,
        tau_k=2.5,
        tau_d=0.3,
        k_neighbours=16,
        visit_exponent=0.0,
        sigma_mode="off",
    )
    ag = IBRLLearner(1, [-1.0], [1.0], cfg, [-1.0], [1.0], seed=0)
    q = ag.q

    class Model:
        def predict(self, x):
            return q.predict(x)

        def update(self, x, y):
            _, d2 = q.neighbours(x[None])
            far = not np.isfinite(d2[0, 0]) or d2[0, 0] > cfg.tau_d**2
            q.update(x, y, alpha=0.5)
            if far:  # store as in Figure 1 step (7)
                q.add_instances(x[None], np.array([y]))

    return Model()


def run(model, rng):
    # region A: x0 in [-1, -0.2]; region B: x0 in [0.2, 1] (x1 in [-1, 1] for both)
    def sample(lo, hi, n):
        return np.column_stack([rng.uniform(lo, hi, n), rng.uniform(-1, 1, n)])

    for _ in range(3):
        for x in sample(-1, -0.2, 1500):
            model.update(x, target(x[None])[0])
    test_a = sample(-1, -0.2, 300)
    err_a1 = np.sqrt(np.mean((model.predict(test_a) - target(test_a)) ** 2))
    for x in sample(0.2, 1, 6000):
        model.update(x, target(x[None])[0])
    err_a2 = np.sqrt(np.mean((model.predict(test_a) - target(test_a)) ** 2))
    return err_a1, err_a2


def test_instance_based_q_does_not_forget_but_global_approximators_do():
    e1, e2 = run(ibrl_model(), np.random.default_rng(0))
    assert e1 < 0.15
    assert abs(e2 - e1) < 1e-9  # region A untouched by the updates in B: no forgetting
    l1, l2 = run(LinearRBF(np.random.default_rng(1)), np.random.default_rng(0))
    m1, m2 = run(TinyMLP(np.random.default_rng(2)), np.random.default_rng(0))
    assert l2 > 3 * l1 and l2 > 3 * e2, (l1, l2, e2)
    assert m2 > 1.3 * m1 and m2 > 3 * e2, (m1, m2, e2)
