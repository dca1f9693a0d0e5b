"""Forgetting, the paper's central claim (Section 1; issue 9.3): train on the winding track, then
only on the long straight, then drive the winding track again.

"Global" function approximators trained on a long run of similar states (the straight) lose
what they learned elsewhere (the curves); an instance-based Q keeps its instances. Each run:

  phase A  --phase-a environment steps on `winding`, speeds cycled (--speeds, 60 s trials)
  phase B  --phase-b environment steps on `straight` (10 km), the same speeds (--track-b
           winding: the control run, phase B without the shift of the data)
  greedy evaluation every --eval-every steps on `winding` (and the phase B track), --eval-trials
  fixed-seed trials per speed, the same trials for every learner and the hand-coded controller

Learners: model-free IBRL (config/ibrl_controller.yaml, as figure4.py) and SAC from
stable-baselines3 on the project's Gymnasium env (peers.py's settings: SB3 defaults except
net_arch [64, 64] and fixed observation scaling). `sac` keeps SB3's default replay buffer (1e6
transitions: it still holds all of phase A at the end of phase B); `sac_fifo` has a buffer of
--fifo-buffer transitions, so in phase B it trains on straight data only (the online setting
of the claim).

    .venv/bin/python bench/experiments/forgetting.py                    # defaults below
    .venv/bin/python bench/experiments/forgetting.py --learners ibrl --seeds 3
    .venv/bin/python bench/experiments/forgetting.py --learners ibrl_ps \
        --config config/ibrl_lane.yaml          # the `lane` state, planning (issue 17)
    .venv/bin/python bench/experiments/forgetting.py --smoke            # < 20 s

Outputs (--out-dir, default docs/img): forgetting_simple.png (greedy cost on winding / hand-coded,
against steps, every seed unsmoothed, phase boundary marked), forgetting_simple.md (the drop per
learner and seed), forgetting_simple.json (every evaluation), forgetting_simple_runs/ (one result
file per run as it finishes: the same command resumes, --fresh starts over). Runs are Ray tasks
(runner.py: --workers, --address).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import figure4 as f4  # noqa: E402
import numpy as np  # noqa: E402
import peers  # noqa: E402
import runner  # noqa: E402

LABELS = {
    "ibrl": "model-free IBRL",
    "ibrl_ps": "IBRL + prioritized sweeping (--planner-config)",
    "sac": "SAC (SB3, default 1e6 replay buffer)",
    "sac_fifo": "SAC (SB3, replay buffer = phase A length)",
}


def _cells(track: str, args) -> list[tuple[str, float]]:
    return [(track, float(v)) for v in args.speeds]


@dataclass
class Training:
    """An IBRL run between two training trials: the learner with its simulator (peers.IBRLRun),
    the evaluations so far and where the run is in its two phases, so a checkpoint continues
    it bit for bit."""

    run: object
    curve: list[dict]
    trial: int = 0  # training trials so far, both phases
    phase: int = 0  # index into the phases: 0 = A, 1 = B
    first: int = 0  # the first trial of the current phase
    next_eval: int = 0  # [steps] when the next evaluation is due


def train_ibrl(name: str, seed: int, args, phases, evaluate, checkpoint=None) -> Training:
    """Phase A then phase B, trial by trial, evaluating every args.eval_every steps (and at
    each phase's end); from `checkpoint`'s state when it holds one, saved every
    checkpoint.every trials."""
    state = checkpoint.load() if checkpoint is not None else None
    if state is None:
        build = f4.planning("prioritized_sweeping") if name == "ibrl_ps" else None
        state = Training(peers.IBRLRun(seed, args, build=build), [])
        evaluate(state.run, "A", state.curve)
        state.next_eval = args.eval_every
    else:
        print(f"continuing from {checkpoint.path} after trial {state.trial}", flush=True)
    run = state.run
    while state.phase < len(phases):
        phase, schedule, until = phases[state.phase]
        if run.steps >= until:  # this phase is done: the next one starts here
            state.phase += 1
            state.first, state.next_eval = state.trial, run.steps + args.eval_every
            continue
        run.train_trial(*schedule.trial(state.trial - state.first))
        state.trial += 1
        if run.steps >= state.next_eval or run.steps >= until:
            evaluate(run, phase, state.curve)
            state.next_eval += args.eval_every
        if checkpoint is not None and checkpoint.due(state.trial):
            checkpoint.save(state)
    return state


def run_one(name: str, seed: int, args, checkpoint=None) -> dict:
    """One learner, one seed: phase A on winding, phase B on straight, evaluating as it goes
    (an IBRL run continues from `checkpoint`'s state when it holds one)."""
    from highway_sim.schedule import TrialSchedule

    phase_a = TrialSchedule.of([args.track_a], args.speeds)
    phase_b = TrialSchedule.of([args.track_b], args.speeds)

    def evaluate(run, phase: str, curve: list[dict]) -> None:
        agent = run.agent()
        a, off_a = peers.greedy_cost(args, agent, _cells(args.track_a, args))
        eargs = argparse.Namespace(**{**vars(args), "eval_trials": 1})
        b, off_b = peers.greedy_cost(eargs, agent, _cells(args.track_b, args))
        curve.append(
            dict(
                phase=phase, steps=run.steps, cpu=run.cpu, cost_a=a, off_road_a=off_a,
                cost_b=b, off_road_b=off_b,
            )
        )  # fmt: skip

    wall = time.perf_counter()
    if name in ("ibrl", "ibrl_ps"):
        phases = (("A", phase_a, args.phase_a), ("B", phase_b, args.phase_a + args.phase_b))
        state = train_ibrl(name, seed, args, phases, evaluate, checkpoint)
        run, curve = state.run, state.curve
        extra = dict(instances=int(run.core.learner.q.count), trials=state.trial)
    else:
        curve = []
        buffer = args.fifo_buffer if name == "sac_fifo" else None
        run = peers.SB3Run(
            "sac", seed, peers.scaled_env(args.track_a, args.speeds[0], args.trial_time, phase_a),
            buffer_size=buffer,
        )  # fmt: skip
        evaluate(run, "A", curve)
        for phase, until in (("A", args.phase_a), ("B", args.phase_a + args.phase_b)):
            if phase == "B":
                run.set_env(
                    peers.scaled_env(args.track_b, args.speeds[0], args.trial_time, phase_b)
                )
            while run.steps < until:
                run.train(min(args.eval_every, until - run.steps))
                evaluate(run, phase, curve)
        extra = {}
    return dict(
        name=name, seed=seed, curve=curve, cpu=run.cpu, wall=time.perf_counter() - wall, **extra
    )


def end_of(curve: list[dict], phase: str) -> dict:
    return [c for c in curve if c["phase"] == phase][-1]


def analyse(results: list[dict], hc: dict, args) -> tuple[str, dict]:
    lines = [
        f"Phase A: {args.phase_a} steps on {args.track_a}, phase B: {args.phase_b} steps on "
        f"{args.track_b} ({args.phase_b / args.phase_a:.1f}x as many), speeds "
        f"{'/'.join(f'{v:g}' for v in args.speeds)} m/s cycled, simple dynamics, "
        f"{args.trial_time:g} s trials. Greedy cost on {args.track_a} = sum over the speeds of "
        f"the mean cost of {args.eval_trials} fixed-seed trials (hand-coded: {hc['a']:.4f}); "
        f"on {args.track_b} one trial per speed (hand-coded: {hc['b']:.4f}). "
        f"Drop = cost after B / cost after A on winding (> 1: worse after {args.track_b}).",
        "",
        f"| learner | seed | {args.track_a} after A (x hc) | best in A (x hc) | "
        f"{args.track_a} after B (x hc) | worst in B (x hc) | drop after B / after A | "
        f"{args.track_b} after B (x hc) | CPU [s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    summary = {}
    for n in args.learners:
        runs = sorted((r for r in results if r["name"] == n), key=lambda r: r["seed"])
        drops = []
        for r in runs:
            if r.get("unfinished") and not any(c["phase"] == "B" for c in r["curve"]):
                a = end_of(r["curve"], "A")
                lines.append(
                    f"| {LABELS[n]} | {r['seed']} | stopped in phase A at {a['steps']} steps: "
                    f"{a['cost_a']:.4f} ({a['cost_a'] / hc['a']:.2f}) | | | | | | "
                    f"{r['cpu']:.0f} |"
                )
                continue
            a, b = end_of(r["curve"], "A"), end_of(r["curve"], "B")
            in_a = [c["cost_a"] for c in r["curve"] if c["phase"] == "A" and c["steps"] > 0]
            in_b = [c["cost_a"] for c in r["curve"] if c["phase"] == "B"]
            drop = b["cost_a"] / a["cost_a"]
            drops.append(drop)
            stopped = f" (stopped at {b['steps']} steps)" if r.get("unfinished") else ""
            lines.append(
                f"| {LABELS[n]}{stopped} | {r['seed']} | "
                f"{a['cost_a']:.4f} ({a['cost_a'] / hc['a']:.2f}) | "
                f"{min(in_a) / hc['a']:.2f} | {b['cost_a']:.4f} ({b['cost_a'] / hc['a']:.2f}) | "
                f"{max(in_b) / hc['a']:.2f} | {drop:.2f} | "
                f"{b['cost_b']:.4f} ({b['cost_b'] / hc['b']:.2f}) | {r['cpu']:.0f} |"
            )
        gm = float(np.exp(np.mean(np.log(drops)))) if drops else math.nan
        lines.append(f"| **{LABELS[n]}** | geo. mean | | | | | {gm:.2f} | | |")
        summary[n] = dict(drop=drops, drop_geomean=gm)
    return "\n".join(lines), summary


def plot(results: list[dict], hc: dict, args, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for k, n in enumerate(args.learners):
        runs = sorted((r for r in results if r["name"] == n), key=lambda r: r["seed"])
        for j, r in enumerate(runs):
            x = [c["steps"] for c in r["curve"]]
            kw = dict(color=f"C{k + 1}", lw=1.0, alpha=0.8, marker=".", ms=3)
            label = f"{LABELS[n]}" if j == 0 else None
            ax.plot(x, [c["cost_a"] / hc["a"] for c in r["curve"]], label=label, **kw)
            bx.plot(x, [c["cost_b"] / hc["b"] for c in r["curve"]], label=label, **kw)
    for a, track in ((ax, args.track_a), (bx, args.track_b)):
        a.axvline(args.phase_a, color="k", lw=1, ls=":")
        a.axhline(1.0, color="C0", lw=0.8, label="hand-coded")
        a.set_yscale("log")
        a.grid(True, which="both", alpha=0.3)
        a.set_ylabel(f"greedy cost on {track}\n/ hand-coded")
    ax.set_title(
        f"train on {args.track_a} (left of the dotted line), then on {args.track_b}; "
        f"{'/'.join(f'{v:g}' for v in args.speeds)} m/s, simple dynamics\n"
        "greedy policy on fixed-seed trials, every seed, unsmoothed",
        fontsize=9,
    )
    ax.legend(fontsize=8)
    bx.set_xlabel("environment steps (0.1 s each)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--learners", nargs="+", default=["ibrl", "sac", "sac_fifo"])
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--first-seed", type=int, default=0, help="seeds first .. first + n - 1")
    p.add_argument("--sac-seeds", type=int, default=None, help="seeds of `sac` (--seeds)")
    p.add_argument("--fifo-seeds", type=int, default=None, help="seeds of `sac_fifo` (--sac-seeds)")
    p.add_argument("--speeds", nargs="+", type=float, default=[15.0, 25.0])
    p.add_argument("--phase-a", type=int, default=24000, help="steps on the winding track")
    p.add_argument("--phase-b", type=int, default=72000, help="steps on --track-b")
    p.add_argument(
        "--track-b", default="straight",
        help="phase B's track; `winding` is the control run: the same number of steps without "
        "the shift of the data, so what changes is the learner's own drift, not forgetting",
    )  # fmt: skip
    p.add_argument("--eval-every", type=int, default=6000)
    p.add_argument("--eval-trials", type=int, default=2)
    p.add_argument("--fifo-buffer", type=int, default=None, help="default: --phase-a")
    p.add_argument("--trial-time", type=float, default=60.0)
    runner.add_arguments(p)
    runner.add_checkpoint_argument(p, "an IBRL run")
    p.add_argument("--out-dir", default=str(f4.ROOT / "docs" / "img"))
    p.add_argument("--config", default=str(f4.ROOT / "config" / "ibrl_controller.yaml"))
    p.add_argument("-p", "--param", action="append", default=[], help="IBRL override NAME=VALUE")
    p.add_argument("--planner-config", default=str(f4.ROOT / "config" / "planner.yaml"),
                   help="the planner of `ibrl_ps`")  # fmt: skip
    p.add_argument("-P", "--planner-param", action="append", default=[],
                   help="planner override NAME=VALUE")  # fmt: skip
    p.add_argument("--smoke", action="store_true", help="tiny version (< 20 s), for CI")
    p.add_argument(
        "--replot", metavar="JSON",
        help="only rewrite the table and plot from a (possibly incomplete) forgetting_simple.json",
    )  # fmt: skip
    args = p.parse_args(argv)
    if args.smoke:
        args.seeds, args.phase_a, args.phase_b, args.eval_every = 1, 200, 200, 200
        args.eval_trials, args.trial_time, args.speeds = 1, 10.0, [25.0]
        args.learners, args.sac_seeds = ["ibrl", "sac"], 1
    args.track_a, args.dynamics = "winding", "simple"
    if args.sac_seeds is None:
        args.sac_seeds = args.seeds
    if args.fifo_seeds is None:
        args.fifo_seeds = args.sac_seeds
    if args.fifo_buffer is None:
        args.fifo_buffer = args.phase_a
    return args


def main(argv=None) -> int:
    args = f4.resolve_configs(parse_args(argv))  # parameter files read once, here
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if args.replot:
        data = json.loads(Path(args.replot).read_text())
        saved = argparse.Namespace(**{**data["args"], "out_dir": str(out)})
        return write_outputs(data["runs"], data["handcoded"], saved, out, math.nan,
                             complete=bool(data.get("complete")))  # fmt: skip
    opts = runner.options(args)
    args.command = " ".join(sys.argv[1:] if argv is None else argv)
    hc_agent = f4._handcoded()
    hc = dict(
        a=peers.greedy_cost(args, hc_agent, _cells(args.track_a, args))[0],
        b=peers.greedy_cost(
            argparse.Namespace(**{**vars(args), "eval_trials": 1}), hc_agent,
            _cells(args.track_b, args),
        )[0],
    )  # fmt: skip
    t0 = time.perf_counter()
    seeds = dict(ibrl=args.seeds, ibrl_ps=args.seeds, sac=args.sac_seeds,
                 sac_fifo=args.fifo_seeds)  # fmt: skip
    first = args.first_seed
    every = dict.fromkeys(seeds, 0) | dict(
        ibrl=args.checkpoint_every, ibrl_ps=args.checkpoint_every
    )  # SB3: none yet
    selectors = frozenset({"learners", "seeds", "first_seed", "sac_seeds", "fifo_seeds"})
    runs = [runner.Run(f"{n}-seed{s}", run_one, (n, s, args), every[n], selectors)
            for n in args.learners for s in range(first, first + seeds[n])]  # fmt: skip
    print(f"forgetting: {args.phase_a} + {args.phase_b} steps per run; hand-coded cost "
          f"{args.track_a} {hc['a']:.4f}, {args.track_b} {hc['b']:.4f}", flush=True)  # fmt: skip
    with runner.session(opts):
        sweep = runner.run_sweep("forgetting", runs, out / "forgetting_simple_runs", opts)
    return write_outputs(sweep.values, hc, args, out, time.perf_counter() - t0, complete=True,
                         where=runner.where(opts), sweep=sweep)  # fmt: skip


def write_outputs(results, hc, args, out: Path, wall: float, complete: bool, where: str = "",
                  sweep: runner.SweepResult | None = None) -> int:  # fmt: skip
    """Table, plot and raw data of the finished runs (complete=False: an older, stopped
    experiment's JSON, replotted)."""
    args.learners = [n for n in args.learners if any(r["name"] == n for r in results)]
    table, summary = analyse(results, hc, args)
    where = where or f"{getattr(args, 'workers', '?')} workers"
    header = f4.run_header("forgetting.py", args.command, wall, where, sweep=sweep)
    if not complete:
        done = ", ".join(f"{r['name']} seed {r['seed']}" for r in results)
        header += f"**Incomplete**: only the runs that finished before it was stopped ({done}).\n\n"
    f4.write_report(out / "forgetting_simple", header, table,
                    dict(args=vars(args), handcoded=hc, summary=summary, runs=results,
                         complete=complete))  # fmt: skip
    plot(results, hc, args, out / "forgetting_simple.png")
    print(table)
    print(f"wrote {out / 'forgetting_simple.png'}, .md, .json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
