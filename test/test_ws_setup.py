"""The set-up script: idempotent, and clear about what a machine lacks."""

from __future__ import annotations

import os
import shutil
import subprocess
import time

from conftest import REPO_ROOT

SETUP = REPO_ROOT / "scripts" / "setup.sh"


def test_a_second_setup_with_nothing_changed_is_fast():
    subprocess.run([str(SETUP)], check=True, capture_output=True, timeout=900)
    t0 = time.monotonic()
    proc = subprocess.run([str(SETUP)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert time.monotonic() - t0 < 10.0
    assert "installing" not in proc.stderr and "building" not in proc.stderr


def test_missing_tools_are_named(tmp_path):
    """A PATH with python3 but no cmake or compiler: setup stops before touching .venv."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for tool in ("python3", "bash", "dirname", "cat", "find", "sort", "xargs", "sha256sum",
                 "cut", "mkdir"):  # fmt: skip
        found = shutil.which(tool)
        if found:
            os.symlink(found, bin_dir / tool)
    proc = subprocess.run(
        ["bash", str(SETUP)], env={"PATH": str(bin_dir), "HOME": str(tmp_path)},
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert proc.returncode != 0
    assert "missing system tools" in proc.stderr
    assert "cmake" in proc.stderr and "compiler" in proc.stderr
