"""ROS-free model-based planning for the IBRL learner (Forbes & Andre, Section 2, Figure 2).

Public API:
    DBNModel, RLS                       linear-Gaussian DBN vehicle + reward model (dbn.py)
    Budget, BudgetConfig                time or update-count budget per control step
    Planner, PlannerConfig, PlannerStats, make_model, LANE_STRUCTURE, STRATEGIES
    PlanningController                  ControllerCore + Planner for headless training
"""

from .budget import Budget, BudgetConfig
from .controller import PlanningController
from .dbn import RLS, DBNModel, parse_structure, parse_term
from .planner import (
    LANE_STRUCTURE,
    STRATEGIES,
    Planner,
    PlannerConfig,
    PlannerStats,
    default_action_names,
    make_model,
)
from .propagation import Backup, ValuePropagation
from .successors import SuccessorIndex
from .sweeping import PrioritizedSweeping

__all__ = [
    "LANE_STRUCTURE",
    "RLS",
    "STRATEGIES",
    "Backup",
    "Budget",
    "BudgetConfig",
    "DBNModel",
    "Planner",
    "PlannerConfig",
    "PlannerStats",
    "PlanningController",
    "PrioritizedSweeping",
    "SuccessorIndex",
    "ValuePropagation",
    "default_action_names",
    "make_model",
    "parse_structure",
    "parse_term",
]
