"""Trials, reward, commands and configuration of the headless simulator."""

import dataclasses
import math
from pathlib import Path

import pytest

from highway_sim.config import (
    load_sim_config,
    load_vehicle_params,
    sim_config_from_params,
    unknown_params,
)
from highway_sim.dynamics import ComplexParams
from highway_sim.handcoded import HandcodedController
from highway_sim.simulator import Observation, SimConfig, Simulator

CONFIG = Path(__file__).resolve().parents[1] / "config"


def drive(sim: Simulator, steps: int, ctrl=None) -> list:
    ctrl = ctrl or HandcodedController.for_simulator(sim)
    obs, out = sim.observation, []
    for _ in range(steps):
        res = sim.step(*ctrl.command(obs))
        out.append(res)
        obs = res.observation
        if res.terminal:
            break
    return out


def test_observation_is_plain_floats_and_consistent():
    sim = Simulator(SimConfig(track="winding", speed=25.0), seed=3)
    obs = sim.reset()
    assert obs.trial == 0 and obs.step == 0 and obs.time == 0.0
    for f in dataclasses.fields(Observation):
        v = getattr(obs, f.name)
        if isinstance(v, tuple):
            assert all(type(x) is float for x in v)
        elif f.name in ("trial", "step"):
            assert type(v) is int
        elif f.name == "tracking":
            assert v is None  # no traffic scenario (docs/traffic.md)
        elif f.name not in ("track", "dynamics"):
            assert type(v) is float, f.name
    assert abs(obs.lateral_offset) <= 0.5 and abs(obs.heading_error) <= 0.02
    assert obs.speed == 25.0 and obs.target_speed == 25.0
    assert len(obs.preview_curvature) == len(obs.preview_distance) == 4
    assert obs.preview_curvature[2] == sim.track.curvature_at(obs.arc_length + 20.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        obs.x = 1.0  # type: ignore[misc]


def test_seeded_reset_is_deterministic():
    runs = []
    for _ in range(2):
        sim = Simulator(SimConfig(track="figure_eight", dynamics="complex", speed=20.0), seed=7)
        first = sim.reset()
        runs.append((first, [r.observation for r in drive(sim, 50)], sim.reset()))
    assert runs[0] == runs[1]  # the same initial states, trajectories and next trial
    assert runs[0][0] != runs[0][2]
    sim = Simulator(SimConfig(track="oval"), seed=0)
    a, b = sim.reset(seed=42), sim.reset(seed=42)
    assert (a.x, a.y, a.heading) == (b.x, b.y, b.heading) and b.trial == a.trial + 1
    assert sim.reset(seed=43).x != a.x


def test_nonfinite_commands_raise_and_out_of_range_are_clamped():
    sim = Simulator(SimConfig(track="straight", speed=20.0), seed=0)
    sim.reset()
    before = sim.observation
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(ValueError, match="steering must be finite"):
            sim.step(bad, 0.0)
        with pytest.raises(ValueError, match="acceleration must be finite"):
            sim.step(0.0, bad)
    assert sim.observation == before  # rejected commands change nothing
    res = sim.step(1.0, 20.0)
    assert res.clamped
    assert res.observation.steering_angle == pytest.approx(0.15)
    assert res.observation.acceleration == pytest.approx(3.0)
    res = sim.step(-0.01, -100.0)
    assert res.clamped and res.observation.acceleration == pytest.approx(-8.0)
    assert not sim.step(0.0, 0.0).clamped


def test_trial_ends_at_200_s_with_timeout():
    sim = Simulator(SimConfig(track="oval", speed=25.0), seed=1)
    sim.reset()
    results = drive(sim, 5000)
    assert len(results) == 2000
    last = results[-1]
    assert last.terminal and not any(r.terminal for r in results[:-1])
    s = last.summary
    assert s.termination_reason == "timeout" and s.steps == 2000
    assert s.duration == pytest.approx(200.0) and last.observation.time == pytest.approx(200.0)
    assert s.total_reward == pytest.approx(sum(r.reward for r in results))
    assert s.distance == pytest.approx(25.0 * 200.0, rel=0.002)  # laps past s = 0 counted
    rms = math.sqrt(sum(r.observation.lateral_offset**2 for r in results) / 2000)
    assert s.rms_lateral_error == pytest.approx(rms)
    assert (s.trial, s.track, s.dynamics, s.target_speed) == (0, "oval", "simple", 25.0)
    with pytest.raises(RuntimeError, match="call reset"):
        sim.step(0.0, 0.0)


def test_leaving_the_road_ends_the_trial_with_the_penalty():
    sim = Simulator(SimConfig(track="straight", speed=30.0, random_start=False), seed=2)
    obs = sim.reset()
    rewards = []
    for _ in range(200):
        res = sim.step(0.1, 0.0)  # hard left on a straight
        rewards.append(res.reward)
        if res.terminal:
            break
    assert res.summary.termination_reason == "off_road"
    assert res.reward == -10.0
    assert res.observation.lateral_offset > 2.0
    assert all(-1.0 < r < 0.0 for r in rewards[:-1])
    assert res.summary.total_reward == pytest.approx(sum(rewards))
    assert obs.arc_length == 0.0


def test_step_reward_formula():
    sim = Simulator(SimConfig(track="oval"), seed=5)
    sim.reset()
    res = sim.step(0.0, 0.0)
    y, e = res.observation.lateral_offset, res.observation.heading_error
    assert res.reward == pytest.approx(-(y * y + (5.0 * e) ** 2) * 0.1)


def test_reset_ends_the_running_trial_and_validates_first():
    sim = Simulator(SimConfig(track="oval"), seed=0)
    sim.reset()
    drive(sim, 30)
    with pytest.raises(ValueError, match="valid names"):
        sim.reset(track="nowhere")
    with pytest.raises(ValueError, match="'speed' must be"):
        sim.reset(speed=-3.0)
    with pytest.raises(ValueError, match="unknown dynamics"):
        sim.reset(dynamics="magic")
    assert sim.active and sim.observation.step == 30  # nothing changed
    obs = sim.reset(track="winding", speed=35.0, dynamics="complex")
    s = sim.last_summary
    assert s.termination_reason == "reset" and s.steps == 30 and s.track == "oval"
    assert (obs.trial, obs.track, obs.speed, obs.dynamics) == (1, "winding", 35.0, "complex")
    cfg = sim.config  # describes the running trial
    assert (cfg.track, cfg.speed, cfg.dynamics) == ("winding", 35.0, "complex")


def test_straight_track_start_leaves_room_for_a_full_trial():
    sim = Simulator(SimConfig(track="straight", speed=35.0), seed=0)
    for _ in range(20):
        obs = sim.reset()
        assert obs.arc_length + 35.0 * 200.0 <= sim.track.length


def test_config_files_match_code_defaults():
    assert load_sim_config(CONFIG / "highway_sim.yaml") == SimConfig()
    assert load_vehicle_params(CONFIG / "vehicle_complex.yaml") == ComplexParams()


def test_config_validation_names_the_field():
    with pytest.raises(ValueError, match=r"SimConfig\.dt must be"):
        SimConfig(dt=0.0)
    with pytest.raises(ValueError, match=r"SimConfig\.dynamics"):
        SimConfig(dynamics="fancy")
    with pytest.raises(ValueError, match="'random_start' must be true or false"):
        sim_config_from_params({"random_start": "yes"})
    params = {"speed": 30, "publish_markers": True}
    cfg = sim_config_from_params(params)
    assert cfg.speed == 30.0 and unknown_params(params) == {"publish_markers": True}
    # every field documents itself (the node's ROS parameter descriptions)
    assert all(f.metadata.get("doc") for f in dataclasses.fields(SimConfig))


def test_control_rate_is_configurable():
    sim = Simulator(SimConfig(track="oval", dt=0.05, max_trial_time=10.0), seed=0)
    sim.reset()
    results = drive(sim, 1000)
    assert len(results) == 200 and results[-1].summary.termination_reason == "timeout"
