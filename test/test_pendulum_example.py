"""examples/ibrl_pendulum.py: a short run with its default planner (Dyna on the pendulum DBN)
plans and ends with the 'greedy mean return: X' line."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_pendulum_example_plans_and_reports_its_greedy_return():
    args = [sys.executable, str(ROOT / "examples" / "ibrl_pendulum.py"), "--steps", "400",
            "--seed", "3", "--eval-episodes", "1"]  # fmt: skip
    proc = subprocess.run(args, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    last = proc.stdout.strip().splitlines()[-1]
    assert re.fullmatch(r"greedy mean return: -?\d+\.\d", last), last
    backups = re.search(r"planner: (\d+) backups", proc.stdout)
    assert backups and int(backups.group(1)) > 400 * 40  # ~50 per step after the first
    assert float(last.split(": ")[1]) <= 0.0  # every Pendulum reward is <= 0
