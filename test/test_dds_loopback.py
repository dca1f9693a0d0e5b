"""DDS stays on loopback: every UDP/TCP socket of running nodes (the simulator and a controller
driving it, and this test's own node) is bound to 127.0.0.1 or to a multicast group joined on
loopback, never to 0.0.0.0 or an external address; IBRL_DDS_NETWORK=1 switches that off."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_prefix

from ros_harness import ros_env, sim_driven_by, stop_process

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parent.parent / "config"


def _address(hex_ip: str) -> str:
    return ".".join(str(int(hex_ip[i : i + 2], 16)) for i in (6, 4, 2, 0))


def bound_addresses(pid: int) -> set[str]:
    """Local IPv4 addresses of the process's UDP and TCP sockets (from /proc)."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    out = set()
    for proto in ("udp", "tcp", "udp6", "tcp6"):
        for line in Path(f"/proc/net/{proto}").read_text().splitlines()[1:]:
            fields = line.split()
            if fields[9] in inodes:
                local = fields[1].split(":")[0]
                out.add(_address(local) if len(local) == 8 else f"ipv6:{local}")
    return out


def is_local(address: str) -> bool:
    return address == "127.0.0.1" or 224 <= int(address.split(".")[0]) <= 239


def node(name: str) -> list[str]:
    package = "highway_sim"
    return [str(Path(get_package_prefix(package)) / "lib" / package / name), "--ros-args"]


def test_running_nodes_listen_on_loopback_only(make_node, spin_until):
    sim_argv = [*node("highway_sim_node"), "--params-file", str(CONFIG / "highway_sim.yaml"),
                "-p", "max_trial_time:=2.0", "-p", "max_trials:=1"]  # fmt: skip
    ctrl_argv = node("handcoded_controller_node")
    with sim_driven_by(make_node, spin_until, sim_argv, ctrl_argv, trials=1, timeout=60.0) as loop:
        sim, ctrl, _, _ = loop
        pids = {"simulator": sim.pid, "controller": ctrl.pid, "test": os.getpid()}
        seen = {name: bound_addresses(pid) for name, pid in pids.items()}
        stop_process(sim), stop_process(ctrl)
    for name, addresses in seen.items():
        assert addresses, f"{name}: no socket found"
        assert all(is_local(a) for a in addresses), (name, sorted(addresses))


def test_the_network_switch_uses_every_interface():
    probe = ("import time, rclpy; rclpy.init(); n = rclpy.create_node('probe'); "
             "time.sleep(0.5); print('ready', flush=True); time.sleep(30)")  # fmt: skip
    env = {
        k: v
        for k, v in ros_env().items()
        if k not in ("FASTDDS_DEFAULT_PROFILES_FILE", "ROS_AUTOMATIC_DISCOVERY_RANGE")
    }
    env["IBRL_DDS_NETWORK"] = "1"
    env.pop("IBRL_CLAIMED_DOMAIN")  # so that isolate() runs again in the child
    script = f"from ibrl_controller.ros_isolation import isolate; isolate(False); {probe}"
    proc = subprocess.Popen([sys.executable, "-c", script], env=env, stdout=subprocess.PIPE,
                            text=True)  # fmt: skip
    try:
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(0.2)
        addresses = bound_addresses(proc.pid)
    finally:
        proc.kill()
        proc.wait()
    assert not all(is_local(a) for a in addresses), sorted(addresses)
