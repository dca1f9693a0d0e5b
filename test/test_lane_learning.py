"""Learning is tested: a seeded headless run on the `lane` representation (config/ibrl_lane.yaml,
raw lane state, batched prioritized sweeping with config/planner.yaml) must drive the greedy
policy to complete its evaluation trials under a measured cost. A change that breaks the
learner, the planner or their coupling turns this red."""

from __future__ import annotations

from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TRIALS = 40  # 60 s trials on the oval at 25 m/s; ~40 s CPU here
# measured for seed 0 with this code: greedy -1.14 and -1.46 per 60 s trial on these two
# evaluation trials, both completed (hand-coded -0.013 / -0.003; the feed-forward alone, no
# learning, leaves the road within 4.3 s on both, -16.0 / -16.3; a trial that leaves the road
# costs at least -10). The threshold leaves a factor 2 of margin.
MAX_COST = 3.0  # per 60 s trial


def _drive(sim, agent, track="oval", speed=25.0):
    obs = sim.reset(track=track, speed=speed)
    agent.begin_trial()
    reward = 0.0
    while True:
        steering, acceleration = agent.step(obs, reward)
        assert np.isfinite(steering) and abs(steering) <= 0.15 + 1e-12
        res = sim.step(steering, acceleration)
        obs, reward = res.observation, res.reward
        if res.terminal:
            agent.step(obs, reward, terminal=True,
                       truncated=res.summary.termination_reason == "timeout")  # fmt: skip
            return res.summary


def test_lane_representation_learns_to_drive_with_planning():
    from highway_sim.simulator import SimConfig, Simulator
    from ibrl_controller.controller import (
        ControllerCore,
        controller_config_from_params,
        load_controller_params,  # fmt: skip
    )
    from ibrl_controller.planning import PlannerConfig, PlanningController

    params = load_controller_params(ROOT / "config" / "ibrl_lane.yaml")
    core = ControllerCore(controller_config_from_params({**params, "seed": 0, "mode": "learn"}))
    pc = PlannerConfig.from_dict(PlannerConfig.yaml_params(ROOT / "config" / "planner.yaml"))
    agent = PlanningController.build(core, pc)
    cfg = SimConfig(max_trial_time=60.0)
    sim = Simulator(cfg, seed=0)
    for _ in range(TRIALS):
        _drive(sim, agent)
    assert agent.planner.stats.updates > 100_000  # the sweep did the work
    core.cfg.mode = "evaluate"
    for j in range(2):  # evaluation trials no training trial used (other seeds)
        s = _drive(Simulator(cfg, seed=1000 + j), core)
        assert s.termination_reason == "timeout", f"greedy trial {j} left the road"
        assert -s.total_reward < MAX_COST, s.total_reward
    vals = core.learner.q.instances().values
    assert np.max(vals) <= 0.0  # every reward is <= 0: no stored value above it
    core.learner.q.check_consistency()
