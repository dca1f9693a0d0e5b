"""What planning may read of the learner and how it backs values up (Section 2's seam).

The planner (`ibrl_controller.planning`) imports nothing else of the learner: these protocols
name every attribute and method it uses, so the seam is visible to readers, type checkers and
import tools (test/test_planning_api.py checks both the imports and that IBRLLearner and
QFunction provide every member). Reading is of the instance memory and the argsup search;
writing is only through `QFunction.update` (one TD-style backup, Eq. 2),
`QFunction.apply_value_deltas` (batched sweeps) and `QFunction.add_instances` (the action
fan's model-valued instances), which keep the learner's bookkeeping
(value bounds, averaging scores, versions, listeners) in one place.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

from ._jit import njit
from .kernel import table_value, weighted_mean
from .q_function import ABSURD, return_range

__all__ = [
    "ABSURD",
    "PlanningLearner",
    "PlanningLearnerConfig",
    "PlanningLearnerStats",
    "PlanningMemory",
    "PlanningQ",
    "PlanningQConfig",
    "PlanningSearch",
    "njit",
    "return_range",
    "table_value",
    "weighted_mean",
]


@runtime_checkable
class PlanningQConfig(Protocol):
    """The kernel settings planning reads (learner.config.LearnerConfig)."""

    k_neighbours: int
    tau_k: float
    prior_weight: float
    prior_q: float
    tau_d: float  # the density bound the action fan keeps too


@runtime_checkable
class PlanningLearnerConfig(Protocol):
    """The learning settings planning reads (learner.config.LearnerConfig)."""

    gamma: float
    value_estimator: str  # single | double | clipped


@runtime_checkable
class PlanningLearnerStats(Protocol):
    """The learner's counters planning reads (learner.agent.LearnerStats)."""

    last_td_error: float  # a new instance enters the sweep's queue with it


@runtime_checkable
class PlanningMemory(Protocol):
    """The stored instances (learner.instances.InstanceMemory), read only."""

    x: np.ndarray  # (capacity, state_dim + action_dim) inputs of the instances
    q: np.ndarray  # (n_tables, capacity) stored values
    alive: np.ndarray  # (capacity,) bool: slot holds an instance
    birth: np.ndarray  # (capacity,) birth number of each slot's instance
    high: int  # slots [0, high) have been used
    next_birth: int  # birth number of the next stored instance

    @property
    def capacity(self) -> int: ...
    def alive_ids(self) -> np.ndarray: ...
    def born_since(self, cut: int) -> np.ndarray | None: ...


@runtime_checkable
class PlanningSearch(Protocol):
    """The beam-search argsup (learner.argsup.BeamSearch)."""

    def candidates(self, state: np.ndarray): ...
    def argsup(self, state, table=None, previous=None, cand=None) -> np.ndarray: ...
    def neighbours_at(self, cand, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...
    def state_part_batch(self, states: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class PlanningQ(Protocol):
    """The instance-based Q-function (learner.q_function.QFunction) as planning sees it."""

    cfg: PlanningQConfig
    memory: PlanningMemory
    search: PlanningSearch
    state_dim: int
    action_dim: int
    dim: int
    n_tables: int
    action_low: np.ndarray
    action_high: np.ndarray
    z_epoch: int  # bumped when every instance's whitened coordinates change
    structure_version: int  # bumped on every add / remove / re-index

    def to_z(self, x: np.ndarray) -> np.ndarray: ...
    def neighbours(self, x) -> tuple[np.ndarray, np.ndarray]: ...
    def greedy(self, states, table=None, previous_actions=None) -> tuple[np.ndarray, ...]: ...
    def value_bounds(self) -> tuple[float, float]: ...
    def add_instances(self, x, values, visits=None, stamp=None, enforce=True) -> np.ndarray: ...
    def values_of(self, ids: np.ndarray, table=None) -> np.ndarray: ...
    def value_at(self, ids: np.ndarray, d2: np.ndarray, table=None) -> float: ...
    def subscribe(self, listener: Callable) -> None: ...
    def update(self, x, target, alpha: float | None = None, table: int | None = None) -> float: ...
    def apply_value_deltas(self, slots: np.ndarray, table: int, delta: np.ndarray) -> None: ...


@runtime_checkable
class PlanningLearner(Protocol):
    """The agent (learner.agent.IBRLLearner): its Q-function, step size, gamma and estimator."""

    q: PlanningQ
    cfg: PlanningLearnerConfig
    stats: PlanningLearnerStats

    @property
    def alpha(self) -> float: ...
