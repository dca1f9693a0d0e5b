"""The `lane` representation with planning: learning curves of IBRL on the raw lane state
(lateral offset, heading error, curvature, preview curvature) for several planning budgets
(backups per real step; 0 = model-free), against the hand-coded controller on the same trials.

Each (seed, budget) run trains from scratch on one track and speed with the controller settings
of config/ibrl_lane.yaml (+ `-p` overrides) and config/planner.yaml (+ `-P`), then evaluates the
greedy policy on --eval-trials trials whose seeds (1000 + seed, ...) no training trial uses.
Runs are Ray tasks (runner.py: --workers, --address); each run's result is written to
<out>_runs/ as it finishes (the same command resumes, --fresh starts over), --out at the end.

    .venv/bin/python bench/experiments/lane_planning.py --seeds 1 2 3 --trials 60 \
        --backups 0 50 500 --out docs/img/lane_planning.json
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import runner

# (figure4: one thread per process, sys.path for the packages)
from figure4 import CHATTER_SKIP, ROOT, parse_overrides


def resolve_configs(args: argparse.Namespace) -> argparse.Namespace:
    """The parameter files read once, before any run is submitted, into plain dicts on `args`
    (figure4.resolve_configs' reason: a file edited mid-sweep cannot reach a run)."""
    from ibrl_controller.controller import controller_config_from_params, load_controller_params
    from ibrl_controller.planning import PlannerConfig

    args.controller_params = load_controller_params(args.config, parse_overrides(args.param))
    controller_config_from_params(dict(args.controller_params))  # bad parameters fail here
    overrides = parse_overrides(args.planner_param)
    args.planner_params = PlannerConfig.yaml_params(args.planner_config, overrides)
    PlannerConfig.from_dict(dict(args.planner_params))
    return args


def build(seed: int, backups: int, args):
    """(agent that trains, controller core evaluated greedily, planner or None)."""
    from ibrl_controller.controller import ControllerCore, controller_config_from_params
    from ibrl_controller.planning import PlannerConfig, PlanningController

    params = {**args.controller_params, "seed": seed, "mode": "learn"}
    core = ControllerCore(controller_config_from_params(params))
    if backups == 0:
        return core, core, None
    pc = PlannerConfig.from_dict({**args.planner_params, "seed": seed, "budget_updates": backups})
    ctl = PlanningController.build(core, pc)
    return ctl, core, ctl.planner


def drive(sim, agent, track: str, speed: float):
    """One trial; returns (summary, steering commands)."""
    from ibrl_controller.training import run_trial

    steering: list[float] = []
    return run_trial(sim, agent, track, speed, steering), steering


@dataclass
class Training:
    """A run between two training trials: everything the next trial depends on (learner,
    planner, their random generators, both simulators), so a checkpoint continues it bit for
    bit. `cpu` adds up the training CPU time over every continuation."""

    agent: object
    core: object
    planner: object
    sim: object
    ref_sim: object
    handcoded: object
    rows: list[dict] = field(default_factory=list)
    cpu: float = 0.0


def start(seed: int, backups: int, args) -> Training:
    from highway_sim.handcoded import HandcodedController
    from highway_sim.simulator import SimConfig, Simulator

    cfg = SimConfig(max_trial_time=args.trial_time)
    agent, core, planner = build(seed, backups, args)
    return Training(agent, core, planner, Simulator(cfg, seed=seed), Simulator(cfg, seed=seed),
                    HandcodedController())  # fmt: skip


def one_run(seed: int, backups: int, args, checkpoint=None) -> dict:
    """Train (continuing from `checkpoint`'s state when it holds one, saving it every
    checkpoint.every trials), then evaluate the greedy policy."""
    from highway_sim.simulator import SimConfig, Simulator
    from ibrl_controller.learner.metric import Metric
    from ibrl_controller.training import run_trial, steering_chatter

    cfg = SimConfig(max_trial_time=args.trial_time)
    run = checkpoint.load() if checkpoint is not None else None
    if run is None:
        run = start(seed, backups, args)
    else:
        print(f"continuing from {checkpoint.path} after trial {len(run.rows)}", flush=True)
    core, planner, hc = run.core, run.planner, run.handcoded
    while len(run.rows) < args.trials:
        i = len(run.rows)
        c0 = time.process_time()
        s = run_trial(run.sim, run.agent, args.track, args.speed)
        cpu = time.process_time() - c0
        h = run_trial(run.ref_sim, hc, args.track, args.speed)
        run.cpu += time.process_time() - c0
        run.rows.append(dict(trial=i, reward=s.total_reward, handcoded=h.total_reward,
                             off_road=s.termination_reason == "off_road", steps=s.steps,
                             cpu=cpu, instances=int(core.learner.q.count)))  # fmt: skip
        if checkpoint is not None and checkpoint.due(i + 1) and i + 1 < args.trials:
            checkpoint.save(run)
    rows, train_cpu = run.rows, run.cpu
    core.cfg.mode = "evaluate"
    ev = []
    for j in range(args.eval_trials):
        trial_seed = 1000 + 10 * seed + j
        es, hs = Simulator(cfg, seed=trial_seed), Simulator(cfg, seed=trial_seed)
        s, steer = drive(es, core, args.track, args.speed)
        h, hsteer = drive(hs, hc, args.track, args.speed)
        ev.append(dict(reward=s.total_reward, handcoded=h.total_reward,
                       completed=s.termination_reason == "timeout",
                       smooth=steering_chatter(steer[CHATTER_SKIP:]),
                       smooth_handcoded=steering_chatter(hsteer[CHATTER_SKIP:])))  # fmt: skip
    q = core.learner.q
    vals = q.memory.q[:, q.memory.alive_ids()]
    out = dict(seed=seed, backups=backups, trials=rows, eval=ev, train_cpu=train_cpu,
               steps=int(sum(r["steps"] for r in rows)),
               q_max=float(vals.max()) if vals.size else 0.0,
               planner_updates=int(planner.stats.updates) if planner else 0,
               relevant=core.learner.relevance.relevant.tolist(),
               sigma_initial=np.diag(Metric(q.dim, q.cfg, q.action_dim).sigma).tolist(),
               sigma=np.diag(q.metric.sigma).tolist())  # fmt: skip
    return out


def summarise(runs: list[dict], label: str = "") -> str:
    """Markdown table: per budget, mean and 95 % t-band over seeds (rows named `label` too)."""
    from scipy import stats

    def band(v):
        v = np.asarray(v, float)
        if len(v) < 2:
            return f"{v.mean():.3g}"
        h = stats.t.ppf(0.975, len(v) - 1) * v.std(ddof=1) / np.sqrt(len(v))
        return f"{v.mean():.3g} ± {h:.2g}"

    lines = ["| run | backups / step | seeds | greedy cost / hand-coded | greedy completed | "
             "last 10 training trials: cost / hand-coded | off-road training trials | "
             "steering RMS change (learned / hand-coded) [mrad] | instances | CPU per step [ms] |",
             "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for b in sorted({r["backups"] for r in runs}):
        rs = [r for r in runs if r["backups"] == b]
        g = [np.mean([e["reward"] for e in r["eval"]])
             / np.mean([e["handcoded"] for e in r["eval"]]) for r in rs]  # fmt: skip
        done = sum(e["completed"] for r in rs for e in r["eval"])
        n_ev = sum(len(r["eval"]) for r in rs)
        last = [sum(t["reward"] for t in r["trials"][-10:])
                / sum(t["handcoded"] for t in r["trials"][-10:]) for r in rs]  # fmt: skip
        off = [sum(t["off_road"] for t in r["trials"]) for r in rs]
        sm = [np.mean([e["smooth"] for e in r["eval"]]) * 1e3 for r in rs]
        smh = [np.mean([e["smooth_handcoded"] for e in r["eval"]]) * 1e3 for r in rs]
        inst = [r["trials"][-1]["instances"] for r in rs]
        cpu = [r["train_cpu"] / r["steps"] * 1e3 for r in rs]
        lines.append(f"| {label} | {b} | {len(rs)} | {band(g)} | {done}/{n_ev} | {band(last)} | "
                     f"{off} | {band(sm)} / {band(smh)} | {band(inst)} | "
                     f"{band(cpu)} |")  # fmt: skip
    return "\n".join(lines)


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--trials", type=int, default=60)
    ap.add_argument("--trial-time", type=float, default=60.0, help="[s] per trial")
    ap.add_argument("--track", default="oval")
    ap.add_argument("--speed", type=float, default=25.0)
    ap.add_argument("--eval-trials", type=int, default=2)
    ap.add_argument("--backups", type=int, nargs="+", default=[0, 50, 500])
    ap.add_argument("--config", default=str(ROOT / "config" / "ibrl_lane.yaml"))
    ap.add_argument("-p", "--param", action="append", default=[], help="controller NAME=VALUE")
    ap.add_argument("--planner-config", default=str(ROOT / "config" / "planner.yaml"))
    ap.add_argument("-P", "--planner-param", action="append", default=[], help="planner NAME=VALUE")
    runner.add_arguments(ap)
    runner.add_checkpoint_argument(ap)
    ap.add_argument("--out", default=str(ROOT / "docs" / "img" / "lane_planning.json"))
    ap.add_argument(
        "--table",
        metavar="JSON",
        nargs="+",
        help="only print the table of saved runs (one row group per file)",
    )
    return ap.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.table:
        tables = [summarise(json.loads(Path(f).read_text())["runs"], Path(f).stem).splitlines()
                  for f in args.table]  # fmt: skip
        print("\n".join(tables[0][:2] + [ln for t in tables for ln in t[2:]]))
        return 0
    opts = runner.options(args)
    resolve_configs(args)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    runs = [runner.Run(f"seed{s}-backups{b}", one_run, (s, b, args), args.checkpoint_every,
                       frozenset({"seeds", "backups"}))
            for b in args.backups for s in args.seeds]  # fmt: skip
    with runner.session(opts):
        sweep = runner.run_sweep("lane_planning", runs, out.with_name(f"{out.stem}_runs"), opts)
    for r in sweep.values:
        g = [e["reward"] for e in r["eval"]]
        print(
            f"seed {r['seed']} backups {r['backups']}: greedy {np.mean(g):.4f}, "
            f"off-road training trials {sum(t['off_road'] for t in r['trials'])}, "
            f"CPU {r['train_cpu']:.0f} s",
            flush=True,
        )
    meta = {k: v for k, v in vars(args).items() if k != "table"}
    out.write_text(json.dumps({"args": meta, "runs": sweep.values}))
    print(summarise(sweep.values))
    return 0


if __name__ == "__main__":
    raise SystemExit(runner.guarded(main))
