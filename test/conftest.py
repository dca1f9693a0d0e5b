"""Shared fixtures. Importing ros_harness isolates this test process (domain, loopback, logs)
before rclpy is ever initialised."""

from __future__ import annotations

from pathlib import Path

import pytest

import ros_harness  # (pyproject.toml puts test/ on the path)

ros_harness.isolate_process()

REPO_ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(autouse=True)
def _ros_needs_its_marker(request, monkeypatch):
    """A test without the `ros` marker may neither initialise rclpy nor start a ROS process
    (ros_harness.ros_env refuses), so `-m "not ros"` starts no node."""
    if request.node.get_closest_marker("ros") is not None:
        return
    import rclpy

    monkeypatch.setenv(ros_harness.UNMARKED_TEST, request.node.nodeid)
    monkeypatch.setattr(rclpy, "init", lambda *_a, **_k: ros_harness.refuse_unmarked())


@pytest.fixture
def ros_context():
    """A fresh, initialised rclpy context for one test; shut down afterwards."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        if context.ok():
            rclpy.shutdown(context=context)


@pytest.fixture
def executor(ros_context):
    """A single-threaded executor in the test's context. Nodes made with `make_node` are
    added to it and destroyed at teardown, so no node or thread outlives the test."""
    from rclpy.executors import SingleThreadedExecutor

    ex = SingleThreadedExecutor(context=ros_context)
    try:
        yield ex
    finally:
        for node in list(ex.get_nodes()):
            ex.remove_node(node)
            node.destroy_node()
        ex.shutdown(timeout_sec=1.0)


@pytest.fixture
def make_node(ros_context, executor):
    """make_node(name) or make_node(NodeClass, *args, **kw): a node added to the executor."""
    from rclpy.node import Node

    def _make(name_or_cls, *args, **kwargs):
        if isinstance(name_or_cls, str):
            node = Node(name_or_cls, context=ros_context, **kwargs)
        else:
            node = name_or_cls(*args, context=ros_context, **kwargs)
        executor.add_node(node)
        return node

    return _make


@pytest.fixture
def spin_until(executor):
    """spin_until(predicate, timeout=5.0) -> bool, bound to the test's executor."""

    def _spin(predicate, timeout: float = 5.0):
        return ros_harness.spin_until(executor, predicate, timeout)

    return _spin


@pytest.fixture(scope="module")
def rerun_home(tmp_path_factory):
    """Keep the Rerun SDK's analytics/config files out of $HOME (use with usefixtures)."""
    home = tmp_path_factory.mktemp("rerun_home")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("XDG_CONFIG_HOME", str(home / "config"))
        mp.setenv("XDG_DATA_HOME", str(home / "data"))
        yield home
