"""`ibrl train | eval | run | demo`: training headless, evaluating, and the whole ROS stack."""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import re
import sys
from pathlib import Path

from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

REPO = Path(__file__).resolve().parents[3]
DEFAULT_CONTROLLER_CONFIG = REPO / "config" / "ibrl_controller.yaml"
DEFAULT_SIM_CONFIG = REPO / "config" / "highway_sim.yaml"
DEFAULT_PLANNER_CONFIG = REPO / "config" / "planner.yaml"
# the demo's controller: the paper's raw lane state, with the planner sweeping (docs/results.md)
DEMO_CONTROLLER_CONFIG = REPO / "config" / "ibrl_lane.yaml"
console = Console(stderr=True)


# ---- argument types: a bad value is an argparse error (one line, exit 2), not a traceback ----
def _number(text: str, cast, low: float, inclusive: bool, what: str):
    try:
        value = cast(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: {what}") from None
    if not math.isfinite(value) or value < low or (value == low and not inclusive):
        raise argparse.ArgumentTypeError(f"{text!r}: {what}")
    return value


def count(text: str) -> int:
    return _number(text, int, 1, True, "must be an integer >= 1")


def seed(text: str) -> int:
    return _number(text, int, 0, True, "must be an integer >= 0")


def positive(text: str) -> float:
    return _number(text, float, 0.0, False, "must be a finite number > 0")


def non_negative(text: str) -> float:
    return _number(text, float, 0.0, True, "must be a finite number >= 0")


def _track_names() -> list[str]:
    from highway_sim.track_library import TRACK_NAMES

    return list(TRACK_NAMES)


def register(subparsers) -> None:
    p = subparsers.add_parser("train", help="train headless (no ROS): fast, thousands of trials")
    _add_run_args(p)
    p.add_argument("--load", default="", help="start from this learner checkpoint")
    p.set_defaults(func=cmd_train)

    p = subparsers.add_parser("run", help="run the whole stack as ROS 2 nodes for N trials")
    _add_run_args(p)
    _add_stack_args(p)
    p.set_defaults(func=cmd_run)

    p = subparsers.add_parser(
        "demo", help="train on the default track through ROS, evaluate, record, visualise"
    )
    p.add_argument("--trials", type=count, default=60)
    p.add_argument("--trial-time", type=positive, default=60.0)
    p.add_argument("--track", default="oval", choices=_track_names())
    p.add_argument("--speed", type=positive, default=25.0)
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--runs-dir", default="runs")
    p.add_argument("--bags-dir", default=str(REPO / "bags"))
    p.set_defaults(func=cmd_demo)

    p = subparsers.add_parser("eval", help="evaluate a checkpoint on every track and speed")
    p.add_argument("checkpoint", help="learner checkpoint (learner.npz of a run folder)")
    p.add_argument("--config", default=str(DEFAULT_CONTROLLER_CONFIG))
    p.add_argument("--tracks", nargs="+", default=["figure_eight", "oval", "winding"],
                   choices=_track_names())  # fmt: skip
    p.add_argument("--speeds", nargs="+", type=positive, default=[15.0, 25.0, 35.0])
    p.add_argument("--dynamics", default="simple", choices=["simple", "complex"])
    p.add_argument("--trials", type=count, default=2, help="trials per track and speed")
    p.add_argument("--trial-time", type=positive, default=200.0, help="[s] trial length")
    p.add_argument("--seed", type=seed, default=1000)
    p.set_defaults(func=cmd_eval)


def _add_run_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", default=str(DEFAULT_CONTROLLER_CONFIG),
                   help="controller parameter file (ROS format)")  # fmt: skip
    p.add_argument("--tracks", nargs="+", default=["oval"], choices=_track_names())
    p.add_argument("--speeds", nargs="+", type=positive, default=[25.0])
    p.add_argument("--order", default="cycle", choices=["cycle", "random"])
    p.add_argument("--dynamics", default="simple", choices=["simple", "complex"])
    p.add_argument("--trials", type=count, default=100)
    p.add_argument("--trial-time", type=positive, default=200.0, help="[s] maximum trial length")
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--runs-dir", default="runs", help="run folders are made here")
    p.add_argument("--name", default="", help="run folder suffix (default: the verb)")
    p.add_argument(
        "--planner",
        default="",
        metavar="STRATEGY",
        choices=["", "none", "dyna", "forward", "backward", "prioritized_sweeping"],
        help="plan with this strategy in the controller's spare time (Section 2)",
    )
    p.add_argument("--planner-config", default=str(DEFAULT_PLANNER_CONFIG))
    p.add_argument("-p", "--param", action="append", default=[], metavar="NAME=VALUE",
                   help="override a controller parameter, e.g. -p learner.gamma=0.95")  # fmt: skip
    p.add_argument("--supervisor", action="store_true",
                   help="learn with the safety supervisor (-p supervisor.enabled=true; "
                   "docs/supervisor.md)")  # fmt: skip


