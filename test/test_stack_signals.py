"""The stack's processes (recorder, controller, simulator, as `ibrl run` starts them) stop
cleanly on SIGTERM as on SIGINT: exit status 0, a closed bag, an intact final checkpoint."""

from __future__ import annotations

import signal

import pytest

from ibrl_controller.learner import IBRLLearner
from ibrl_controller.stack import Stack, StackMonitor, StackSpec

pytestmark = [pytest.mark.ros, pytest.mark.slow]  # three ROS processes: ~15 s


@pytest.mark.parametrize("sig", [signal.SIGTERM])  # SIGINT: Stack.stop, test_cli_verbs.py
def test_every_node_stops_cleanly_on_a_signal(tmp_path, sig):
    spec = StackSpec(trials=1, tracks=["oval"], speeds=[25.0], trial_time=1.5,
                     bag_dir=str(tmp_path / "bags"), bag_name="signals",
                     checkpoint=str(tmp_path / "learner.npz"))  # fmt: skip
    results = []
    monitor = StackMonitor(results.append)
    stack = Stack(spec, tmp_path)
    try:
        stack.start(
            wait_recorder=lambda: monitor.wait_for(lambda: monitor.sees_node("recorder"), 15),
            wait_sim=lambda: monitor.wait_for(
                lambda: monitor.sees_publisher("/sim/trial_result"), 15),
        )  # fmt: skip
        assert monitor.wait_for(lambda: results, 60), "no trial finished"
        for p in stack.processes:
            p.proc.send_signal(sig)
        codes = {p.name: p.proc.wait(timeout=20) for p in stack.processes}
    finally:
        monitor.close()
        stack.stop(grace=2.0)
    assert codes == {"recorder": 0, "controller": 0, "sim": 0}, [
        p.log.read_text()[-2000:] for p in stack.processes]  # fmt: skip
    assert IBRLLearner.load(spec.checkpoint).q.count > 0
    assert (tmp_path / "bags" / "signals" / "metadata.yaml").is_file()
