"""The experiment runner every sweep in bench/experiments uses (issue 19), on Ray.

A sweep is a list of runs (learner x seed x cell), each a `Run`: a key (its result file's name),
a module-level function and its arguments. Every run is one Ray task; its result is written to
`<folder>/<key>.json` (temporary file + rename) the moment it arrives, so a sweep that stops,
fails or is killed keeps every finished run, and the same command started again skips them and
runs only the others (`--fresh` starts over). A result file is only reused when it was made
from the very same arguments (a fingerprint of them is stored in it); a damaged file is
reported, kept as `<key>.json.corrupt`, and its run runs again. A run that raises is reported
with its traceback (also in `<key>.failed.txt`); the others go on. A run made with
`checkpoint_every=N` gets a `Checkpoint` and saves its whole state every N trials
(`<key>.<fingerprint>.ckpt`); started again after a kill it continues from there, bit for bit
the run it would have been.

The arguments of every run are serialised when the run is submitted (the scripts resolve their
parameter files into plain dicts first), so a configuration file edited during a sweep cannot
reach a run already submitted.

Without `--address` Ray starts inside the script (embedded, `--workers` CPUs, one run per CPU,
nothing to start by hand); `--address HOST:PORT` joins a cluster started with
`ray start --head` (docs/experiments.md). The results are always written on the machine that
runs the script.
"""

from __future__ import annotations

import argparse
import contextlib
import glob
import hashlib
import importlib
import json
import logging
import os
import re
import socket
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
# what a Ray worker imports from: the experiment scripts and the packages' sources (a cluster
# node needs the same checkout at the same path, docs/experiments.md)
WORKER_PATH = (HERE, ROOT / "bench", ROOT / "src" / "highway_sim", ROOT / "src" / "ibrl_controller")
FORMAT, FORMAT_VERSION = "ibrl-run-result", 1
# options that say where and how a sweep runs, or what is done with its results, not what a
# run computes: left out of every run's fingerprint (moving to a cluster keeps the finished runs)
NOT_RUN_INPUTS = frozenset({"workers", "address", "fresh", "out_dir", "checkpoint_every",
                            "replot", "title", "table", "command"})  # fmt: skip
PROBE_TIMEOUT_S = 10.0  # ray.init retries an unreachable head for minutes; this is the deadline
KEY = re.compile(r"^[A-Za-z0-9_.@=+-]+$")
ANSI = re.compile(r"\x1b\[[0-9;]*m")


class SweepError(Exception):
    """Bad input that stops a sweep before it starts (one line, exit status 2)."""


class SweepFailed(Exception):
    """Some runs raised; the message names them (their tracebacks were printed)."""


# ---- what the scripts describe -------------------------------------------------------------
@dataclass(frozen=True)
class Run:
    """One run of a sweep: `fn(*args)` in a Ray worker, its JSON-able result saved as `key`;
    with checkpoint_every > 0, `fn(*args, checkpoint=Checkpoint(...))`."""

    key: str
    fn: Callable[..., object]
    args: tuple
    checkpoint_every: int = 0  # trials between checkpoints of the run's state (0: none)
    # options of the script that only choose which runs the sweep has (--seeds, --learners:
    # each run gets its own seed and learner as arguments), so adding seeds keeps the others
    selectors: frozenset[str] = frozenset()

    def fingerprint(self) -> str:
        """sha256 of the function's name and the run's inputs (NOT_RUN_INPUTS and the
        selectors left out of argparse namespaces)."""
        fn = importable(self.fn)
        skip = NOT_RUN_INPUTS | self.selectors
        text = json.dumps([f"{fn.__module__}.{fn.__qualname__}", _inputs(self.args, skip)],
                          sort_keys=True, default=repr)  # fmt: skip
        return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class SweepOptions:
    """Where a sweep runs: embedded Ray with `workers` CPUs, or the cluster at `address`."""

    workers: int
    address: str | None = None
    fresh: bool = False


def add_arguments(parser: argparse.ArgumentParser, workers: int | None = None) -> None:
    """--workers (local CPUs), --address (a cluster) and --fresh, the same in every script."""
    parser.add_argument("--workers", type=int, default=workers or os.cpu_count() or 1,
                        help="CPUs of the embedded Ray instance (one run each; not with "
                        "--address)")  # fmt: skip
    parser.add_argument("--address", metavar="HOST:PORT",
                        help="join the Ray cluster whose head listens there (`ray start --head` "
                        "prints it); default: a Ray instance inside this script")  # fmt: skip
    parser.add_argument(
        "--fresh",
        action="store_true",
        help="discard the saved results of finished runs and run them all",
    )


