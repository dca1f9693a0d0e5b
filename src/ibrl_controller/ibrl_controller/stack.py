"""Run the whole stack as ROS 2 nodes in separate processes, and watch it.

    recorder_node (optional)  -> bags/<name>/        started first, so it sees every topic
    highway_sim_node          lockstep, the trial schedule, max_trials = N
    ibrl_controller_node      the learner (+ the planner composed in the same process),
                              started last: in lockstep nothing moves until it answers, so
                              the monitor has matched the simulator's /sim/trial_result first
                              (a short first trial's result is never missed)

The executables are found as `ros2 run` finds them (ament index prefix, lib/<pkg>/<exe>).
This process runs a monitor node that follows /sim/trial_result and /ibrl/stats for the
progress display, and stops the stack (SIGINT, then SIGKILL after a grace period) when the
N-th trial ends, on Ctrl-C, or when a node dies.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from ibrl_controller.ros_isolation import isolate


def die_with_parent() -> None:
    """In the child, before exec: get SIGTERM when the parent dies (Linux prctl), so a
    killed `ibrl run` never leaves nodes behind."""
    import ctypes

    PR_SET_PDEATHSIG = 1
    ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def ros2_run_argv(pkg: str, exe: str) -> list[str]:
    from ament_index_python.packages import get_package_prefix

    path = Path(get_package_prefix(pkg)) / "lib" / pkg / exe
    if not path.is_file():
        raise FileNotFoundError(f"{pkg}/{exe} not found at {path}: run scripts/setup.sh")
    return [str(path)]


def ros_args(params_files, params: dict) -> list[str]:
    """--ros-args with parameter files (a path, a list of paths or None) and -p overrides."""
    argv = ["--ros-args"]
    files = params_files if isinstance(params_files, list | tuple) else [params_files]
    for path in files:
        if path:
            argv += ["--params-file", str(path)]
    for name, value in params.items():
        argv += ["-p", f"{name}:={_ros_value(value)}"]
    return argv


def _ros_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple):
        return "[" + ",".join(_ros_value(v) for v in value) + "]"
    if isinstance(value, str):
        return f"'{value}'" if value else "''"
    return repr(value)


@dataclass
class StackSpec:
    trials: int
    tracks: list[str]
    speeds: list[float]
    dynamics: str = "simple"
    trial_time: float = 200.0
    seed: int = 0
    order: str = "cycle"
    controller_config: str = ""
    controller_params: dict = field(default_factory=dict)
    sim_config: str = ""
    record: bool = True
    bag_dir: str = "bags"
    bag_name: str = ""
    checkpoint: str = ""  # where the controller saves its learner
    load_checkpoint: str = ""
    mode: str = "lockstep"
    planner: str = ""  # a planning strategy composes planner_node with the controller
    planner_config: str = ""  # its parameter file (config/planner.yaml)


@dataclass
class StackProcess:
    name: str
    proc: subprocess.Popen
    log: Path

    def reason(self) -> str:
        """The node's own last word: the last log line that is not a ROS log record (a node
        main prints its one-line reason to stderr before exiting 2)."""
        try:
            lines = self.log.read_text(errors="replace").splitlines()
        except OSError:
            return ""
        said = [ln.strip() for ln in lines if ln.strip() and not ln.lstrip().startswith("[")]
        starts = [i for i, ln in enumerate(said) if re.match(r"^[\w.-]+: ", ln)]
        if starts:  # "<prog>: <reason>", possibly continued on the following lines
            return " ".join(said[starts[-1] :])
        return said[-1] if said else (lines[-1].strip() if lines else "")


class Stack:
    """Starts the processes of a StackSpec; `stop()` ends them all."""

    def __init__(self, spec: StackSpec, log_dir: Path):
        self.spec = spec
        self.log_dir = log_dir
        self.processes: list[StackProcess] = []
        self.domain = isolate()

    def _start(self, name: str, argv: list[str]) -> None:
        log = self.log_dir / f"{name}.log"
        fh = open(log, "w")  # noqa: SIM115 - closed with the process
        proc = subprocess.Popen(argv, stdout=fh, stderr=subprocess.STDOUT, env=dict(os.environ),
                                preexec_fn=die_with_parent)  # fmt: skip
        self.processes.append(StackProcess(name, proc, log))

    def start(
        self,
        wait_recorder: Callable[[], bool] | None = None,
        wait_sim: Callable[[], bool] | None = None,
    ) -> None:
        """Start recorder, simulator, controller; `wait_recorder` / `wait_sim` are called
        after the first two are started (e.g. to wait until the monitor sees them)."""
        s = self.spec
        if s.record:
            self._start("recorder", ros2_run_argv("ibrl_controller", "recorder_node") + ros_args(
                None, {"output_dir": s.bag_dir, "bag_name": s.bag_name}))  # fmt: skip
            if wait_recorder:
                wait_recorder()
        sim = {"mode": s.mode, "max_trials": s.trials, "schedule_tracks": s.tracks,
               "schedule_speeds": [float(v) for v in s.speeds], "schedule_order": s.order,
               "track": s.tracks[0], "speed": float(s.speeds[0]), "dynamics": s.dynamics,
               "max_trial_time": float(s.trial_time), "seed": s.seed}  # fmt: skip
        self._start("sim", ros2_run_argv("highway_sim", "highway_sim_node")
                    + ros_args(s.sim_config, sim))  # fmt: skip
        if wait_sim:
            wait_sim()
        controller = {"seed": s.seed, "checkpoint_path": s.checkpoint,
                      "load_checkpoint": s.load_checkpoint, **s.controller_params}  # fmt: skip
        if s.record:
            controller["wait_for_nodes"] = ["recorder"]
        files, flags = [s.controller_config], []
        if s.planner:
            files.append(self._planner_params())
            flags = ["--planner"]
        self._start("controller", ros2_run_argv("ibrl_controller", "ibrl_controller_node")
                    + flags + ros_args(files, controller))  # fmt: skip

    def _planner_params(self) -> Path:
        """config/planner.yaml with the chosen strategy, in the run folder."""
        import yaml

        data = yaml.safe_load(Path(self.spec.planner_config).read_text())
        data["planner_node"]["ros__parameters"]["strategy"] = self.spec.planner
        path = self.log_dir / "planner_params.yaml"
        path.write_text(yaml.safe_dump(data, sort_keys=False))
        return path

    def dead(self) -> list[StackProcess]:
        return [p for p in self.processes if p.proc.poll() is not None]

    def stop(self, grace: float = 15.0) -> dict[str, int]:
        """SIGINT in reverse start order (the recorder last, so it gets everything)."""
        for p in reversed(self.processes):
            if p.proc.poll() is None:
                p.proc.send_signal(signal.SIGINT)
            deadline = time.monotonic() + grace
            while p.proc.poll() is None and time.monotonic() < deadline:
                time.sleep(0.05)
            if p.proc.poll() is None:
                p.proc.kill()
                p.proc.wait()
        return {p.name: p.proc.returncode for p in self.processes}


class StackMonitor:
    """In-process node: trial results and learner statistics for the progress display."""

    def __init__(self, on_trial: Callable, on_stats: Callable | None = None):
        import rclpy

        from highway_sim.ros import STATE_QOS, RosProcess
        from ibrl_msgs.msg import LearnerStats, TrialResult

        # the CLI answers Ctrl-C itself (it stops the stack): no signal handlers here
        self.process = RosProcess(executor="single", handle_signals=False)
        (self.node,) = self.process.add(
            rclpy.create_node("ibrl_stack_monitor", context=self.process.context)
        )
        self.node.create_subscription(TrialResult, "/sim/trial_result", on_trial, STATE_QOS)
        if on_stats:
            self.node.create_subscription(LearnerStats, "/ibrl/stats", on_stats, STATE_QOS)

    def topic_types(self) -> dict[str, list[str]]:
        return dict(self.node.get_topic_names_and_types())

    def wait_for(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Spin until predicate() or timeout; its final value."""
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline:
            self.spin_once(0.05)
        return bool(predicate())

    def sees_node(self, name_part: str) -> bool:
        return any(name_part in n for n in self.node.get_node_names())

    def sees_publisher(self, topic: str) -> bool:
        return self.node.count_publishers(topic) > 0

    def spin_once(self, timeout: float = 0.1) -> None:
        self.process.spin_once(timeout)

    def close(self) -> None:
        self.process.close()