def _add_stack_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--sim-config", default=str(DEFAULT_SIM_CONFIG))
    p.add_argument("--no-record", dest="record", action="store_false",
                   help="do not start the recorder")  # fmt: skip
    p.add_argument("--bags-dir", default=str(REPO / "bags"))
    p.add_argument("--load", default="", help="start the controller from this checkpoint")
    p.add_argument("--rerun", default="", choices=["", "save", "serve", "spawn"],
                   help="live Rerun view: save to <run>/live.rrd, serve the web viewer on "
                   "127.0.0.1, or spawn the native viewer")  # fmt: skip
    p.add_argument("--timeout", type=non_negative, default=0.0,
                   help="[s] stop after this wall time (0 = none)")  # fmt: skip


def _check_params_file(path: str) -> None:
    """A ROS parameter file that a node would refuse at start: FileNotFoundError, or
    ConfigError naming the file and the YAML problem."""
    import yaml

    from ibrl_controller.learner.config import ConfigError

    try:
        data = yaml.safe_load(Path(path).read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({' '.join(str(exc).split())})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: not a ROS parameter file (no node sections)")


_EXPONENT_FLOAT = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)[eE][+-]?\d+$")


def parse_overrides(items: list[str]) -> dict:
    """`-p NAME=VALUE` items as a dict, each value parsed as YAML; `1e-4` is a number too
    (YAML 1.1 reads an exponent without a dot as a string)."""
    import yaml

    out = {}
    for item in items:
        if "=" not in item:
            raise SystemExit(f"-p expects NAME=VALUE, got {item!r}")
        name, value = item.split("=", 1)
        parsed = yaml.safe_load(value)
        if isinstance(parsed, str) and _EXPONENT_FLOAT.match(parsed.strip()):
            parsed = float(parsed)
        out[name.strip()] = parsed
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

    config = load_controller_config(args.config, controller_overrides(args))
    config.seed = args.seed
    schedule = TrialSchedule.of(args.tracks, args.speeds, args.order, args.seed)
    sim_config = SimConfig(
        track=args.tracks[0], speed=args.speeds[0], dynamics=args.dynamics,
        max_trial_time=args.trial_time, seed=args.seed,
    )  # fmt: skip
    learner = IBRLLearner.load(args.load) if args.load else None
    core = agent = ControllerCore(config, learner)
    planner_config = None
    if args.planner and args.planner != "none":
        from ibrl_controller.planning import PlannerConfig
        from ibrl_controller.planning.controller import PlanningController

        planner_config = PlannerConfig.from_yaml(args.planner_config, {"strategy": args.planner})
        agent = PlanningController.build(core, planner_config)
    run_dir = run_folder.make_run_dir(args.runs_dir, args.name or "train")
    run_folder.write_config(run_dir, controller=config, simulator=sim_config,
                            schedule=schedule, planner=planner_config, mode="headless")  # fmt: skip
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

        train(Simulator(sim_config), agent, schedule, args.trials, on_trial=on_trial)
    core.learner.save(run_dir / "learner.npz")
    sup = core.supervisor
    extra = {} if sup is None else {"supervisor": {"interventions": sup.total_interventions,
                                                   "fallback_steps": sup.total_steps}}  # fmt: skip
    finish_run(run_dir, rows, sim_config, args.tracks, args.speeds, extra)
    if sup is not None:
        steps = sum(r["steps"] for r in rows)
        console.print(f"  supervisor: {sup.total_interventions} take-overs, the fallback drove "
                      f"{sup.total_steps} of {steps} steps")  # fmt: skip
    return 0