def add_checkpoint_argument(parser, what: str = "each run", default: int = 10) -> None:
    """--checkpoint-every N: `what` saves its state every N training trials (0: never), so a
    killed sweep continues where it stopped."""
    parser.add_argument("--checkpoint-every", type=int, default=default, metavar="N",
                        help=f"{what} saves its state every N training trials, to continue it "
                        "after a kill (0: never)")  # fmt: skip


def options(args: argparse.Namespace) -> SweepOptions:
    if args.workers < 1:
        raise SweepError(f"--workers must be >= 1, got {args.workers}")
    return SweepOptions(workers=args.workers, address=args.address, fresh=args.fresh)


def importable(fn: Callable) -> Callable:
    """The same function from its script's module when it was defined in __main__: Ray then
    sends it by name, and a worker imports the script instead of receiving a copy."""
    if fn.__module__ != "__main__":
        return fn
    module = importlib.import_module(Path(sys.modules["__main__"].__file__).stem)
    return getattr(module, fn.__qualname__)


def _inputs(value, skip: frozenset[str]):
    """A run's arguments as plain data for the fingerprint (argparse namespaces as dicts,
    without the options in `skip`)."""
    if isinstance(value, argparse.Namespace):
        value = {k: v for k, v in vars(value).items() if k not in skip}
    if isinstance(value, dict):
        return {str(k): _inputs(v, skip) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_inputs(v, skip) for v in value]
    return value


@dataclass(frozen=True)
class Checkpoint:
    """Where a run saves its state (any picklable object, cloudpickle for the learners'
    lambdas) every `every` trials, to continue from it after a kill. The file name holds the
    run's fingerprint, so a run with other inputs never continues from it."""

    path: str
    every: int

    def due(self, trials_done: int) -> bool:
        return self.every > 0 and trials_done % self.every == 0

    def load(self):
        """The saved state, or None (no file; a damaged one is reported and ignored)."""
        import cloudpickle

        path = Path(self.path)
        if not path.exists():
            return None
        try:
            return cloudpickle.loads(path.read_bytes())
        except Exception as exc:  # any unpickling failure: start the run over
            print(f"checkpoint {path} unusable ({type(exc).__name__}: {exc}); starting over",
                  file=sys.stderr)  # fmt: skip
            return None

    def save(self, state) -> None:
        """Atomically (temporary file, fsync, rename): a kill mid-save keeps the previous one."""
        import cloudpickle

        path = Path(self.path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        with open(tmp, "wb") as f:
            f.write(cloudpickle.dumps(state))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)


def checkpoint_path(folder: Path, key: str, fingerprint: str) -> Path:
    return folder / f"{key}.{fingerprint[:16]}.ckpt"


# ---- result files --------------------------------------------------------------------------
@dataclass(frozen=True)
class Saved:
    """What a result file holds: the run's value and its cost."""

    value: object
    cpu: float
    wall: float


def result_path(folder: Path, key: str) -> Path:
    return folder / f"{key}.json"


def write_result(folder: Path, key: str, fingerprint: str, saved: Saved, node: str) -> Saved:
    """The result file, atomically (temporary file, fsync, rename); returns what a later load
    of it returns, so a resumed sweep computes its table from exactly the same data."""
    text = json.dumps(dict(format=FORMAT, version=FORMAT_VERSION, key=key,
                           fingerprint=fingerprint, cpu=saved.cpu, wall=saved.wall, node=node,
                           finished=time.strftime("%Y-%m-%dT%H:%M:%S"), value=saved.value),
                      default=float)  # fmt: skip
    tmp = folder / f".{key}.{os.getpid()}.tmp"  # the driver alone writes this key's file
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, result_path(folder, key))
    (folder / f"{key}.failed.txt").unlink(missing_ok=True)
    checkpoint_path(folder, key, fingerprint).unlink(missing_ok=True)  # the result replaces it
    data = json.loads(text)
    return Saved(data["value"], data["cpu"], data["wall"])


def load_result(folder: Path, key: str, fingerprint: str) -> tuple[Saved | None, str]:
    """(saved result, "") for a usable file; (None, why) otherwise: "" when there is none,
    "stale: ..." when it was made from other inputs, "corrupt: ..." when it cannot be read."""
    path = result_path(folder, key)
    if not path.exists():
        return None, ""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise ValueError("not a run result")
        if data.get("version") != FORMAT_VERSION or data.get("key") != key:
            raise ValueError(f"version {data.get('version')!r}, key {data.get('key')!r}")
        saved = Saved(data["value"], float(data["cpu"]), float(data["wall"]))
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as exc:
        return None, f"corrupt: {' '.join(str(exc).split())}"
    if data.get("fingerprint") != fingerprint:
        return None, "stale: made from other inputs (configuration or options changed)"
    return saved, ""


