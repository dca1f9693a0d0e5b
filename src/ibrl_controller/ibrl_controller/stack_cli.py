"""`ibrl train | eval | run | demo`: training headless, evaluating, and the whole ROS stack."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

REPO = Path(__file__).resolve().parents[3]
DEFAULT_CONTROLLER_CONFIG = REPO / "config" / "ibrl_controller.yaml"
DEFAULT_SIM_CONFIG = REPO / "config" / "highway_sim.yaml"
console = Console(stderr=True)


def register(subparsers) -> None:
    p = subparsers.add_parser("train", help="train headless (no ROS): fast, thousands of trials")
    _add_run_args(p)
    p.add_argument("--load", default="", help="start from this learner checkpoint")
    p.set_defaults(func=cmd_train)

    p = subparsers.add_parser("eval", help="evaluate a checkpoint on every track and speed")
    p.add_argument("checkpoint", help="learner checkpoint (learner.npz of a run folder)")
    p.add_argument("--config", default=str(DEFAULT_CONTROLLER_CONFIG))
    p.add_argument("--tracks", nargs="+", default=["figure_eight", "oval", "winding"])
    p.add_argument("--speeds", nargs="+", type=float, default=[15.0, 25.0, 35.0])
    p.add_argument("--dynamics", default="simple", choices=["simple", "complex"])
    p.add_argument("--trials", type=int, default=2, help="trials per track and speed")
    p.add_argument("--trial-time", type=float, default=200.0, help="[s] trial length")
    p.add_argument("--seed", type=int, default=1000)
    p.set_defaults(func=cmd_eval)


def _add_run_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", default=str(DEFAULT_CONTROLLER_CONFIG),
                   help="controller parameter file (ROS format)")  # fmt: skip
    p.add_argument("--tracks", nargs="+", default=["oval"])
    p.add_argument("--speeds", nargs="+", type=float, default=[25.0])
    p.add_argument("--order", default="cycle", choices=["cycle", "random"])
    p.add_argument("--dynamics", default="simple", choices=["simple", "complex"])
    p.add_argument("--trials", type=int, default=100)
    p.add_argument("--trial-time", type=float, default=200.0, help="[s] maximum trial length")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--runs-dir", default="runs", help="run folders are made here")
    p.add_argument("--name", default="", help="run folder suffix (default: the verb)")
    p.add_argument("-p", "--param", action="append", default=[], metavar="NAME=VALUE",
                   help="override a controller parameter, e.g. -p learner.gamma=0.95")  # fmt: skip


def parse_overrides(items: list[str]) -> dict:
    import yaml

    out = {}
    for item in items:
        if "=" not in item:
            raise SystemExit(f"-p expects NAME=VALUE, got {item!r}")
        name, value = item.split("=", 1)
        out[name.strip()] = yaml.safe_load(value)
    return out


def _progress() -> Progress:
    return Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
        TextColumn("{task.fields[info]}"), TimeElapsedColumn(), console=console,
    )  # fmt: skip


def trial_row(summary, instances: int, wall: float) -> dict:
    row = {f.name: getattr(summary, f.name) for f in dataclasses.fields(summary)}
    row.update(instances=instances, wall_time=round(wall, 4))
    return row


# ---- train ------------------------------------------------------------------------------
def cmd_train(args) -> int:
    from highway_sim.schedule import TrialSchedule
    from highway_sim.simulator import SimConfig, Simulator
    from ibrl_controller import run_folder
    from ibrl_controller.controller import ControllerCore, load_controller_config
    from ibrl_controller.learner import IBRLLearner
    from ibrl_controller.training import train

    config = load_controller_config(args.config, parse_overrides(args.param))
    config.seed = args.seed
    schedule = TrialSchedule.of(args.tracks, args.speeds, args.order, args.seed)
    sim_config = SimConfig(
        track=args.tracks[0], speed=args.speeds[0], dynamics=args.dynamics,
        max_trial_time=args.trial_time, seed=args.seed,
    )  # fmt: skip
    learner = IBRLLearner.load(args.load) if args.load else None
    core = ControllerCore(config, learner)
    run_dir = run_folder.make_run_dir(args.runs_dir, args.name or "train")
    run_folder.write_config(run_dir, controller=config, simulator=sim_config,
                            schedule=schedule, mode="headless")  # fmt: skip
    rows = []
    with _progress() as progress:
        task = progress.add_task("train", total=args.trials, info="")

        def on_trial(i, rec):
            rows.append(trial_row(rec.summary, rec.instances, rec.wall_time))
            s = rec.summary
            progress.update(task, advance=1, info=(
                f"trial {i} {s.track}@{s.target_speed:.0f} {s.termination_reason:8s} "
                f"reward {s.total_reward:9.4f}  instances {rec.instances:6d}  "
                f"{rec.steps_per_second:6.0f} steps/s"))  # fmt: skip

        train(Simulator(sim_config), core, schedule, args.trials, on_trial=on_trial)
    core.learner.save(run_dir / "learner.npz")
    finish_run(run_dir, rows, sim_config, args.tracks, args.speeds)
    return 0


def finish_run(run_dir: Path, rows: list[dict], sim_config, tracks, speeds) -> dict:
    """trials.csv, summary.json and the learning-curve plot of a run."""
    from ibrl_controller import run_folder

    reference = handcoded_reference(sim_config, tracks, speeds)
    run_folder.write_trials(run_dir, rows)
    summary = run_folder.write_summary(run_dir, rows, {"handcoded_mean_reward": reference})
    run_folder.plot_learning_curve(
        run_dir / "learning_curve.png", rows, reference,
        title=f"{'/'.join(tracks)} at {'/'.join(f'{v:g}' for v in speeds)} m/s, "
              f"{sim_config.dynamics} dynamics",
    )  # fmt: skip
    ratio = summary["mean_reward_last_10pct"] / reference if reference else math.nan
    console.print(
        f"[bold]run folder:[/] {run_dir}\n"
        f"  mean reward of the last 10% of trials: {summary['mean_reward_last_10pct']:.4f} "
        f"(hand-coded {reference:.4f}, {ratio:.1f}x its cost); off road: {summary['off_road']}\n"
        f"  learning curve: {run_dir / 'learning_curve.png'}"
    )
    return summary


def handcoded_reference(sim_config, tracks, speeds, trials: int = 2) -> float:
    """Mean reward per trial of the hand-coded controller on the same tracks and speeds."""
    from ibrl_controller.evaluation import HandcodedAgent, _run_cell

    rewards = []
    for track in tracks:
        for speed in speeds:
            res = _run_cell(HandcodedAgent(), sim_config, track, speed, trials, seed=12345)
            rewards += [s.total_reward for s in res]
    return float(sum(rewards) / len(rewards))


# ---- eval -------------------------------------------------------------------------------
def cmd_eval(args) -> int:
    from highway_sim.simulator import SimConfig
    from ibrl_controller.controller import ControllerCore, load_controller_config
    from ibrl_controller.evaluation import evaluate
    from ibrl_controller.learner import IBRLLearner

    config = load_controller_config(args.config, {"mode": "evaluate"})
    core = ControllerCore(config, IBRLLearner.load(args.checkpoint))
    cells = evaluate(core, args.tracks, args.speeds, args.dynamics, args.trials, args.seed,
                     SimConfig(max_trial_time=args.trial_time))  # fmt: skip
    print_eval_table(cells, f"{args.checkpoint}: {args.dynamics} dynamics, "
                            f"{args.trials} trials of {args.trial_time:g} s per cell")  # fmt: skip
    return 0


def print_eval_table(cells, title: str) -> None:
    table = Table(title=title)
    for col in ("track", "speed", "IBRL reward", "completed", "RMS lat. [m]",
                "hand-coded reward", "cost ratio"):  # fmt: skip
        table.add_column(col, justify="right")
    for c in cells:
        table.add_row(c.track, f"{c.speed:g}", f"{c.mean_reward:.4f}", f"{c.completed:.0%}",
                      f"{c.rms_lateral_error:.3f}", f"{c.handcoded_reward:.4f}",
                      f"{c.ratio:.1f}x")  # fmt: skip
    Console().print(table)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="ibrl")
    register(parser.add_subparsers(dest="verb"))
    a = parser.parse_args()
    sys.exit(a.func(a))
