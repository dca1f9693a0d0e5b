"""The IBRL stack's speed: lockstep steps/s through DDS, realtime latency, headless training.

    source scripts/env.sh
    .venv/bin/python bench/bench_stack.py [--trials 20] [--trial-time 10] [--skip-realtime]

Lockstep (target >= 300 steps/s): highway_sim_node and ibrl_controller_node as separate
processes, exactly as `ibrl run` starts them (ibrl_controller.stack.Stack, no recorder),
learning on, planning off, on the default task (oval at 25 m/s). This script only listens to
/sim/trial_result and /ibrl/stats; the first trial (discovery, start-up) is not counted.
Reported: wall steps/s, CPU per step of each process (from /proc, so a loaded machine shows
up as lower steps/s but not as more CPU), and the learner's share: the mean `step_time`
(ControllerCore.step: features, DoIBRLStep, command, wall time) that /ibrl/stats samples
every `stats_period` steps.

Realtime: the simulator at 20 Hz (dt 0.05, mode realtime) as a process, the controller node
in this process (its ring buffer of latencies, state received -> command published, is read
directly): p50 / p99 over --realtime-seconds.

Headless: training.train with the same seed and trials, learning on: the same trajectory
step for step (the stack is deterministic), so its CPU time in ControllerCore.step is the
learner's share of the controller process's CPU per step; the rest is ROS and the node. Then
the same trials once more with prioritized sweeping at config/planner.yaml's budget
(PlanningController, as `--planner` composes it): steps/s and CPU per step.

Realtime with planning: the simulator at 10 Hz (dt 0.1), the controller node on the lane
representation (config/ibrl_lane.yaml) and the planner node on its learner, composed in one
single-threaded executor, planning in time mode until deadline_margin before the next state
is due (until_next_state): latency p50 / p99 and backups per control step (targets: >= 1000
backups per step, p99 <= 3 ms).

Prints figures and a last JSON line; asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TARGET = 300.0


def isolate() -> None:
    """A private domain on loopback, logs in a temporary directory (before rclpy starts)."""
    sys.path.insert(0, str(REPO / "test"))
    import ros_harness

    ros_harness.isolate_process()


def cpu_seconds(pid: int) -> float:
    """user + system CPU time of a live process (Linux /proc)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def bench_lockstep(args) -> dict:
    from ibrl_controller.stack import Stack, StackMonitor, StackSpec

    results: list[tuple[float, int]] = []  # (wall time, steps) per finished trial
    step_times: list[float] = []
    instances = [0]
    cpu_at_first: dict[str, float] = {}

    def on_trial(msg) -> None:
        results.append((time.perf_counter(), msg.steps))
        if len(results) == 1:
            cpu_at_first.update({p.name: cpu_seconds(p.proc.pid) for p in stack.processes})

    def on_stats(msg) -> None:
        if len(results) >= 1:
            step_times.append(msg.step_time)
        instances[0] = msg.instance_count

    spec = StackSpec(
        trials=args.trials + 1, tracks=[args.track], speeds=[args.speed],
        trial_time=args.trial_time, seed=args.seed, record=False,
        controller_config=str(REPO / "config" / "ibrl_controller.yaml"),
        sim_config=str(REPO / "config" / "highway_sim.yaml"),
    )  # fmt: skip
    log_dir = Path(tempfile.mkdtemp(prefix="bench_stack_"))
    stack = Stack(spec, log_dir)
    monitor = StackMonitor(on_trial, on_stats)
    try:
        stack.start(wait_sim=lambda: monitor.wait_for(
            lambda: monitor.sees_publisher("/sim/trial_result"), 15))  # fmt: skip
        deadline = time.monotonic() + args.timeout
        while len(results) < args.trials + 1 and time.monotonic() < deadline:
            monitor.spin_once(0.05)
            if stack.dead():
                raise SystemExit(f"a node died; logs in {log_dir}")
        cpu = {p.name: cpu_seconds(p.proc.pid) - cpu_at_first.get(p.name, 0.0)
               for p in stack.processes}  # fmt: skip
    finally:
        monitor.close()
        stack.stop()
    if len(results) < 2:
        raise SystemExit(f"only {len(results)} trials finished in {args.timeout} s ({log_dir})")
    steps = sum(s for _, s in results[1:])
    wall = results[-1][0] - results[0][0]
    return {
        "trials": len(results) - 1,
        "steps": steps,
        "steps_per_s": steps / wall,
        "cpu_ms": {name: 1e3 * c / steps for name, c in cpu.items()},
        "learner_ms": 1e3 * statistics.fmean(step_times) if step_times else float("nan"),
        "instances": instances[0],
    }


def lane_parameters():
    """config/ibrl_lane.yaml as rclpy Parameters (the controller node's overrides)."""
    from rclpy.parameter import Parameter

    from ibrl_controller.controller import load_controller_params

    params = load_controller_params(REPO / "config" / "ibrl_lane.yaml")
    keep = {k: v for k, v in params.items() if k not in ("checkpoint_path", "load_checkpoint")}
    return [Parameter(k, value=v) for k, v in keep.items()]