def clear(folder: Path) -> None:
    """--fresh: every result, failure and leftover temporary file of this sweep's folder."""
    for pattern in ("*.json", "*.failed.txt", "*.json.corrupt", "*.ckpt", ".*.tmp"):
        for path in folder.glob(pattern):
            path.unlink()


# ---- Ray -----------------------------------------------------------------------------------
def worker_env() -> dict:
    """Ray's runtime_env for every worker: our import path first (not the venv's installed
    copy of the packages), then the driver's own, where the installed packages' metadata
    lives (their entry points: the lane keeper plugins); one BLAS/OpenMP thread per run."""
    inherited = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    path = [str(p) for p in WORKER_PATH] + inherited
    threads = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    return {"env_vars": {"PYTHONPATH": os.pathsep.join(path), **threads}}


def check_address(address: str) -> None:
    """Fail within seconds, in one line, when no Ray head answers at `address`."""
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise SweepError(f"--address {address!r}: expected HOST:PORT of a Ray head "
                         "(`ray start --head` prints it)")  # fmt: skip
    try:
        socket.create_connection((host, int(port)), timeout=PROBE_TIMEOUT_S / 2).close()
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise SweepError(f"--address {address}: no Ray head reachable there ({reason})") from None
    # something listens there; a child process tries Ray itself under a deadline
    probe = "import ray, sys; ray.init(address=sys.argv[1], logging_level=40); ray.shutdown()"
    try:
        proc = subprocess.run([sys.executable, "-c", probe, address], capture_output=True,
                              text=True, timeout=PROBE_TIMEOUT_S)  # fmt: skip
    except subprocess.TimeoutExpired:
        raise SweepError(f"--address {address}: no Ray head answered within "
                         f"{PROBE_TIMEOUT_S:g} s") from None  # fmt: skip
    if proc.returncode != 0:
        last = [ln for ln in proc.stderr.splitlines() if ln.strip()][-1:] or ["no message"]
        raise SweepError(f"--address {address}: not a usable Ray head ({last[0].strip()})")


def connect(opts: SweepOptions) -> None:
    """ray.init: the cluster at opts.address, or an embedded instance with opts.workers CPUs."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage report leaves the machine
    if opts.address:
        check_address(opts.address)
    import ray

    common = dict(runtime_env=worker_env(), logging_level=logging.WARNING, log_to_driver=True)
    if opts.address:
        ray.init(address=opts.address, **common)
    else:
        # "local": always an instance of our own, never a `ray start` cluster found on this host
        ray.init(address="local", num_cpus=opts.workers, include_dashboard=False, **common)


@contextlib.contextmanager
def session(opts: SweepOptions) -> Iterator[None]:
    """Ray for the duration of a script's sweeps, connected by the first sweep that has a run
    to run (a sweep whose runs are all saved needs none); an embedded instance ends with it."""
    import ray

    try:
        yield
    finally:
        if ray.is_initialized():
            ray.shutdown()


def _execute(fn: Callable, args: tuple, checkpoint: Checkpoint | None):
    """The Ray task of one run: a first item when it starts (so the driver can count running
    runs), then the value with this process's CPU time and the wall time."""
    node = f"{socket.gethostname()}:{os.getpid()}"
    yield node
    # told to the driver with the value: a worker's own prints reach it late or not at all
    resumed = checkpoint is not None and os.path.exists(checkpoint.path)
    cpu, wall = time.process_time(), time.perf_counter()
    value = fn(*args) if checkpoint is None else fn(*args, checkpoint=checkpoint)
    yield Saved(value, time.process_time() - cpu, time.perf_counter() - wall), node, resumed


