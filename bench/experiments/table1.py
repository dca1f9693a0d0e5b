"""Table 1 of Forbes & Andre (Section 3): lane following with the complex dynamics, the
hand-coded controller against IBRL with prioritized sweeping (and model-free IBRL), reward per
trial and completion rate per track and speed, including 45 m/s on the curved highway where
the paper's hand-coded controller left the road.

One learner per cell (track x speed), trained from scratch on that cell alone: the state has no
speed, so one learner across speeds would average incompatible corrections, and on the complex
car the steering correction a state needs grows with V^2 (understeer, actuator lag). The hand-coded
controller (its complex-car gains) drives the very same training trials (same simulator seed).
After training the greedy policy and the hand-coded controller drive the same fixed-seed
evaluation trials. Shared machinery (learner factories, trial loop, evaluation) comes from
figure4.py; the runs are Ray tasks (runner.py: --workers, --address, --fresh).

Controller settings: config/ibrl_controller.yaml plus COMPLEX_PARAMS (below; `-p` overrides
come after them and win): the look-ahead feature at the complex car's look-ahead distance
(14.4 m, the k_e / k_y of its hand-coded gains) and a +-0.02 rad correction (at 45 m/s 0.05 rad
is more than 1 g of lateral acceleration).

Outputs (in --out-dir, default docs/img):
  table1_complex.md    the table, per cell and learner
  table1_complex.png   cost per training trial per cell: mean over seeds, 95 % t-band, unsmoothed
  table1_complex.json  every trial of every run
  table1_complex_runs/ one result file per run as it finishes (the same command resumes)

    .venv/bin/python bench/experiments/table1.py                  # 3 seeds x 40 trials x 4 cells
    .venv/bin/python bench/experiments/table1.py --smoke          # < 1 min
    .venv/bin/python bench/experiments/table1.py --cells winding_highway@45 --trials 80
"""

from __future__ import annotations

import argparse
import copy
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import figure4 as f4  # (sets up sys.path for the packages too)
import numpy as np
import runner

CELLS = ("oval@15", "oval@25", "winding_highway@35", "winding_highway@45")
COMPLEX_PARAMS = ("features=[lookahead_offset_long_sqrt]", "steering_range=0.02")
G = 9.81
SELECTORS = frozenset({"seeds", "learners", "cells"})  # options that only choose the runs


def parse_cell(text: str) -> tuple[str, float]:
    track, sep, speed = text.partition("@")
    try:
        if not sep:
            raise ValueError
        return track, float(speed)
    except ValueError:
        raise SystemExit(f"--cells expects TRACK@SPEED (e.g. oval@25), got {text!r}") from None


def key(track: str, speed: float) -> str:
    return f"{track}@{speed:g}"


def peak_lateral_g(track: str, speed: float) -> float:
    """V^2 max|kappa| / g: the lateral acceleration the tightest curve needs at this speed."""
    from highway_sim.track_library import resolve_track

    tr = resolve_track(track)
    s = np.linspace(0.0, tr.length, 20_000, endpoint=False)
    kappa = max(abs(tr.curvature_at(float(v))) for v in s)
    return speed**2 * kappa / G


def _cell_args(args, track: str, speed: float):
    cargs = copy.copy(args)
    cargs.tracks, cargs.speeds = [track], [speed]
    return cargs


def run_cell(name: str, track: str, speed: float, seed: int, args, checkpoint=None) -> dict:
    """Train learner `name` on one cell with `seed` (or drive the hand-coded controller on the
    same trials; either continuing from `checkpoint`'s state when it has one), then the greedy
    evaluation trials."""
    cargs, cell = _cell_args(args, track, speed), [(track, speed)]
    out = dict(name=name, cell=key(track, speed), seed=seed)
    if name == "handcoded":
        run = f4.train(cargs, seed, lambda: f4.Learner(f4._handcoded(), None), checkpoint)
        out["trials"] = run.rows
        out["final"] = f4.evaluate_trials(cargs, run.learner.agent, cell)[key(track, speed)]
        return dict(out, wall=run.wall)
    run = f4.train(cargs, seed, lambda: f4.LEARNERS[name](seed, cargs), checkpoint)
    learner, out["trials"], wall = run.learner, run.rows, run.wall
    learner.core.cfg.mode = "evaluate"  # greedy policy, no learning, no memory change
    out["final"] = f4.evaluate_trials(cargs, learner.core, cell)[key(track, speed)]
    return dict(out, wall=wall, instances=learner.count(), planner=learner.stats())


# ---- analysis ------------------------------------------------------------------------------
def _done(trials: list[dict]) -> np.ndarray:
    return np.array([not t["off_road"] for t in trials])


