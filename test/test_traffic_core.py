"""Traffic core (docs/traffic.md): IDM, lead profiles, scenario validation, the tracking
task's gap, reward and collisions, the PD baseline. ROS-free and fast."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from highway_sim.observation import TrackingObservation
from highway_sim.simulator import SimConfig, Simulator
from highway_sim.traffic.baseline import IDMController, TrackingPDController
from highway_sim.traffic.idm import IDMParams, equilibrium_gap, idm_acceleration
from highway_sim.traffic.lead_profile import profile_from_mapping
from highway_sim.traffic.scenario import load_scenario, scenario_from_mapping, scenario_names
from highway_sim.traffic.tracking import TrackingConfig, tracking_reward
from highway_sim.trial import run_trial

STANDARD = ("steady", "sinusoidal", "braking", "oval_traffic")


def _scenario(**changes) -> dict:
    base = {
        "name": "t", "track": "straight", "speed": 25.0, "max_trial_time": 30.0,
        "lanes": 3, "ego_lane": 1,
        "lead": {"gap": 40.0, "profile": {"kind": "steady", "speed": 25.0}},
        "traffic": [{"lane": 0, "offset": 10.0, "speed": 25.0}],
    }  # fmt: skip
    base.update(changes)
    return base


def _write(tmp_path, data) -> str:
    path = tmp_path / f"{data.get('name', 's')}.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def _drive(sim, accel_fn, seed=0):
    """One trial: lane-keeper steering, accel_fn(obs) acceleration; the last StepResult."""
    keeper = TrackingPDController(sim=sim).lane_keeper
    obs = sim.reset(seed=seed)
    while True:
        res = sim.step(keeper.command(obs)[0], accel_fn(obs))
        obs = res.observation
        if res.terminal:
            return res


# ---- IDM ----------------------------------------------------------------------------------
def test_idm_has_treibers_published_parameters():
    p = IDMParams()
    assert (p.desired_speed, p.time_gap, p.max_acceleration) == (120 / 3.6, 1.6, 0.73)
    assert (p.comfortable_deceleration, p.exponent, p.min_gap) == (1.67, 4.0, 2.0)


def test_idm_free_road_and_equilibrium_formula():
    p = IDMParams()
    # free road at v0: no acceleration; at rest: the maximum acceleration a
    assert idm_acceleration(p, p.desired_speed, np.inf, 0.0) == pytest.approx(0.0, abs=1e-12)
    assert idm_acceleration(p, 0.0, np.inf, 0.0) == pytest.approx(p.max_acceleration)
    # at the equilibrium gap and zero approach rate the IDM acceleration vanishes (eq. 4)
    for v in (5.0, 15.0, 25.0, 30.0):
        s_e = equilibrium_gap(p, v)
        assert idm_acceleration(p, v, s_e, 0.0) == pytest.approx(0.0, abs=1e-12)
        assert idm_acceleration(p, v, 0.9 * s_e, 0.0) < 0.0 < idm_acceleration(p, v, 1.1 * s_e, 0.0)


def test_idm_follower_reaches_the_analytic_equilibrium_gap_in_the_simulator(tmp_path):
    """An IDM vehicle behind the controlled one (held at a constant 25 m/s) settles at
    s_e(25 m/s) = (s0 + v T) / sqrt(1 - (v / v0)^4)."""
    data = _scenario(max_trial_time=240.0, traffic=[{"lane": 1, "offset": -80.0, "speed": 20.0}])
    sim = Simulator(SimConfig(scenario=_write(tmp_path, data)))
    res = _drive(sim, lambda obs: 0.0)
    assert res.summary.termination_reason == "timeout"
    w = sim.traffic
    gap = res.observation.arc_length - w.s[1] - w.scenario.length
    expected = equilibrium_gap(IDMParams(), 25.0)
    assert expected == pytest.approx(50.80, abs=0.01)
    assert gap == pytest.approx(expected, rel=1e-3)
    assert w.v[1] == pytest.approx(25.0, abs=1e-3)


# ---- lead profiles ------------------------------------------------------------------------
def test_lead_profiles():
    steady = profile_from_mapping({"kind": "steady", "speed": 20.0})
    assert steady.speed_at(0.0) == steady.speed_at(99.0) == 20.0
    sin = profile_from_mapping({"kind": "sinusoidal", "speed": 20.0, "amplitude": 3.0,
                                "period": 8.0})  # fmt: skip
    assert sin.speed_at(2.0) == pytest.approx(23.0) and sin.speed_at(6.0) == pytest.approx(17.0)
    brake = profile_from_mapping(
        {
            "kind": "braking",
            "speed": 25.0,
            "events": [
                {
                    "time": 10.0,
                    "deceleration": 5.0,
                    "to_speed": 5.0,
                    "hold": 2.0,
                    "acceleration": 2.0,
                }
            ],
        }
    )
    assert brake.speed_at(10.0) == 25.0
    assert brake.speed_at(12.0) == pytest.approx(15.0)  # braking at 5 m/s^2
    assert brake.speed_at(15.0) == pytest.approx(5.0)  # held (14 s .. 16 s)
    assert brake.speed_at(21.0) == pytest.approx(15.0)  # back at 2 m/s^2
    assert brake.speed_at(40.0) == 25.0


# ---- scenario validation ------------------------------------------------------------------
def test_standard_scenarios_load():
    assert set(STANDARD) <= set(scenario_names())
    for name in STANDARD:
        sc = load_scenario(name)
        assert sc.lanes >= 2 and sc.vehicles


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"colour": "red"}, r"unknown field\(s\) \['colour'\]"),
        ({"lead": {"gap": -20.0, "profile": {"kind": "steady", "speed": 25.0}}},
         "lead vehicle is behind the controlled vehicle"),
        ({"lead": {"gap": -2.0, "profile": {"kind": "steady", "speed": 25.0}}},
         "lead vehicle overlaps the controlled vehicle"),
        ({"lead": {"gap": 40.0, "profile": {"kind": "steady", "speed": 25.0, "amp": 1}}},
         r"unknown field\(s\) \['amp'\]"),
        ({"lead": {"gap": 40.0, "profile": {"kind": "jerky", "speed": 25.0}}},
         "unknown 'jerky'"),
        ({"traffic": [{"lane": 0, "offset": 0.0, "speed": 20.0},
                      {"lane": 0, "offset": 3.0, "speed": 20.0}]},
         "traffic.0. and traffic.1. overlap in lane 0"),
        ({"traffic": [{"lane": 1, "offset": 2.0, "speed": 20.0}]},
         "the controlled vehicle and traffic.0. overlap in lane 1"),
        ({"traffic": [{"lane": 1, "offset": 20.0, "speed": 20.0}]},
         "between the controlled vehicle and the lead"),
        ({"traffic": [{"lane": 3, "offset": 20.0, "speed": 20.0}]}, r"lane 3 is not a lane"),
        ({"traffic": [{"lane": 0, "offset": 20.0, "speed": 20.0, "colour": 1}]},
         r"traffic\[0\]: unknown field"),
        ({"speed": float("nan")}, "speed must be a finite number"),
        ({"tracking": {"time_gap": -1.0}}, "time_gap must be >= 0"),
        ({"idm": {"delta": 4}}, r"idm: unknown field\(s\) \['delta'\]"),
        ({"lead": None}, "needs a lead vehicle"),
    ],
)  # fmt: skip
def test_bad_scenarios_are_refused_by_name(changes, message):
    with pytest.raises(ValueError, match=message):
        scenario_from_mapping(_scenario(**changes))


def test_bad_scenario_file_refused_by_the_simulator(tmp_path):
    lead = {"gap": -30.0, "profile": {"kind": "steady", "speed": 25.0}}
    path = _write(tmp_path, _scenario(lead=lead))
    with pytest.raises(ValueError, match="behind the controlled vehicle"):
        Simulator(SimConfig(scenario=path))
    with pytest.raises(ValueError, match="unknown scenario 'nope'"):
        Simulator(SimConfig(scenario="nope"))


# ---- the tracking task --------------------------------------------------------------------
def test_no_scenario_means_no_traffic():
    sim = Simulator(SimConfig())
    obs = sim.reset()
    assert sim.traffic is None and obs.tracking is None
    assert sim.step(0.0).observation.tracking is None


def test_gap_and_relative_speed_equal_those_of_the_poses():
    sim = Simulator(SimConfig(scenario="oval_traffic"))
    obs = sim.reset(seed=3)
    ctrl = TrackingPDController(sim=sim)
    tc, length = sim.scenario.tracking, sim.scenario.length
    for _ in range(400):  # through the first curve of the oval
        res = sim.step(*ctrl.command(obs))
        obs = res.observation
        x, y, _ = sim.traffic.poses()[0]
        lead_s = sim.track.project(x, y, s_hint=float(sim.traffic.s[0])).s
        gap = math.remainder(lead_s - obs.arc_length, sim.track.length) - length
        tr = obs.tracking
        assert tr.gap == pytest.approx(gap, abs=1e-6)
        assert tr.relative_speed == pytest.approx(sim.traffic.v[0] - obs.speed, abs=1e-12)
        assert tr.desired_gap == pytest.approx(tc.standstill_distance + tc.time_gap * obs.speed)
        assert tr.gap_error == pytest.approx(tr.gap - tr.desired_gap)
    assert res.summary is None  # still running


def test_reward_formula():
    cfg = TrackingConfig()
    obs = TrackingObservation(0, 30.0, -1.0, 24.0, 0.0, 39.5, -9.5, 1.5, 2.0)
    expected = -(0.01 * 9.5**2 + 0.1 * 1.0 + 0.05 * 2.0**2) * 0.1
    assert tracking_reward(cfg, obs, 2.0, 0.1) == pytest.approx(expected)
    far = TrackingObservation(0, 70.0, 0.0, 24.0, 0.0, 40.0, 30.0, 1.5, 2.0)
    assert tracking_reward(cfg, far, 0.0, 0.1) == pytest.approx(-0.01 * 10 * (60 - 10) * 0.1)


def test_collision_ends_the_trial_with_the_penalty():
    """Coasting into the braking lead: the trial ends 'collision' on the step the gap
    closes, with exactly the collision penalty as that step's reward."""
    sim = Simulator(SimConfig(scenario="braking"))
    res = _drive(sim, lambda obs: 0.0)
    assert res.summary.termination_reason == "collision"
    assert res.reward == sim.scenario.tracking.collision_penalty == -100.0
    assert res.observation.tracking.gap <= 0.0 and not sim.active
    assert sim.tracking_stats.collided
    assert res.summary.duration < sim.scenario.max_trial_time