# ---- progress ------------------------------------------------------------------------------
@dataclass
class Progress:
    """The counts behind the live line, and the per-run CPU and wall times measured."""

    total: int
    skipped: int = 0
    done: int = 0
    failed: int = 0
    started: dict[str, float] = field(default_factory=dict)  # running: key -> start time
    cpu: list[float] = field(default_factory=list)
    wall: list[float] = field(default_factory=list)
    resumed: set[str] = field(default_factory=set)  # runs that started from a checkpoint
    t0: float = field(default_factory=time.perf_counter)

    def eta(self, slots: int) -> float | None:
        """Seconds left: runs not done x mean wall time of this session's runs, over the
        runs at a time; None until one run finished."""
        if not self.wall:
            return None
        mean = statistics.fmean(self.wall)
        now = time.perf_counter()
        running = sum(max(0.0, mean - (now - t)) for t in self.started.values())
        queued = self.total - self.skipped - self.done - self.failed - len(self.started)
        return (running + queued * mean) / max(1, slots)

    def line(self, name: str, slots: int) -> str:
        eta = self.eta(slots)
        cpu = f"{statistics.median(self.cpu):.0f} s" if self.cpu else "-"
        return (
            f"{name}: {self.skipped + self.done}/{self.total} done ({self.skipped} saved), "
            f"{len(self.started)} running, {self.failed} failed | "
            f"{_clock(time.perf_counter() - self.t0)}, ETA {'-' if eta is None else _clock(eta)}"
            f" | CPU/run {cpu}"
        )


def _clock(seconds: float) -> str:
    m, s = divmod(round(seconds), 60)
    return f"{m // 60}:{m % 60:02d}:{s:02d}" if m >= 60 else f"{m}:{s:02d}"


def _slots() -> int:
    """How many runs can run at once: the cluster's CPUs (one run per CPU)."""
    import ray

    return max(1, int(ray.cluster_resources().get("CPU", 1)))


def _traceback(exc: BaseException) -> str:
    text = getattr(exc, "traceback_str", None) or str(exc)
    return ANSI.sub("", text).rstrip()


# ---- a sweep -------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepResult:
    """Every run's value in the order of the runs, how many came from an earlier invocation's
    files, and the CPU seconds of all runs (theirs included, as measured when they ran)."""

    values: list
    reused: int
    cpu: float


def where(opts: SweepOptions) -> str:
    """Where the runs ran, for a results header."""
    if opts.address:
        return f"Ray cluster at {opts.address}"
    return f"embedded Ray, {opts.workers} worker{'s' if opts.workers != 1 else ''}"


def run_sweep(name: str, runs: list[Run], folder: Path, opts: SweepOptions) -> SweepResult:
    """Every run's value: saved results of earlier invocations reused, the others run as Ray
    tasks (call inside `session`). Raises SweepFailed, after the others finished, when a run
    raised."""
    import ray
    from rich.console import Console

    keys = [r.key for r in runs]
    bad = [k for k in keys if not KEY.match(k)]
    if bad or len(set(keys)) != len(keys):
        raise ValueError(f"run keys must be unique file names: {bad or keys}")
    fingerprints = {r.key: r.fingerprint() for r in runs}
    _tidy(folder, fingerprints, opts.fresh)
    console = Console(soft_wrap=True, highlight=False)
    if not console.is_terminal:  # a log file: whole lines (a terminal crops the live line)
        console.width = 1000
    values: dict[str, object] = {}
    cpu = 0.0
    todo = []
    for run in runs:
        saved = _saved(name, folder, run.key, fingerprints[run.key], console)
        if saved is None:
            todo.append(run)
        else:
            values[run.key], cpu = saved.value, cpu + saved.cpu
    progress, reused = Progress(total=len(runs), skipped=len(values)), len(values)
    if not todo:
        console.print(f"{name}: all {len(runs)} runs saved in {folder}", markup=False)
        return SweepResult([values[k] for k in keys], reused, cpu)
    if not ray.is_initialized():
        connect(opts)
    slots = _slots()
    console.print(f"{name}: {len(runs)} runs, {len(values)} saved in {folder}, {len(todo)} to "
                  f"run on {slots} CPUs", markup=False)  # fmt: skip
    task = ray.remote(_execute).options(num_cpus=1, max_retries=2)
    pending = {task.remote(importable(r.fn), r.args, _checkpoint(r, folder, fingerprints[r.key])): r
               for r in todo}  # fmt: skip
    failures: dict[str, str] = {}
    _watch(name, pending, folder, fingerprints, progress, values, failures, console, slots)
    if failures:
        for key, tb in failures.items():
            console.print(f"\n{name}: run {key} failed:\n{tb}", markup=False)
        raise SweepFailed(f"{name}: {len(failures)} of {len(runs)} runs failed "
                          f"({', '.join(failures)}); tracebacks in {folder}/*.failed.txt; the "
                          "same command runs them again and keeps the others")  # fmt: skip
    return SweepResult([values[k] for k in keys], reused, cpu + sum(progress.cpu))


