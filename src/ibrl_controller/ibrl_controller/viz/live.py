"""The live logger the stack calls per control step and per trial.

    viz = LiveViz(mode="save", path="runs/train.rrd")   # or "spawn" / "serve"
    viz.log_road(centre, left, right)
    for each step:  viz.log_step(t, trial, step, x=..., y=..., heading=..., ...)
    at trial end:   viz.log_trial(trial, t, total_reward, "off_road", steps=...)
    every N trials: viz.log_q_memory(X, Q, names, axes=(0, 1, 2), sim_time=t)
    viz.close()

A step only appends numbers to Python lists (about a microsecond); every `flush_steps` steps
or `flush_interval` seconds, and at each trial end, the buffers go out as columns through the
same functions as the bag converter (drive.py). Not thread-safe: call it from one thread.

Modes: "save" writes `path` (.rrd); "spawn" starts the native viewer (needs a display);
"serve" starts `rerun --serve-web` bound to 127.0.0.1 and prints the web viewer's URL. With
"spawn" or "serve", `path` (optional) also saves the recording.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import socket
import subprocess
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from urllib.parse import quote

import numpy as np
import rerun as rr

from ibrl_controller.stack import die_with_parent
from ibrl_controller.viz import drive, qviz
from ibrl_controller.viz.blueprint import default_blueprint, log_world_frame

MODES = ("save", "spawn", "serve")
LOCALHOST = "127.0.0.1"

_STATE_KEYS = ("sim_time", "trial", "x", "y", "heading", "speed", "steering_angle")
_LANE_KEYS = ("sim_time", "trial", "lateral_offset", "heading_error")


def rerun_executable() -> str:
    """The `rerun` binary that ships with the SDK (package rerun_cli), else the one on PATH.

    Not the venv's `bin/rerun`: that is a Python wrapper that runs the binary as a child, so
    terminating it would leave the viewer or web server running."""
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin:
        binary = Path(spec.origin).parent / "rerun"
        if binary.is_file():
            return str(binary)
    found = shutil.which("rerun")
    if not found:
        raise RuntimeError("the `rerun` executable was not found (is rerun-sdk installed?)")
    return found


def free_port(host: str = LOCALHOST) -> int:
    """A TCP port that is free on `host` now (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def web_viewer_url(web_port: int, grpc_port: int, host: str = LOCALHOST) -> str:
    """The URL that opens the web viewer on `web_port` connected to the gRPC proxy."""
    proxy = f"rerun+http://{host}:{grpc_port}/proxy"
    return f"http://{host}:{web_port}/?url={quote(proxy, safe='')}"


def start_web_server(
    web_port: int | None = None,
    grpc_port: int | None = None,
    rrd: str | os.PathLike | None = None,
    timeout: float = 20.0,
) -> tuple[subprocess.Popen, str, str]:
    """Start `rerun --serve-web` bound to 127.0.0.1 only (optionally serving the recording
    `rrd`); wait until it accepts connections. Returns (process, web URL, gRPC proxy URL)."""
    web_port = web_port or free_port()
    grpc_port = grpc_port or free_port()
    cmd = [
        rerun_executable(),
        "--serve-web",
        "--bind",
        LOCALHOST,
        "--web-viewer-port",
        str(web_port),
        "--port",
        str(grpc_port),
    ]
    if rrd is not None:
        cmd.append(str(rrd))
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, preexec_fn=die_with_parent
    )  # a killed caller leaves no server behind
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
            raise RuntimeError(f"rerun --serve-web exited with {proc.returncode}: {err[-500:]}")
        if all(_accepts(LOCALHOST, p) for p in (web_port, grpc_port)):
            proc.stderr.close()
            return (
                proc,
                web_viewer_url(web_port, grpc_port),
                f"rerun+http://{LOCALHOST}:{grpc_port}/proxy",
            )
        time.sleep(0.05)
    proc.terminate()
    raise RuntimeError(
        f"rerun --serve-web did not listen on ports {web_port}/{grpc_port} within {timeout} s"
    )


def _accepts(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host, port), timeout=0.2):
            return True
    except OSError:
        return False


