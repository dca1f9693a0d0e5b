"""planner_node: model-based planning (Section 2, Figure 2) as a ROS 2 node (a thin adapter).

Subscribes /ibrl/transition (ibrl_msgs/Transition): each transition updates the DBN model,
then the chosen strategy plans within its budget on the learner's instance-based Q.
Publishes /ibrl/planner/stats (ibrl_msgs/PlannerStats) every `stats_period` transitions.

Sharing the learner: the planner changes the controller's Q, so both must hold the *same*
learner object. Compose them in one process and one single-threaded executor:

    learner = IBRLLearner(...)
    executor.add_node(IBRLControllerNode(learner=learner))
    executor.add_node(make_planner_node(learner))

Callbacks then run one at a time, so a planning slice runs between two control steps and never
concurrently with the learner's update: the instance memory, kd-tree and counters stay
consistent without locks, and the planner only uses the controller's spare time. Destroying the
planner node detaches it (it stops listening to the Q function) and leaves the learner intact.

Standalone (`ros2 run ibrl_controller planner_node`), a separate process cannot share memory
with the controller: it refuses to start unless `load_checkpoint` names a learner checkpoint;
then it plans on that private copy and publishes planner stats only (a diagnostic of the model
and the strategy; the running controller is not affected).
"""

from __future__ import annotations

import sys
import time
from collections import deque
from dataclasses import dataclass

import numpy as np
from rclpy.node import Node

from highway_sim import msg_checks
from highway_sim.ros import (
    STATE_QOS,
    declare_dataclass,
    node_main,
    read_dataclass,
    refuse_unknown_parameters,
)
from highway_sim.validation import param, validate
from ibrl_controller.controller import LANE_FEATURES
from ibrl_controller.features import FeatureMap
from ibrl_controller.learner import IBRLLearner
from ibrl_controller.planning import Planner, PlannerConfig, default_action_names, make_model
from ibrl_msgs.msg import PlannerStats, Transition


@dataclass(frozen=True)
class PlannerNodeOptions:
    """The node's own parameters (the planner's are PlannerConfig); validated at start."""

    features: tuple[str, ...] = param(
        LANE_FEATURES, "state feature names, in the controller's order"
    )
    stats_period: int = param(
        10, "[transitions] publish /ibrl/planner/stats every N transitions (0: as 1)", ge=0
    )
    load_checkpoint: str = param("", "standalone only: plan on the learner in this checkpoint")
    until_next_state: bool = param(
        False,
        "budget_mode time: plan until deadline_margin before the next state is due "
        "(the measured transition period), not budget_time",
    )
    deadline_margin: float = param(
        0.005, "[s] until_next_state: stop this long before the next state"
    )

    def __post_init__(self) -> None:
        validate(self, "parameter {name!r} must be {rule}, got {value!r}")