def test_falling_behind_loses_the_lead():
    sim = Simulator(SimConfig(scenario="steady"))
    res = _drive(sim, lambda obs: -1.0)
    assert res.summary.termination_reason == "lost_lead"
    assert res.reward == sim.scenario.tracking.lost_penalty
    assert res.observation.tracking.gap_error > sim.scenario.tracking.max_gap_error


def test_reset_refuses_another_track():
    sim = Simulator(SimConfig(scenario="steady"))
    with pytest.raises(ValueError, match="runs on track 'straight', not 'oval'"):
        sim.reset(track="oval")


@pytest.mark.parametrize("name", STANDARD)
def test_pd_baseline_completes_the_standard_scenarios(name):
    sim = Simulator(SimConfig(scenario=name))
    ctrl = TrackingPDController(sim=sim)
    for seed in range(3):
        summary = run_trial(sim, ctrl, seed=seed)
        assert summary.termination_reason == "timeout", (seed, sim.tracking_stats)
        assert sim.tracking_stats.min_gap > 2.0
        assert sim.tracking_stats.rms_gap_error < 5.0


def test_idm_controller_brakes_in_time_but_accelerates_gently():
    """IDM as the controller never collides with the braking lead; with Treiber's a = 0.73
    m/s^2 it then falls behind the lead re-accelerating at 1.5 m/s^2 (docs/traffic.md)."""
    sim = Simulator(SimConfig(scenario="braking"))
    assert run_trial(sim, IDMController(sim=sim), seed=0).termination_reason == "lost_lead"
    assert sim.tracking_stats.min_gap > 2.0 and not sim.tracking_stats.collided


