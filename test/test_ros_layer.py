"""The shared ROS layer (highway_sim.ros): the phased node main and its process life, on real
rclpy nodes in this process."""

from __future__ import annotations

import os
import signal

import pytest
from rclpy.node import Node

from highway_sim.ros import RosProcess, declare_parameters, node_main

pytestmark = pytest.mark.ros


def _main(make_nodes, execute, **kwargs):
    # 'single': EventsExecutor enables faulthandler, which needs a real stderr (not capsys)
    return node_main("probe_node", "a probe", make_nodes, ["probe_node"], execute=execute,
                     executors=("single",), restore_signals=True, **kwargs)  # fmt: skip


def test_a_signal_stops_the_spin_and_teardown_runs_in_order(capsys):
    before = signal.getsignal(signal.SIGTERM)
    seen = []

    def execute(process, nodes):
        nodes[0].create_timer(0.01, lambda: os.kill(os.getpid(), signal.SIGTERM))
        process.spin()  # returns once the handler has set `stop`
        seen.append(("stopped", process.stop.is_set()))

    def on_exit(nodes):
        seen.append(("on_exit", [n.get_name() for n in nodes], nodes[0].context.ok()))

    code = _main(lambda _args, context: [Node("a", context=context), Node("b", context=context)],
                 execute, on_exit=on_exit)  # fmt: skip
    assert code == 0
    assert seen == [("stopped", True), ("on_exit", ["a", "b"], True)]
    assert signal.getsignal(signal.SIGTERM) is before
    assert capsys.readouterr().err == ""


def test_a_bad_parameter_is_one_line_and_status_2(capsys):
    def make(_args, context):
        node = Node("picky", context=context)
        value = declare_parameters(node, {"gain": (0.0, "must be > 0")})["gain"]
        raise ValueError(f"parameter 'gain' must be > 0, got {value}")

    assert _main(make, None) == 2
    assert capsys.readouterr().err == "probe_node: parameter 'gain' must be > 0, got 0.0\n"


def test_a_node_whose_constructor_raised_is_destroyed_before_the_exit(capsys, monkeypatch):
    from std_msgs.msg import String

    destroyed = []  # whether the context was still valid at each destroy_node
    base_destroy = Node.destroy_node

    def recording_destroy(node):
        destroyed.append(node.context.ok())
        base_destroy(node)

    monkeypatch.setattr(Node, "destroy_node", recording_destroy)

    class Picky(Node):
        def __init__(self, context):
            super().__init__("picky", context=context)
            self.create_publisher(String, "out", 1)
            raise ValueError("parameter 'gain' must be > 0, got 0.0")
            self.helper = object()  # never reached

        def destroy_node(self):  # a complete node's teardown: needs what __init__ sets
            del self.helper
            super().destroy_node()

    assert _main(lambda _args, context: Picky(context), None) == 2
    assert capsys.readouterr().err.count("\n") == 1  # the message only: no traceback
    assert destroyed == [True]  # destroyed once, in order, while the context is valid


def test_bad_ros_arguments_are_one_line_and_status_2(capsys, tmp_path):
    argv = ["probe_node", "--ros-args", "--params-file", str(tmp_path / "missing.yaml")]
    assert node_main("probe_node", "a probe", lambda *_: [], argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("probe_node: bad ROS arguments: ") and err.count("\n") == 1


def test_parameters_reach_the_nodes_of_the_process_context():
    process = RosProcess(["probe", "--ros-args", "-p", "gain:=2.5"], handle_signals=False)
    try:
        (node,) = process.add(Node("tuned", context=process.context))
        assert declare_parameters(node, {"gain": (1.0, "a gain")}) == {"gain": 2.5}
        process.spin_once(0.01)
    finally:
        process.close()
    assert not process.context.ok()
