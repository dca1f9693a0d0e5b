"""How every node executable runs, in ros2/demos' three phases: initialization (arguments, one
rclpy context, SIGINT/SIGTERM handlers, the nodes), execution (spin until a signal), teardown
(the node's own last words, detach, destroy, shut down).

    def main(argv=None):
        return node_main("highway_sim_node", DESCRIPTION,
                         lambda args, context: HighwaySimNode(context=context), argv)

A bad parameter or ROS argument ends the process with its reason in one line
(`<prog>: <reason>`) and exit status 2, never a traceback; Ctrl-C and SIGTERM end it with 0.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import signal
import sys
import threading
from collections.abc import Callable

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

# 'events' (EventsExecutor) costs ~4x less per message than 'single' (SingleThreadedExecutor)
EXECUTORS = ("events", "single")
# what a node raises for a bad parameter, a file it cannot read or a bad ROS argument
BAD_INPUT = (ValueError, OSError, ParameterException)


class RosArgumentsError(ValueError):
    """rclpy refused the process's ROS arguments (e.g. a params file that does not parse)."""


@contextlib.contextmanager
def _ros_arguments():
    """rclpy's RCLError (a RuntimeError) for bad ROS arguments -> RosArgumentsError."""
    try:
        yield
    except RuntimeError as exc:
        raise RosArgumentsError(f"bad ROS arguments: {exc}") from None


def make_executor(kind: str, context):
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


class RosProcess:
    """One rclpy context with its executor and nodes, and this process's SIGINT/SIGTERM.

    The signal handlers only set `stop`, so no callback is interrupted halfway (EventsExecutor
    would log a KeyboardInterrupt raised in a callback as FATAL). `restore_signals`: put the
    previous handlers back in `close()`, for a caller that goes on in the same process; an
    executable keeps them, so a second signal during its exit is ignored, not a traceback.
    """

    def __init__(
        self,
        argv: list[str] | None = None,
        executor: str | None = "single",
        handle_signals: bool = True,
        restore_signals: bool = False,
    ) -> None:
        self.context = rclpy.Context()
        with _ros_arguments():
            rclpy.init(args=argv, context=self.context,
                       signal_handler_options=SignalHandlerOptions.NO)  # fmt: skip
        self.stop = threading.Event()
        self._previous = {}
        if handle_signals:
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._previous[sig] = signal.signal(sig, lambda *_: self.stop.set())
        self._restore = restore_signals
        self.executor = make_executor(executor, self.context) if executor else None
        self.nodes: list[Node] = []

    def add(self, made: Node | list[Node]) -> list[Node]:
        """Own these nodes (one or a list) and spin them in this process's executor."""
        nodes = made if isinstance(made, list) else [made]
        self.nodes += nodes
        if self.executor is not None:
            for node in nodes:
                self.executor.add_node(node)
        return nodes

    def ok(self) -> bool:
        return self.context.ok() and not self.stop.is_set()

    def spin_once(self, timeout: float = 0.1) -> None:
        self.executor.spin_once(timeout_sec=timeout)

    def spin(self) -> None:
        """Spin until a signal or a shutdown (not executor.spin(): EventsExecutor.spin
        ignores signals)."""
        while self.ok():
            self.spin_once(0.1)

    def close(self) -> None:
        if self.executor is not None:
            # detach before destroying: a node destroyed while still attached to an executor
            # can deadlock the executor's teardown (rclcpp#272)
            for node in list(self.executor.get_nodes()):
                self.executor.remove_node(node)
            self.executor.shutdown(timeout_sec=1.0)
        for node in reversed(self.nodes):
            node.destroy_node()
        self.nodes = []
        # a node whose constructor raised is unreachable but not yet freed (its callbacks make
        # cycles): free it while the context is valid, since freeing it after shutdown can crash
        gc.collect()
        rclpy.try_shutdown(context=self.context)
        if self._restore:
            for sig, handler in self._previous.items():
                signal.signal(sig, handler)


def destroy_half_built(exc: BaseException) -> None:
    """Destroy the nodes whose constructor raised ``exc`` (found in its traceback), entities
    before the node handle, while the context is valid: left to the reference count, such a
    node is freed in no particular order while the DDS threads still run, which can crash the
    process after its one-line error. The base class's destroy_node: a subclass's own
    teardown may read attributes its constructor never set."""
    tb, seen = exc.__traceback__, set()
    while tb is not None:
        frame = tb.tb_frame
        node = frame.f_locals.get("self")
        if frame.f_code.co_name == "__init__" and isinstance(node, Node) and id(node) not in seen:
            seen.add(id(node))
            with contextlib.suppress(Exception):  # half-built: some handles may not exist
                Node.destroy_node(node)
        tb = tb.tb_next


def node_main(
    prog: str,
    description: str,
    make_nodes: Callable[[argparse.Namespace, object], Node | list[Node]],
    argv: list[str] | None = None,
    *,
    add_arguments: Callable[[argparse.ArgumentParser], None] | None = None,
    on_exit: Callable[[list[Node]], None] | None = None,
    execute: Callable[[RosProcess, list[Node]], None] | None = None,
    executors: tuple[str, ...] = EXECUTORS,
    restore_signals: bool = False,
) -> int:
    """The `main` of a node executable; returns its exit status.

    `make_nodes(args, context)` makes the node, or several composed in one executor;
    `execute(process, nodes)` replaces the default spin until a signal; `on_exit(nodes)` runs
    before the nodes are destroyed, also after an error. `executors`: the choices of
    `--executor` (the first is the default; one choice, no option)."""
    argv = sys.argv if argv is None else argv
    parser = argparse.ArgumentParser(prog=prog, description=description)
    if add_arguments is not None:
        add_arguments(parser)
    if len(executors) > 1:
        parser.add_argument("--executor", choices=executors, default=executors[0],
                            help="rclpy executor: 'events' (EventsExecutor, ~4x less overhead "
                            "per message) or 'single' (SingleThreadedExecutor)")  # fmt: skip
    process, nodes = None, []
    try:
        with _ros_arguments():
            own_argv = remove_ros_args(argv)[1:]
        args = parser.parse_args(own_argv)
        executor = getattr(args, "executor", executors[0])
        process = RosProcess(argv, executor, restore_signals=restore_signals)
        nodes = process.add(make_nodes(args, process.context))
        if execute is None:
            process.spin()
        else:
            execute(process, nodes)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except BAD_INPUT as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        destroy_half_built(exc)
        return 2
    finally:
        if on_exit is not None and nodes:
            on_exit(nodes)
        if process is not None:
            process.close()
    return 0
