"""ROS-free instance-based RL learner (Forbes & Andre, "Representations for Learning Control
Policies", Section 1).

Public API:
    LearnerConfig, ConfigError          typed hyper-parameters (config.py)
    IBRLLearner                          DoIBRLStep agent: step / begin_episode / act / save / load
    QFunction, InstanceView              the instance-based Q (agent.q): planner-facing API
    IBRLAgent                            Gymnasium adapter: from_env / train / evaluate
    save_learner, load_learner, CheckpointError
"""

from .agent import IBRLLearner, LearnerStats, load_learner, save_learner
from .checkpoint import CheckpointError
from .config import ConfigError, LearnerConfig
from .gym_agent import IBRLAgent
from .q_function import InstanceView, QFunction
from .schedules import Schedule

__all__ = [
    "CheckpointError",
    "ConfigError",
    "IBRLAgent",
    "IBRLLearner",
    "InstanceView",
    "LearnerConfig",
    "LearnerStats",
    "QFunction",
    "Schedule",
    "load_learner",
    "save_learner",
]
