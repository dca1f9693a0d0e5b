"""Hill-climbing tuner for the hand-coded controller's gains ("a PD controller where the gains
have been fine tuned by hill climbing", Section 3).

    python -m highway_sim.tune --track oval winding --speed 15 25 35 --out config/handcoded.yaml

Objective: mean total reward per trial over every (track, speed, seed) combination, with an
extra -100 for each trial that leaves the road (so completing beats crashing early). Search:
multiplicative coordinate ascent; each round tries every gain x (1 +/- step) and keeps the
best; a round without improvement halves the step.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

from highway_sim.handcoded import (
    HandcodedController,
    HandcodedGains,
    default_gains,
    load_handcoded_gains,
    save_handcoded_gains,
)
from highway_sim.simulator import SimConfig, Simulator
from highway_sim.track_library import TRACK_NAMES
from highway_sim.trial import run_trial

TUNED = ("k_lateral", "k_heading", "preview_time")
CRASH_PENALTY = -100.0


@dataclass(frozen=True)
class Evaluation:
    objective: float  # mean reward per trial plus the crash penalties
    mean_reward: float
    failures: int
    trials: int


def evaluate(
    gains: HandcodedGains,
    tracks: Sequence[str],
    speeds: Sequence[float],
    dynamics: str = "simple",
    seeds: Sequence[int] = (0,),
    trial_time: float = 200.0,
) -> Evaluation:
    total, failures, n = 0.0, 0, 0
    for track in tracks:
        cfg = SimConfig(track=track, dynamics=dynamics, max_trial_time=trial_time)
        sim = Simulator(cfg)
        ctrl = HandcodedController(gains, wheelbase=sim.wheelbase)
        for speed in speeds:
            for seed in seeds:
                summary = run_trial(sim, ctrl, speed=float(speed), seed=seed)
                total += summary.total_reward
                failures += summary.termination_reason == "off_road"
                n += 1
    mean = total / n
    return Evaluation(mean + CRASH_PENALTY * failures / n, mean, failures, n)


def hill_climb(
    initial: HandcodedGains,
    score: Callable[[HandcodedGains], Evaluation],
    rounds: int = 15,
    step: float = 0.3,
    min_step: float = 0.01,
    log: Callable[[str], None] = print,
    names: Sequence[str] = TUNED,
) -> tuple[HandcodedGains, Evaluation]:
    """`initial` is any frozen dataclass of gains; `names` the fields searched (default: the
    hand-coded controller's; highway_sim.classic's controllers pass their own)."""
    best, best_eval = initial, score(initial)
    log(
        f"start  {_fmt(best, names)}  objective {best_eval.objective:.5f} "
        f"fails {best_eval.failures}"
    )
    for r in range(rounds):
        improved = False
        for name in names:
            for factor in (1.0 + step, 1.0 / (1.0 + step)):
                value = getattr(best, name) * factor
                if name == "preview_time" and value == 0.0:
                    value = 0.05 * factor
                cand = replace(best, **{name: value})
                ev = score(cand)
                if ev.objective > best_eval.objective:
                    best, best_eval, improved = cand, ev, True
        log(
            f"round {r:2d} step {step:.3f}  {_fmt(best, names)}  "
            f"objective {best_eval.objective:.5f} fails {best_eval.failures}"
        )
        if not improved:
            step *= 0.5
            if step < min_step:
                break
    return best, best_eval


def _fmt(g, names: Sequence[str] = TUNED) -> str:
    return " ".join(f"{k}={getattr(g, k):.4g}" for k in names)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m highway_sim.tune", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("--track", nargs="+", default=list(TRACK_NAMES), help="tracks to tune on")
    ap.add_argument("--speed", nargs="+", type=float, default=[15.0, 25.0, 35.0])
    ap.add_argument("--dynamics", default="simple", choices=["simple", "complex"])
    ap.add_argument("--seeds", type=int, default=1, help="trials per (track, speed)")
    ap.add_argument("--trial-time", type=float, default=200.0)
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--step", type=float, default=0.3, help="initial relative step")
    ap.add_argument("--init", help="YAML with starting gains (default: built-in defaults)")
    ap.add_argument(
        "--out", help="write the best gains to this YAML file (section gains / gains_complex)"
    )
    args = ap.parse_args(argv)

    init = (
        load_handcoded_gains(args.init, args.dynamics) if args.init
        else default_gains(args.dynamics)
    )  # fmt: skip
    seeds = list(range(args.seeds))
    t0 = time.perf_counter()
    best, ev = hill_climb(
        init,
        lambda g: evaluate(g, args.track, args.speed, args.dynamics, seeds, args.trial_time),
        rounds=args.rounds,
        step=args.step,
    )
    print(f"best gains: {best.as_dict()}")
    print(
        f"mean reward/trial {ev.mean_reward:.5f}, off-road {ev.failures}/{ev.trials}, "
        f"{time.perf_counter() - t0:.0f} s"
    )
    if args.out:
        comment = (
            f"Hand-coded controller gains, tuned by: python -m highway_sim.tune "
            f"{' '.join(sys.argv[1:]) if argv is None else ' '.join(argv)}\n"
            f"mean reward/trial {ev.mean_reward:.5f} ({args.dynamics}, tracks "
            f"{', '.join(args.track)}, speeds {', '.join(f'{s:g}' for s in args.speed)} m/s, "
            f"{args.trial_time:g} s trials), off-road {ev.failures}/{ev.trials}"
        )
        save_handcoded_gains(args.out, best, args.dynamics, comment)
        print(f"wrote {args.out}")
    return 0 if math.isfinite(ev.objective) else 1


if __name__ == "__main__":
    raise SystemExit(main())
