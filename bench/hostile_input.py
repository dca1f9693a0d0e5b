"""Hostile input against every node that subscribes: a seeded stream of hostile messages built
by introspecting the message types, sent to a running node executable, while its outputs are
checked. Each node must stay alive, publish nothing non-finite or out of range, exit cleanly on
SIGINT and (the IBRL controller) leave a checkpoint that loads.

Messages: every field hostile (NaN, +-inf, +-1e308, huge and negative values, empty, huge and
non-UTF-8-looking strings, empty and 10,000-entry arrays, stale and out-of-order trial/step
numbers), and correctly paired steps (a state, its lane geometry and its reward with the same
trial and step, steps counting up) with one extreme field, so the learner itself is reached.

    .venv/bin/python bench/hostile_input.py --seconds 30            # every node, ~3.5 min
    .venv/bin/python bench/hostile_input.py --nodes controller --seconds 60 --seed 3

Ends with one JSON line: per node, messages sent, outputs seen, bad outputs, alive, exit code.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FLOATS = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1e30, -1e30, 1e6, -1e6, 0.0, -0.0,
          5e-324, 3.0]  # fmt: skip
STRINGS = ["", "x" * 100_000, "simple", "complex", "oval", "\u00e4\u00df\ufffd", "nan", " "]


def hostile_value(ftype: str, rng: np.random.Generator):
    """One hostile value of a ROS field type (introspected: msg.get_fields_and_field_types)."""
    if ftype.startswith("sequence<"):
        inner = ftype[len("sequence<") : -1].split(",")[0]
        n = int(rng.choice([0, 1, 3, 10_000]))
        return [hostile_value(inner, rng) for _ in range(min(n, 50))] * max(1, n // 50)
    if ftype in ("double", "float"):
        v = float(rng.choice(FLOATS)) if rng.random() < 0.8 else float(rng.normal(0, 1e3))
        return v if ftype == "double" or not math.isfinite(v) or abs(v) < 3e38 else math.inf
    if ftype == "boolean":
        return bool(rng.integers(2))
    if ftype == "string":
        return str(rng.choice(STRINGS))
    if ftype.startswith(("int", "uint")):
        bits = int("".join(c for c in ftype if c.isdigit()))
        half = 2 ** (bits - 1)
        lo, hi = (0, 2 * half - 1) if ftype.startswith("u") else (-half, half - 1)
        options = [lo, hi, 0, 1, lo + int(rng.integers(0, 1000))]  # Python ints: 2**64 - 1 exact
        return options[int(rng.integers(len(options)))]
    if ftype == "builtin_interfaces/Time":
        from builtin_interfaces.msg import Time

        sec = [0, 2**31 - 1, 5][int(rng.integers(3))]
        return Time(sec=sec, nanosec=int(rng.integers(0, 10**9)))
    if ftype == "std_msgs/Header":
        from std_msgs.msg import Header

        return Header(stamp=hostile_value("builtin_interfaces/Time", rng),
                      frame_id=str(rng.choice(STRINGS)))  # fmt: skip
    raise ValueError(f"no hostile value for field type {ftype!r}")


def hostile(cls, rng: np.random.Generator, base=None, fields: list[str] | None = None):
    """A message of cls: a copy of base (or a default message) with `fields` (default: every
    field) set to hostile values."""
    msg = cls() if base is None else base
    types = cls.get_fields_and_field_types()
    for name in fields if fields is not None else list(types):
        setattr(msg, name, hostile_value(types[name], rng))
    return msg


def paired_step(trial: int, step: int, rng: np.random.Generator):
    """(VehicleState, LaneGeometry, Reward, Tracking) of one plausible step, one field of one
    of them made extreme."""
    from ibrl_msgs.msg import LaneGeometry, Reward, Tracking, VehicleState

    state = VehicleState(trial=trial, step=step, trial_time=0.1 * step, dynamics="simple",
                         x=10.0, y=5.0, heading=0.1, speed=25.0)  # fmt: skip
    lane = LaneGeometry(trial=trial, step=step, track="oval", arc_length=10.0,
                        track_length=1000.0, lateral_offset=0.2, heading_error=0.01,
                        lane_width=3.6, road_half_width=3.0, target_speed=25.0,
                        curvature=0.002, preview_distance=[5.0 * i for i in range(8)],
                        preview_curvature=[0.002] * 8)  # fmt: skip
    reward = Reward(trial=trial, step=step, reward=-0.01)
    tracking = Tracking(trial=trial, step=step, gap=30.0, relative_speed=0.0, lead_speed=25.0,
                        desired_gap=30.0, time_gap=1.2, standstill_distance=2.0)  # fmt: skip
    target = [state, lane, reward, tracking][int(rng.integers(4))]
    numeric = [n for n, t in type(target).get_fields_and_field_types().items()
               if t in ("double", "float") or t.startswith("sequence<double")]  # fmt: skip
    hostile(type(target), rng, target, [str(rng.choice(numeric))])
    return state, lane, reward, tracking


@dataclass
class Target:
    """A node executable, the topics it takes (name -> message type) and what it publishes."""

    package: str
    executable: str
    inputs: dict[str, str]
    outputs: dict[str, str]
    params: list[str] = field(default_factory=list)
    paired: bool = False  # also send paired steps (nodes that step on state + lane + reward)


TARGETS = {
    "simulator": Target("highway_sim", "highway_sim_node", {"/vehicle/command": "VehicleCommand"},
                        {"/vehicle/state": "VehicleState", "/lane/geometry": "LaneGeometry"},
                        ["mode:=realtime"]),
    "handcoded": Target("highway_sim", "handcoded_controller_node",
                        {"/vehicle/state": "VehicleState", "/lane/geometry": "LaneGeometry"},
                        {"/vehicle/command": "VehicleCommand"}, paired=True),
    "tracking": Target("highway_sim", "tracking_controller_node",
                       {"/vehicle/state": "VehicleState", "/lane/geometry": "LaneGeometry",
                        "/sim/tracking": "Tracking"},
                       {"/vehicle/command": "VehicleCommand"}, paired=True),
    "controller": Target("ibrl_controller", "ibrl_controller_node",
                         {"/vehicle/state": "VehicleState", "/lane/geometry": "LaneGeometry",
                          "/sim/reward": "Reward"},
                         {"/vehicle/command": "VehicleCommand", "/ibrl/stats": "LearnerStats"},
                         paired=True),
    "planner": Target("ibrl_controller", "planner_node", {"/ibrl/transition": "Transition"},
                      {"/ibrl/planner/stats": "PlannerStats"}),
    "recorder": Target("ibrl_controller", "recorder_node",
                       {"/vehicle/state": "VehicleState", "/lane/geometry": "LaneGeometry",
                        "/sim/reward": "Reward", "/ibrl/transition": "Transition"}, {}),
}  # fmt: skip


def _finite_fields(msg) -> list[str]:
    """Names of the float fields (scalars and arrays) of msg that are not finite."""
    bad = []
    for name, ftype in type(msg).get_fields_and_field_types().items():
        v = getattr(msg, name)
        scalar = ftype in ("double", "float")
        if (scalar and not math.isfinite(v)) or (
            ftype.startswith("sequence<double") and not all(math.isfinite(x) for x in v)
        ):
            bad.append(name)
    return bad


def output_problem(topic: str, msg) -> str:
    """Why an output message is unacceptable ('' when it is fine): non-finite anywhere, or
    outside the bounds a receiver accepts (highway_sim.msg_checks)."""
    from highway_sim import msg_checks

    bad = _finite_fields(msg)
    if bad:
        return f"{topic}: non-finite {', '.join(bad)}"
    problem = msg_checks.problem(msg) if type(msg).__name__ in msg_checks.BOUNDS else ""
    return f"{topic}: {problem}" if problem else ""


@dataclass
class Report:
    node: str
    sent: int = 0
    outputs: int = 0
    bad_outputs: list[str] = field(default_factory=list)
    alive: bool = False
    exit_code: int | None = None
    rejected: int = 0  # the largest drop count the node's own stats reported
    checkpoint_loads: bool | None = None
    bag_readable: bool | None = None
    log_tail: str = ""


def _executable(t: Target) -> str:
    from ament_index_python.packages import get_package_prefix

    return str(Path(get_package_prefix(t.package)) / "lib" / t.package / t.executable)


def _planner_checkpoint(folder: Path) -> tuple[Path, list[str]]:
    """A fresh learner over the controller's default features (and those features), for a
    standalone planner."""
    from ibrl_controller.controller import ControllerCore, load_controller_config

    core = ControllerCore(load_controller_config(ROOT / "config" / "ibrl_controller.yaml"))
    path = folder / "planner_learner.npz"
    core.learner.save(path)
    return path, list(core.cfg.features)


def paired_transition(step: int, dim: int, rng: np.random.Generator):
    """A Transition of the right sizes with one extreme field (reaches the model)."""
    from ibrl_msgs.msg import Transition

    msg = Transition(trial=0, state=[0.1] * dim, action=[0.01], reward=-0.01,
                     next_state=[0.12] * dim, terminal=False)  # fmt: skip
    name = ["state", "action", "reward", "next_state"][int(rng.integers(4))]
    value = float(rng.choice(FLOATS))
    setattr(msg, name, value if name == "reward" else [value] * len(getattr(msg, name)))
    return msg


def fuzz(name: str, seconds: float, seed: int, rate_hz: float = 400.0) -> Report:
    """Run node `name` under hostile input for `seconds`; the report says how it coped. The
    caller's process must be isolated (ros_isolation.isolate) before."""
    import rclpy

    import ibrl_msgs.msg as msgs
    from highway_sim.ros import STATE_QOS as qos
    from highway_sim.ros import RosProcess

    t = TARGETS[name]
    rng = np.random.default_rng(seed)
    rep = Report(name)
    work = Path(tempfile.mkdtemp(prefix=f"hostile-{name}-"))
    params = list(t.params)
    if name == "controller":
        params += [f"checkpoint_path:={work / 'learner.npz'}", "stats_period:=1"]
    features: list[str] = []
    if name == "planner":
        checkpoint, features = _planner_checkpoint(work)
        params += [f"load_checkpoint:={checkpoint}", f"features:={features!r}"]
    if name == "recorder":
        params += [f"output_dir:={work}", "bag_name:=hostile", "topics:=['/vehicle/state', "
                   "'/lane/geometry', '/sim/reward', '/ibrl/transition']"]  # fmt: skip
    argv = [_executable(t), "--ros-args"] + [a for p in params for a in ("-p", p)]
    log = work / "node.log"
    with log.open("w") as fh:
        proc = subprocess.Popen(argv, stdout=fh, stderr=subprocess.STDOUT, env=dict(os.environ))
    process = RosProcess(handle_signals=False)
    (node,) = process.add(rclpy.create_node("hostile_publisher", context=process.context))
    executor = process.executor
    pubs = {topic: node.create_publisher(getattr(msgs, typ), topic, qos)
            for topic, typ in t.inputs.items()}  # fmt: skip

    def seen(topic):
        def on(msg):
            rep.outputs += 1
            rep.rejected = max(rep.rejected, int(getattr(msg, "rejected", 0)))
            problem = output_problem(topic, msg)
            if problem and len(rep.bad_outputs) < 20:
                rep.bad_outputs.append(problem)

        return on

    for topic, typ in t.outputs.items():
        node.create_subscription(getattr(msgs, typ), topic, seen(topic), qos)
    try:
        deadline = time.monotonic() + 15.0  # wait for the node to come up and match
        while time.monotonic() < deadline and proc.poll() is None:
            if all(p.get_subscription_count() > 0 for p in pubs.values()):
                break
            executor.spin_once(timeout_sec=0.05)
        end = time.monotonic() + seconds
        trial, step = 0, 0
        while time.monotonic() < end and proc.poll() is None:
            if features and rng.random() < 0.5:
                step += 1
                pubs["/ibrl/transition"].publish(paired_transition(step, len(features), rng))
                rep.sent += 1
            elif t.paired and rng.random() < 0.5:
                step += 1
                if rng.random() < 0.02:
                    trial, step = trial + 1, 0
                for m in paired_step(trial, step, rng):
                    topic = {"VehicleState": "/vehicle/state", "LaneGeometry": "/lane/geometry",
                             "Reward": "/sim/reward", "Tracking": "/sim/tracking"}[
                                 type(m).__name__]  # fmt: skip
                    if topic in pubs:
                        pubs[topic].publish(m)
                        rep.sent += 1
            else:
                topic = list(pubs)[int(rng.integers(len(pubs)))]
                pubs[topic].publish(hostile(getattr(msgs, t.inputs[topic]), rng))
                rep.sent += 1
            executor.spin_once(timeout_sec=1.0 / rate_hz)
        settle = time.monotonic() + 1.0
        while time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.05)
        rep.alive = proc.poll() is None
    finally:
        if proc.poll() is None:
            proc.send_signal(2)
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        rep.exit_code = proc.returncode
        process.close()
    rep.log_tail = "\n".join(log.read_text(errors="replace").splitlines()[-5:])
    if name == "controller":
        from ibrl_controller.learner import IBRLLearner

        try:
            IBRLLearner.load(work / "learner.npz")
            rep.checkpoint_loads = True
        except Exception as exc:
            rep.checkpoint_loads = False
            rep.log_tail += f"\ncheckpoint: {exc}"
    if name == "recorder":
        from ibrl_controller.bag.reader import BagReader

        try:
            with BagReader(work / "hostile") as bag:
                rep.bag_readable = sum(1 for _ in bag.messages()) > 0
        except Exception as exc:
            rep.bag_readable = False
            rep.log_tail += f"\nbag: {exc}"
    return rep


