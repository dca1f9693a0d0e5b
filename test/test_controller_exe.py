"""The ibrl_controller_node executable: a bad parameter or file stops it at start with a
message naming the parameter; SIGINT / SIGTERM stop it cleanly with an intact final
checkpoint holding the learner as it was at shutdown."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest
from rclpy.parameter import Parameter

from highway_sim.ros import STATE_QOS
from highway_sim.sim_node import HighwaySimNode
from ibrl_controller.learner import IBRLLearner
from ibrl_msgs.msg import LearnerStats, TrialResult
from ros_harness import Collector, ros_env, stop_process

pytestmark = pytest.mark.ros  # starts real rclpy nodes

EXE = Path(sys.prefix) / "lib" / "ibrl_controller" / "ibrl_controller_node"


def run_exe(*ros_args: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run([str(EXE), "--ros-args", *ros_args], env=ros_env(), timeout=timeout,
                          capture_output=True, text=True)  # fmt: skip


def test_bad_parameter_fails_at_start_naming_it():
    out = run_exe("-p", "learner.gamma:=2.0")
    assert out.returncode != 0
    assert "gamma" in out.stderr and "Traceback" not in out.stderr


def test_bad_files_fail_at_start(tmp_path):
    corrupt = tmp_path / "learner.npz"
    corrupt.write_bytes(b"not a checkpoint")
    params = tmp_path / "params.yaml"
    params.write_text(
        "ibrl_controller_node:\n  ros__parameters:\n"
        f"    learner.tau_d: 5.0\n    load_checkpoint: {corrupt}\n"
    )
    out = run_exe("--params-file", str(params))
    assert out.returncode != 0 and "tau_d" in out.stderr
    out = run_exe("--params-file", str(params), "-p", "learner.tau_d:=0.5")
    assert out.returncode != 0 and "load_checkpoint" in out.stderr
    out = run_exe("--params-file", str(tmp_path / "missing.yaml"))
    assert out.returncode != 0 and "Traceback" not in out.stderr and "missing.yaml" in out.stderr


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_cleanly_with_an_intact_final_checkpoint(sig, make_node, spin_until,
                                                              tmp_path):  # fmt: skip
    ckpt = tmp_path / "learner.npz"
    proc = subprocess.Popen(
        [str(EXE), "--ros-args", "-p", f"checkpoint_path:={ckpt}", "-p", "checkpoint_period:=0"],
        env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    try:
        probe = make_node("probe")
        results, stats = Collector(), Collector()
        probe.create_subscription(TrialResult, "/sim/trial_result", results, STATE_QOS)
        probe.create_subscription(LearnerStats, "/ibrl/stats", stats, STATE_QOS)
        overrides = [Parameter("max_trials", value=2), Parameter("max_trial_time", value=1.5)]
        sim = make_node(HighwaySimNode, parameter_overrides=overrides)
        assert spin_until(lambda: sim.idle, timeout=40), "the stack did not run two trials"
        # the terminal step's stats are the learner at shutdown (the simulator is idle now)
        assert spin_until(lambda: len(results) == 2 and len(stats) and stats.last.trial == 1,
                          timeout=5)  # fmt: skip
        spin_until(lambda: False, timeout=0.5)  # nothing more comes
        assert not ckpt.exists()  # checkpoint_period 0: only at exit
        proc.send_signal(sig)
        assert proc.wait(timeout=15) == 0
    finally:
        out = stop_process(proc)
    learner = IBRLLearner.load(ckpt)
    assert learner.q.count == stats.last.instance_count
    assert learner.t == stats.last.step
    assert "checkpoint" in out
