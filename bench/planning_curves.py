"""Learning curves on the lane-following task: model-free IBRL against each planning strategy
(Forbes & Andre, Section 3, Figure 4), same seeds, reward per trial against trials.

Each (strategy, seed) run trains a fresh controller (config/ibrl_controller.yaml, seed replaced)
with training.train; planning strategies run through PlanningController with a fixed update
budget per control step (deterministic). Runs are Ray tasks (bench/experiments/runner.py:
--workers local CPUs, --address a cluster); each run's result is saved in <json>_runs/ as it
finishes (the same command resumes, --fresh starts over). Writes a JSON of every trial (with the
git commit and controller config), a PNG plot and a markdown table (printed, and into --table).

    .venv/bin/python bench/planning_curves.py --trials 25             # ~25-40 min on 2 shared cores
    .venv/bin/python bench/planning_curves.py --trials 10 --seeds 0   # smoke run
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src" / "ibrl_controller"))
sys.path.insert(0, str(ROOT / "src" / "highway_sim"))
sys.path.insert(0, str(ROOT / "bench" / "experiments"))

import numpy as np  # noqa: E402
import runner  # noqa: E402

STRATEGIES = ("model_free", "dyna", "forward", "backward", "prioritized_sweeping")


def run_one(strategy: str, seed: int, a: dict) -> dict:
    from highway_sim.schedule import TrialSchedule
    from highway_sim.simulator import SimConfig, Simulator
    from ibrl_controller.controller import ControllerCore, controller_config_from_params
    from ibrl_controller.planning import PlannerConfig, PlanningController
    from ibrl_controller.training import train

    sim = Simulator(
        SimConfig(track=a["track"], speed=a["speed"], max_trial_time=a["trial_time"]), seed=seed
    )
    core = ControllerCore(controller_config_from_params({**a["controller_params"], "seed": seed}))
    ctl, planner = core, None
    if strategy != "model_free":
        cfg = PlannerConfig(strategy=strategy, budget_mode="updates",
                            budget_updates=a["updates"], seed=seed)  # fmt: skip
        ctl = PlanningController.build(core, cfg)  # DBN over the controller's features
        planner = ctl.planner
    t0 = time.perf_counter()
    recs = train(sim, ctl, TrialSchedule.single(a["track"], a["speed"]), a["trials"])
    out = {
        "strategy": strategy,
        "seed": seed,
        "reward": [r.summary.total_reward for r in recs],
        "steps": [r.summary.steps for r in recs],
        "off_road": [r.summary.termination_reason == "off_road" for r in recs],
        "instances": [r.instances for r in recs],
        "wall": time.perf_counter() - t0,
    }
    if planner is not None:
        s = planner.stats
        out.update(updates=s.updates, skipped=s.skipped, model_error=s.model_error)
    return out


def summarise(results: list[dict], strategies, trials: int) -> str:
    """Markdown table: mean (over seeds) reward per trial in windows of trials."""
    edges = [0, 5, 10, 20, 30, 40, 60, 80, 120, 200]
    wins = [(lo, hi) for lo, hi in itertools.pairwise(edges) if lo < trials]
    wins[-1] = (wins[-1][0], min(wins[-1][1], trials))
    head = "| strategy | " + " | ".join(f"trials {lo + 1}-{hi}" for lo, hi in wins)
    head += " | all trials | off-road trials | first trial w/o crash (mean) | wall s (mean) |"
    rows = [head, "|" + "---|" * (len(wins) + 5)]
    for st in strategies:
        runs = [r for r in results if r["strategy"] == st]
        if not runs:
            continue
        R = np.array([r["reward"] for r in runs])
        cells = [f"{R[:, lo:hi].mean():.2f} ± {R[:, lo:hi].mean(axis=1).std():.2f}"
                 for lo, hi in wins]  # fmt: skip
        crashes = np.mean([sum(r["off_road"]) for r in runs])
        first = np.mean(
            [next((i + 1 for i, c in enumerate(r["off_road"]) if not c), np.nan) for r in runs]
        )
        allm = f"{R.mean():.2f} ± {R.mean(axis=1).std():.2f}"
        wall = np.mean([r["wall"] for r in runs])
        rows.append(f"| {st} (n={len(runs)}) | " + " | ".join(cells)
                    + f" | {allm} | {crashes:.1f} | {first:.1f} | {wall:.0f} |")  # fmt: skip
    return "\n".join(rows)


def plot(results: list[dict], strategies, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for st in strategies:
        runs = [r for r in results if r["strategy"] == st]
        if not runs:
            continue
        R = np.array([r["reward"] for r in runs])
        k = min(5, R.shape[1])  # moving average over trials
        sm = np.array([np.convolve(x, np.ones(k) / k, mode="valid") for x in R])
        t = np.arange(k, R.shape[1] + 1)
        m = sm.mean(axis=0)
        ax.plot(t, m, label=f"{st} (n={len(runs)})")
        ax.fill_between(t, sm.min(axis=0), sm.max(axis=0), alpha=0.15)
    ax.set_xlabel("trial")
    ax.set_ylabel("reward per trial (5-trial moving average)\nline: mean, band: min-max over seeds")
    ax.set_yscale("symlog", linthresh=0.1)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def provenance(controller_config: Path) -> dict:
    """What the curves were run with: git commit (+ dirty files), the controller config."""
    import dataclasses
    import subprocess

    from ibrl_controller.controller import load_controller_config

    where = os.environ.get("IBRL_GIT_ROOT", ROOT)  # a snapshot run names its checkout

    def git(*cmd):
        try:
            return subprocess.run(["git", *cmd], capture_output=True, text=True, cwd=where,
                                  timeout=10).stdout.strip()  # fmt: skip
        except (OSError, subprocess.SubprocessError):
            return ""

    cfg = load_controller_config(controller_config, {"seed": 0})
    return {"git_commit": git("rev-parse", "HEAD"), "git_dirty": git("status", "--short"),
            "controller_config_file": str(controller_config),
            "controller_config": dataclasses.asdict(cfg)}  # fmt: skip


def write_outputs(results, a, title, done: bool) -> str:
    """Plot + table (also for partial results, so a cut-short run still leaves both)."""
    plot(results, a.strategies, a.plot, title)
    table = summarise(results, a.strategies, a.trials)
    n = len(a.seeds) * len(a.strategies)
    status = "" if done else f"**partial: {len(results)} of {n} runs finished**\n\n"
    a.table.parent.mkdir(parents=True, exist_ok=True)
    a.table.write_text(f"{title}\n\n{status}{table}\n")
    return table


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=25)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--strategies", nargs="+", default=list(STRATEGIES), choices=STRATEGIES)
    ap.add_argument("--updates", type=int, default=5, help="planning updates per control step")
    ap.add_argument("--track", default="oval")
    ap.add_argument("--speed", type=float, default=25.0)
    ap.add_argument("--trial-time", type=float, default=60.0)
    runner.add_arguments(ap)
    ap.add_argument("--controller-config", type=Path, default=ROOT / "config/ibrl_controller.yaml")
    ap.add_argument("--from-json", action="store_true", help="only re-plot / re-tabulate --json")
    ap.add_argument("--json", type=Path, default=ROOT / "bench/results/planning_curves.json")
    ap.add_argument("--plot", type=Path, default=ROOT / "docs/img/planning_curves.png")
    ap.add_argument("--table", type=Path, default=ROOT / "bench/results/planning_curves.md")
    a = ap.parse_args(argv)
    conf = {"trials": a.trials, "updates": a.updates, "track": a.track, "speed": a.speed,
            "trial_time": a.trial_time, "controller_config": str(a.controller_config)}  # fmt: skip
    # longest runs first, so the last ones to finish are short
    order = sorted(a.strategies, key=lambda s: s == "model_free")
    t0 = time.perf_counter()
    title = (f"{a.track} at {a.speed:g} m/s, {a.trial_time:g} s trials, "
             f"{a.updates} planning updates/step, seeds {a.seeds}")  # fmt: skip
    if a.from_json:
        saved = json.loads(a.json.read_text())
        results, conf, a.seeds = saved["runs"], saved["config"], saved["seeds"]
        a.trials, a.updates, a.speed = conf["trials"], conf["updates"], conf["speed"]
        a.track, a.trial_time = conf["track"], conf["trial_time"]
        title = (f"{a.track} at {a.speed:g} m/s, {a.trial_time:g} s trials, "
                 f"{a.updates} planning updates/step, seeds {a.seeds}")  # fmt: skip
    else:
        from ibrl_controller.controller import load_controller_config, load_controller_params

        opts = runner.options(a)
        load_controller_config(a.controller_config)  # a bad file fails here, before any run
        # the file read once, at submission: an edit during the sweep cannot reach a run
        params = {**conf, "controller_params": load_controller_params(a.controller_config)}
        prov = provenance(a.controller_config)
        runs = [runner.Run(f"{st}-seed{seed}", run_one, (st, seed, params))
                for seed in a.seeds for st in order]  # fmt: skip
        a.json.parent.mkdir(parents=True, exist_ok=True)
        with runner.session(opts):
            folder = a.json.with_name(f"{a.json.stem}_runs")
            results = runner.run_sweep("planning_curves", runs, folder, opts).values
        a.json.write_text(
            json.dumps({"config": conf, "seeds": a.seeds, "provenance": prov, "runs": results})
        )
    table = write_outputs(results, a, title, done=True)
    print(table)
    print(f"total {time.perf_counter() - t0:.0f} s; plot {a.plot}; data {a.json}; table {a.table}")
    return 0


if __name__ == "__main__":
    raise SystemExit(runner.guarded(main))
