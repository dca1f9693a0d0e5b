"""Headless simulator throughput with the hand-coded controller in the loop (one core).

    .venv/bin/python bench/bench_sim_headless.py [--steps 20000] [--repeats 5]

Prints the median steps per second over the repeats for each (dynamics, track); targets:
>= 20,000 steps/s with simple dynamics, >= 5,000 with complex. Trials auto-reset on ending.
Rates are per CPU second of this process (time.process_time), i.e. what one dedicated core
delivers, so other jobs on a shared machine do not distort them; wall-clock rates are printed
alongside.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src" / "highway_sim"))

from highway_sim.handcoded import HandcodedController
from highway_sim.simulator import SimConfig, Simulator

TARGET = {"simple": 20_000, "complex": 5_000}


def steps_per_second(dynamics: str, track: str, speed: float, steps: int) -> tuple[float, float]:
    """(steps per CPU second, steps per wall-clock second)."""
    sim = Simulator(SimConfig(track=track, dynamics=dynamics, speed=speed), seed=0)
    ctrl = HandcodedController.for_simulator(sim)
    obs = sim.reset()
    c0, w0 = time.process_time(), time.perf_counter()
    for _ in range(steps):
        res = sim.step(*ctrl.command(obs))
        obs = sim.reset() if res.terminal else res.observation
    return steps / (time.process_time() - c0), steps / (time.perf_counter() - w0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--speed", type=float, default=25.0)
    ap.add_argument("--tracks", nargs="+", default=["oval", "winding"])
    args = ap.parse_args()
    print(f"speed {args.speed:g} m/s, dt 0.1 s, median of {args.repeats} repeats")
    print(
        f"{'dynamics':8s} {'track':10s} {'steps/CPU-s':>12s} {'min':>8s} {'max':>8s} "
        f"{'steps/wall-s':>12s}  target"
    )
    headline = {}
    for dynamics in ("simple", "complex"):
        n = args.steps if dynamics == "simple" else max(args.steps // 4, 1)
        for track in args.tracks:
            runs = [steps_per_second(dynamics, track, args.speed, n) for _ in range(args.repeats)]
            cpu = [r[0] for r in runs]
            med = statistics.median(cpu)
            wall = statistics.median(r[1] for r in runs)
            verdict = "ok" if med >= TARGET[dynamics] else "MISSED"
            print(
                f"{dynamics:8s} {track:10s} {med:12,.0f} {min(cpu):8,.0f} {max(cpu):8,.0f} "
                f"{wall:12,.0f}  {TARGET[dynamics]:,} {verdict}"
            )
            headline[f"steps_per_cpu_s@{dynamics}_{track}"] = round(med)
    print(json.dumps(headline))


if __name__ == "__main__":
    main()