def finish_run(run_dir: Path, rows: list[dict], sim_config, tracks, speeds,
               extra: dict | None = None) -> dict:  # fmt: skip
    """trials.csv, summary.json (with `extra`) and the learning-curve plot of a run."""
    from ibrl_controller import run_folder

    reference = handcoded_reference(sim_config, tracks, speeds)
    run_folder.write_trials(run_dir, rows)
    summary = run_folder.write_summary(
        run_dir, rows, {"handcoded_mean_reward": reference, **(extra or {})}
    )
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


def controller_overrides(args) -> dict:
    """The controller parameter overrides of `-p` and `--supervisor`."""
    overrides = parse_overrides(args.param)
    if getattr(args, "supervisor", False):
        overrides["supervisor.enabled"] = True
    return overrides


def supervisor_summary(bag: Path) -> dict:
    """Take-overs and fallback steps, from the /ibrl/supervisor messages of a bag ({} if none)."""
    from ibrl_controller.bag.reader import BagError, open_bag

    counts = {"interventions": 0, "fallback_steps": 0, "steps": 0}
    try:
        with open_bag(bag) as reader:
            for _, msg in reader.decoded(["/ibrl/supervisor"]):
                counts["interventions"] += int(msg.takeover)
                counts["fallback_steps"] += int(msg.intervene)
                counts["steps"] += 1
    except (BagError, OSError) as exc:
        console.print(f"[yellow]  supervisor decisions unreadable: {exc}")
        return {}
    return counts if counts["steps"] else {}


def planner_summary(bag: Path) -> dict:
    """What planning did, from the last /ibrl/planner/stats message of a bag ({} if none)."""
    from ibrl_controller.bag.reader import BagError, open_bag

    last = None
    try:
        with open_bag(bag) as reader:
            for _, msg in reader.decoded(["/ibrl/planner/stats"]):
                last = msg
    except (BagError, OSError) as exc:
        console.print(f"[yellow]  planner stats unreadable: {exc}")
        return {}
    if last is None:
        return {}
    n = max(int(last.transitions), 1)
    return {"strategy": last.strategy, "transitions": int(last.transitions),
            "updates": int(last.updates), "updates_per_transition": int(last.updates) / n,
            "model_error": float(last.model_error), "rejected": int(last.rejected)}  # fmt: skip


def handcoded_reference(sim_config, tracks, speeds, trials: int = 2) -> float:
    """Mean reward per trial of the hand-coded controller on the same tracks and speeds."""
    from highway_sim.handcoded import HandcodedController
    from ibrl_controller.evaluation import _run_cell

    rewards = []
    for track in tracks:
        for speed in speeds:
            res = _run_cell(HandcodedController(), sim_config, track, speed, trials, seed=12345)
            rewards += [s.total_reward for s in res]
    return float(sum(rewards) / len(rewards))


# ---- run (the ROS 2 stack) --------------------------------------------------------------
def cmd_run(args) -> int:
    from highway_sim.simulator import SimConfig
    from ibrl_controller import run_folder
    from ibrl_controller.controller import load_controller_config
    from ibrl_controller.ros_isolation import user_domain_id

    overrides = controller_overrides(args)
    config = load_controller_config(args.config, overrides)  # fails early on a bad value
    user_domain_id()  # ... and on a bad exported ROS_DOMAIN_ID
    _check_params_file(args.sim_config)  # ... and on a simulator file that does not parse
    run_dir = run_folder.make_run_dir(args.runs_dir, args.name or "run")
    sim_config = SimConfig(track=args.tracks[0], speed=args.speeds[0], dynamics=args.dynamics,
                           max_trial_time=args.trial_time, seed=args.seed)  # fmt: skip
    bag_name = run_dir.name
    run_folder.write_config(run_dir, controller=config, simulator=sim_config, mode="ros",
                            bag=str(Path(args.bags_dir) / bag_name))  # fmt: skip
    rows, ok = run_stack(args, overrides, run_dir, bag_name)
    supervised = args.record and config.supervisor.enabled
    extra = {"supervisor": supervisor_summary(Path(args.bags_dir) / bag_name)} if supervised else {}
    if rows:
        finish_run(run_dir, rows, sim_config, args.tracks, args.speeds, extra)
    if extra.get("supervisor"):
        sup = extra["supervisor"]
        console.print(f"  supervisor: {sup['interventions']} take-overs, the fallback drove "
                      f"{sup['fallback_steps']} of {sup['steps']} steps")  # fmt: skip
    if args.record:
        console.print(f"  bag: {Path(args.bags_dir) / bag_name}")
    return 0 if ok else 1