def has_display() -> bool:
    """Whether a native viewer window could open (X11 or Wayland)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class _Buffer:
    """Named columns of Python lists; appends are cheap, `take` returns numpy arrays."""

    def __init__(self, keys: Sequence[str]):
        self.keys = tuple(keys)
        self.lists: dict[str, list] = {k: [] for k in self.keys}

    def __len__(self) -> int:
        return len(self.lists[self.keys[0]])

    def append(self, *values) -> None:
        for key, value in zip(self.keys, values):
            self.lists[key].append(value)

    def take(self) -> dict[str, np.ndarray]:
        cols = {k: np.asarray(v) for k, v in self.lists.items()}
        self.lists = {k: [] for k in self.keys}
        return cols


class LiveViz:
    """Buffered live logging of a running stack to Rerun (see the module docstring).

    mode:            "save" (to `path`), "spawn" (native viewer) or "serve" (web viewer on
                     127.0.0.1; `url` holds the address to open).
    flush_interval:  [s] send buffered columns at least this often (checked at each step).
    flush_steps:     send after this many buffered steps.
    """

    def __init__(
        self,
        mode: str = "save",
        path: str | os.PathLike | None = None,
        *,
        app_id: str = "ibrl",
        recording_name: str | None = None,
        flush_interval: float = 0.5,
        flush_steps: int = 200,
        web_port: int | None = None,
        grpc_port: int | None = None,
        style: drive.DriveStyle | None = None,
        action_names: Sequence[str] = ("steering",),
    ):
        if mode not in MODES:
            raise ValueError(f"mode: expected one of {MODES}, got {mode!r}")
        if mode == "save" and path is None:
            raise ValueError("path: mode 'save' needs a .rrd path")
        if path is not None and Path(path).suffix != ".rrd":
            raise ValueError(f"path: expected a .rrd path, got {str(path)!r}")
        if flush_interval <= 0 or flush_steps < 1:
            raise ValueError("flush_interval must be > 0 and flush_steps >= 1")
        if mode == "spawn" and not has_display():
            raise RuntimeError(
                "mode 'spawn': no display (DISPLAY/WAYLAND_DISPLAY unset); "
                "use mode 'serve' (web viewer) or 'save'"
            )
        self.mode, self.path = mode, None if path is None else Path(path)
        self.flush_interval, self.flush_steps = float(flush_interval), int(flush_steps)
        self.style = style or drive.DriveStyle()
        self.url: str | None = None
        self._server: subprocess.Popen | None = None
        self.rec = drive.new_recording(app_id, recording_name)
        blueprint = default_blueprint(action_names)
        sinks = []
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(self.path)))
        if mode == "serve":
            self._server, self.url, proxy = start_web_server(web_port, grpc_port)
            sinks.append(rr.GrpcSink(proxy))
            print(f"Rerun web viewer: {self.url}", flush=True)
        elif mode == "spawn":
            self.rec.spawn(connect=False)  # start the viewer; the sink below connects to it
            sinks.append(rr.GrpcSink())
        self.rec.set_sinks(*sinks, default_blueprint=blueprint)
        log_world_frame(self.rec)
        drive.log_series_styles(self.rec, *drive.ALL_PLOTS)
        drive.log_vehicle_style(self.rec, self.style)
        self._trail = drive.TrailBuilder(self.style)
        self._state = _Buffer(_STATE_KEYS)
        self._lane = _Buffer(_LANE_KEYS)
        self._target = _Buffer(("sim_time", "trial", "target_speed"))
        self._command = _Buffer(("sim_time", "trial", "steering_angle"))
        self._reward = _Buffer(("sim_time", "trial", "reward"))
        self._trials = _Buffer(
            (
                "sim_time",
                "trial",
                "total_reward",
                "termination_reason",
                "steps",
                "duration",
                "rms_lateral_error",
            )
        )
        self._learner = _Buffer(
            (
                "sim_time",
                "trial",
                "instance_count",
                "td_error",
                "epsilon",
                "alpha",
                "q_estimate",
                "step_time",
            )
        )
        self._planner = _Buffer(
            ("sim_time", "updates", "queue_length", "model_error", "budget_used")
        )
        self._supervisor = _Buffer(
            ("sim_time", "trial", "intervene", "takeover", "time_to_edge", "reason",
             "trial_interventions")
        )  # fmt: skip
        self._last_flush = time.monotonic()
        self.steps_logged = 0
        self.flushes = 0
        self._closed = False

    # -- per step ---------------------------------------------------------------------------

    def log_step(
        self,
        sim_time: float,
        trial: int,
        step: int,
        *,
        x: float,
        y: float,
        heading: float,
        speed: float,
        lateral_offset: float,
        heading_error: float,
        steering: float,
        steering_command: float | None = None,
        reward: float | None = None,
        target_speed: float | None = None,
    ) -> None:
        """One control step: pose [m, rad], speed [m/s], lane errors [m, rad], actual and
        commanded steering [rad], the reward r of the step (None on a trial's first state)."""
        self._state.append(sim_time, trial, x, y, heading, speed, steering)
        self._lane.append(sim_time, trial, lateral_offset, heading_error)
        if target_speed is not None:
            self._target.append(sim_time, trial, target_speed)
        if steering_command is not None:
            self._command.append(sim_time, trial, steering_command)
        if reward is not None:
            self._reward.append(sim_time, trial, reward)
        self.steps_logged += 1
        if len(self._state) >= self.flush_steps or (
            time.monotonic() - self._last_flush >= self.flush_interval
        ):
            self.flush()

    def log_learner(
        self,
        sim_time: float,
        trial: int,
        *,
        instances: int,
        td_error: float,
        epsilon: float,
        step_time: float,
        alpha: float = float("nan"),
        q_estimate: float = float("nan"),
    ) -> None:
        """Learner statistics (as LearnerStats): instance count, TD error E, ε, α, Q(s,a) and
        the wall time of the learning step [s]."""
        self._learner.append(
            sim_time, trial, instances, td_error, epsilon, alpha, q_estimate, step_time
        )

    def log_planner(
        self,
        sim_time: float,
        *,
        updates: int,
        queue_length: int,
        model_error: float,
        budget_used: float,
    ) -> None:
        """Planner statistics (as PlannerStats)."""
        self._planner.append(sim_time, updates, queue_length, model_error, budget_used)

    def log_supervisor(
        self,
        sim_time: float,
        trial: int,
        *,
        intervene: bool,
        takeover: bool,
        time_to_edge: float,
        reason: str,
        trial_interventions: int,
    ) -> None:
        """A safety-supervisor decision (as SupervisorEvent)."""
        self._supervisor.append(sim_time, trial, float(intervene), takeover, time_to_edge,
                                reason, trial_interventions)  # fmt: skip

    # -- per trial and occasional -----------------------------------------------------------

    def log_trial(
        self,
        trial: int,
        sim_time: float,
        total_reward: float,
        termination_reason: str,
        *,
        steps: int = 0,
        duration: float = float("nan"),
        rms_lateral_error: float = float("nan"),
    ) -> None:
        """A finished trial (as TrialResult); flushes, so the viewer shows it at once."""
        self._trials.append(
            sim_time, trial, total_reward, termination_reason, steps, duration, rms_lateral_error
        )
        self.flush()

    def log_road(
        self,
        centre: np.ndarray,
        left: np.ndarray,
        right: np.ndarray,
        *,
        sim_time: float | None = None,
        closed: bool = True,
    ) -> None:
        """The road: centreline and edges as (n, 2) arrays [m] (static when sim_time is None)."""
        drive.send_road(self.rec, centre, left, right, sim_time, closed, self.style)

    def log_q_memory(
        self,
        X: np.ndarray,
        Q: np.ndarray,
        axis_names: Sequence[str],
        axes: Sequence[int] = (0, 1, 2),
        *,
        sim_time: float | None = None,
        trial: int | None = None,
        q_range: tuple[float, float] | None = None,
    ) -> dict[str, np.ndarray]:
        """The instance memory as a point cloud coloured by Q (qviz.log_q_memory)."""
        return qviz.log_q_memory(
            self.rec, X, Q, axis_names, axes, sim_time, trial=trial, q_range=q_range
        )

    def log_policy_slice(
        self,
        greedy_fn: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
        grid_axes: Sequence[int],
        ranges: Sequence[Sequence[float]],
        fixed_state: np.ndarray,
        *,
        sim_time: float | None = None,
        trial: int | None = None,
        **kwargs,
    ) -> qviz.PolicySlice:
        """The greedy policy and max Q over a 2-D state slice (qviz.log_policy_slice)."""
        return qviz.log_policy_slice(
            self.rec, greedy_fn, grid_axes, ranges, fixed_state, sim_time, trial=trial, **kwargs
        )

    # -- sending ----------------------------------------------------------------------------

    def flush(self) -> None:
        """Send everything buffered, as one column batch per entity."""
        rec = self.rec
        if len(self._state):
            drive.send_vehicle(rec, self._state.take(), self.style, self._trail)
        for buf, send in (
            (self._lane, drive.send_lane),
            (self._target, drive.send_lane),
            (self._command, drive.send_command),
            (self._reward, drive.send_reward),
            (self._trials, drive.send_trials),
            (self._learner, drive.send_learner),
            (self._planner, drive.send_planner),
            (self._supervisor, drive.send_supervisor),
        ):
            if len(buf):
                send(rec, buf.take())
        self._last_flush = time.monotonic()
        self.flushes += 1

    def close(self) -> None:
        """Flush, finish the current trial's path, close the sinks (the .rrd is complete
        afterwards) and stop a web server this logger started."""
        if self._closed:
            return
        self._closed = True
        self.flush()
        self._trail.finish(self.rec)
        self.rec.flush()
        self.rec.disconnect()
        if self._server is not None:
            self._server.terminate()
            try:
                self._server.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self._server.kill()
                self._server.wait()

    def __enter__(self) -> LiveViz:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
