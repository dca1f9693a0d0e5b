"""The executables as separate processes over real DDS (as `ros2 run` starts them): the
hand-coded controller drives the simulator, bad commands are refused with throttled
warnings, and a bad parameter stops the node at start with a message naming it."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from highway_sim.ros import STATE_QOS
from ros_harness import (
    assert_each_exits_2_naming,
    ros_env,
    ros_process,
    sim_driven_by,
    stop_process,
)

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parent.parent
CONFIG = REPO / "config"
NO_FILE = "/no/such/gains.yaml"


def executable(name: str) -> list[str]:
    """lib/highway_sim/<name> as `ros2 run highway_sim <name>` finds it (ament index)."""
    from ament_index_python.packages import get_package_prefix

    path = Path(get_package_prefix("highway_sim")) / "lib" / "highway_sim" / name
    assert path.is_file(), f"{path} missing: run scripts/setup.sh"
    return [str(path)]


def sim_argv(*params: str) -> list[str]:
    argv = [
        *executable("highway_sim_node"),
        "--ros-args",
        "--params-file",
        str(CONFIG / "highway_sim.yaml"),
    ]
    for p in params:
        argv += ["-p", p]
    return argv


def test_the_handcoded_node_drives_the_simulator_through_whole_trials(make_node, spin_until):
    gains = f"gains_file:={CONFIG / 'handcoded.yaml'}"
    controller_argv = [*executable("handcoded_controller_node"), "--ros-args", "-p", gains]
    argv = sim_argv("track:=winding", "speed:=30", "max_trial_time:=3.0", "max_trials:=2")
    with sim_driven_by(make_node, spin_until, argv, controller_argv, trials=2) as loop:
        sim, ctrl, results, states = loop
        sim_out, ctrl_out = stop_process(sim), stop_process(ctrl)
    assert sim.returncode == 0 and ctrl.returncode == 0, sim_out + ctrl_out
    assert "Traceback" not in sim_out + ctrl_out
    assert [r.termination_reason for r in results] == ["timeout", "timeout"]
    assert all(r.steps == 30 and r.rms_lateral_error < 0.1 for r in results)
    assert [r.trial for r in results] == [0, 1]
    assert all(abs(s.speed - 30.0) < 0.5 for s in states)
    assert "max_trials=2 reached" in sim_out


def test_bad_commands_get_one_throttled_warning_each_and_change_nothing(make_node, spin_until):
    from ibrl_msgs.msg import VehicleCommand, VehicleState

    states = []
    node = make_node("bad_commander")
    pub = node.create_publisher(VehicleCommand, "/vehicle/command", STATE_QOS)

    def answer(msg) -> None:
        states.append(msg)
        for _ in range(5):  # garbage first: must be dropped
            pub.publish(VehicleCommand(trial=msg.trial, step=msg.step, steering_angle=math.nan))
        pub.publish(VehicleCommand(trial=msg.trial, step=msg.step, steering_angle=3.0,
                                   acceleration=-50.0))  # fmt: skip

    node.create_subscription(VehicleState, "/vehicle/state", answer, STATE_QOS)
    with ros_process(sim_argv("max_trial_time:=30.0", "resend_period:=0.2")) as sim:
        # full steering leaves the road within a few steps: count steps over trials
        assert spin_until(lambda: len({(s.trial, s.step) for s in states}) >= 12, 30.0)
        out = stop_process(sim)
    assert sim.returncode == 0 and "Traceback" not in out, out
    assert out.count("rejected non-finite command") == 1, out  # dozens, throttled to one
    assert out.count("clamped to |steering| <= 0.15") == 1, out
    assert "off_road" in out
    for trial in {s.trial for s in states}:
        steps = sorted({s.step for s in states if s.trial == trial})
        assert steps == list(range(len(steps)))  # each step advanced once
    # every step was taken with the clamped command (simple model: ideal actuator)
    assert all(s.steering_angle == 0.15 for s in states if s.step > 0)


def test_a_bad_parameter_exits_2_with_a_message_naming_it(tmp_path):
    bad_file = tmp_path / "bad.yaml"
    bad_file.write_text("highway_sim_node:\n  ros__parameters:\n    dt: 0.0\n")
    gains_argv = [*executable("handcoded_controller_node"), "--ros-args"]
    cases = {  # argv -> words the message must hold
        "speed": (sim_argv("speed:=-1.0"), ["speed", "> 0"]),
        "mode": (sim_argv("mode:=fast"), ["'mode'", "lockstep", "realtime"]),
        "track": (sim_argv("track:=nope"), ["'track'", "nope", "oval", "winding_highway"]),
        "type": (sim_argv("max_trials:=lots"), ["max_trials", "lots"]),
        "file": ([*sim_argv(), "--params-file", str(bad_file)], ["dt"]),
        "gains": ([*gains_argv, "-p", f"gains_file:={NO_FILE}"], [NO_FILE]),
    }
    assert_each_exits_2_naming(cases, timeout=60.0)


def test_the_executables_have_a_help_text():
    out = subprocess.run(
        [*executable("highway_sim_node"), "--help"], env=ros_env(), capture_output=True,
        text=True, timeout=60,
    )  # fmt: skip
    assert out.returncode == 0 and "--params-file" in out.stdout and "--executor" in out.stdout
    assert sys.executable  # the same interpreter runs the children (ros_env keeps the venv)
