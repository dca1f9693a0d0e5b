"""Headless training and evaluation: the simulator core and the controller core in one
process, no ROS. The same loop, step for step, as the nodes run in lockstep mode:

    obs = sim.reset(track, speed)                   # trial i of the schedule
    loop: command = controller.step(obs, r_{t-1})   # DoIBRLStep
          obs, r, terminal = sim.step(command)
    controller.step(obs, r, terminal, truncated)    # the terminal update
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from highway_sim import trial
from highway_sim.schedule import TrialSchedule
from highway_sim.simulator import Simulator, TrialSummary
from ibrl_controller.controller import ControllerCore


@dataclass
class TrialRecord:
    summary: TrialSummary
    instances: int
    wall_time: float  # [s]
    steps_per_second: float


def run_trial(
    sim: Simulator, controller, track: str, speed: float, steering_log: list | None = None
) -> TrialSummary:
    """One trial of `controller` on `sim` (highway_sim.trial's loop); each steering command is
    appended to `steering_log` when one is given."""
    on_step = None if steering_log is None else (lambda command, _: steering_log.append(command[0]))
    return trial.run_trial(sim, controller, on_step, track=track, speed=speed)


def train(
    sim: Simulator,
    controller: ControllerCore,
    schedule: TrialSchedule,
    n_trials: int,
    first_trial: int = 0,
    on_trial: Callable[[int, TrialRecord], None] | None = None,
) -> list[TrialRecord]:
    """Run trials first_trial .. first_trial + n_trials - 1 of the schedule."""
    records = []
    for i in range(first_trial, first_trial + n_trials):
        track, speed = schedule.trial(i)
        t0 = time.perf_counter()
        summary = run_trial(sim, controller, track, speed)
        wall = time.perf_counter() - t0
        rate = summary.steps / max(wall, 1e-9)
        rec = TrialRecord(summary, controller.learner.q.count, wall, rate)
        records.append(rec)
        if on_trial is not None:
            on_trial(i, rec)
    return records


def steering_chatter(steering: list[float]) -> float:
    """RMS step-to-step change of the steering command [rad] (smoothness beside cost)."""
    d = np.diff(np.asarray(steering, dtype=float))
    return float(np.sqrt(np.mean(d**2))) if len(d) else 0.0