class PlannerNode(Node):
    def __init__(
        self,
        learner: IBRLLearner | None = None,
        action_names=None,
        composed_parameters=(),
        **kwargs,
    ):
        super().__init__("planner_node", **kwargs)
        declare_dataclass(self, PlannerNodeOptions)
        declare_dataclass(self, PlannerConfig)
        refuse_unknown_parameters(self, also=composed_parameters)
        PlannerNodeOptions(**read_dataclass(self, PlannerNodeOptions))  # refuses a bad one
        self.config = PlannerConfig.from_dict(read_dataclass(self, PlannerConfig))
        if learner is None:
            path = self.get_parameter("load_checkpoint").value
            if not path:
                raise ValueError(
                    "planner_node shares the controller's learner: compose it in the "
                    "controller's process (make_planner_node(learner)), or set "
                    "load_checkpoint to plan on a saved learner (stats only)"
                )
            learner = IBRLLearner.load(path)
            self.get_logger().warning(
                f"standalone: planning on a private copy loaded from {path}; the running "
                "controller is not affected (publishing planner stats only)"
            )
        features = FeatureMap(tuple(self.get_parameter("features").value))
        if len(features) != learner.state_dim:
            raise ValueError(
                f"features: {len(features)} names for a {learner.state_dim}-D learner state"
            )
        lo, hi = features.nominal_ranges()
        actions = action_names or default_action_names(learner.action_dim)
        model = make_model(self.config, features.names, actions, (hi - lo) / 2)
        self.learner = learner
        self.planner = Planner(learner, model, self.config.strategy, self.config.budget(),
                               self.config)  # fmt: skip
        self.pub_stats = self.create_publisher(PlannerStats, "/ibrl/planner/stats", STATE_QOS)
        self.create_subscription(Transition, "/ibrl/transition", self._on_transition, STATE_QOS)
        self._last_header = None
        self._arrivals = _PeriodEstimate()
        self.get_logger().info(
            f"strategy {self.config.strategy}, budget {self.config.budget_mode} "
            f"({self.config.budget_updates} updates / {self.config.budget_time * 1e3:.1f} ms)"
        )

    def _on_transition(self, msg: Transition) -> None:
        """One real transition: model update (Figure 2 (3)), then a planning slice (5)-(7)."""
        p = self.planner
        period = self._arrivals.tick(time.monotonic())
        if self.get_parameter("until_next_state").value and p.budget.cfg.mode == "time":
            # the spare time: until shortly before the next state is due
            margin = float(self.get_parameter("deadline_margin").value)
            p.budget.cfg.time = max(0.0, period - margin) if period > 0 else 0.0
        problem = msg_checks.problem(msg)
        if problem:
            ok = p.reject(problem)
        else:
            ok = p.observe(np.asarray(msg.state), np.asarray(msg.action), msg.reward,
                           np.asarray(msg.next_state), msg.terminal)  # fmt: skip
        if not ok:
            self.get_logger().warning(
                f"dropped transition of trial {msg.trial}: {p.last_rejection}",
                throttle_duration_sec=5.0,
            )
        elif not msg.terminal:
            p.plan()
        self._last_header = msg.header
        n = p.stats.transitions + p.stats.rejected
        if n % max(1, int(self.get_parameter("stats_period").value)) == 0:
            self.publish_stats()

    def publish_stats(self) -> None:
        s = self.planner.stats
        msg = PlannerStats(strategy=s.strategy, transitions=s.transitions, rejected=s.rejected)
        if self._last_header is not None:
            msg.header = self._last_header
        msg.updates = s.updates
        msg.updates_last_step = s.updates_last_step
        msg.queue_length = s.queue_length
        msg.model_error = float(s.model_error)
        msg.budget_used = float(s.budget_used)
        self.pub_stats.publish(msg)

    def destroy_node(self) -> None:
        self.planner.close()  # detach from the shared learner first
        super().destroy_node()


class _PeriodEstimate:
    """The period of the transitions (= of the control steps), a running median of the last
    intervals: robust to the gap between two trials."""

    def __init__(self, window: int = 15) -> None:
        self.intervals: deque[float] = deque(maxlen=window)
        self.last: float | None = None

    def tick(self, now: float) -> float:
        if self.last is not None:
            self.intervals.append(now - self.last)
        self.last = now
        return float(np.median(self.intervals)) if self.intervals else 0.0


def make_planner_node(learner: IBRLLearner, **kwargs) -> PlannerNode:
    """The planner node on the controller's learner, for composition in one executor.
    kwargs go to the node (context=, parameter_overrides=, action_names=, composed_parameters=:
    the names the controller node declares, which a process-wide `-p` may set)."""
    return PlannerNode(learner=learner, **kwargs)


def main(argv: list[str] | None = None) -> int:
    return node_main(
        "planner_node",
        "Model-based planning for the IBRL learner. It must share the "
        "controller's learner: compose it with the controller in one process "
        "(make_planner_node); standalone it needs -p load_checkpoint:=FILE and then only "
        "publishes planner stats. Parameters: --ros-args --params-file config/planner.yaml.",
        lambda _args, context: PlannerNode(context=context),
        argv,
    )


if __name__ == "__main__":
    sys.exit(main())
