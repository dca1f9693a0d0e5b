"""ControllerCore without ROS: commands always finite and within limits, bad input refused
before the learner is touched, configuration errors name the field."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from highway_sim.simulator import SimConfig, Simulator
from ibrl_controller.controller import (
    LANE_FEATURES,
    ControllerConfig,
    ControllerCore,
    controller_config_from_params,
    load_controller_config,
)

CONFIG_DIR = Path(__file__).resolve().parents[1] / "config"


@pytest.fixture(scope="module")
def core():
    return ControllerCore(ControllerConfig())


@settings(max_examples=300, deadline=None)
@given(st.floats(allow_nan=True, allow_infinity=True),
       st.floats(allow_nan=True, allow_infinity=True))  # fmt: skip
def test_clamp_gives_finite_commands_within_the_limits(core, steering, acceleration):
    s, a = core.clamp(steering, acceleration)
    cfg = core.cfg
    assert math.isfinite(s) and math.isfinite(a)
    assert abs(s) <= cfg.max_steering and cfg.min_acceleration <= a <= cfg.max_acceleration
    if math.isfinite(steering) and math.isfinite(acceleration) and abs(steering) < 0.1:
        assert s == steering  # inside the limits: untouched


def _snapshot(learner):
    return learner.q.count, learner.t, str(learner.rng.bit_generator.state)


def test_bad_observations_are_refused_before_the_learner():
    # the full lane state, so that a short curvature preview is a missing input too
    core = ControllerCore(ControllerConfig(seed=2, features=LANE_FEATURES))
    sim = Simulator(SimConfig(seed=2))
    obs = sim.reset()
    core.begin_trial()
    for _ in range(5):
        obs = sim.step(*core.step(obs, -0.01)).observation
    before = _snapshot(core.learner)
    bad = [
        dataclasses.replace(obs, lateral_offset=float("nan")),
        dataclasses.replace(obs, preview_curvature=obs.preview_curvature[:2]),
        dataclasses.replace(obs, heading_error=float("inf")),
    ]
    for o in bad:
        with pytest.raises(ValueError):
            core.step(o, -0.01)
    with pytest.raises(ValueError, match="reward"):
        core.step(obs, float("nan"))
    assert _snapshot(core.learner) == before


@pytest.mark.parametrize(
    ("field", "value"),
    [("mode", "drive"), ("steering_reference", "x"), ("throttle", "x"), ("max_steering", -1.0),
     ("wheelbase", float("nan")), ("feedforward_preview", -2), ("seed", -1),
     ("speed_gain", float("inf")), ("min_acceleration", 1.0), ("features", ("nope",))],
)  # fmt: skip
def test_config_errors_name_the_field(field, value):
    with pytest.raises(ValueError, match=field.split("_")[0] if field != "features" else "nope"):
        ControllerConfig(**{field: value})


def test_params_and_file_give_the_same_config():
    from_file = load_controller_config(CONFIG_DIR / "ibrl_controller.yaml")
    assert from_file == ControllerConfig()  # the file holds the documented defaults
    assert controller_config_from_params({"learner.gamma": 0.9, "state_timeout": 2.0,
                                          "seed": 4}).learner.gamma == 0.9  # fmt: skip
    with pytest.raises(ValueError, match="bogus"):
        controller_config_from_params({"bogus": 1})


def test_learned_throttle_uses_a_second_action_dimension():
    core = ControllerCore(ControllerConfig(throttle="learned"))
    lo, hi = core.action_box()
    assert len(lo) == 2 and np.all(hi == -lo) and core.learner.action_dim == 2
    obs = Simulator(SimConfig()).reset()
    core.begin_trial()
    s, a = core.step(obs)
    assert abs(a) <= core.cfg.acceleration_range and math.isfinite(s)


@pytest.mark.parametrize("speed", [15.0, 35.0])
def test_a_lateral_acceleration_action_has_the_same_effect_at_every_speed(speed):
    """steering_action lateral_acceleration: holding action a for one step changes the
    lateral offset's rate v sin(e) by a dt on a curve, whatever the speed."""
    cfg = ControllerConfig(
        features=("lateral_offset", "offset_rate"),
        steering_action="lateral_acceleration",
        lateral_acceleration_range=2.0,
    )
    core = ControllerCore(cfg)
    assert np.array_equal(core.action_box()[1], [2.0])
    start = SimConfig(track="figure_eight", speed=speed, seed=3)
    sim = Simulator(dataclasses.replace(start, initial_heading_error_max=0.0,
                                        initial_lateral_offset_max=0.0))  # fmt: skip
    obs = sim.reset()
    assert abs(obs.curvature) > 1e-3  # on a curve: the feed-forward part matters
    for a in (1.5, -1.5):
        before = core.features(obs)[1]
        steering, _ = core.command_from_action(obs, np.array([a]))
        assert abs(steering) < cfg.max_steering
        obs = sim.step(steering, 0.0).observation
        rate_change = core.features(obs)[1] - before
        assert rate_change == pytest.approx(a * 0.1, rel=0.1)


def test_the_feedforward_lead_reads_the_curvature_ahead_of_the_car():
    sim = Simulator(SimConfig(track="winding", speed=25.0, seed=1))
    obs = dataclasses.replace(sim.reset(), curvature=0.0, preview_distance=(5.0, 10.0),
                              preview_curvature=(0.004, 0.008))  # fmt: skip
    under = ControllerCore(ControllerConfig())
    assert under.feedforward_curvature(obs) == 0.0
    lead = ControllerCore(ControllerConfig(feedforward_lead=0.1))  # 2.5 m ahead at 25 m/s
    assert lead.feedforward_curvature(obs) == pytest.approx(0.002)
    far = ControllerCore(ControllerConfig(feedforward_lead=1.0))  # 25 m: past the last sample
    assert far.feedforward_curvature(obs) == pytest.approx(0.008)


def test_half_a_step_of_feedforward_lead_follows_curvature_changes_more_closely():
    """The command holds for a control step while the curvature changes along it: the
    curvature half a step ahead is the step's mean, and the cost after the start correction
    shrinks (the exact model's LQR law, winding at 35 m/s)."""
    from highway_sim.trial import run_trial
    from ibrl_controller.evaluation import FixedLaw, lane_rate_lqr_gain

    k = lane_rate_lqr_gain()
    tail = {}
    for lead in (0.0, 0.05):
        cfg = ControllerConfig(features=("lateral_offset", "offset_rate"), feedforward_lead=lead,
                               steering_action="lateral_acceleration",
                               lateral_acceleration_range=16.0)  # fmt: skip
        law = FixedLaw(cfg, lambda s: np.array([-(k[0] * s[0] + k[1] * s[1])]))
        sim = Simulator(SimConfig(track="winding", speed=35.0, seed=4, max_trial_time=60.0))
        rewards: list[float] = []
        run_trial(sim, law, lambda _, result, log=rewards: log.append(result.reward))
        tail[lead] = -sum(rewards[100:])  # after the first 10 s
    # measured: 2.1e-3 under the car, 1.8e-4 half a step ahead
    assert tail[0.05] < 0.5 * tail[0.0]