def run_stack(args, overrides: dict, run_dir: Path, bag_name: str) -> tuple[list[dict], bool]:
    """Start the stack, show progress until the last trial, stop it; (trial rows, clean)."""
    import time

    from ibrl_controller.stack import Stack, StackMonitor, StackSpec

    spec = StackSpec(
        trials=args.trials, tracks=args.tracks, speeds=args.speeds, dynamics=args.dynamics,
        trial_time=args.trial_time, seed=args.seed, order=args.order,
        controller_config=args.config, controller_params=overrides, sim_config=args.sim_config,
        record=args.record, bag_dir=args.bags_dir, bag_name=bag_name,
        checkpoint=str(run_dir / "learner.npz"), load_checkpoint=args.load,
        planner="" if getattr(args, "planner", "") in ("", "none") else args.planner,
        planner_config=getattr(args, "planner_config", str(DEFAULT_PLANNER_CONFIG)),
    )  # fmt: skip
    from ibrl_controller.ros_isolation import user_domain_id

    exported = "IBRL_CLAIMED_DOMAIN" not in os.environ and user_domain_id() is not None
    stack = Stack(spec, run_dir)
    console.print(f"  ROS_DOMAIN_ID={stack.domain} ({'exported' if exported else 'a free one'})")
    rows: list[dict] = []
    stats = {"instances": 0, "step_time": 0.0}
    t_start = time.monotonic()
    with _progress() as progress:
        task = progress.add_task("ros stack", total=args.trials, info="starting nodes")

        def on_trial(msg):
            rows.append({
                "trial": msg.trial, "track": msg.track, "dynamics": msg.dynamics,
                "target_speed": msg.target_speed, "total_reward": msg.total_reward,
                "duration": msg.duration, "steps": msg.steps,
                "termination_reason": msg.termination_reason,
                "rms_lateral_error": msg.rms_lateral_error, "distance": msg.distance,
                "instances": stats["instances"], "wall_time": round(time.monotonic() - t_start, 3),
            })  # fmt: skip
            steps = sum(r["steps"] for r in rows)
            rate = steps / max(time.monotonic() - t_start, 1e-9)
            progress.update(task, advance=1, info=(
                f"trial {msg.trial} {msg.termination_reason:8s} reward {msg.total_reward:9.4f} "
                f"instances {stats['instances']:6d} {rate:5.0f} steps/s"))  # fmt: skip

        def on_stats(msg):
            stats["instances"], stats["step_time"] = msg.instance_count, msg.step_time

        monitor = StackMonitor(on_trial, on_stats)
        viz = _live_viz(getattr(args, "rerun", ""), run_dir, monitor)
        if viz is not None:
            spec.controller_params.setdefault("rerun_q_path", str(run_dir / "q_function.rrd"))
        ok = True
        try:
            stack.start(  # a node that dies while starting ends the wait (reported below)
                wait_recorder=lambda: monitor.wait_for(
                    lambda: monitor.sees_node("recorder") or stack.dead(), 15),
                wait_sim=lambda: monitor.wait_for(lambda: stack.dead() or (monitor.sees_publisher(
                    "/sim/trial_result") and (not args.record or _recorder_subscribes(
                        monitor, "/vehicle/state"))), 15),
            )  # fmt: skip
            while len(rows) < args.trials:
                monitor.spin_once(0.1)
                dead = stack.dead()
                if dead:
                    console.print(
                        f"[red]{dead[0].name} node exited (code {dead[0].proc.returncode}): "
                        f"{escape(dead[0].reason())}[/red]\n  log: {dead[0].log}",
                    )  # fmt: skip
                    ok = False
                    break
                if args.timeout and time.monotonic() - t_start > args.timeout:
                    console.print(f"[yellow]timeout after {args.timeout:g} s")
                    break
        except KeyboardInterrupt:
            console.print("[yellow]interrupted: stopping the stack")
            ok = False
        finally:
            if viz is not None:  # let the viewer's subscriptions take what is in flight
                monitor.wait_for(lambda: False, 1.0)
            codes = stack.stop()
            if viz is not None:
                viz.close()
                console.print(f"  live Rerun recording: {viz.path}" if viz.path else "")
            monitor.close()
    bad = {n: c for n, c in codes.items() if c not in (0, -2, 130)}
    if bad:
        console.print(f"[red]nodes exited with errors: {bad} (logs in {run_dir})")
        ok = False
    return rows, ok


