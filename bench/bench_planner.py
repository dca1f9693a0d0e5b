"""Benchmark the planner (planning/): value-propagation updates per second on one core at
10k and 50k instances, per strategy, the share of a time budget actually used, and the slice
time (observe + plan: everything the planner does between two control steps) against the
budget, p50 and p99.

The memory is filled with instances spread over a 4-D state + 1-D action box (values from a
smooth function), the DBN has learned a linear model of a random walk, and each slice is one
observe() + plan(): updates mode (fixed count) for the rate, time mode for the budget share.

    .venv/bin/python bench/bench_planner.py                       # ~4 min
    .venv/bin/python bench/bench_planner.py --strategies prioritized_sweeping \
        prioritized_sweeping_batched                              # the batched/single ratio
    .venv/bin/python bench/bench_planner.py --sizes 10000 --slices 100 --budget-time 0.01
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src" / "ibrl_controller"))

import numpy as np

from ibrl_controller.learner import IBRLLearner, LearnerConfig
from ibrl_controller.planning import Budget, BudgetConfig, Planner, PlannerConfig

STATE_DIM = 4
NAMES = ("s0", "s1", "s2", "s3")
STRUCTURE = ("s0' <- s0, s1", "s1' <- s1, steering", "s2' <- s2", "s3' <- s3",
             "reward <- sq(s0'), sq(s1')")  # fmt: skip
STRATEGIES = (
    "dyna",
    "dyna_batched",
    "forward",
    "backward",
    "prioritized_sweeping",
    "prioritized_sweeping_batched",
)


def make(n: int, strategy: str, rng, updates: int = 10) -> tuple[IBRLLearner, Planner]:
    cfg = LearnerConfig(max_instances=n, initial_capacity=n + 2)
    ones = np.ones(STATE_DIM)
    learner = IBRLLearner(STATE_DIM, [-1.0], [1.0], cfg, -ones, ones, seed=0)
    x = rng.uniform(-1.0, 1.0, (n, STATE_DIM + 1))
    v = -(np.sum(x[:, :STATE_DIM] ** 2, axis=1) + (x[:, -1] + 0.5 * x[:, 0]) ** 2)
    learner.q.add_instances(x, v + rng.normal(0.0, 0.05, n))
    learner.q.index.rebuild()
    batched = strategy.endswith("_batched")
    pc = PlannerConfig(strategy=strategy.removesuffix("_batched"), structure=STRUCTURE,
                       terminal="abs(s0) > 1.0", backup="batched" if batched else "single",
                       budget_updates=updates, reward_max=0.0)  # fmt: skip
    planner = Planner.build(learner, pc, state_names=NAMES, action_names=("steering",))
    return learner, planner


def step(s: np.ndarray, a: np.ndarray, rng) -> np.ndarray:
    s2 = s.copy()
    s2[0] = s[0] + 0.2 * s[1]
    s2[1] = 0.95 * s[1] + 0.3 * a[0]
    s2[2:] = 0.98 * s[2:]
    return np.clip(s2 + rng.normal(0, 0.02, STATE_DIM), -0.95, 0.95)


def run(planner: Planner, slices: int, rng) -> tuple[float, list[float], list[int]]:
    """(plan seconds, per-slice times, per-slice updates) over `slices` observe+plan; the
    slices' CPU times go to run.cpu_times."""
    s = rng.uniform(-0.5, 0.5, STATE_DIM)
    total, times, ups = 0.0, [], []
    run.cpu_times = []
    cpu0 = time.thread_time()
    for _ in range(slices):
        a = rng.uniform(-1, 1, 1)
        s2 = step(s, a, rng)
        t0, c0 = time.perf_counter(), time.thread_time()
        planner.observe(s, a, -float(s2[0] ** 2 + s2[1] ** 2), s2, False)
        st = planner.plan()
        dt = time.perf_counter() - t0
        run.cpu_times.append(time.thread_time() - c0)
        total += dt
        times.append(dt)
        ups.append(st.updates_last_step + 0)
        s = s2
    run.cpu = time.thread_time() - cpu0  # CPU seconds of this thread (observe + plan)
    return total, times, ups


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10000, 50000])
    ap.add_argument("--strategies", nargs="+", default=list(STRATEGIES), choices=STRATEGIES)
    ap.add_argument("--slices", type=int, default=40, help="observe+plan slices per run")
    ap.add_argument("--time-slices", type=int, default=200, help="slices in time mode")
    ap.add_argument("--updates", type=int, default=10, help="updates per slice (updates mode)")
    ap.add_argument(
        "--batched-updates",
        type=int,
        default=500,
        help="backups per slice of the batched sweep (updates mode)",
    )
    ap.add_argument("--budget-time", type=float, default=0.005, help="[s] time-mode slice")
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="the budget's clock: wall (perf_counter, as deployed) or cpu "
                         "(thread_time: what the budget logic achieves without preemption "
                         "on a shared machine)")  # fmt: skip
    ap.add_argument("--verbose", action="store_true", help="print update / piece costs")
    a = ap.parse_args()
    cols = ["instances", "strategy", "updates/s", "per CPU s", "skipped",
            "time mode: updates/slice", "budget used (mean)", "slice p50 / budget",
            "slice p99 / budget", "max / budget", "(p99 - budget) / update",
            "CPU: p50 / budget", "CPU: p99 / budget"]  # fmt: skip
    print("| " + " | ".join(cols) + " |\n|" + "---|" * len(cols))
    headline = {}
    for n in a.sizes:
        for strategy in a.strategies:
            rng = np.random.default_rng(0)
            batched = strategy.endswith("_batched")
            updates = a.batched_updates if batched else a.updates
            learner, planner = make(n, strategy, rng, updates)
            s = rng.uniform(-0.5, 0.5, STATE_DIM)
            for _ in range(300):  # the model learns the dynamics first (no planning)
                a_ = rng.uniform(-1, 1, 1)
                s2 = step(s, a_, rng)
                planner.observe(s, a_, -float(s2[0] ** 2 + s2[1] ** 2), s2, False)
                s = s2
            run(planner, 3, rng)  # warm-up: successor index
            warm = 0.0
            if batched:  # steady state: every row's successor argsup cached (timed apart)
                t0 = time.thread_time()
                sw = planner.sweep
                sw.refresh(sw.refresh_order(sw.sync(), n))
                warm = time.thread_time() - t0
            planner.budget = Budget(BudgetConfig("updates", updates=updates))
            skipped0, up0 = planner.stats.skipped, planner.stats.updates
            total, _, _ = run(planner, a.slices, rng)
            sims = planner.stats.updates - up0 + planner.stats.skipped - skipped0
            rate = sims / total
            cpu_rate = sims / max(run.cpu, 1e-9)
            clock = time.perf_counter if a.clock == "wall" else time.thread_time
            planner.budget = Budget(BudgetConfig("time", time=a.budget_time), clock)
            used = []
            times, ups, cpus = [], [], []
            for _ in range(a.time_slices):
                _, t, u = run(planner, 1, rng)
                times += t
                ups += u
                cpus += run.cpu_times
                used.append(planner.stats.budget_used)
            b = a.budget_time
            p50, p99 = np.percentile(times, 50), np.percentile(times, 99)
            u = planner.budget.update_cost
            over = f"{(p99 - b) / u:.2f}" if u > 0 else "-"
            row = [n, strategy, f"{rate:.0f}", f"{cpu_rate:.0f}", planner.stats.skipped - skipped0,
                   f"{np.mean(ups):.1f}", f"{np.mean(used):.2f}", f"{p50 / b:.2f}",
                   f"{p99 / b:.2f}", f"{max(times) / b:.2f}", over,
                   f"{np.percentile(cpus, 50) / b:.2f}",
                   f"{np.percentile(cpus, 99) / b:.2f}"]  # fmt: skip
            print("| " + " | ".join(map(str, row)) + " |", flush=True)
            if strategy.startswith("prioritized_sweeping"):
                headline[f"{'batched' if batched else 'single'}_backups_per_s@{n}"] = round(rate)
                headline[f"{'batched' if batched else 'single'}_backups_per_cpu_s@{n}"] = round(
                    cpu_rate
                )
            if batched:
                print(
                    f"    batched sweep: {planner.sweep.stats}; cache warm-up {warm:.1f} CPU s "
                    f"({n / max(warm, 1e-9):.0f} argsups/s)",
                    flush=True,
                )
            if a.verbose:
                print(
                    f"    update {planner.budget.update_cost * 1e3:.2f} ms, pieces "
                    + ", ".join(
                        f"{k} {v * 1e3:.2f} ms" for k, v in planner.budget.piece_cost.items()
                    ),
                    flush=True,
                )
            learner.q.check_consistency()
    for n in a.sizes:
        b = headline.get(f"batched_backups_per_s@{n}")
        s1 = headline.get(f"single_backups_per_s@{n}")
        if b and s1:
            headline[f"batched_over_single@{n}"] = round(b / s1, 1)
    print(json.dumps(headline))


if __name__ == "__main__":
    main()
