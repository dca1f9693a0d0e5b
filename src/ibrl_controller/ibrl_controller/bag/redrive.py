"""Re-drive: feed the recorded states of a bag into a controller, offline, and compare its
commands with the recorded ones (checking a new controller against old drives).

For each step the bag holds (/vehicle/state + /lane/geometry of the same (trial, step)),
the controller's greedy command is computed from exactly the recorded observation and
compared with the /vehicle/command recorded for that step. Terminal states (from
/sim/reward) are skipped: their recorded command is the lockstep acknowledgement, not a
decision. Nothing is simulated: the
states stay the recorded ones, so this measures how the controllers' decisions differ, not
where the new one would have driven.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

from ibrl_controller.bag.reader import open_bag

TOPICS = ("/vehicle/state", "/lane/geometry", "/vehicle/command")
REWARD = "/sim/reward"


@dataclass
class TrialDiff:
    trial: int
    steps: int = 0
    sq_steering: float = 0.0
    sq_acceleration: float = 0.0
    max_steering: float = 0.0
    max_acceleration: float = 0.0

    def add(self, d_steering: float, d_acceleration: float) -> None:
        self.steps += 1
        self.sq_steering += d_steering**2
        self.sq_acceleration += d_acceleration**2
        self.max_steering = max(self.max_steering, abs(d_steering))
        self.max_acceleration = max(self.max_acceleration, abs(d_acceleration))

    @property
    def rms_steering(self) -> float:
        return math.sqrt(self.sq_steering / self.steps) if self.steps else math.nan

    @property
    def rms_acceleration(self) -> float:
        return math.sqrt(self.sq_acceleration / self.steps) if self.steps else math.nan


@dataclass
class RedriveReport:
    trials: list[TrialDiff] = field(default_factory=list)
    unmatched_states: int = 0  # states with no recorded command
    terminal_states: int = 0  # skipped: answered with the acknowledgement, not a decision

    @property
    def steps(self) -> int:
        return sum(t.steps for t in self.trials)

    def total(self) -> TrialDiff:
        out = TrialDiff(-1)
        for t in self.trials:
            out.steps += t.steps
            out.sq_steering += t.sq_steering
            out.sq_acceleration += t.sq_acceleration
            out.max_steering = max(out.max_steering, t.max_steering)
            out.max_acceleration = max(out.max_acceleration, t.max_acceleration)
        return out

    def text(self) -> str:
        lines = [f"{'trial':>5} {'steps':>6} {'rms dsteer [rad]':>17} {'max dsteer':>11} "
                 f"{'rms daccel [m/s2]':>18} {'max daccel':>11}"]  # fmt: skip
        for t in [*self.trials, self.total()]:
            name = "all" if t.trial < 0 else str(t.trial)
            lines.append(f"{name:>5} {t.steps:6d} {t.rms_steering:17.6f} {t.max_steering:11.6f} "
                         f"{t.rms_acceleration:18.6f} {t.max_acceleration:11.6f}")  # fmt: skip
        if self.unmatched_states:
            lines.append(f"({self.unmatched_states} recorded states had no recorded command)")
        return "\n".join(lines)


def redrive(bag: str | Path, controller) -> RedriveReport:
    """Commands of `controller` (a ControllerCore in evaluate mode, or anything with
    begin_trial()/step(obs)) on the bag's recorded states, against the recorded commands."""
    from highway_sim.ros_convert import observation_from_msgs

    parts: dict[str, dict] = {t: {} for t in (*TOPICS, REWARD)}
    with open_bag(bag) as reader:
        missing = [t for t in TOPICS if t not in reader.topics]
        if missing:
            raise ValueError(f"{bag}: cannot re-drive without {', '.join(missing)}")
        wanted = [*TOPICS, REWARD] if REWARD in reader.topics else list(TOPICS)
        for meta, msg in reader.decoded(wanted):
            parts[meta.topic][(int(msg.trial), int(msg.step))] = msg
    states, lanes, commands = (parts[t] for t in TOPICS)
    terminal = {k for k, r in parts[REWARD].items() if r.terminal}
    report = RedriveReport()
    per_trial: dict[int, TrialDiff] = defaultdict(lambda: TrialDiff(0))
    current = None
    for key in sorted(states):
        if key not in lanes:
            continue
        if key in terminal:
            report.terminal_states += 1
            continue
        if key not in commands:
            report.unmatched_states += 1
            continue
        trial, _ = key
        if trial != current:
            current = trial
            controller.begin_trial()
            per_trial[trial].trial = trial
        obs = observation_from_msgs(states[key], lanes[key])
        steering, acceleration = controller.step(obs)
        rec = commands[key]
        per_trial[trial].add(steering - rec.steering_angle, acceleration - rec.acceleration)
    report.trials = [per_trial[t] for t in sorted(per_trial)]
    return report
