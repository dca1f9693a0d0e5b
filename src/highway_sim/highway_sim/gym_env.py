"""Gymnasium environment over the same simulator core.

    import gymnasium as gym
    import highway_sim.gym_env  # registers the ids
    env = gym.make("HighwayLaneFollow-v0", track="winding", speed=25.0, dynamics="simple")

Observation (Box, float64): [lateral_offset (m, +/-10), heading_error (rad, +/-pi), curvature
(1/m, +/-0.5), preview_curvature at each SimConfig.preview_distance (1/m, +/-0.5)..., speed
(m/s, 0..100), yaw_rate (rad/s, +/-10)], clipped into those bounds.
Action (Box, float32, in [-1, 1]): [steering / max_steering] for HighwayLaneFollow-v0; with
control_acceleration=True (HighwayLaneFollowAccel-v0) also [acceleration / limit], scaled by
max_acceleration when positive and -min_acceleration when negative. Without acceleration
control the speed is held by the hand-coded P controller (the paper's learner steers only).
terminated = left the road; truncated = max_trial_time reached.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from highway_sim.config import SimConfig
from highway_sim.observation import Observation
from highway_sim.simulator import Simulator

ENV_ID = "HighwayLaneFollow-v0"
ENV_ID_ACCEL = "HighwayLaneFollowAccel-v0"


# finite bounds of each observation entry (values are clipped into them; the trial ends long
# before the lateral offset reaches 10 m)
_LAT, _CURV, _SPEED, _YAW = 10.0, 0.5, 100.0, 10.0


def observation_bounds(n_preview: int) -> tuple[np.ndarray, np.ndarray]:
    high = np.array([_LAT, math.pi, *([_CURV] * (1 + n_preview)), _SPEED, _YAW])
    low = -high
    low[-2] = 0.0
    return low, high


def observation_vector(obs: Observation) -> np.ndarray:
    """[y, e, kappa, preview kappa..., speed, yaw rate] as float64, clipped into the Box."""
    low, high = observation_bounds(len(obs.preview_curvature))
    v = np.array(
        [
            obs.lateral_offset,
            obs.heading_error,
            obs.curvature,
            *obs.preview_curvature,
            obs.speed,
            obs.yaw_rate,
        ],
        dtype=np.float64,
    )
    return np.clip(v, low, high)


class HighwayLaneFollowEnv(gym.Env):
    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(
        self,
        track: str = "oval",
        speed: float = 25.0,
        dynamics: str = "simple",
        control_acceleration: bool = False,
        config: SimConfig | None = None,
        speed_gain: float = 1.0,
    ) -> None:
        base = config or SimConfig()
        self.config = base.replace(track=track, speed=float(speed), dynamics=dynamics)
        self.sim = Simulator(self.config)
        self.control_acceleration = bool(control_acceleration)
        self.speed_gain = float(speed_gain)
        low, high = observation_bounds(len(self.config.preview_distance))
        self.observation_space = spaces.Box(low, high, dtype=np.float64)
        n_act = 2 if self.control_acceleration else 1
        self.action_space = spaces.Box(-1.0, 1.0, shape=(n_act,), dtype=np.float32)
        self._obs: Observation | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        trial_seed = int(self.np_random.integers(0, 2**31 - 1))
        opts = options or {}
        self._obs = self.sim.reset(
            track=opts.get("track"), speed=opts.get("speed"), seed=trial_seed
        )
        return observation_vector(self._obs), {"trial": self._obs.trial, "seed": trial_seed}

    def step(self, action):
        if self._obs is None:
            raise RuntimeError("HighwayLaneFollowEnv.step before reset")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        cfg = self.config
        steering = float(np.clip(a[0], -1.0, 1.0)) * cfg.max_steering
        if self.control_acceleration:
            u = float(np.clip(a[1], -1.0, 1.0))
            accel = u * (cfg.max_acceleration if u >= 0.0 else -cfg.min_acceleration)
        else:
            accel = self.speed_gain * (self._obs.target_speed - self._obs.speed)
        res = self.sim.step(steering, accel)
        self._obs = res.observation
        info: dict[str, Any] = {"clamped": res.clamped}
        terminated = truncated = False
        if res.summary is not None:
            info["summary"] = res.summary
            terminated = res.summary.termination_reason == "off_road"
            truncated = not terminated
        return observation_vector(self._obs), float(res.reward), terminated, truncated, info


def _register() -> None:
    for env_id, accel in ((ENV_ID, False), (ENV_ID_ACCEL, True)):
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="highway_sim.gym_env:HighwayLaneFollowEnv",
                kwargs={"control_acceleration": accel},
            )


_register()