def _tidy(folder: Path, fingerprints: dict[str, str], fresh: bool) -> None:
    """The folder of a sweep, without leftovers: --fresh empties it; writes cut short by a
    kill and checkpoints made from other inputs (never to be continued) go."""
    folder.mkdir(parents=True, exist_ok=True)
    if fresh:
        clear(folder)
    for tmp in folder.glob(".*.tmp"):
        tmp.unlink()
    for key, fingerprint in fingerprints.items():
        keep = checkpoint_path(folder, key, fingerprint)
        for old in folder.glob(f"{glob.escape(key)}.*.ckpt"):
            if old != keep and re.fullmatch(r"[0-9a-f]{16}", old.name[len(key) + 1 : -5]):
                old.unlink()


def _saved(name: str, folder: Path, key: str, fingerprint: str, console) -> Saved | None:
    """A run's usable saved result, or None (then it runs; a damaged or stale file is
    reported, a damaged one kept as .corrupt)."""
    saved, why = load_result(folder, key, fingerprint)
    path = result_path(folder, key)
    if why.startswith("corrupt"):
        path.replace(path.with_name(path.name + ".corrupt"))
        console.print(f"{name}: result file {path} is {why}; kept as {path.name}.corrupt, "
                      "running it again", markup=False)  # fmt: skip
    elif why:
        console.print(f"{name}: result file {path} is {why}; running it again", markup=False)
    return saved


def _watch(name: str, pending: dict, folder: Path, fingerprints: dict, progress: Progress,
           values: dict, failures: dict, console, slots: int) -> None:  # fmt: skip
    """Receive the items of every pending run until none is left, under the live line."""
    import ray
    from rich.live import Live

    try:
        with Live(console=console, refresh_per_second=2, transient=False) as live:
            live.update(progress.line(name, slots))
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)
                for gen in ready:
                    run = pending.pop(gen)
                    outcome = _receive(gen, run, folder, fingerprints[run.key], progress)
                    if outcome == "started":
                        pending[gen] = run  # the value is still to come
                    elif isinstance(outcome, Saved):
                        values[run.key] = outcome.value
                        how = " (started from its checkpoint)" * (run.key in progress.resumed)
                        live.console.print(f"{name}: {run.key} done{how}, {outcome.wall:.0f} s "
                                           f"wall, {outcome.cpu:.0f} s CPU",
                                           markup=False)  # fmt: skip
                    else:
                        failures[run.key] = outcome
                        live.console.print(f"{name}: {run.key} FAILED (traceback in "
                                           f"{folder / run.key}.failed.txt)",
                                           markup=False)  # fmt: skip
                live.update(progress.line(name, slots))
    finally:
        if not console.is_terminal:
            console.line()  # the live line's last state ends without one off a terminal


def _checkpoint(run: Run, folder: Path, fingerprint: str) -> Checkpoint | None:
    if run.checkpoint_every <= 0:
        return None
    return Checkpoint(str(checkpoint_path(folder, run.key, fingerprint)), run.checkpoint_every)


def _receive(gen, run: Run, folder: Path, fingerprint: str, progress: Progress):
    """The next item of a run's task: "started", its value (saved at once, as a Saved), or
    its failure (the traceback text, also saved as <key>.failed.txt)."""
    import ray

    try:
        item = ray.get(next(gen))
    except StopIteration:  # cannot happen unless the task is changed: never drop a run
        item = RuntimeError(f"run {run.key}: its task ended without a result")
    except Exception as exc:  # the run raised (RayTaskError) or its worker died
        item = exc
    if isinstance(item, str):  # the task started, on the worker `item`
        progress.started[run.key] = time.perf_counter()
        return "started"
    progress.started.pop(run.key, None)
    if isinstance(item, BaseException):
        progress.failed += 1
        tb = _traceback(item)
        (folder / f"{run.key}.failed.txt").write_text(tb + "\n", encoding="utf-8")
        return tb
    saved, node, resumed = item
    if resumed:
        progress.resumed.add(run.key)
    saved = write_result(folder, run.key, fingerprint, saved, node)
    progress.done += 1
    progress.cpu.append(saved.cpu)
    progress.wall.append(saved.wall)
    return saved


def guarded(main: Callable[[list[str] | None], int], argv: list[str] | None = None) -> int:
    """A script's main with the project's CLI error style: bad input (an unreachable
    --address, a bad option) one line and exit 2; failed runs exit 1 after their tracebacks;
    Ctrl-C exits 130."""
    prog = Path(sys.argv[0]).name
    try:
        return int(main(argv) or 0)
    except SweepError as exc:
        print(f"{prog}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except SweepFailed as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{prog}: interrupted; the finished runs are saved, the same command resumes",
              file=sys.stderr)  # fmt: skip
        return 130