def _first_completed(runs: list[dict]) -> str:
    firsts = []
    for r in runs:
        hit = np.flatnonzero(_done(r["trials"]))
        firsts.append(int(hit[0]) + 1 if len(hit) else None)
    ok = [f for f in firsts if f is not None]
    if not ok:
        return "none"
    return ", ".join("-" if f is None else str(f) for f in firsts)


def analyse(results: list[dict], args) -> tuple[str, dict]:
    names = ["handcoded", *args.learners]
    last = min(10, args.trials)
    lines = [
        f"{args.seeds} seeds x {args.trials} training trials of {args.trial_time:g} s per cell, "
        f"complex dynamics, one learner per cell from scratch; greedy = the policy after "
        f"training on {args.eval_trials} fixed-seed trials (the same for every controller and "
        "seed). Rewards: mean per trial (a trial that leaves the road ends with -10); completed: "
        "share of trials that did not leave the road; training: the last "
        f"{last} training trials of every seed (exploration on, the hand-coded controller on the "
        "same trials); first completed: the first training trial that stayed on the road, per "
        "seed.",
        "",
        "| track | speed [m/s] | peak V²κ/g | controller | greedy reward/trial | greedy completed "
        f"| training reward/trial (last {last}) | training completed (last {last}) "
        "| training completed (all) | first completed trial |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    summary = {}
    for text in args.cells:
        track, speed = parse_cell(text)
        k = key(track, speed)
        g = peak_lateral_g(track, speed)
        summary[k] = {"peak_lateral_g": g}
        for name in names:
            runs = sorted(
                (r for r in results if r["name"] == name and r["cell"] == k),
                key=lambda r: r["seed"],
            )
            if not runs:
                continue
            final = [t for r in runs for t in r["final"]]
            if name == "handcoded":  # the same evaluation trials for every seed: count once
                final = runs[0]["final"]
            fr = float(np.mean([t["reward"] for t in final]))
            fc = float(np.mean([not t["off_road"] for t in final]))
            tail = [t for r in runs for t in r["trials"][-last:]]
            tr = float(np.mean([t["reward"] for t in tail]))
            tc = float(np.mean(_done(tail)))
            allc = float(np.mean([np.mean(_done(r["trials"])) for r in runs]))
            first = "n/a" if name == "handcoded" else _first_completed(runs)
            lines.append(
                f"| {track} | {speed:g} | {g:.2f} | {f4.LABELS.get(name, name)} | {fr:.3f} | "
                f"{fc:.0%} | {tr:.3f} | {tc:.0%} | {allc:.0%} | {first} |"
            )
            summary[k][name] = dict(
                greedy_reward=fr,
                greedy_completed=fc,
                training_reward_last=tr,
                training_completed_last=tc,
                training_completed_all=allc,
                first_completed=first,
                greedy_per_seed=[float(np.mean([t["reward"] for t in r["final"]])) for r in runs],
            )
    notes = []
    for name in args.learners:
        runs = [r for r in results if r["name"] == name]
        cpu = [t["cpu"] for r in runs for t in r["trials"] if not t["off_road"]]
        med = f"{np.median(cpu):.2f} s" if cpu else "n/a (none completed)"
        notes.append(
            f"{f4.LABELS.get(name, name)}: CPU per completed training trial (median) {med}; "
            f"instances at the end {[r['instances'] for r in runs]}"
            + (
                f"; planner updates {[r['planner']['updates'] for r in runs]}"
                if runs and runs[0].get("planner")
                else ""
            )
            + "."
        )
    lines += ["", *notes, ""]
    return "\n".join(lines), summary


def plot(results: list[dict], args, path: Path) -> None:
    """Per cell: cost per training trial (log), mean over seeds with a 95 % t-band (lower edge
    floored at 1e-3 for the log axis), every learner and the hand-coded controller on the same
    trials. No smoothing."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = [parse_cell(c) for c in args.cells]
    cols = min(2, len(cells))
    rows = math.ceil(len(cells) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6.5 * cols, 3.6 * rows), squeeze=False)
    trials = np.arange(1, args.trials + 1)
    for ax, (track, speed) in zip(axes.flat, cells):
        for name in ["handcoded", *args.learners]:
            runs = sorted(
                (r for r in results if r["name"] == name and r["cell"] == key(track, speed)),
                key=lambda r: r["seed"],
            )
            if not runs:
                continue
            cost = np.array([[-t["reward"] for t in r["trials"]] for r in runs])
            mean, lo, hi = f4._band(cost)
            (line,) = ax.plot(trials, mean, lw=1.2, label=f"{f4.LABELS.get(name, name)}")
            ax.fill_between(trials, np.maximum(lo, 1e-3), hi, color=line.get_color(), alpha=0.2)
        ax.axhline(10.0, color="grey", ls=":", lw=0.8)
        ax.set_yscale("log")
        ax.set_title(f"{track} at {speed:g} m/s (peak {peak_lateral_g(track, speed):.2f} g)",
                     fontsize=10)  # fmt: skip
        ax.set_xlabel("trial")
        ax.set_ylabel("cost per trial = -reward")
        ax.grid(True, which="both", alpha=0.3)
    for ax in list(axes.flat)[len(cells) :]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=8)
    fig.suptitle(
        f"Lane following, complex dynamics, one learner per cell, {args.trial_time:g} s trials; "
        f"training trials, mean over {args.seeds} seeds, 95% band, unsmoothed "
        "(dotted: the -10 off-road penalty)",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---- main ----------------------------------------------------------------------------------
def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--seeds", type=int, default=3, help="number of seeds (0..n-1)")
    p.add_argument("--trials", type=int, default=40, help="training trials per seed and cell")
    p.add_argument("--trial-time", type=float, default=60.0, help="[s] per trial")
    p.add_argument("--cells", nargs="+", default=list(CELLS), metavar="TRACK@SPEED")
    p.add_argument("--eval-trials", type=int, default=4, help="greedy trials per cell at the end")
    p.add_argument(
        "--learners",
        nargs="+",
        default=["prioritized_sweeping", "model_free"],
        choices=sorted(f4.LEARNERS),
    )
    p.add_argument("--config", default=str(f4.ROOT / "config" / "ibrl_controller.yaml"))
    p.add_argument("-p", "--param", action="append", default=[], metavar="NAME=VALUE",
                   help="controller override, after COMPLEX_PARAMS")  # fmt: skip
    p.add_argument("--planner-config", default=str(f4.ROOT / "config" / "planner.yaml"))
    p.add_argument("-P", "--planner-param", action="append", default=[], metavar="NAME=VALUE",
                   help="planner override (PlannerConfig field)")  # fmt: skip
    runner.add_arguments(p)
    runner.add_checkpoint_argument(p)
    p.add_argument("--out-dir", default=str(f4.ROOT / "docs" / "img"))
    p.add_argument("--stem", default="table1_complex", help="output file name (no suffix)")
    p.add_argument("--smoke", action="store_true", help="tiny run (< 1 min): pipeline check")
    args = p.parse_args(argv)
    if args.smoke:
        args.seeds, args.trials, args.trial_time, args.eval_trials = 2, 3, 8.0, 1
        args.cells = ["oval@25", "winding_highway@45"]
    if args.seeds < 1 or args.trials < 1 or args.workers < 1 or args.eval_trials < 1:
        p.error("--seeds, --trials, --workers and --eval-trials must be >= 1")
    for c in args.cells:
        parse_cell(c)
    args.param = [*COMPLEX_PARAMS, *args.param]
    args.dynamics = "complex"
    return args


def main(argv=None) -> int:
    args = f4.resolve_configs(parse_args(argv))  # parameter files read once, here
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    opts = runner.options(args)
    t0 = time.perf_counter()
    cells = [parse_cell(c) for c in args.cells]
    # planning runs first (the longest), then model-free, then the cheap hand-coded runs
    order = [*sorted(args.learners, key=lambda n: n == "model_free"), "handcoded"]
    runs = [runner.Run(f"{n}-{key(t, v)}-seed{s}", run_cell, (n, t, v, s, args),
                       args.checkpoint_every, SELECTORS)
            for n in order for (t, v) in cells for s in range(args.seeds)]  # fmt: skip
    with runner.session(opts):
        sweep = runner.run_sweep("table1", runs, out / f"{args.stem}_runs", opts)
    results = sweep.values
    table, summary = analyse(results, args)
    command = " ".join(sys.argv[1:] if argv is None else argv)
    overrides = f"Controller overrides: {' '.join(f'-p {p}' for p in args.param)}.  \n"
    header = f4.run_header("table1.py", command, time.perf_counter() - t0, runner.where(opts),
                           overrides, sweep)  # fmt: skip
    f4.write_report(out / args.stem, header, table,
                    dict(args=vars(args), summary=summary, runs=results))  # fmt: skip
    plot(results, args, out / f"{args.stem}.png")
    print(table)
    print(f"wrote {out / args.stem}.png, .md, .json")
    return 0


if __name__ == "__main__":
    raise SystemExit(runner.guarded(main))
