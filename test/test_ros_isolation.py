"""`isolate()`: an exported ROS_DOMAIN_ID is the user's choice and is kept; without one a free id
is claimed; a bad one is refused by name. Each case in a fresh process (isolate sets os.environ
once per process)."""

import os
import subprocess
import sys

import pytest

from ibrl_controller.ros_isolation import DOMAIN_RANGE

PROBE = "from ibrl_controller.ros_isolation import isolate; print(isolate())"


def domain_in_fresh_process(**env: str) -> subprocess.CompletedProcess:
    clean = {k: v for k, v in os.environ.items()
             if k not in ("ROS_DOMAIN_ID", "IBRL_CLAIMED_DOMAIN")}  # fmt: skip
    return subprocess.run([sys.executable, "-c", PROBE], env={**clean, **env},
                          capture_output=True, text=True, timeout=60)  # fmt: skip


def test_exported_domain_is_honoured():
    out = domain_in_fresh_process(ROS_DOMAIN_ID="63")
    assert out.returncode == 0 and out.stdout.strip() == "63"


def test_a_free_domain_is_claimed_when_none_is_exported():
    out = domain_in_fresh_process()
    assert out.returncode == 0 and int(out.stdout) in DOMAIN_RANGE


@pytest.mark.parametrize("bad", ["seven", "-1", "300"])
def test_a_bad_exported_domain_is_named(bad):
    out = domain_in_fresh_process(ROS_DOMAIN_ID=bad)
    assert out.returncode != 0 and f"ROS_DOMAIN_ID={bad!r}" in out.stderr
