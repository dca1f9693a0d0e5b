"""Benchmark one IBRL control step (agent.step: beam-search action selection + TD update +
storage/averaging upkeep) on one core, in a 5-D state-action space (4-D state + 1-D action).

Prints, per memory size: median / p99 / max step time, taken as the per-step minimum over
--replays runs of the same seeded sequence (this removes the shared host's noise; each run's
own p99 is printed too); the same step with a brute-force neighbour search ("brute": a numpy
scan over all instances for every neighbour query, no tree; the beam search still works on
one state's candidate set, found by one scan), and the textbook step ("naive": also every Q
evaluation of the beam search a regression over all instances), each with its ratio; the
memory per instance. The memory is filled to its bound (max_instances = N) with instances
spread over the state-action box, so every stored example triggers the size bound (averaging).

    .venv/bin/python bench/bench_learner_step.py                  # ~40 s
    .venv/bin/python bench/bench_learner_step.py --steps 5000 --sizes 1000 10000 50000 100000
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
from ibrl_controller.learner.argsup import BeamSearch, Candidates

STATE_DIM = 4
CLOCK = time.perf_counter  # --cpu-time: time.thread_time (robust on a shared, busy machine)


def make_learner(n: int, search: str, args) -> IBRLLearner:
    cfg = LearnerConfig(
        max_instances=n,
        initial_capacity=n + 2,
        k_neighbours=args.k,
        n_beams=args.beams,
        neighbour_search=search,
        rebuild_every=args.rebuild_every,
        epsilon_initial=0.1,
        epsilon_floor=0.1,
    )
    ones = np.ones(STATE_DIM)
    return IBRLLearner(STATE_DIM, [-1.0], [1.0], cfg, -ones, ones, seed=0)


class NaiveSearch(BeamSearch):
    """The textbook step: every Q evaluation of the beam search is a kernel regression over
    all instances (numpy: the squared distances to every instance, the k nearest within
    tau_k by np.partition), no candidate set, no pruning; the same actions as BeamSearch."""

    def candidates(self, state: np.ndarray) -> Candidates:
        mem, (zs, la) = self.memory, self.state_part(state)
        ids = mem.alive_ids()  # every instance is a candidate
        return Candidates(zs, la, ids, True, mem.next_birth, self.coords.epoch)

    def argsup(self, state, table=None, previous=None, cand=None, acting=False) -> np.ndarray:
        return self.argsup_reference(state, table, previous, cand, acting)


def make_naive(n: int, args) -> IBRLLearner:
    ag = make_learner(n, "brute", args)
    fast = ag.q.search
    ag.q.search = NaiveSearch(fast.cfg, fast.memory, fast.coords)
    return ag


def fill(learner: IBRLLearner, n: int, rng: np.random.Generator) -> None:
    x = rng.uniform(-1.0, 1.0, (n, STATE_DIM + 1))
    v = -10.0 * (np.sum(x[:, :STATE_DIM] ** 2, axis=1) + (x[:, -1] + 0.5 * x[:, 0]) ** 2)
    learner.q.add_instances(x, v + rng.normal(0.0, 0.1, n))
    learner.q.index.rebuild()


def run(learner: IBRLLearner, steps: int, warmup: int, rng: np.random.Generator) -> np.ndarray:
    """A smooth random-walk trajectory through the state box; times each agent.step."""
    return run_with_actions(learner, steps, warmup, rng)[0]


def run_with_actions(learner, steps, warmup, rng) -> tuple[np.ndarray, np.ndarray]:
    """run(), also returning the actions taken (replays must take the same ones)."""
    s = rng.uniform(-0.5, 0.5, STATE_DIM)
    times, actions = np.empty(steps), np.empty(warmup + steps)
    learner.begin_episode()
    reward = 0.0
    for i in range(warmup + steps):
        t0 = CLOCK()
        a = learner.step(s, reward)
        dt = CLOCK() - t0
        if i >= warmup:
            times[i - warmup] = dt
        actions[i] = a[0]
        s = np.clip(0.97 * s + 0.05 * rng.normal(size=STATE_DIM) + 0.02 * a[0], -1, 1)
        reward = -float(s @ s)
    return times, actions


def replayed(n: int, args) -> tuple[np.ndarray, np.ndarray, IBRLLearner, int]:
    """The same seeded run ``args.replays`` times (a fresh, identically filled learner each
    time): (times (replays, steps), per-step minimum, the last learner, its rebuilds). On a
    shared machine a single run's slowest steps are mostly the host's noise (other tenants,
    preemption): the slowest 1 % of steps hardly overlap between replays of the identical
    sequence. The per-step minimum keeps what the step itself costs: its p99 is the code's
    tail."""
    times, first = [], None
    for _ in range(args.replays):
        ag = make_learner(n, "kdtree", args)
        fill(ag, n, np.random.default_rng(n))
        r0 = ag.q.index.rebuilds
        t, acts = run_with_actions(ag, args.steps, args.warmup, np.random.default_rng(1))
        if first is None:
            first = acts
        elif not np.array_equal(acts, first):
            raise RuntimeError("replays took different actions: the run is not deterministic")
        times.append(t)
    times = np.array(times)
    return times, times.min(axis=0), ag, ag.q.index.rebuilds - r0


def memory_per_instance(learner: IBRLLearner) -> float:
    """Bytes per instance: memory arrays + the index (both kd-trees, their snapshot, the
    slot maps and a rebuild in progress, if any)."""
    mem = learner.q.memory
    b = mem.nbytes_per_instance() * mem.capacity + getattr(learner.q.index, "nbytes", 0)
    return b / mem.count


def headless_training(trials: int) -> str:
    """Steps/s of training.train on the default task (oval, 25 m/s, seed 0, 10 s trials):
    bench/bench_stack.py's headless figure (one warm-up trial, then ``trials`` counted)."""
    import argparse

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_stack import bench_headless

    task = argparse.Namespace(track="oval", speed=25.0, trial_time=10.0, seed=0, trials=trials)
    h = bench_headless(task)
    return (
        f"headless training, {trials} trials, {h['steps']} steps, {h['instances']} instances: "
        f"{h['steps_per_s']:,.0f} steps/s wall, {h['steps_per_cpu_s']:,.0f} steps per "
        f"CPU-second, ControllerCore.step {h['learner_cpu_ms']:.3f} ms CPU per step"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 50000, 100000])
    ap.add_argument("--steps", type=int, default=1500, help="timed steps per size (kd-tree)")
    ap.add_argument("--brute-steps", type=int, default=150, help="timed steps, brute force")
    ap.add_argument(
        "--naive-steps", type=int, default=20, help="timed steps, textbook step (0: skip)"
    )
    ap.add_argument("--warmup", type=int, default=100)
    ap.add_argument(
        "--replays",
        type=int,
        default=3,
        help="runs of the same seeded sequence; step time = the per-step minimum (see replayed)",
    )
    ap.add_argument("--k", type=int, default=24)
    ap.add_argument("--beams", type=int, default=4, help="refined beams (+ the preferred one)")
    ap.add_argument("--rebuild-every", type=int, default=LearnerConfig().rebuild_every)
    ap.add_argument(
        "--cpu-time",
        action="store_true",
        help="time with the thread's CPU clock instead of wall-clock",
    )
    ap.add_argument(
        "--headless-training",
        type=int,
        metavar="TRIALS",
        help="instead: training speed on the default task (as bench/bench_stack.py)",
    )
    args = ap.parse_args()
    if args.replays < 1:
        ap.error("--replays must be >= 1")
    if args.headless_training:
        print(headless_training(args.headless_training))
        return
    global CLOCK
    if args.cpu_time:
        CLOCK = time.thread_time

    print(
        f"IBRL step benchmark: 4-D state + 1-D action, k={args.k}, beams={args.beams} "
        f"(+1, after screening {LearnerConfig().screen_points} actions), "
        f"1 core (numpy {np.__version__}), clock: {'thread CPU' if args.cpu_time else 'wall'}"
    )
    print(
        f"step times: per-step minimum over {args.replays} replays of the same seeded run; "
        "'run p99': each replay's own p99 (host noise included)"
    )
    hdr = (
        f"{'N':>7} | {'median ms':>9} {'p99 ms':>7} {'max ms':>7} | {'run p99':>11} | "
        f"{'brute med':>9} {'brute p99':>9} | {'speed-up':>8} | {'naive med':>9} {'speed-up':>8} | "
        f"{'B/inst':>6} | {'cand':>5} {'rebuilds':>8}"
    )
    print(hdr)
    print("-" * len(hdr))
    notes, headline = [], {}
    for n in args.sizes:
        runs, t, ag, rebuilds = replayed(n, args)
        notes.append(f"{n:>7} | {replay_agreement(runs)}")
        cand = ag.q.search.last_candidates
        bpi = memory_per_instance(ag)
        bf = make_learner(n, "brute", args)
        fill(bf, n, np.random.default_rng(n))
        tb = run(bf, args.brute_steps, min(args.warmup, 20), np.random.default_rng(1))
        nmed = np.nan
        if args.naive_steps:
            nv = make_naive(n, args)
            fill(nv, n, np.random.default_rng(n))
            tn = run(nv, args.naive_steps, 3, np.random.default_rng(1))
            nmed = np.median(tn) * 1e3
        med, p99, mx = (np.median(t) * 1e3, np.percentile(t, 99) * 1e3, t.max() * 1e3)
        raw = np.percentile(runs, 99, axis=1) * 1e3  # each replay's own p99
        bmed, bp99 = np.median(tb) * 1e3, np.percentile(tb, 99) * 1e3
        print(
            f"{n:>7} | {med:>9.3f} {p99:>7.3f} {mx:>7.2f} | {raw.min():>5.3f}-{raw.max():<5.3f} | "
            f"{bmed:>9.3f} {bp99:>9.3f} | {bmed / med:>7.1f}x | {nmed:>9.2f} {nmed / med:>7.0f}x | "
            f"{bpi:>6.0f} | {cand:>5} {rebuilds:>8}",
            flush=True,
        )
        headline[f"step_median_ms@{n}"] = round(float(med), 4)
        headline[f"step_p99_ms@{n}"] = round(float(p99), 4)
    if args.replays > 1:
        print("replays: how far the slowest steps are the step's own cost (see replayed)")
        print("\n".join(notes))
    print(json.dumps(headline))


def replay_agreement(runs: np.ndarray) -> str:
    """How much the replays' slow steps agree: the slowest 1 % of each replay shared with
    the first replay's, the per-step correlation with it, and the p99 of the per-step
    median (between the per-step minimum and a single run)."""
    k = max(len(runs[0]) // 100, 1)
    slow = [set(np.argsort(r)[-k:].tolist()) for r in runs]
    shared = [len(slow[0] & s) for s in slow[1:]]
    corr = [np.corrcoef(runs[0], r)[0, 1] for r in runs[1:]]
    p99_med = np.percentile(np.median(runs, axis=0), 99) * 1e3
    return (
        f"slowest 1 % shared with replay 1: {', '.join(f'{v}/{k}' for v in shared)}; "
        f"per-step correlation {', '.join(f'{c:.2f}' for c in corr)}; "
        f"p99 of the per-step median {p99_med:.3f} ms"
    )


if __name__ == "__main__":
    main()
