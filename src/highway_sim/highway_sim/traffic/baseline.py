"""Hand-coded vehicle tracking (Section 3: "a PD controller where the gains have been fine
tuned by hill climbing"), and the IDM used as a controller, for comparison (docs/traffic.md).

    PD   a = k_gap e + k_rel dv              e = g - g*, dv = v_lead - v
    IDM  a = IDM(v, g, -dv) with v0, a, b, delta from Treiber et al. and the task's T and g0

Steering is the hand-coded lane keeper (highway_sim.handcoded) in both. Tune the PD gains
with the project's hill climber (highway_sim.tune.hill_climb):

    python -m highway_sim.traffic.baseline --scenario steady sinusoidal braking --seeds 3 \
        --out config/tracking_pd.yaml
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path

import yaml

from highway_sim.handcoded import HandcodedController
from highway_sim.traffic.idm import IDMParams, idm_acceleration
from highway_sim.validation import param, validate

TUNED = ("k_gap", "k_relative_speed")


@dataclass(frozen=True)
class TrackingPDGains:
    """Defaults: tuned by the command in the module docstring (config/tracking_pd.yaml)."""

    k_gap: float = param(0.2834, "[1/s^2] acceleration per metre of gap error", ge=0.0)
    k_relative_speed: float = param(1.352, "[1/s] acceleration per m/s of relative speed", ge=0.0)

    def __post_init__(self) -> None:
        validate(self, "TrackingPDGains.{name} must be {rule}, got {value!r}")

    def as_dict(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}


def pd_acceleration(gains: TrackingPDGains, tracking) -> float:
    """a = k_gap (g - g*) + k_rel (v_lead - v)."""
    return gains.k_gap * tracking.gap_error + gains.k_relative_speed * tracking.relative_speed


def idm_controller_acceleration(idm: IDMParams, obs) -> float:
    """The IDM's acceleration for the controlled vehicle behind its lead, with the task's T
    and g0 (so it aims at the same gap at standstill; its free-road term still widens it)."""
    tr = obs.tracking
    p = idm.replace(min_gap=tr.standstill_distance)
    return float(idm_acceleration(p, obs.speed, tr.gap, -tr.relative_speed,
                                  time_gap=tr.time_gap))  # fmt: skip


class _Tracker:
    def __init__(self, sim=None) -> None:
        self.lane_keeper = HandcodedController.for_simulator(sim) if sim else HandcodedController()

    def command(self, obs) -> tuple[float, float]:
        if obs.tracking is None:
            raise ValueError("tracking controller: the observation has no lead vehicle "
                             "(run the simulator with a traffic scenario)")  # fmt: skip
        steering, _ = self.lane_keeper.command(obs)
        acc = self.acceleration(obs)
        if not math.isfinite(acc):
            raise ValueError(f"tracking controller: non-finite acceleration from {obs.tracking}")
        return steering, acc


class TrackingPDController(_Tracker):
    """(lane keeper steering, PD acceleration)."""

    def __init__(self, gains: TrackingPDGains | None = None, sim=None) -> None:
        super().__init__(sim)
        self.gains = gains or TrackingPDGains()

    def acceleration(self, obs) -> float:
        return pd_acceleration(self.gains, obs.tracking)


class IDMController(_Tracker):
    """(lane keeper steering, IDM acceleration)."""

    def __init__(self, idm: IDMParams | None = None, sim=None) -> None:
        super().__init__(sim)
        self.idm = idm or IDMParams()

    def acceleration(self, obs) -> float:
        return idm_controller_acceleration(self.idm, obs)


def load_pd_gains(path: str | Path) -> TrackingPDGains:
    data = yaml.safe_load(Path(path).read_text())
    gains = data.get("gains") if isinstance(data, dict) else None
    if not isinstance(gains, dict):
        raise ValueError(f"{path}: expected a top-level 'gains:' mapping")
    unknown = sorted(set(gains) - set(TUNED))
    if unknown:
        raise ValueError(f"{path}: unknown gain(s) {unknown}; known: {list(TUNED)}")
    return TrackingPDGains(**gains)


def evaluate(gains: TrackingPDGains, scenarios: Sequence[str], seeds: Sequence[int]):
    """tune.Evaluation over every (scenario, seed): mean total reward, collisions and
    off-road trials counted as failures (each -100 more in the objective, as tune.py does)."""
    from highway_sim.simulator import SimConfig, Simulator
    from highway_sim.trial import run_trial
    from highway_sim.tune import CRASH_PENALTY, Evaluation

    total, failures, n = 0.0, 0, 0
    for name in scenarios:
        sim = Simulator(SimConfig(scenario=name))
        ctrl = TrackingPDController(gains, sim)
        for seed in seeds:
            summary = run_trial(sim, ctrl, seed=seed)
            total += summary.total_reward
            failures += summary.termination_reason != "timeout"
            n += 1
    mean = total / n
    return Evaluation(mean + CRASH_PENALTY * failures / n, mean, failures, n)


def main(argv: Sequence[str] | None = None) -> int:
    from highway_sim.tune import hill_climb

    ap = argparse.ArgumentParser(
        prog="python -m highway_sim.traffic.baseline",
        description="Tune the tracking PD gains by hill climbing.",
    )
    ap.add_argument("--scenario", nargs="+", default=["steady", "sinusoidal", "braking"])
    ap.add_argument("--seeds", type=int, default=3, help="trials per scenario")
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--step", type=float, default=0.3)
    ap.add_argument("--out", help="write the best gains to this YAML file")
    args = ap.parse_args(argv)
    t0 = time.process_time()
    seeds = list(range(args.seeds))
    best, ev = hill_climb(TrackingPDGains(0.2, 0.8), lambda g: evaluate(g, args.scenario, seeds),
                          rounds=args.rounds, step=args.step, names=TUNED)  # fmt: skip
    print(f"best gains: {best.as_dict()}")
    print(f"mean reward/trial {ev.mean_reward:.4f}, failures {ev.failures}/{ev.trials}, "
          f"{time.process_time() - t0:.0f} s CPU")  # fmt: skip
    if args.out:
        cmd = " ".join(sys.argv[1:] if argv is None else argv)
        text = (f"# Tracking PD gains, tuned by: python -m highway_sim.traffic.baseline {cmd}\n"
                f"# mean reward/trial {ev.mean_reward:.4f}, failures {ev.failures}/{ev.trials}\n"
                + yaml.safe_dump({"gains": best.as_dict()}, sort_keys=False))  # fmt: skip
        Path(args.out).write_text(text)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
