"""Learning is tested on the speed-invariant representation: one seeded headless learner on
the `lane_rate` state (config/ibrl_lane_rate.yaml + config/planner_lane_rate.yaml) cycles
Figure 4's schedule (three tracks x 15 / 25 / 35 m/s) and its greedy policy must then drive a
cell of every speed under a measured cost, with no training trial off the road (the config's
safety supervisor is on). A change that breaks the learner, the planner, the
lateral-acceleration action, the supervisor or their coupling turns this red."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TRIALS, TRIAL_TIME = 36, 30.0  # four schedule cycles of 30 s trials; ~50 s CPU here
EVAL_CELLS = (("figure_eight", 15.0), ("oval", 25.0), ("winding", 35.0))
# measured with this code and config (+-16 m/s^2, epsilon decay 0.025, the safety supervisor on):
# greedy 0.046 / 0.028 / 0.019 per 30 s trial on the three cells for seed 0 and 0.032 / 0.029 /
# 0.041 for seed 1, all completed, no off-road training trial, 48-50 s CPU (hand-coded 0.023 /
# 0.013 / 0.011; the untuned PD of evaluation.control_laws on the same state and action 0.25 /
# 0.44 / 1.67; a trial that leaves the road costs at least 10). The threshold leaves a factor
# 2.2 of margin over the worst cell.
MAX_COST = 0.1  # per 30 s evaluation trial, every cell


@pytest.mark.slow
def test_one_lane_rate_learner_drives_every_speed_after_four_schedule_cycles():
    from highway_sim.schedule import TrialSchedule
    from highway_sim.simulator import SimConfig, Simulator
    from ibrl_controller.controller import (
        ControllerCore,
        controller_config_from_params,
        load_controller_params,
    )
    from ibrl_controller.planning import PlannerConfig, PlanningController
    from ibrl_controller.training import run_trial

    params = load_controller_params(ROOT / "config" / "ibrl_lane_rate.yaml")
    core = ControllerCore(controller_config_from_params({**params, "seed": 0, "mode": "learn"}))
    planner_file = ROOT / "config" / "planner_lane_rate.yaml"
    agent = PlanningController.build(
        core, PlannerConfig.from_dict(PlannerConfig.yaml_params(planner_file))
    )
    cfg = SimConfig(max_trial_time=TRIAL_TIME)
    sim = Simulator(cfg, seed=0)
    schedule = TrialSchedule.of(["figure_eight", "oval", "winding"], [15.0, 25.0, 35.0])
    cpu = time.process_time()
    off_road = 0
    for i in range(TRIALS):
        off_road += run_trial(sim, agent, *schedule.trial(i)).termination_reason == "off_road"
    cpu = time.process_time() - cpu
    assert off_road == 0, f"{off_road} training trials left the road under the supervisor"
    core.cfg.mode = "evaluate"
    costs = {}
    for track, speed in EVAL_CELLS:  # trials no training trial used (another seed)
        s = run_trial(Simulator(cfg, seed=1000), core, track, speed)
        assert s.termination_reason == "timeout", f"greedy trial on {track}@{speed} left the road"
        costs[f"{track}@{speed:g}"] = -s.total_reward
    assert max(costs.values()) < MAX_COST, f"costs {costs}, training CPU {cpu:.0f} s"
    assert core.learner.q.instances().values.max() <= 0.0  # every reward is <= 0
