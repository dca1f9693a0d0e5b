"""Lockstep round trips per second through real DDS: highway_sim_node <-> hand-coded controller.

    source scripts/env.sh
    .venv/bin/python bench/bench_sim_lockstep.py [--steps 1000] [--runs 5] [--skip-inprocess]

Each configuration runs with both executors the executables offer (`--executor events`, the
default, and `--executor single`).

A round trip is one control step: the simulator publishes state, lane geometry, reward and
/clock, the controller pairs state + lane and answers with a command, the simulator steps.

Processes: the two executables run as separate processes (as `ros2 run` would start them) in
a private ROS_DOMAIN_ID on loopback. Each "run" is one trial of exactly --steps steps
(max_trial_time = steps * dt, on the open `straight` track so no trial leaves the road); this
script only listens to /sim/trial_result and times consecutive results, so it adds nothing to
the loop. The first trial received (discovery, start-up) is not counted. Each interval includes the
terminal ack and the reset of the next trial, as a training run would.

In-process: both nodes in one executor in this process (no inter-process
transport, but still DDS), for comparison.

Target: >= 500 round trips/s between processes. Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LIB = Path(sys.prefix) / "lib" / "highway_sim"
TARGET = 500.0
DT = 0.1


def isolate() -> None:
    """A private domain on loopback, logs in a temporary directory (before rclpy starts)."""
    sys.path.insert(0, str(REPO / "test"))
    import ros_harness

    ros_harness.isolate_process()


def sim_params(steps: int, trials: int) -> list[str]:
    params = {
        "track": "straight",
        "speed": 25.0,
        "dt": DT,
        "max_trial_time": steps * DT,
        "max_trials": trials,
        "random_start": False,
    }
    return [f"{k}:={v}" for k, v in params.items()]


def executable(name: str) -> list[str]:
    path = LIB / name
    if path.exists():
        return [str(path)]
    module = {"highway_sim_node": "sim_node", "handcoded_controller_node": "handcoded_node"}
    return [sys.executable, "-m", f"highway_sim.{module[name]}"]


def rates_from_results(stamps: list[float], steps: int) -> list[float]:
    """Round trips per wall second between consecutive trial results (the first is warm-up)."""
    return [steps / (b - a) for a, b in itertools.pairwise(stamps)]


def bench_processes(
    steps: int, runs: int, timeout: float, executor: str = "events"
) -> tuple[list[float], float]:
    """(rates of each counted trial, CPU seconds of the two child processes per counted step)."""
    import rclpy

    from highway_sim.ros import STATE_QOS, RosProcess
    from ibrl_msgs.msg import TrialResult
    from ros_harness import ros_env

    process = RosProcess(handle_signals=False)
    (node,) = process.add(rclpy.create_node("bench_listener", context=process.context))
    stamps: list[float] = []
    steps_seen: list[int] = []
    cpu: list[float] = []  # CPU seconds of both children at each result

    def on_result(msg) -> None:
        stamps.append(time.perf_counter())
        steps_seen.append(msg.steps)
        cpu.append(_cpu_seconds(sim.pid) + _cpu_seconds(ctrl.pid))

    node.create_subscription(TrialResult, "/sim/trial_result", on_result, STATE_QOS)
    ros_args = [
        "--executor",
        executor,
        "--ros-args",
        "--params-file",
        str(REPO / "config" / "highway_sim.yaml"),
    ]
    for p in sim_params(steps, 0):  # run until stopped: the listener may miss the first result
        ros_args += ["-p", p]
    env = ros_env()
    log = tempfile.TemporaryFile(mode="w+")  # noqa: SIM115 - read on failure, then dropped
    ctrl = subprocess.Popen([*executable("handcoded_controller_node"), "--executor", executor],
                            env=env, stdout=log,
                            stderr=subprocess.STDOUT)  # fmt: skip
    sim = subprocess.Popen(executable("highway_sim_node") + ros_args, env=env, stdout=log,
                           stderr=subprocess.STDOUT)  # fmt: skip
    try:
        deadline = time.monotonic() + timeout
        while len(stamps) < runs + 1 and time.monotonic() < deadline:
            process.spin_once(0.1)
    finally:
        for proc in (sim, ctrl):
            proc.send_signal(2)
        for proc in (sim, ctrl):
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
        process.close()
    if len(stamps) < runs + 1:
        log.seek(0)
        raise SystemExit(f"only {len(stamps)} trials finished in {timeout} s:\n{log.read()}")
    if any(s != steps for s in steps_seen):
        raise SystemExit(f"a trial ended early (steps {steps_seen}): not a clean benchmark")
    return rates_from_results(stamps, steps), (cpu[-1] - cpu[0]) / (steps * runs)


def _cpu_seconds(pid: int) -> float:
    """user + system CPU time of a live process (Linux /proc)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def bench_in_process(steps: int, runs: int, timeout: float, executor: str) -> list[float]:
    import rclpy

    from highway_sim.handcoded_node import HandcodedControllerNode
    from highway_sim.ros import STATE_QOS, RosProcess
    from highway_sim.sim_node import HighwaySimNode
    from ibrl_msgs.msg import TrialResult

    process = RosProcess(executor=executor, handle_signals=False)
    context = process.context
    stamps: list[float] = []
    overrides = []
    for p in sim_params(steps, runs + 1):
        name, value = p.split(":=")
        overrides.append(rclpy.parameter.Parameter(name, value=_typed(value)))
    ctrl = HandcodedControllerNode(context=context)
    sim = HighwaySimNode(context=context, parameter_overrides=overrides)
    listener = rclpy.create_node("bench_listener", context=context)
    listener.create_subscription(
        TrialResult, "/sim/trial_result", lambda m: stamps.append(time.perf_counter()), STATE_QOS
    )
    process.add([ctrl, sim, listener])
    try:
        deadline = time.monotonic() + timeout
        while len(stamps) < runs + 1 and time.monotonic() < deadline:
            process.spin_once(0.1)
    finally:
        process.close()
    return rates_from_results(stamps, steps)


