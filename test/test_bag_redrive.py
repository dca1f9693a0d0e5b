"""Re-drive: a bag's recorded states fed to a controller from a checkpoint, offline.

The bag is written from a headless evaluation run with the project's own bag writer and
message conversion (the same bytes the nodes publish), so the expected differences are known:
the controller that drove it re-drives it with zero difference; another one does not."""

from __future__ import annotations

import subprocess
import sys

import pytest
from rclpy.serialization import serialize_message

from highway_sim import ros_convert
from highway_sim.simulator import SimConfig, Simulator
from ibrl_controller.bag.redrive import redrive
from ibrl_controller.bag.writer import BagWriter, TopicInfo
from ibrl_controller.controller import ControllerConfig, ControllerCore
from ibrl_controller.training import run_trial
from ibrl_msgs.msg import VehicleCommand

TOPIC_TYPES = {
    "/vehicle/state": "ibrl_msgs/msg/VehicleState",
    "/lane/geometry": "ibrl_msgs/msg/LaneGeometry",
    "/vehicle/command": "ibrl_msgs/msg/VehicleCommand",
    "/sim/reward": "ibrl_msgs/msg/Reward",
}


class Recording:
    """Wraps a controller like the nodes do and writes what they would publish."""

    def __init__(self, core, writer):
        self.core, self.writer, self.t = core, writer, 0

    def begin_trial(self):
        self.core.begin_trial()

    def step(self, obs, reward=0.0, terminal=False, truncated=False):
        command = self.core.step(obs, reward, terminal, truncated)
        ns = self.t = self.t + 100_000_000
        t, write = ns * 1e-9, self.writer.write
        write("/vehicle/state", serialize_message(ros_convert.state_msg(obs, t)), ns)
        write("/lane/geometry", serialize_message(ros_convert.lane_msg(obs, t)), ns)
        if obs.step > 0:
            msg = ros_convert.reward_msg(obs, reward, terminal, truncated, t)
            write("/sim/reward", serialize_message(msg), ns)
        cmd = VehicleCommand(trial=obs.trial, step=obs.step)
        cmd.steering_angle, cmd.acceleration = command
        write("/vehicle/command", serialize_message(cmd), ns)
        return command


def trained_core(seed: int, trials: int = 3) -> ControllerCore:
    sim = Simulator(SimConfig(max_trial_time=4.0), seed=seed)
    core = ControllerCore(ControllerConfig(seed=seed))
    for _ in range(trials):
        run_trial(sim, core, "oval", 25.0)
    core.cfg.mode = "evaluate"
    return core


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    """A bag of two greedy trials of a briefly trained learner, and its checkpoint."""
    root = tmp_path_factory.mktemp("redrive")
    core = trained_core(seed=3)
    core.learner.save(root / "learner.npz")
    with BagWriter(root / "bag") as writer:
        for name, type_name in TOPIC_TYPES.items():
            writer.add_topic(TopicInfo(name, type_name))
        rec = Recording(core, writer)
        sim = Simulator(SimConfig(max_trial_time=3.0), seed=11)
        for _ in range(2):
            run_trial(sim, rec, "oval", 25.0)
    return root


def evaluate_core(checkpoint) -> ControllerCore:
    from ibrl_controller.learner import IBRLLearner

    return ControllerCore(ControllerConfig(mode="evaluate"), IBRLLearner.load(checkpoint))


def test_the_same_controller_redrives_its_bag_exactly(drive):
    report = redrive(drive / "bag", evaluate_core(drive / "learner.npz"))
    assert len(report.trials) == 2
    assert report.steps > 20
    assert report.terminal_states == 2  # each trial's last state: the acknowledgement
    total = report.total()
    assert total.max_steering == 0.0 and total.max_acceleration == 0.0


def test_another_controller_differs_and_the_report_says_by_how_much(drive, tmp_path):
    other = trained_core(seed=99, trials=1)
    report = redrive(drive / "bag", other)
    total = report.total()
    assert total.max_steering > 0.0
    assert 0.0 < total.rms_steering <= total.max_steering
    assert "all" in report.text()


def test_redrive_verb(drive):
    proc = subprocess.run(
        [sys.executable, "-m", "ibrl_controller.cli", "bag", "redrive", str(drive / "bag"),
         str(drive / "learner.npz")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "rms dsteer" in proc.stdout and "all" in proc.stdout


def test_redrive_refuses_a_bag_without_commands(tmp_path, drive):
    with BagWriter(tmp_path / "bag") as writer:
        writer.add_topic(TopicInfo("/vehicle/state", TOPIC_TYPES["/vehicle/state"]))
    with pytest.raises(ValueError, match="/vehicle/command"):
        redrive(tmp_path / "bag", evaluate_core(drive / "learner.npz"))
