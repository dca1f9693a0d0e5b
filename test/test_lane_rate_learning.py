"""Learning is tested on the speed-invariant representation: one seeded headless learner on
the `lane_rate` state (config/ibrl_lane_rate.yaml + config/planner_lane_rate.yaml) cycles
Figure 4's schedule (three tracks x 15 / 25 / 35 m/s) and its greedy policy must then drive a
cell of every speed under a measured cost. A change that breaks the learner, the planner, the
lateral-acceleration action or their coupling turns this red."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TRIALS, TRIAL_TIME = 45, 30.0  # five schedule cycles of 30 s trials; ~25 s CPU here
EVAL_CELLS = (("figure_eight", 15.0), ("oval", 25.0), ("winding", 35.0))
# measured with this code (the config's signed-sqrt state warp): greedy 0.029 / 0.027 / 0.034
# per 30 s trial on the three cells for seed 0 and 0.037 / 0.039 / 0.036 for seed 1, all
# completed (hand-coded 0.023 / 0.013 / 0.011; the untuned PD of evaluation.control_laws on the
# same state and action 0.25 / 0.44 / 1.67; after 27 trials seed 0 was still at 0.36 / 0.16 /
# 0.10; a trial that leaves the road costs at least 10). The threshold leaves a factor 2.5 of
# margin over the worst cell.
MAX_COST = 0.1  # per 30 s evaluation trial, every cell


@pytest.mark.slow
def test_one_lane_rate_learner_drives_every_speed_after_five_schedule_cycles():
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
    for i in range(TRIALS):
        run_trial(sim, agent, *schedule.trial(i))
    cpu = time.process_time() - cpu
    core.cfg.mode = "evaluate"
    costs = {}
    for track, speed in EVAL_CELLS:  # trials no training trial used (another seed)
        s = run_trial(Simulator(cfg, seed=1000), core, track, speed)
        assert s.termination_reason == "timeout", f"greedy trial on {track}@{speed} left the road"
        costs[f"{track}@{speed:g}"] = -s.total_reward
    assert max(costs.values()) < MAX_COST, f"costs {costs}, training CPU {cpu:.0f} s"
    assert core.learner.q.instances().values.max() <= 0.0  # every reward is <= 0
