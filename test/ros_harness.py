"""Test harness for node logic over real rclpy and real DDS (no launch_testing, no mocks).

Isolation is built in: importing this module (conftest does) pins this test process to
loopback discovery, a ROS_DOMAIN_ID no other process on the machine holds (claimed with a
lock file), and a temporary ROS_LOG_DIR. Child processes started with `ros_env()` inherit
the same domain, so a test can talk to the executables it starts and to nothing else.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

from ibrl_controller.ros_isolation import isolate


def isolate_process() -> int:
    """Pin this test process to loopback, a private domain and a temporary log folder."""
    os.environ["ROS_LOG_DIR"] = os.environ.get("IBRL_TEST_LOG_DIR") or tempfile.mkdtemp(
        prefix="ibrl-test-ros-log-"
    )
    os.environ["IBRL_TEST_LOG_DIR"] = os.environ["ROS_LOG_DIR"]
    return isolate(respect_user_domain=False)  # tests never share a user's domain


# set (to the test's id) while a test without the `ros` marker runs (conftest.py)
UNMARKED_TEST = "IBRL_TEST_WITHOUT_ROS_MARKER"


def refuse_unmarked() -> None:
    import pytest

    pytest.fail(f"{os.environ[UNMARKED_TEST]} starts ROS: mark it `ros`", pytrace=False)


def ros_env(**extra: str) -> dict[str, str]:
    """Environment for a child process: the parent's, intact (the ROS wheels' bootstrap
    needs its LD_LIBRARY_PATH), with this test process's isolation."""
    if os.environ.get(UNMARKED_TEST):
        refuse_unmarked()
    isolate_process()
    env = dict(os.environ)
    env.update(extra)
    return env


def spin_until(
    executor, predicate: Callable[[], bool], timeout: float = 5.0, step: float = 0.01
) -> bool:
    """Spin `executor` until `predicate()` is true or `timeout` seconds pass; returns the
    predicate's final value. Never blocks longer than timeout + step."""
    deadline = time.monotonic() + timeout
    while True:
        if predicate():
            return True
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return bool(predicate())
        executor.spin_once(timeout_sec=min(step, remaining))


def spin_for(executor, seconds: float) -> None:
    """Spin for a fixed time (to let messages that should NOT arrive have their chance)."""
    spin_until(executor, lambda: False, timeout=seconds)


@dataclass
class Collector:
    """Subscription callback that keeps every message it receives."""

    messages: list = field(default_factory=list)

    def __call__(self, msg) -> None:
        self.messages.append(msg)

    def __len__(self) -> int:
        return len(self.messages)

    @property
    def last(self):
        return self.messages[-1]


@contextlib.contextmanager
def ros_process(args: list[str], **extra_env: str) -> Iterator[subprocess.Popen]:
    """Run a ROS executable (or `python -m module`) in this test's domain; on exit send
    SIGINT, then kill after a grace period, so no process outlives the test."""
    proc = subprocess.Popen(
        args,
        env=ros_env(**extra_env),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        yield proc
    finally:
        stop_process(proc)


def stop_process(proc: subprocess.Popen, grace: float = 5.0) -> str:
    """SIGINT, wait, then SIGKILL; returns what the process printed."""
    if proc.poll() is None:
        proc.send_signal(2)
        try:
            proc.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    out = proc.stdout.read() if proc.stdout else ""
    return out or ""


def python_module(module: str, *args: str) -> list[str]:
    """argv running `module` with this interpreter."""
    return [sys.executable, "-m", module, *args]


def assert_each_exits_2_naming(cases: dict[str, tuple[list[str], list[str]]], timeout=90.0):
    """Start every `name -> (argv, words)` process at once (in this test's domain); each must
    exit with status 2, no traceback, and every word in its stderr."""
    import pytest

    procs = {
        name: subprocess.Popen(
            argv, env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        for name, (argv, _) in cases.items()
    }
    for name, proc in procs.items():
        try:
            out, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            pytest.fail(f"{name}: the node did not exit on a bad parameter")
        assert proc.returncode == 2, (name, out, err)
        assert "Traceback" not in err, (name, err)
        for word in cases[name][1]:
            assert word in err, (name, word, err)


@contextlib.contextmanager
def sim_driven_by(make_node, spin_until, sim_argv: list[str], controller_argv: list[str],
                  trials: int, timeout: float = 30.0):  # fmt: skip
    """Start the simulator, then (once an observer hears it, so no trial result is missed)
    the controller; yields (sim, controller, results, states) after `trials` trial results."""
    from highway_sim.ros import STATE_QOS
    from ibrl_msgs.msg import TrialResult, VehicleState

    results, states = [], []
    node = make_node("process_observer")
    result_sub = node.create_subscription(TrialResult, "/sim/trial_result", results.append,
                                          STATE_QOS)  # fmt: skip
    node.create_subscription(VehicleState, "/vehicle/state", states.append, STATE_QOS)
    with ros_process(sim_argv) as sim:
        # the simulator waits (re-sending its first state) until the controller comes
        assert spin_until(lambda: states and result_sub.get_publisher_count() > 0, timeout)
        with ros_process(controller_argv) as ctrl:
            assert spin_until(lambda: len(results) == trials, timeout), "the loop did not finish"
            yield sim, ctrl, results, states
