"""The safety supervisor (ibrl_controller.supervisor) and the controller core with it: a
fresh learner that leaves the road on its own stays on it with the supervisor, learns from
the fallback's steps, and bad settings are refused with the parameter's name."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from highway_sim.simulator import SimConfig, Simulator
from ibrl_controller.controller import (
    LANE_FEATURES,
    ControllerConfig,
    ControllerCore,
    controller_config_from_params,
)
from ibrl_controller.supervisor import SupervisorConfig, time_to_edge
from ibrl_controller.training import run_trial


def test_time_to_edge_at_a_constant_lateral_rate():
    assert time_to_edge(0.5, 1.0, 1.5) == pytest.approx(1.0)
    assert time_to_edge(0.5, -1.0, 1.5) == pytest.approx(2.0)
    assert time_to_edge(-1.6, 0.3, 1.5) == 0.0  # already beyond the edge
    assert time_to_edge(0.2, 0.0, 1.5) == math.inf


def _core(supervised: bool, **kw) -> ControllerCore:
    cfg = ControllerConfig(features=LANE_FEATURES, seed=1,
                           supervisor=SupervisorConfig(enabled=supervised), **kw)  # fmt: skip
    return ControllerCore(cfg)


def _trials(core, n: int, seed: int = 4):
    sim = Simulator(SimConfig(track="winding", speed=25.0, seed=seed, max_trial_time=30.0))
    return [run_trial(sim, core, "winding", 25.0) for _ in range(n)]


def test_a_fresh_learner_leaves_the_road_alone_and_stays_on_it_with_the_supervisor():
    alone = _trials(_core(False), 4)
    assert sum(s.termination_reason == "off_road" for s in alone) >= 3
    core = _core(True)
    supervised = _trials(core, 4)
    assert all(s.termination_reason == "timeout" for s in supervised)
    sup = core.supervisor
    assert sup.total_interventions > 0 and 0 < sup.total_steps < sum(s.steps for s in supervised)
    # every step was learned from, the fallback's included (off-policy; +1 per trial for the
    # time limit's bootstrap step)
    assert core.learner.t == sum(s.steps for s in supervised) + len(supervised)


def test_the_fallback_steps_are_stored_as_the_learners_actions():
    core = _core(True)
    obs = Simulator(SimConfig(seed=2)).reset()
    obs = dataclasses.replace(obs, lateral_offset=1.4, heading_error=0.01)  # 0.1 m in 0.4 s
    core.begin_trial()
    steering, acceleration = core.step(obs, 0.0)
    assert core.last_decision.intervene and core.last_decision.takeover
    assert core.last_decision.reason.startswith("edge in")
    assert (steering, acceleration) == core.clamp(*core.supervisor.command(obs))
    expected = core.action_from_command(obs, steering, acceleration)
    np.testing.assert_array_equal(core.learner._prev.x[-1:], expected)


@pytest.mark.parametrize("steering_action", ["angle", "lateral_acceleration"])
def test_action_from_command_inverts_command_from_action(steering_action):
    core = ControllerCore(ControllerConfig(features=("lateral_offset", "offset_rate"),
                                           steering_action=steering_action))  # fmt: skip
    obs = Simulator(SimConfig(track="figure_eight", seed=3)).reset()
    lo, hi = core.action_box()
    for a in np.linspace(lo, hi, 7):
        command = core.command_from_action(obs, a)
        np.testing.assert_allclose(core.action_from_command(obs, *command), a, atol=1e-9)


@pytest.mark.parametrize(
    ("key", "value"),
    [("fallback", "pilot"), ("horizon", 0.0), ("release_horizon", 0.5),
     ("edge_margin", -1.0), ("intervention_penalty", 1.0), ("enabled", "yes"),
     ("horizon", float("nan"))],
)  # fmt: skip
def test_bad_supervisor_settings_are_refused_naming_them(key, value):
    with pytest.raises(ValueError, match="supervisor"):
        controller_config_from_params({f"supervisor.{key}": value})
    with pytest.raises(ValueError, match="unknown supervisor parameter"):
        controller_config_from_params({"supervisor.pilot": 1})


def test_the_rerun_view_shows_each_takeover_and_why():
    import rerun as rr

    from ibrl_controller.viz import drive

    rec = rr.RecordingStream("supervisor-test")
    rec.memory_recording()
    cols = {"sim_time": np.array([0.0, 0.1, 0.2]), "trial": np.array([3, 3, 3]),
            "intervene": np.array([0.0, 1.0, 1.0]), "takeover": np.array([False, True, False]),
            "time_to_edge": np.array([np.inf, 0.8, 1.2]),
            "reason": np.array(["", "edge in 0.80 s < 1 s", "holding"]),
            "trial_interventions": np.array([0, 1, 1])}  # fmt: skip
    sent = drive.send_supervisor(rec, cols)
    assert drive.SUPERVISOR_LOG in sent and f"{drive.SUPERVISOR}/intervene" in sent


def test_demonstration_trials_are_driven_by_the_fallback_and_learned_from():
    cfg = ControllerConfig(features=LANE_FEATURES, seed=1,
                           supervisor=SupervisorConfig(demonstration_trials=2))  # fmt: skip
    core = ControllerCore(cfg)
    trials = _trials(core, 3)
    sup = core.supervisor
    demo_steps = trials[0].steps + trials[1].steps
    assert all(s.termination_reason == "timeout" for s in trials[:2])  # the lane keeper drove
    assert sup.total_interventions == 0  # demonstrations are no take-overs (no penalty)
    assert sup.total_steps == demo_steps  # not enabled: nothing after the demonstrations
    assert core.learner.q.count > 0 and core.learner.t > demo_steps


def test_the_greedy_policy_is_evaluated_alone_unless_asked():
    core = _core(True)
    _trials(core, 1)
    core.cfg.mode = "evaluate"
    obs = dataclasses.replace(Simulator(SimConfig(seed=2)).reset(), lateral_offset=1.4,
                              heading_error=0.01)  # fmt: skip
    core.begin_trial()
    core.step(obs, 0.0)
    assert core.last_decision is None  # the policy alone
    core.cfg.supervisor.evaluate = True
    core.begin_trial()
    core.step(obs, 0.0)
    assert core.last_decision.intervene