def _live_viz(mode: str, run_dir: Path, monitor):
    """A LiveViz fed from the monitor's subscriptions, or None."""
    if not mode:
        return None
    from ibrl_controller.viz.live import LiveViz
    from ibrl_controller.viz.ros_feed import LiveFeed

    viz = LiveViz(mode, run_dir / "live.rrd" if mode == "save" else None,
                  recording_name=run_dir.name)  # fmt: skip
    LiveFeed(monitor.node, viz)
    return viz


def _recorder_subscribes(monitor, topic: str) -> bool:
    """The recorder has subscribed to `topic` (so the simulator's first states are kept)."""
    return any(i.node_name == "recorder"
               for i in monitor.node.get_subscriptions_info_by_topic(topic))  # fmt: skip


# ---- demo ---------------------------------------------------------------------------------
def cmd_demo(args) -> int:
    """Train through ROS on the default track, evaluate, convert the bag to Rerun."""
    run_args = argparse.Namespace(
        config=str(DEMO_CONTROLLER_CONFIG), tracks=[args.track], speeds=[args.speed],
        order="cycle", dynamics="simple", trials=args.trials, trial_time=args.trial_time,
        seed=args.seed, runs_dir=args.runs_dir, name="demo", param=[],
        sim_config=str(DEFAULT_SIM_CONFIG), record=True, bags_dir=args.bags_dir, load="",
        timeout=0.0, planner="prioritized_sweeping", planner_config=str(DEFAULT_PLANNER_CONFIG),
    )  # fmt: skip
    from highway_sim.simulator import SimConfig
    from ibrl_controller import run_folder
    from ibrl_controller.ros_isolation import user_domain_id

    user_domain_id()  # a bad exported ROS_DOMAIN_ID fails before anything is written
    console.rule("[bold]1/3 training through ROS 2 (lockstep), recording every topic")

    run_dir = run_folder.make_run_dir(args.runs_dir, "demo")
    bag = Path(args.bags_dir) / run_dir.name
    sim_config = SimConfig(track=args.track, speed=args.speed, max_trial_time=args.trial_time,
                           seed=args.seed)  # fmt: skip
    run_folder.write_config(run_dir, simulator=sim_config, mode="demo", bag=str(bag))
    rows, ok = run_stack(run_args, {}, run_dir, run_dir.name)
    if not rows:
        console.print("[red]no trial finished; see the logs in " + str(run_dir))
        return 1
    planning = planner_summary(bag)
    finish_run(run_dir, rows, sim_config, [args.track], [args.speed], {"planner": planning})
    if planning:
        console.print(
            f"  planning: {planning['updates']} backups over {planning['transitions']} real "
            f"transitions ({planning['updates_per_transition']:.0f} per step), model error "
            f"{planning['model_error']:.4f} (scaled RMS), from /ibrl/planner/stats in the bag"
        )
    else:
        console.print("[yellow]  planning: no /ibrl/planner/stats message in the bag")

    console.rule("[bold]2/3 evaluating the learned policy (greedy, headless)")
    from ibrl_controller.controller import ControllerCore, load_controller_config
    from ibrl_controller.evaluation import evaluate
    from ibrl_controller.learner import IBRLLearner

    core = ControllerCore(load_controller_config(DEMO_CONTROLLER_CONFIG, {"mode": "evaluate"}),
                          IBRLLearner.load(run_dir / "learner.npz"))  # fmt: skip
    cells = evaluate(core, [args.track], [args.speed], trials=3,
                     config=SimConfig(max_trial_time=args.trial_time))  # fmt: skip
    print_eval_table(cells, f"greedy policy after {len(rows)} trials")

    console.rule("[bold]3/3 Rerun recording of the bag")
    from ibrl_controller.viz.convert import convert_bag

    rrd = run_dir / "demo.rrd"
    report = convert_bag(bag, rrd)
    for note in report.notes():
        console.print(f"  note: {note}")
    console.print(
        f"[bold]demo done[/]\n  run folder: {run_dir}\n  bag: {bag}\n  rerun: {rrd} "
        f"(open with: rerun {rrd})\n  plot: {run_dir / 'learning_curve.png'}"
    )
    return 0 if ok else 1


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