def test_same_seed_same_traffic():
    runs = []
    for _ in range(2):
        sim = Simulator(SimConfig(scenario="sinusoidal"))
        ctrl = TrackingPDController(sim=sim)
        obs = sim.reset(seed=5)
        for _ in range(100):
            obs = sim.step(*ctrl.command(obs)).observation
        runs.append((obs, sim.traffic.s.copy()))
    assert runs[0][0] == runs[1][0] and np.array_equal(runs[0][1], runs[1][1])


def test_ibrl_two_dimensional_action_steering_and_acceleration():
    """Both learned (the issue's goal): a 2-D action box [steering, acceleration] searched by
    the learner's 2-D beam search; the commands stay finite and within the limits."""
    from ibrl_controller.controller import ControllerConfig, ControllerCore
    from ibrl_controller.training import run_trial

    cfg = ControllerConfig(
        features=("lookahead_offset_sqrt", "gap_error", "relative_speed"),
        steering="learned",
        throttle="learned",
        acceleration_range=6.0,
    )
    core = ControllerCore(cfg)
    lo, hi = core.action_box()
    assert core.learner.action_dim == 2 and list(hi) == [0.05, 6.0] and list(lo) == [-0.05, -6.0]
    sim = Simulator(SimConfig(scenario="steady"))
    sim.config = sim.config.replace(max_trial_time=3.0)
    summary = run_trial(sim, core, sim.config.track, sim.config.speed)
    assert summary.steps >= 10 and core.learner.q.count > 0
    steering, acc = core.last_command
    assert abs(steering) <= cfg.max_steering and cfg.min_acceleration <= acc <= cfg.max_acceleration
