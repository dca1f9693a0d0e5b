"""The lane-following controller around the IBRL learner (no ROS import).

One control step: Observation -> state features s_t -> learner (DoIBRLStep, or the greedy
policy in evaluate mode) -> action -> steering / acceleration command, clamped and checked
finite. The ROS node and the headless trainer both call `ControllerCore.step`, so the same
seed gives the same commands either way.

Action parametrisation (`steering_reference`):
  none         the learned action is the road-wheel angle itself (the paper's set-up).
  feedforward  the learned action is a correction around the curvature feed-forward
               asin(W kappa) of the hand-coded controller (Section 3): the learner only has
               to learn the feedback part. Both are measured in docs/results.md.
Unit of the learned steering action (`steering_action`):
  angle                 radians of tyre angle (within +-steering_range).
  lateral_acceleration  m/s^2 of lane-frame lateral acceleration (within
               +-lateral_acceleration_range), turned into a tyre angle by the simple model's
               inverse, asin(W (kappa + a / v^2)) (kappa = 0 without the feed-forward): the same
               action has the same effect on (y, dy/dt) at every speed, so one learner can
               generalise across speeds (domain knowledge: the kinematic bicycle model).
Throttle (`throttle`): held by a P speed controller (the paper's lane-following learner
controls only the steering), or learned as a second action dimension.
Steering (`steering`): learned (above), or held by the hand-coded lane keeper (the
`handcoded` plugin of lane_keepers) so that only the acceleration is learned: the
vehicle-tracking task of docs/traffic.md (steering handcoded + throttle learned: a 1-D
action, the acceleration; both learned: the 2-D action [steering, acceleration] with the
learner's 2-D beam search).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from highway_sim.observation import curvature_ahead
from highway_sim.validation import param, refuse_unknown, validate
from ibrl_controller import lane_keepers
from ibrl_controller.features import FeatureMap
from ibrl_controller.learner import IBRLLearner, LearnerConfig
from ibrl_controller.learner.config import ConfigError
from ibrl_controller.supervisor import Decision, SafetySupervisor, SupervisorConfig

# The default state: one look-ahead feature, sign(xi) sqrt|xi| with xi = y + 7 m sin(e); chosen
# by the experiments of docs/results.md (it learned fastest and got closest to hand-coded).
DEFAULT_FEATURES = ("lookahead_offset_sqrt",)
# The full lane state, which the planner's DBN structure (config/planner.yaml) is written for.
LANE_FEATURES = ("lateral_offset", "heading_error", "curvature", "preview_curvature_2")
# [m/s] below this the lateral-acceleration action is converted as if at this speed: a / v^2
# would ask for full lock at a standstill.
MIN_SPEED_FOR_LATERAL_ACCELERATION = 5.0


@dataclass
class ControllerConfig:
    """Controller parameters (config/ibrl_controller.yaml); units in brackets."""

    mode: str = param(
        "learn", "learn | evaluate (greedy policy, no learning)", choices=("learn", "evaluate")
    )
    features: tuple[str, ...] = param(DEFAULT_FEATURES, "state vector s_t, see features.py")
    steering_reference: str = param(
        "feedforward", "none | feedforward", choices=("none", "feedforward")
    )
    feedforward_preview: int = param(
        -1, "curvature for the feed-forward: -1 under the car, i: preview i", ge=-1
    )
    feedforward_lead: float = param(
        0.0,
        "[s] with feedforward_preview -1: the feed-forward's curvature speed x lead ahead "
        "(0: under the car; half a control step: the curvature along the step a command holds)",
        ge=0.0,
    )
    steering_range: float = param(0.05, "[rad] half-range of the learned steering action", gt=0.0)
    steering_action: str = param(
        "angle",
        "angle | lateral_acceleration (unit of the learned action)",
        choices=("angle", "lateral_acceleration"),
    )
    lateral_acceleration_range: float = param(
        2.0, "[m/s^2] half-range of a lateral-acceleration action", gt=0.0
    )
    max_steering: float = param(0.15, "[rad] limit of the published steering command", gt=0.0)
    throttle: str = param(
        "speed_controller", "speed_controller | learned", choices=("speed_controller", "learned")
    )
    steering: str = param(
        "learned",
        "learned | handcoded (the lane keeper; needs throttle learned)",
        choices=("learned", "handcoded"),
    )
    acceleration_range: float = param(2.0, "[m/s^2] half-range of a learned acceleration", gt=0.0)
    speed_gain: float = param(0.5, "[1/s] P gain of the speed controller", ge=0.0)
    min_acceleration: float = param(-8.0, "[m/s^2] limit of the published acceleration", le=0.0)
    max_acceleration: float = param(3.0, "[m/s^2] limit of the published acceleration", ge=0.0)
    wheelbase: float = param(2.8, "[m] W, for the feed-forward asin(W kappa)", gt=0.0)
    seed: int = param(0, "seeds the learner's random numbers (exploration, table choice)", ge=0)
    # a narrower kernel than the learner's own default (0.15): resolution near the centre
    learner: LearnerConfig = field(default_factory=lambda: LearnerConfig(bandwidth=0.1))
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)  # off by default

    def __post_init__(self) -> None:
        if isinstance(self.learner, dict):
            self.learner = LearnerConfig.from_dict(self.learner)
        if isinstance(self.supervisor, dict):
            self.supervisor = SupervisorConfig.from_dict(self.supervisor)
        validate(self)
        if self.steering == "handcoded" and self.throttle != "learned":
            raise ValueError("steering='handcoded' needs throttle='learned' (nothing to learn)")
        FeatureMap(self.features)  # validates the names

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ControllerConfig:
        return cls(**refuse_unknown(cls, data, "controller parameter"))


class ControllerCore:
    """Observation in, command out; owns the learner."""

    def __init__(self, config: ControllerConfig, learner: IBRLLearner | None = None):
        self.cfg = config
        self.features = FeatureMap(config.features)
        lo, hi = self.action_box()
        if learner is None:
            state_lo, state_hi = self.features.nominal_ranges()
            learner = IBRLLearner(
                len(self.features), lo, hi, config.learner, state_lo, state_hi, seed=config.seed
            )
        elif learner.state_dim != len(self.features) or learner.action_dim != len(lo):
            raise ValueError(
                f"learner has state/action dims {learner.state_dim}/{learner.action_dim}, "
                f"the configuration needs {len(self.features)}/{len(lo)}"
            )
        self.learner = learner
        # previews the features and the feed-forward read: an observation with fewer is refused
        previews = [int(n.rsplit("_", 1)[1]) for n in config.features if n.startswith("preview_")]
        if config.steering_reference == "feedforward" and config.steering == "learned":
            previews.append(config.feedforward_preview)
        self.previews_needed = max(previews, default=-1) + 1
        self.last_state: np.ndarray | None = None
        self.last_action: np.ndarray | None = None
        self.last_command = (0.0, 0.0)
        sup = config.supervisor
        wanted = sup.enabled or sup.demonstration_trials > 0
        self.supervisor = SafetySupervisor(sup) if wanted else None
        self.last_decision: Decision | None = None  # the supervisor's, this step
        self.lane_keeper = None
        if config.steering == "handcoded":  # tuned gains of the observation's dynamics
            self.lane_keeper = lane_keepers.load("handcoded", "steering")

    def action_box(self) -> tuple[np.ndarray, np.ndarray]:
        cfg = self.cfg
        steering_half = (
            cfg.lateral_acceleration_range
            if cfg.steering_action == "lateral_acceleration"
            else cfg.steering_range
        )
        half = [steering_half] if cfg.steering == "learned" else []
        if cfg.throttle == "learned":
            half.append(cfg.acceleration_range)
        half = np.array(half)
        return -half, half

    @property
    def learning(self) -> bool:
        return self.cfg.mode == "learn"

    # ---- one control step ----------------------------------------------------------------
    def begin_trial(self) -> None:
        self.learner.begin_episode()
        self.last_action = None
        if self.supervisor is not None:
            self.supervisor.begin_trial()

    def step(
        self, obs, reward: float = 0.0, terminal: bool = False, truncated: bool = False
    ) -> tuple[float, float]:
        """Command for `obs`. `reward` is r_{t-1} (ignored on a trial's first step); a
        terminal state (off road: terminal; time limit: terminal and truncated) gives the
        learner its last update and answers with the safe command. Bad input raises
        ValueError before the learner is touched."""
        if len(obs.preview_curvature) < self.previews_needed:
            raise ValueError(
                f"the configuration reads {self.previews_needed} curvature previews, the "
                f"observation has {len(obs.preview_curvature)} (simulator preview_distance)"
            )
        state = self.features(obs)
        if not np.all(np.isfinite(state)):
            raise ValueError(f"non-finite state features {dict(zip(self.features.names, state))}")
        self.last_state = state
        self.last_decision = None
        if terminal:
            if self.learning:
                self.learner.step(state, reward, terminal=not truncated, truncated=truncated)
            self.last_action = None
            return self.safe_command()
        if self.supervisor is not None and (self.learning or self.cfg.supervisor.evaluate):
            self.last_decision = self.supervisor.decide(obs)
            if self.last_decision.intervene:
                return self._fallback_step(obs, state, reward, self.last_decision)
        if self.learning:
            action = self.learner.step(state, reward)
        else:
            action = self.learner.act(state, greedy=True, previous_action=self.last_action)
        self.last_action = action
        command = self.command_from_action(obs, action)
        self.last_command = command
        return command

    def _fallback_step(self, obs, state, reward: float, decision: Decision) -> tuple[float, float]:
        """The supervisor's fallback drives; the learner learns from its action (off-policy)
        and from the take-over (the penalty on the reward of the step that led to it)."""
        steering, acceleration = self.clamp(*self.supervisor.command(obs))  # what is executed
        action = self.action_from_command(obs, steering, acceleration)
        if self.learning:
            penalty = self.cfg.supervisor.intervention_penalty if decision.takeover else 0.0
            self.learner.step(state, reward + penalty, behaviour_action=action)
        self.last_action = action
        self.last_command = (steering, acceleration)
        return self.last_command

    def action_from_command(self, obs, steering: float, acceleration: float) -> np.ndarray:
        """The learner's action for a command (the inverse of command_from_action), clipped
        into the action box: how a fallback controller's step is stored."""
        cfg = self.cfg
        parts = []
        if self.lane_keeper is None:
            if cfg.steering_action == "lateral_acceleration":
                kappa, v2 = self._lateral_acceleration_frame(obs)
                parts.append((math.sin(steering) / cfg.wheelbase - kappa) * v2)
            elif cfg.steering_reference == "feedforward":
                parts.append(steering - self.feedforward(obs))
            else:
                parts.append(steering)
        if cfg.throttle == "learned":
            parts.append(acceleration)
        lo, hi = self.action_box()
        return np.clip(np.array(parts, dtype=float), lo, hi)

    def command_from_action(self, obs, action: np.ndarray) -> tuple[float, float]:
        cfg = self.cfg
        if self.lane_keeper is not None:  # the action is the acceleration alone
            return self.clamp(self.lane_keeper.command(obs)[0], float(action[0]))
        if cfg.steering_action == "lateral_acceleration":
            steering = self.steering_for_lateral_acceleration(obs, float(action[0]))
        else:
            steering = float(action[0])
            if cfg.steering_reference == "feedforward":
                steering += self.feedforward(obs)
        if cfg.throttle == "learned":
            acceleration = float(action[1])
        else:
            acceleration = cfg.speed_gain * (obs.target_speed - obs.speed)
        return self.clamp(steering, acceleration)

    def feedforward_curvature(self, obs) -> float:
        i = self.cfg.feedforward_preview
        if i >= 0:
            return obs.preview_curvature[i]
        return curvature_ahead(obs, obs.speed * self.cfg.feedforward_lead)  # lead 0: under the car

    def feedforward(self, obs) -> float:
        """Tyre angle that holds the curve: asin(W kappa) (Section 3)."""
        return math.asin(max(-1.0, min(1.0, self.cfg.wheelbase * self.feedforward_curvature(obs))))

    def steering_for_lateral_acceleration(self, obs, a: float) -> float:
        """Tyre angle whose lane-frame lateral acceleration is `a` in the simple model:
        d2y/dt2 = v^2 (sin(alpha) / W - kappa) for small e, so alpha = asin(W (kappa + a / v^2))."""
        kappa, v2 = self._lateral_acceleration_frame(obs)
        return math.asin(max(-1.0, min(1.0, self.cfg.wheelbase * (kappa + a / v2))))

    def _lateral_acceleration_frame(self, obs) -> tuple[float, float]:
        """(kappa the action is measured around, v^2) of the lateral-acceleration conversion."""
        feedforward = self.cfg.steering_reference == "feedforward"
        kappa = self.feedforward_curvature(obs) if feedforward else 0.0
        return kappa, max(obs.speed, MIN_SPEED_FOR_LATERAL_ACCELERATION) ** 2

    def clamp(self, steering: float, acceleration: float) -> tuple[float, float]:
        """Published commands are always finite and within the configured limits."""
        if not (math.isfinite(steering) and math.isfinite(acceleration)):
            return self.safe_command()
        cfg = self.cfg
        steering = min(max(steering, -cfg.max_steering), cfg.max_steering)
        acceleration = min(max(acceleration, cfg.min_acceleration), cfg.max_acceleration)
        return steering, acceleration

    @staticmethod
    def safe_command() -> tuple[float, float]:
        """Fallback when input is missing, stale or bad: steer straight, coast."""
        return 0.0, 0.0


NODE_NAME = "ibrl_controller_node"


@dataclass(frozen=True)
class ControllerNodeOptions:
    """The node's own parameters (not the controller's); validated at the node's start."""

    checkpoint_path: str = param("", "file the learner is saved to ('' = no checkpoints)")
    checkpoint_period: int = param(
        50, "[trials] save the learner every N trials (0 = only at exit)", ge=0
    )
    load_checkpoint: str = param("", "start from this checkpoint file ('' = a fresh learner)")
    state_timeout: float = param(
        1.0, "[s] no complete step (state, lane, reward) this long: safe command", gt=0.0
    )
    stats_period: int = param(10, "[steps] publish /ibrl/stats every this many steps", ge=1)
    publish_transitions: bool = param(True, "publish /ibrl/transition for the planner")
    rerun_q_path: str = param("", "save Rerun views of the learned Q to this .rrd ('' = off)")
    rerun_q_period: int = param(10, "[trials] update the Q views every N trials", ge=1)
    wait_for_nodes: tuple[str, ...] = param(
        ("",),
        "answer no state (no safe command either) until these nodes subscribe to "
        "/vehicle/command (e.g. ['recorder'], so a bag misses no command; [''] = none)",
    )

    def __post_init__(self) -> None:
        validate(self, "parameter {name!r} must be {rule}, got {value!r}")


NODE_ONLY_KEYS = tuple(f.name for f in fields(ControllerNodeOptions))


def controller_config_from_params(params: dict[str, Any]) -> ControllerConfig:
    """ControllerConfig from ROS-style parameters (`learner.<name>` keys for the learner);
    the node's own keys are ignored; an unknown key or bad value raises ValueError naming it."""
    own, learner, supervisor = {}, {}, {}
    for key, value in params.items():
        if key.startswith("learner."):
            learner[key[len("learner.") :]] = value
        elif key.startswith("supervisor."):
            supervisor[key[len("supervisor.") :]] = value
        elif key not in NODE_ONLY_KEYS:
            own[key] = value
    own["learner"] = LearnerConfig.from_dict(learner)
    own["supervisor"] = SupervisorConfig.from_dict(supervisor)
    return ControllerConfig.from_dict(own)


def load_controller_params(path, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """The controller's parameters in a ROS parameter file (config/ibrl_controller.yaml), as
    a plain dict, with ``overrides`` applied (not yet validated)."""
    import yaml

    with open(path, encoding="utf-8") as fh:
        data = yaml.safe_load(fh) or {}
    try:
        params = dict(data[NODE_NAME]["ros__parameters"])
    except (KeyError, TypeError):
        raise ValueError(f"{path}: expected '{NODE_NAME}: ros__parameters: ...'") from None
    params.update(overrides or {})
    return params


def load_controller_config(path, overrides: dict[str, Any] | None = None) -> ControllerConfig:
    """The controller section of a ROS parameter file (config/ibrl_controller.yaml); a bad
    value raises ConfigError naming it."""
    params = load_controller_params(path, overrides)
    try:
        return controller_config_from_params(params)
    except ConfigError:
        raise
    except ValueError as exc:  # e.g. an unknown feature: the configuration is what is wrong
        raise ConfigError(str(exc)) from None
