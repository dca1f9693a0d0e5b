"""`ibrl run --planner`: the planner composed with the controller in one process, on the
controller's learner and features (the default one-feature state included)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from ros_harness import ros_env

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_run_with_a_composed_planner(tmp_path):
    argv = [sys.executable, "-m", "ibrl_controller.cli", "run", "--trials", "2",
            "--trial-time", "2", "--runs-dir", str(tmp_path), "--no-record",
            "--planner", "prioritized_sweeping"]  # fmt: skip
    proc = subprocess.run(argv, env=ros_env(), capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (run_dir,) = [p for p in tmp_path.iterdir() if p.name.endswith("_run")]
    log = (run_dir / "controller.log").read_text()
    assert "[planner_node]: strategy prioritized_sweeping" in log
    assert (run_dir / "learner.npz").is_file()
