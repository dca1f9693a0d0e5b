"""Vehicle tracking (docs/traffic.md, issue 10): IBRL learning the acceleration (throttle and
brake; the hand-coded lane keeper steers) behind a lead vehicle in traffic, against the tuned
PD baseline and against the IDM used as a controller. Reward per trial against trials.

Each seed trains a fresh controller from scratch, the trials cycling the scenarios (steady,
sinusoidal, braking; config/scenarios/*.yaml), with the controller settings of
config/ibrl_controller.yaml + config/ibrl_tracking.yaml (+ `-p name=value` overrides). PD and
IDM drive the very same trials (same simulator seeds, so the same start offsets). After
training the greedy policy is evaluated on every scenario (fixed seeds, every controller on the
same trials).

Outputs (in --out-dir, default docs/img):
  tracking_learning.png   cost per trial (-reward, log axis) against trials, one panel per
                          scenario: mean over seeds and a 95 % t-band per learner, PD and IDM;
                          no smoothing
  tracking_learning.md    table: greedy reward per scenario, failures (collision / lost lead),
                          RMS gap error, for every controller
  tracking_learning.json  every trial of every run (the raw data behind both)
  tracking_learning_runs/ one result file per run as it finishes (the same command resumes;
                          --fresh starts over); runs are Ray tasks (runner.py, --address)

    nice -n 15 .venv/bin/python bench/experiments/tracking.py   # 3 seeds x 90 trials, ~40 min
    .venv/bin/python bench/experiments/tracking.py --smoke                # < 1 min
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import figure4 as f4  # noqa: E402  (puts src/ on sys.path; parse_overrides)
import numpy as np  # noqa: E402
import runner  # noqa: E402

ROOT = f4.ROOT

SCENARIOS = ("steady", "sinusoidal", "braking")
EVAL_SEED = 1000
LABELS = {
    "model_free": "IBRL model-free",
    "prioritized_sweeping": "IBRL + prioritized sweeping",
    "pd": "PD (hill-climbed gains)",
    "idm": "IDM as controller",
}
# The planner's DBN for the tracking state: e' and dv' are linear in (e, dv, a) for the simple
# car (de/dt = dv - T a, d(dv)/dt = a_lead - a); the reward is quadratic in them and in a.
# The learned action is named 'steering' by the planner's default (one action dimension): here
# it is the acceleration.
PLANNER_STRUCTURE = [
    "gap_error' <- gap_error, relative_speed, steering",
    "relative_speed' <- relative_speed, lead_acceleration, steering",
    "lead_acceleration' <- lead_acceleration",
    "reward <- sq(gap_error'), sq(relative_speed'), sq(steering)",
]


def resolve_configs(args) -> None:
    """config/ibrl_controller.yaml, then config/ibrl_tracking.yaml, then -p overrides, and
    config/planner.yaml: read once here, in the parent process, into plain dicts that the
    workers build their configurations from (figure4.resolve_configs' reason)."""
    import yaml

    from ibrl_controller.controller import NODE_NAME, load_controller_params
    from ibrl_controller.planning import PlannerConfig

    tracking = yaml.safe_load((ROOT / "config" / "ibrl_tracking.yaml").read_text())
    overrides = {**tracking[NODE_NAME]["ros__parameters"], **f4.parse_overrides(args.param)}
    args.controller_params = load_controller_params(
        ROOT / "config" / "ibrl_controller.yaml", overrides
    )
    args.planner_params = PlannerConfig.yaml_params(ROOT / "config" / "planner.yaml")


def make_agent(kind: str, args, seed: int):
    """(agent that trains, ControllerCore evaluated greedily) for a learner kind."""
    from ibrl_controller.controller import ControllerCore, controller_config_from_params

    params = {**args.controller_params, "seed": seed, "mode": "learn"}
    core = ControllerCore(controller_config_from_params(params))
    if kind == "model_free":
        return core, core
    from ibrl_controller.planning import Planner, PlannerConfig, PlanningController

    overrides = {"strategy": kind, "seed": seed, "structure": PLANNER_STRUCTURE, "terminal": "",
                 "budget_updates": args.planner_updates}  # fmt: skip
    cfg = PlannerConfig.from_dict({**args.planner_params, **overrides})
    lo, hi = core.features.nominal_ranges()
    planner = Planner.build(core.learner, cfg, state_names=core.features.names,
                            state_scale=(hi - lo) / 2)  # fmt: skip
    return PlanningController(core, planner), core


def make_sims(args, seed: int) -> dict:
    from highway_sim.simulator import SimConfig, Simulator

    sims = {}
    for name in args.scenarios:
        sim = Simulator(SimConfig(scenario=name, seed=seed))
        if args.trial_time:
            sim.config = sim.config.replace(max_trial_time=args.trial_time)
        sims[name] = sim
    return sims


def run_trial(sim, agent) -> dict:
    from ibrl_controller.training import run_trial as train_trial

    cpu = time.process_time()  # this worker only: immune to the machine's other jobs
    s = train_trial(sim, agent, sim.config.track, sim.config.speed)
    st = sim.tracking_stats
    return dict(reward=s.total_reward, reason=s.termination_reason, steps=s.steps,
                rms_gap_error=st.rms_gap_error, min_gap=st.min_gap,
                rms_acceleration=st.rms_acceleration, cpu=time.process_time() - cpu)  # fmt: skip


def baseline(kind: str, sim):
    from highway_sim.traffic.baseline import IDMController, TrackingPDController, load_pd_gains

    if kind == "pd":
        return TrackingPDController(load_pd_gains(ROOT / "config" / "tracking_pd.yaml"), sim)
    return IDMController(sim=sim)


@dataclass
class Training:
    """A run between two training trials: the simulators (one per scenario), the agents and
    the learner's core, so a checkpoint continues it bit for bit; `cpu` adds up the CPU time
    over every continuation."""

    sims: dict
    agents: dict
    core: object
    rows: list[dict] = field(default_factory=list)
    cpu: float = 0.0


def start(kind: str, seed: int, args) -> Training:
    sims = make_sims(args, seed)
    if kind in ("pd", "idm"):
        return Training(sims, {name: baseline(kind, sim) for name, sim in sims.items()}, None)
    agent, core = make_agent(kind, args, seed)
    return Training(sims, dict.fromkeys(sims, agent), core)


def run_job(kind: str, seed: int, args, checkpoint=None) -> dict:
    """One (controller, seed): training trials (continuing from `checkpoint`'s state when it
    holds one, saving it every checkpoint.every trials), then the greedy evaluation."""
    t0 = time.process_time()
    run = checkpoint.load() if checkpoint is not None else None
    if run is None:
        run = start(kind, seed, args)
    else:
        print(f"continuing from {checkpoint.path} after trial {len(run.rows)}", flush=True)
    sims, agents, core, rows = run.sims, run.agents, run.core, run.rows
    while len(rows) < args.trials:
        i = len(rows)
        name = args.scenarios[i % len(args.scenarios)]
        rows.append(dict(trial=i + 1, scenario=name, **run_trial(sims[name], agents[name])))
        if checkpoint is not None and checkpoint.due(i + 1) and i + 1 < args.trials:
            run.cpu += time.process_time() - t0
            t0 = time.process_time()
            checkpoint.save(run)
    if kind not in ("pd", "idm"):
        core.cfg.mode = "evaluate"  # greedy policy, no learning
        agents = dict.fromkeys(sims, core)
    evals = {}
    for name in args.scenarios:
        sim = make_sims(args, EVAL_SEED)[name]
        agent = baseline(kind, sim) if kind in ("pd", "idm") else agents[name]
        evals[name] = [run_trial(sim, agent) for _ in range(args.eval_trials)]
    instances = int(core.learner.q.count) if kind not in ("pd", "idm") else 0
    return dict(kind=kind, seed=seed, trials=rows, eval=evals, instances=instances,
                cpu=run.cpu + time.process_time() - t0)  # fmt: skip


# ---- outputs -------------------------------------------------------------------------------
def plot(results: list[dict], args, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(args.scenarios), figsize=(5 * len(args.scenarios), 4.2),
                             sharey=True, squeeze=False)  # fmt: skip
    colours = {"model_free": "C0", "prioritized_sweeping": "C1", "pd": "k", "idm": "C2"}
    for ax, name in zip(axes[0], args.scenarios, strict=True):
        for kind in [*args.learners, "pd", "idm"]:
            runs = [r for r in results if r["kind"] == kind]
            cost = np.array([[-t["reward"] for t in r["trials"] if t["scenario"] == name]
                             for r in runs])  # fmt: skip
            x = np.arange(1, cost.shape[1] + 1)
            style = "--" if kind in ("pd", "idm") else "-"
            ax.plot(x, cost.mean(axis=0), style, color=colours[kind], label=LABELS[kind], lw=1.6)
            if kind not in ("pd", "idm"):  # every seed as it ran (a t-band is unreadable on a
                for c in cost:  # log axis with 3 seeds: its lower edge goes below zero)
                    ax.plot(x, c, color=colours[kind], lw=0.6, alpha=0.35)
        ax.set_yscale("log")
        ax.set_title(f"scenario '{name}'")
        ax.set_xlabel(f"trial of this scenario (training cycles {len(args.scenarios)} scenarios)")
        ax.grid(alpha=0.3, which="both")
    axes[0][0].set_ylabel("cost per trial (-reward; collision / lost lead: -100)")
    axes[0][-1].legend(fontsize=8)
    n_seeds = len({r["seed"] for r in results})
    fig.suptitle(f"Vehicle tracking: {args.title}; {n_seeds} seeds (thin) and their mean "
                 "(thick), unsmoothed")  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def table(results: list[dict], args) -> str:
    lines = ["| scenario | controller | greedy reward (mean over seeds) | greedy failures "
             "(collision / lost lead / off road) | RMS gap error [m] | min gap [m] | last 10 "
             "training trials: reward, failures |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for name in args.scenarios:
        for kind in [*args.learners, "pd", "idm"]:
            runs = [r for r in results if r["kind"] == kind]
            ev = [t for r in runs for t in r["eval"][name]]
            rewards = [np.mean([t["reward"] for t in r["eval"][name]]) for r in runs]
            col = sum(t["reason"] == "collision" for t in ev)
            lost = sum(t["reason"] == "lost_lead" for t in ev)
            off = sum(t["reason"] == "off_road" for t in ev)
            tail = [[t for t in r["trials"] if t["scenario"] == name][-10:] for r in runs]
            last = [np.mean([t["reward"] for t in ts]) for ts in tail]
            fails = sum(t["reason"] != "timeout" for ts in tail for t in ts)
            lines.append(
                f"| {name} | {LABELS[kind]} | {np.mean(rewards):.2f} ± {np.std(rewards):.2f} | "
                f"{col} / {lost} / {off} of {len(ev)} | "
                f"{np.mean([t['rms_gap_error'] for t in ev]):.2f} | "
                f"{np.min([t['min_gap'] for t in ev]):.1f} | {np.mean(last):.2f}, "
                f"{fails} of {sum(len(ts) for ts in tail)} |"
            )
    return "\n".join(lines) + "\n"


def replot(path: Path, args) -> int:
    """The plot and table of a finished run again, from its raw data (nothing rerun)."""
    raw = json.loads(path.read_text())
    results = raw["results"]
    args.scenarios = raw["scenarios"]
    args.learners = [k for k in LABELS if k not in ("pd", "idm")
                     and any(r["kind"] == k for r in results)]  # fmt: skip
    plot(results, args, path.with_suffix(".png"))
    md = table(results, args)
    header = path.with_suffix(".md").read_text().split("\n\n")[0]
    path.with_suffix(".md").write_text(header + "\n\n" + md)
    print(md)
    return 0


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--trials", type=int, default=90, help="training trials per seed")
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    ap.add_argument("--learners", nargs="+", default=["model_free", "prioritized_sweeping"],
                    choices=["model_free", "prioritized_sweeping", "dyna"])  # fmt: skip
    ap.add_argument("--eval-trials", type=int, default=2, help="greedy trials per scenario")
    ap.add_argument("--trial-time", type=float, default=0.0, help="[s] 0: the scenario's own")
    runner.add_arguments(ap)
    runner.add_checkpoint_argument(ap)
    ap.add_argument(
        "--planner-updates",
        type=int,
        default=5,
        help="value-propagation updates per control step (config/planner.yaml: 5)",
    )
    ap.add_argument("--out-dir", default=str(ROOT / "docs" / "img"))
    ap.add_argument("-p", "--param", action="append", default=[], help="controller NAME=VALUE")
    ap.add_argument("--smoke", action="store_true", help="1 seed, 6 short trials (CI)")
    ap.add_argument("--title", default="learned acceleration, hand-coded steering")
    ap.add_argument("--replot", metavar="JSON", help="redraw plot and table from a run's JSON")
    args = ap.parse_args(argv)
    if args.smoke:
        args.seeds, args.trials, args.eval_trials, args.trial_time = 1, 6, 1, 8.0
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.replot:
        return replot(Path(args.replot), args)
    resolve_configs(args)
    opts = runner.options(args)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    # the slowest first (prioritized sweeping: ~10x the model-free CPU per step)
    kinds = [*sorted(args.learners, key=lambda k: k == "model_free"), "pd", "idm"]
    runs = [runner.Run(f"{k}-seed{s}", run_job, (k, s, args), args.checkpoint_every,
                       frozenset({"seeds", "learners"}))
            for k in kinds for s in range(args.seeds)]  # fmt: skip
    t0 = time.perf_counter()
    with runner.session(opts):
        sweep = runner.run_sweep("tracking", runs, out / "tracking_learning_runs", opts)
    results = sweep.values
    wall = time.perf_counter() - t0
    plot(results, args, out / "tracking_learning.png")
    md = table(results, args)
    cpu = sum(r["cpu"] for r in results)
    cmd = "bench/experiments/tracking.py " + " ".join(sys.argv[1:] if argv is None else argv)
    saved = f", {sweep.reused} runs saved earlier" if sweep.reused else ""
    header = (f"{cmd}\n{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
              f"{runner.where(opts)}{saved}, {wall:.0f} s wall, {cpu:.0f} s CPU\n\n")  # fmt: skip
    (out / "tracking_learning.md").write_text(header + md)
    raw = dict(command=cmd, wall=wall, cpu=cpu, scenarios=args.scenarios, results=[
        {k: v for k, v in r.items()} for r in results])  # fmt: skip
    (out / "tracking_learning.json").write_text(json.dumps(raw, default=float))
    print(header + md)
    return 0


if __name__ == "__main__":
    sys.exit(runner.guarded(main))