def _typed(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return {"True": True, "False": False}.get(text, text)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000, help="steps per run (one trial)")
    parser.add_argument("--runs", type=int, default=5, help="counted runs (plus one warm-up)")
    parser.add_argument("--timeout", type=float, default=120.0, help="[s] per configuration")
    parser.add_argument("--skip-inprocess", action="store_true")
    args = parser.parse_args()
    isolate()
    if shutil.which("nproc"):
        print(f"cores: {os.cpu_count()}, load average: {os.getloadavg()[0]:.1f}")
    print(f"{args.runs} runs of {args.steps} lockstep steps (+1 warm-up run)\n")
    rows = []
    for executor in ("events", "single"):
        rates, cpu_per_step = bench_processes(args.steps, args.runs, args.timeout, executor)
        rows.append((f"separate processes, {executor}", rates, cpu_per_step))
    if not args.skip_inprocess:
        for executor in ("events", "single"):
            rates = bench_in_process(args.steps, args.runs, args.timeout, executor)
            rows.append((f"one process, {executor}", rates, None))
    print("| configuration (executor) | round trips/s, median | min-max | CPU ms/step | target |")
    print("|---|---|---|---|---|")
    for name, r, cpu in rows:
        med = statistics.median(r)
        mark = ("ok" if med >= TARGET else "MISSED") if "separate" in name else "-"
        cpu_text = f"{cpu * 1e3:.2f}" if cpu is not None else "-"
        print(f"| {name} | {med:,.0f} | {min(r):,.0f}-{max(r):,.0f} | {cpu_text} | {mark} |")
    print("\nCPU ms/step: user + system time of the simulator and controller processes together.")
    print("'events' is the executables' default (rclpy EventsExecutor); 'single' is")
    print("SingleThreadedExecutor (`--executor single`).")
    headline = {f"round_trips_per_s@{name.replace(', ', '_').replace(' ', '_')}":
                round(statistics.median(r)) for name, r, _ in rows}  # fmt: skip
    print(json.dumps(headline))


if __name__ == "__main__":
    main()