def report_problems(rep: Report) -> list[str]:
    """What is wrong with a node's run ([] when it coped)."""
    out = list(rep.bad_outputs)
    if not rep.alive:
        out.append(f"{rep.node} died under hostile input: {rep.log_tail}")
    if rep.exit_code not in (0, None):
        out.append(f"{rep.node} exited {rep.exit_code} on SIGINT: {rep.log_tail}")
    if rep.checkpoint_loads is False or rep.bag_readable is False:
        out.append(f"{rep.node}: {rep.log_tail}")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--nodes", nargs="+", default=list(TARGETS), choices=list(TARGETS))
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT / "src" / "ibrl_controller"))
    from ibrl_controller.ros_isolation import isolate

    isolate()
    summary, failed = {}, False
    for i, name in enumerate(args.nodes):
        cpu = time.process_time()
        rep = fuzz(name, args.seconds, args.seed + i)
        problems = report_problems(rep)
        failed |= bool(problems)
        print(f"{name}: sent {rep.sent}, outputs {rep.outputs}, alive {rep.alive}, exit "
              f"{rep.exit_code}, problems {problems or 'none'}", flush=True)  # fmt: skip
        summary[f"{name}_messages_sent"] = rep.sent
        summary[f"{name}_bad_outputs"] = len(rep.bad_outputs)
        summary[f"{name}_rejected_in_stats"] = rep.rejected
        summary[f"{name}_survived"] = not problems
        summary[f"{name}_publisher_cpu_s"] = round(time.process_time() - cpu, 1)
    print(json.dumps(summary))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
