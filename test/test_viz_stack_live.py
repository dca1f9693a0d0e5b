"""The live path: `ibrl run --rerun save` writes valid recordings during a real stack run,
the drive (fed from the topics) and the learned Q (from inside the controller)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from ibrl_controller.viz.rrdread import read_rrd
from ros_harness import ros_env

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_run_with_live_rerun_writes_drive_and_q_recordings(tmp_path):
    env = ros_env(XDG_CONFIG_HOME=str(tmp_path / "xdg"), XDG_DATA_HOME=str(tmp_path / "xdg"))
    argv = [sys.executable, "-m", "ibrl_controller.cli", "run", "--trials", "3",
            "--trial-time", "2", "--runs-dir", str(tmp_path), "--no-record",
            "--rerun", "save", "-p", "rerun_q_period=1"]  # fmt: skip
    proc = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (run_dir,) = [p for p in tmp_path.iterdir() if p.name.endswith("_run")]
    rerun = os.path.join(os.path.dirname(sys.executable), "rerun")
    for name in ("live.rrd", "q_function.rrd"):
        verify = subprocess.run([rerun, "rrd", "verify", str(run_dir / name)], env=env,
                                capture_output=True, text=True, timeout=60)  # fmt: skip
        assert verify.returncode == 0, verify.stdout + verify.stderr
    drive = read_rrd(run_dir / "live.rrd")
    assert drive["plots/lateral_offset"].rows > 10
    assert drive["trials/total_reward"].rows == 3
    assert "world/road/centre" in drive
    q = read_rrd(run_dir / "q_function.rrd")
    assert "q/memory" in q and "q/policy/q" in q