def bench_realtime(args, dt: float = 0.05, planner: bool = False) -> dict:
    """The simulator in realtime mode at 1/dt Hz, the controller node (and, with `planner`, the
    planner node on its learner, time budget until the next state is due, the lane
    representation) in this process; latencies state -> command, backups per control step."""
    import subprocess

    import numpy as np
    from rclpy.parameter import Parameter

    from highway_sim.ros import RosProcess
    from ibrl_controller.controller_node import IBRLControllerNode
    from ibrl_controller.planner_node import make_planner_node
    from ibrl_controller.stack import ros2_run_argv, ros_args
    from ros_harness import ros_env

    process = RosProcess(handle_signals=False)
    context = process.context
    (node,) = process.add(IBRLControllerNode(
        context=context, parameter_overrides=lane_parameters() if planner else []))  # fmt: skip
    pnode = None
    if planner:
        (pnode,) = process.add(make_planner_node(node.core.learner, context=context,
            parameter_overrides=[Parameter("budget_mode", value="time"),
                                 Parameter("until_next_state", value=True),
                                 Parameter("reward_max", value=0.0)]))  # fmt: skip
    sim_params = {"mode": "realtime", "dt": dt, "track": args.track, "speed": args.speed,
                  "max_trial_time": args.trial_time, "seed": args.seed}  # fmt: skip
    sim = subprocess.Popen(
        ros2_run_argv("highway_sim", "highway_sim_node") + ros_args(None, sim_params),
        env=ros_env(), stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 30.0
        while not node.latencies and time.monotonic() < deadline:  # discovery
            process.spin_once(0.05)
        node.latencies.clear()
        p0 = (pnode.planner.stats.updates, pnode.planner.stats.transitions) if pnode else (0, 0)
        end = time.monotonic() + args.realtime_seconds
        while time.monotonic() < end:
            process.spin_once(0.05)
        lat = np.array(node.latencies) * 1e3
        backups = 0.0
        if pnode is not None:
            st = pnode.planner.stats
            backups = (st.updates - p0[0]) / max(st.transitions - p0[1], 1)
    finally:
        sim.send_signal(2)
        sim.wait(timeout=10)
        process.close()
    if not len(lat):
        raise SystemExit("realtime: no command was published")
    return {"n": len(lat), "p50": float(np.percentile(lat, 50)),
            "p99": float(np.percentile(lat, 99)), "max": float(lat.max()),
            "backups_per_step": backups}  # fmt: skip


def bench_headless_planning(args) -> dict:
    """Headless training with prioritized sweeping at the default budget (config/planner.yaml),
    the same seed and trials: steps/s and CPU per step of PlanningController.step."""
    from highway_sim.schedule import TrialSchedule
    from highway_sim.simulator import SimConfig, Simulator
    from ibrl_controller.controller import ControllerCore, load_controller_config
    from ibrl_controller.planning import PlannerConfig, PlanningController
    from ibrl_controller.training import train

    config = load_controller_config(REPO / "config" / "ibrl_controller.yaml", {"seed": args.seed})
    agent = PlanningController.build(
        ControllerCore(config), PlannerConfig.from_yaml(REPO / "config" / "planner.yaml")
    )
    sim = Simulator(SimConfig(track=args.track, speed=args.speed,
                              max_trial_time=args.trial_time, seed=args.seed))  # fmt: skip
    schedule = TrialSchedule.of([args.track], [args.speed])
    train(sim, agent, schedule, 1)
    c0 = time.process_time()
    records = train(sim, agent, schedule, args.trials, first_trial=1)
    cpu = time.process_time() - c0
    steps = sum(r.summary.steps for r in records)
    return {"steps_per_s": steps / sum(r.wall_time for r in records),
            "cpu_ms": 1e3 * cpu / steps, "strategy": agent.planner.cfg.strategy}  # fmt: skip


def bench_headless(args) -> dict:
    from highway_sim.schedule import TrialSchedule
    from highway_sim.simulator import SimConfig, Simulator
    from ibrl_controller.controller import ControllerCore, load_controller_config
    from ibrl_controller.training import train

    config = load_controller_config(REPO / "config" / "ibrl_controller.yaml", {"seed": args.seed})
    core = ControllerCore(config)
    sim = Simulator(SimConfig(track=args.track, speed=args.speed,
                              max_trial_time=args.trial_time, seed=args.seed))  # fmt: skip
    schedule = TrialSchedule.of([args.track], [args.speed])
    train(sim, core, schedule, 1)  # warm-up, as the ROS figure skips its first trial
    step, learner_cpu = core.step, [0.0]

    def timed_step(*a, **kw):
        c0 = time.process_time()
        out = step(*a, **kw)
        learner_cpu[0] += time.process_time() - c0
        return out

    core.step = timed_step
    # the same seed and trials as the lockstep run: the same trajectory, step for step
    c0 = time.process_time()
    records = train(sim, core, schedule, args.trials, first_trial=1)
    cpu = time.process_time() - c0
    steps = sum(r.summary.steps for r in records)
    wall = sum(r.wall_time for r in records)
    return {
        "steps": steps,
        "steps_per_s": steps / wall,
        "steps_per_cpu_s": steps / cpu,
        "instances": core.learner.q.count,
        "learner_cpu_ms": 1e3 * learner_cpu[0] / steps,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=20, help="counted lockstep trials")
    parser.add_argument("--trial-time", type=float, default=10.0, help="[s] max trial length")
    parser.add_argument("--track", default="oval")
    parser.add_argument("--speed", type=float, default=25.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout", type=float, default=120.0, help="[s] lockstep wall limit")
    parser.add_argument("--realtime-seconds", type=float, default=10.0)
    parser.add_argument("--skip-realtime", action="store_true")
    parser.add_argument("--skip-headless", action="store_true")
    parser.add_argument("--skip-lockstep", action="store_true")
    args = parser.parse_args()
    isolate()
    print(
        f"cores: {os.cpu_count()}, load average: {os.getloadavg()[0]:.1f}; task {args.track} "
        f"at {args.speed:g} m/s, trials of at most {args.trial_time:g} s, learning on\n"
    )
    rows, headline = [], {}
    ls = hl = None
    if not args.skip_lockstep:
        ls = bench_lockstep(args)
        mark = "ok" if ls["steps_per_s"] >= TARGET else "MISSED"
        rows.append(("lockstep, 2 processes (DDS)", f"{ls['steps_per_s']:,.0f} steps/s",
                     f">= {TARGET:.0f}: {mark}"))  # fmt: skip
        headline["lockstep_steps_per_s"] = round(ls["steps_per_s"])
    if not args.skip_headless:
        hl = bench_headless(args)
        rows.append(("headless training (no ROS)", f"{hl['steps_per_s']:,.0f} steps/s", "-"))
        hp = bench_headless_planning(args)
        rows.append(
            (
                f"headless training + {hp['strategy']} (config/planner.yaml budget)",
                f"{hp['steps_per_s']:,.0f} steps/s ({hp['cpu_ms']:.2f} ms CPU/step)",
                "-",
            )
        )
        headline["headless_planning_cpu_ms_per_step"] = round(hp["cpu_ms"], 3)
    if not args.skip_realtime:
        rt = bench_realtime(args)
        figure = (
            f"p50 {rt['p50']:.2f} ms, p99 {rt['p99']:.2f} ms (max {rt['max']:.2f}, n={rt['n']})"
        )
        rows.append(("realtime 20 Hz: state -> command", figure, "-"))
        rp = bench_realtime(args, dt=0.1, planner=True)
        ok = rp["backups_per_step"] >= 1000 and rp["p99"] <= 3.0
        rows.append(("realtime 10 Hz, lane state + planner until the next state: "
                     "state -> command", f"p50 {rp['p50']:.2f} ms, p99 {rp['p99']:.2f} ms "
                     f"(max {rp['max']:.2f}, n={rp['n']}); {rp['backups_per_step']:.0f} backups "
                     "per control step", f">= 1000 backups, p99 <= 3 ms: "
                     f"{'ok' if ok else 'MISSED'}"))  # fmt: skip
        headline.update(
            {
                "realtime_20hz_p99_ms": round(rt["p99"], 3),
                "realtime_10hz_planner_p99_ms": round(rp["p99"], 3),
                "realtime_10hz_backups_per_step": round(rp["backups_per_step"]),
            }
        )
    print("| measurement | figure | target |\n|---|---|---|")
    for row in rows:
        print("| " + " | ".join(row) + " |")
    if ls is not None:
        cpu = ls["cpu_ms"]
        ctrl, sim = cpu.get("controller", float("nan")), cpu.get("sim", float("nan"))
        print(
            f"\nlockstep: {ls['steps']} steps in {ls['trials']} trials, {ls['instances']} "
            f"instances at the end; mean wall time of ControllerCore.step (from /ibrl/stats) "
            f"{ls['learner_ms']:.2f} ms"
        )
        print(f"CPU per step: controller process {ctrl:.2f} ms, simulator process {sim:.2f} ms")
        if hl is not None:
            learner = hl["learner_cpu_ms"]
            print(
                f"headless, same seed and trials ({hl['steps']} steps, {hl['instances']} "
                f"instances): ControllerCore.step (features + learner + command) {learner:.2f} "
                "ms CPU per step"
            )
            print(
                f"split of the controller process: learner {learner:.2f} ms, ROS + node "
                f"{ctrl - learner:.2f} ms per step ({100 * learner / ctrl:.0f}% learner)"
            )
    print(json.dumps(headline))


if __name__ == "__main__":
    main()
