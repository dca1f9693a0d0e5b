"""The lane-following task of Section 3: a vehicle on a track, trials of at most 200 s.

Per control step (dt, default 0.1 s) the simulator clamps the commands to the actuator limits,
advances the dynamics, projects the vehicle onto the centreline (local search from the last
arc length) and scores the step:

    r = -(y^2 + (c e)^2) dt           y lateral offset [m], e heading error [rad], c = 5
    r = off_road_penalty (-10)        instead, on the step that ends with |y| > road_half_width

A trial ends when the car leaves the road ('off_road'), when max_trial_time has been simulated
('timeout', also when an open track runs out), or when reset() interrupts it ('reset').

With SimConfig.scenario set (opt-in; docs/traffic.md) the car shares a multi-lane road with a
lead vehicle and IDM traffic: each Observation carries its gap to the lead (`tracking`), the
reward adds the tracking term, and a collision ends the trial ('collision', its penalty), as
does falling too far behind the lead ('lost_lead').

What a step rewards and what ends a trial is the simulator's task (`task`, hooks called around
the dynamics): `task.LaneFollowing`, or `traffic.tracking.VehicleTracking` for a scenario.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from highway_sim.config import (
    SimConfig,
    load_sim_config,
    load_vehicle_params,
    sim_config_from_params,
    simple_params,
)
from highway_sim.dynamics import DYNAMICS_NAMES, ComplexParams, make_dynamics
from highway_sim.observation import Observation, TrackingObservation
from highway_sim.task import (  # noqa: F401  (the reasons are re-exported)
    REASON_COLLISION,
    REASON_LOST_LEAD,
    REASON_OFF_ROAD,
    REASON_RESET,
    REASON_TIMEOUT,
    LaneFollowing,
    TrialStats,
    TrialSummary,
)
from highway_sim.track import Track
from highway_sim.track_library import resolve_track
from highway_sim.traffic.tracking import TrackingStats

__all__ = [
    "Observation",
    "SimConfig",
    "Simulator",
    "StepResult",
    "TrialSummary",
    "load_sim_config",
    "sim_config_from_params",
]


@dataclass(frozen=True, slots=True)
class StepResult:
    observation: Observation
    reward: float
    terminal: bool
    summary: TrialSummary | None  # set when this step ended the trial
    clamped: bool  # a command was outside its limits and was clamped


class Simulator:
    """Headless lane-following simulator; the ROS node is a thin wrapper around this."""

    def __init__(self, config: SimConfig | None = None, seed: int | None = None) -> None:
        self.config = config or SimConfig()
        if seed is not None:
            self.config = self.config.replace(seed=seed)
        self.scenario = None  # traffic: opt-in through config.scenario (docs/traffic.md)
        if self.config.scenario:
            from highway_sim.traffic.scenario import apply_scenario, load_scenario

            self.scenario = load_scenario(self.config.scenario)
            self.config = apply_scenario(self.config, self.scenario)
        self._seeds = np.random.default_rng(self.config.seed)  # draws each trial's seed
        self._tracks: dict[str, Track] = {}
        self._vehicle = (
            load_vehicle_params(self.config.vehicle_params_file)
            if self.config.vehicle_params_file
            else ComplexParams()
        )
        self.track = self._get_track(self.config.track)
        self.task = LaneFollowing(self.config)  # reward, termination, observation extras
        if self.scenario is not None:
            from highway_sim.traffic.tracking import VehicleTracking

            self.task = VehicleTracking(self.config, self.scenario, self.track)
        self.dynamics = make_dynamics(self.config.dynamics, self._params(self.config.dynamics))
        self.speed = self.config.speed
        self.trial = -1
        self.active = False  # a trial is running (reset done, not yet terminal)
        self.last_summary: TrialSummary | None = None
        self._obs: Observation | None = None

    # ----- helpers ----------------------------------------------------------------------------
    def _get_track(self, name: str) -> Track:
        if name not in self._tracks:
            self._tracks[name] = resolve_track(name)
        return self._tracks[name]

    def _params(self, dynamics: str):
        return simple_params(self.config) if dynamics == "simple" else self._vehicle

    @property
    def observation(self) -> Observation:
        if self._obs is None:
            raise RuntimeError("Simulator: call reset() first")
        return self._obs

    @property
    def traffic(self):
        """The other vehicles (traffic.world.TrafficWorld) of a traffic scenario, else None."""
        return getattr(self.task, "world", None)

    @property
    def tracking_stats(self) -> TrackingStats | None:
        """The running trial's gap statistics (traffic scenarios), else None."""
        return getattr(self.task, "stats", None)

    @property
    def wheelbase(self) -> float:
        return self.dynamics.wheelbase

    # ----- trials -----------------------------------------------------------------------------
    def end_trial(self, reason: str = REASON_RESET) -> TrialSummary | None:
        """End the running trial (if any) and return its summary."""
        if not self.active:
            return None
        self.active = False
        self.last_summary = self._stats.summary(reason)
        return self.last_summary

    def reset(
        self,
        track: str | None = None,
        speed: float | None = None,
        dynamics: str | None = None,
        seed: int | None = None,
    ) -> Observation:
        """Start a new trial; None keeps the current track / speed / dynamics and draws the
        next seed. A running trial ends with reason 'reset' (see last_summary). All arguments
        are validated before anything changes."""
        if speed is not None and (
            isinstance(speed, bool) or not isinstance(speed, int | float)
            or not math.isfinite(speed) or speed <= 0.0
        ):  # fmt: skip
            raise ValueError(f"reset: 'speed' must be a finite number > 0, got {speed!r}")
        if dynamics is not None and dynamics not in DYNAMICS_NAMES:
            raise ValueError(
                f"reset: unknown dynamics {dynamics!r}; valid names: {', '.join(DYNAMICS_NAMES)}"
            )
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
            raise ValueError(f"reset: 'seed' must be an int >= 0, got {seed!r}")
        if self.scenario is not None and track is not None and track != self.scenario.track:
            raise ValueError(f"reset: scenario {self.scenario.name!r} runs on track "
                             f"{self.scenario.track!r}, not {track!r}")  # fmt: skip
        new_track = self._get_track(track) if track is not None else self.track  # may raise

        self.end_trial(REASON_RESET)
        self.track = new_track
        changes = {}
        if track is not None:
            changes["track"] = track
        if speed is not None:
            changes["speed"] = float(speed)
            self.speed = float(speed)
        if dynamics is not None and dynamics != self.dynamics.name:
            changes["dynamics"] = dynamics
            self.dynamics = make_dynamics(dynamics, self._params(dynamics))
        if changes:  # sim.config always describes the running trial
            self.config = self.config.replace(**changes)
        trial_seed = int(self._seeds.integers(0, 2**31 - 1)) if seed is None else seed
        self.trial += 1
        self._init_trial(trial_seed)
        return self._obs  # type: ignore[return-value]

    def _init_trial(self, trial_seed: int) -> None:
        cfg, tr = self.config, self.track
        rng = np.random.default_rng(trial_seed)
        if cfg.random_start:
            # an open road must leave room for a whole trial ahead
            room = tr.length if tr.closed else tr.length - 1.05 * self.speed * cfg.max_trial_time
            s0 = float(rng.uniform(0.0, max(room, 0.0)))
        else:
            s0 = tr.wrap_s(cfg.start_arc_length)
        y0 = float(rng.uniform(-cfg.initial_lateral_offset_max, cfg.initial_lateral_offset_max))
        e0 = float(rng.uniform(-cfg.initial_heading_error_max, cfg.initial_heading_error_max))
        cx, cy, psi = tr.pose_at(s0)
        x0, y0w = cx - y0 * math.sin(psi), cy + y0 * math.cos(psi)
        # cruising on the road: the complex car starts in steady cornering for the curvature
        self.dynamics.reset(x0, y0w, psi + e0, self.speed, tr.curvature_at(s0))
        self._step = 0
        self._max_steps = max(1, round(cfg.max_trial_time / cfg.dt))
        st = self.dynamics.state
        proj = tr.project(st.x, st.y, s_hint=s0, heading=st.heading)
        self._s = proj.s
        self._stats = TrialStats(
            self.trial, tr.name, self.dynamics.name, self.speed, trial_seed, cfg.dt
        )
        self._obs = self._observe(st, proj, self.task.begin_trial(proj.s, st.speed))
        self.active = True

    def _observe(self, st, proj, tracking: TrackingObservation | None = None) -> Observation:
        cfg, tr = self.config, self.track
        s = proj.s
        return Observation(
            self.trial,
            self._step,
            self._step * cfg.dt,
            st.x,
            st.y,
            st.heading,
            st.speed,
            st.yaw_rate,
            st.lateral_velocity,
            st.steering_angle,
            st.acceleration,
            tr.name,
            s,
            tr.length,
            proj.lateral_offset,
            proj.heading_error,
            tr.lane_width,
            cfg.road_half_width,
            proj.curvature,
            cfg.preview_distance,
            tuple([tr.curvature_at(s + d) for d in cfg.preview_distance]),
            self.speed,
            self.dynamics.name,
            tracking,
        )

    # ----- stepping ---------------------------------------------------------------------------
    def clamp(self, steering: float, acceleration: float) -> tuple[float, float, bool]:
        """Commands clamped to the actuator limits; ValueError for non-finite ones."""
        if not math.isfinite(steering):
            raise ValueError(f"steering must be finite, got {steering!r}")
        if not math.isfinite(acceleration):
            raise ValueError(f"acceleration must be finite, got {acceleration!r}")
        cfg = self.config
        st = min(max(steering, -cfg.max_steering), cfg.max_steering)
        ac = min(max(acceleration, cfg.min_acceleration), cfg.max_acceleration)
        return st, ac, (st != steering or ac != acceleration)

    def step(self, steering: float, acceleration: float = 0.0) -> StepResult:
        """One control step with the commands held for dt."""
        if not self.active:
            raise RuntimeError("Simulator.step: no running trial; call reset()")
        steering, acceleration, clamped = self.clamp(float(steering), float(acceleration))
        cfg, tr = self.config, self.track
        self.task.before_dynamics(cfg.dt, self._s, self._obs.speed)  # observed: no state rebuilt
        self.dynamics.step(steering, acceleration, cfg.dt)
        st = self.dynamics.state
        proj = tr.project(st.x, st.y, s_hint=self._s, heading=st.heading)
        ds = proj.s - self._s
        if tr.closed:  # crossing s = 0 either way
            ds = math.remainder(ds, tr.length)
        self._s = proj.s
        self._step += 1
        y, e = proj.lateral_offset, proj.heading_error
        score = self.task.score(y, e, proj.s, st.speed, st.acceleration)
        reward, reason, tracking = score.reward, score.reason, score.extra
        out_of_road = not tr.closed and proj.s >= tr.length  # an open track ran out
        if reason is None and (self._step >= self._max_steps or out_of_road):
            reason = REASON_TIMEOUT
        self._stats.add(reward, y, ds)
        obs = self._obs = self._observe(st, proj, tracking)
        summary = None
        if reason is not None:
            self.active = False
            summary = self.last_summary = self._stats.summary(reason)
        return StepResult(obs, reward, reason is not None, summary, clamped)
