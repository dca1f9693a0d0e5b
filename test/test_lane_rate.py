"""The `lane_rate` representation (config/ibrl_lane_rate.yaml, config/planner_lane_rate.yaml):
its files differ from the `lane` files only where the representation does (and in two settings
chosen on its screen), and its DBN is one model of the simple car at every speed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from highway_sim.simulator import SimConfig, Simulator
from ibrl_controller.controller import ControllerCore, load_controller_config
from ibrl_controller.planning import PlannerConfig
from ibrl_controller.planning.planner import make_model

CONFIG = Path(__file__).resolve().parents[1] / "config"


def _params(name: str) -> dict:
    data = yaml.safe_load((CONFIG / name).read_text())
    return next(iter(data.values()))["ros__parameters"]


@pytest.mark.parametrize(
    ("lane", "rate", "differ"),
    [("ibrl_lane.yaml", "ibrl_lane_rate.yaml",
      {"features", "steering_action", "lateral_acceleration_range", "learner.sigma_mode",
       "learner.state_warp", "learner.epsilon_decay", "supervisor.enabled"}),
     ("planner.yaml", "planner_lane_rate.yaml", {"features", "structure"})],
)  # fmt: skip
def test_the_lane_rate_files_differ_from_the_lane_files_only_where_named(lane, rate, differ):
    a, b = _params(lane), _params(rate)
    assert set(a) == set(b)
    assert {k for k in a if a[k] != b[k]} == differ


def test_the_lane_rate_dbn_is_one_exact_model_of_the_simple_car_at_every_speed():
    """Transitions at 15, 25 and 35 m/s under random lateral accelerations fit one linear
    model: its next-state predictions on held-back transitions are off by millimetres."""
    core = ControllerCore(load_controller_config(CONFIG / "ibrl_lane_rate.yaml"))
    cfg = PlannerConfig.from_dict(PlannerConfig.yaml_params(CONFIG / "planner_lane_rate.yaml", {}))
    model = make_model(cfg, core.features.names, ("steering",))
    rng = np.random.default_rng(0)
    held_back = []
    for k, speed in enumerate((15.0, 25.0, 35.0) * 4):
        sim = Simulator(SimConfig(track="winding", speed=speed, seed=k))
        obs = sim.reset()
        for _ in range(40):
            s = core.features(obs)
            a = rng.uniform(-1.0, 1.0, size=1) * core.cfg.lateral_acceleration_range * 0.2
            result = sim.step(*core.command_from_action(obs, a))
            obs = result.observation
            if result.terminal:
                break
            s2 = core.features(obs)
            if k % 4 == 3:
                held_back.append((s, a, s2))
            else:
                model.observe(s, a, result.reward, s2, False)
    S, A, S2 = (np.array(v) for v in zip(*held_back, strict=True))
    predicted = model.predict(S, A)[0]
    median, p95 = np.percentile(np.abs(predicted - S2), [50, 95], axis=0)
    # [m], [m/s]: the misses are the steps that cross a change of curvature (the feed-forward
    # holds the curvature under the car for the whole step)
    assert np.all(median < [1e-3, 0.01]) and np.all(p95 < [5e-3, 0.06])


@pytest.mark.parametrize("name", ["xi_gain", "rate_pd", "rate_lqr"])
def test_the_no_learning_control_laws_drive_every_track(name):
    from ibrl_controller.evaluation import control_laws
    from ibrl_controller.training import run_trial

    law = control_laws()[name]
    for track, speed in (("figure_eight", 15.0), ("winding", 35.0)):
        sim = Simulator(SimConfig(track=track, speed=speed, seed=5, max_trial_time=20.0))
        steering: list[float] = []
        summary = run_trial(sim, law, track, speed, steering)
        assert summary.termination_reason == "timeout"  # completed, not off the road
        assert max(abs(s) for s in steering) <= law.core.cfg.max_steering
