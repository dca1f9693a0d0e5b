"""Classic lateral controllers a user would pick instead of a learner: Stanley, pure pursuit and
LQR, on the kinematic bicycle model (ROS-free, one scalar command per control step).

All three share the hand-coded controller's interface (`command(obs) -> (steering,
acceleration)`, speed held by the same P controller) and read only what an Observation carries
(rear-axle pose, speed, lateral offset, heading error, curvature and its preview, track name);
Stanley and pure pursuit look the track up by name for their path geometry.

Sign conventions (as the simulator's): lateral offset y and steering are positive to the left;
the heading error e is vehicle heading minus tangent heading; the simple model turns at
dpsi/dt = V sin(delta) / W about the rear axle.

- Stanley (Hoffmann, Tomlin, Montemerlo, Thrun, "Autonomous automobile trajectory tracking for
  off-road driving", ACC 2007, eq. 1 and the yaw-damping term of Sec. IV):
      delta = -psi_e - atan(k y_f / (k_soft + V)) + k_yaw (r_traj - r_meas)
  y_f, psi_e: cross-track and heading error of the *front* axle's closest path point;
  r_traj = V kappa the yaw rate of the path.
- Pure pursuit (Coulter, "Implementation of the pure pursuit path tracking algorithm",
  CMU-RI-TR-92-01, 1992): drive the circular arc through the rear axle and a goal point on the
  path a look-ahead distance L_d ahead, curvature gamma = 2 x_l / l^2 (x_l the goal's lateral
  offset in the vehicle frame, l its distance); delta = atan(W gamma). L_d = max(L_min, T_la V).
- LQR (e.g. Rajamani, "Vehicle Dynamics and Control", 2012, Sec. 3.2-3.3, on the kinematic
  model): error state x = [y, e], steering delta = asin(W kappa) (feed-forward) + u, and
      y' = V sin e ~ V e,   e' = V sin(delta) / W - V kappa ~ (V / W) u,
  discretised exactly (zero-order hold over dt) and u = -K x from the discrete Riccati equation
  with the task's own cost: Q = diag(1, c^2) (the reward -(y^2 + (c e)^2) dt), R = r.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are

from highway_sim.handcoded import DEFAULT_WHEELBASE
from highway_sim.observation import curvature_ahead
from highway_sim.track import Track
from highway_sim.track_library import resolve_track
from highway_sim.validation import param, validate

_MESSAGE = "{owner}.{name} must be {failed}, got {value!r}"


@dataclass(frozen=True)
class StanleyGains:
    """Starting values: k, k_soft as in Hoffmann et al. 2007 (k_soft = 1 m/s keeps the gain
    finite at low speed); the yaw damping starts small. Tuned values: docs/results.md."""

    k: float = param(2.5, "[1/s] cross-track gain", ge=0.0)
    k_soft: float = param(1.0, "[m/s] softening speed", ge=0.0)
    k_yaw: float = param(0.05, "[s] yaw-rate damping", ge=0.0)
    k_speed: float = param(1.0, "[1/s] speed P gain (as the hand-coded controller)", ge=0.0)

    def __post_init__(self) -> None:
        validate(self, _MESSAGE)


@dataclass(frozen=True)
class PurePursuitGains:
    """Starting values: a look-ahead of ~1 s of travel, at least 5 m (common practice; Coulter
    leaves L_d to the user: short = tight tracking and oscillation, long = smooth, cuts corners)."""

    lookahead_time: float = param(1.0, "[s] L_d = lookahead_time * V ...", ge=0.0)
    lookahead_min: float = param(5.0, "[m] ... but at least this", ge=0.0)
    k_speed: float = param(1.0, "[1/s] speed P gain", ge=0.0)

    def __post_init__(self) -> None:
        validate(self, _MESSAGE)


@dataclass(frozen=True)
class LQRGains:
    """r: steering weight against the task's cost on (y, e); preview_time: the curvature the
    feed-forward uses, taken V * preview_time ahead (as the hand-coded controller)."""

    r: float = param(1.0, "[1/rad^2] R of the LQR cost, relative to Q = diag(1, c^2)", ge=0.0)
    heading_weight: float = param(
        5.0, "c of the task's reward (Q = diag(1, c^2)); not tuned", ge=0.0
    )
    preview_time: float = param(0.05, "[s] curvature feed-forward look-ahead time", ge=0.0)
    k_speed: float = param(1.0, "[1/s] speed P gain", ge=0.0)

    def __post_init__(self) -> None:
        validate(self, _MESSAGE)


class _TrackCache:
    """Tracks by name (the observation carries the name; geometry is built once); a given
    `track` is used whatever the name."""

    def __init__(self, track: Track | None = None) -> None:
        self._fixed = track
        self._tracks: dict[str, Track] = {}

    def __call__(self, name: str) -> Track:
        if self._fixed is not None:
            return self._fixed
        if name not in self._tracks:
            self._tracks[name] = resolve_track(name)
        return self._tracks[name]


def _wheelbase(obs, wheelbase: float | None) -> float:
    return wheelbase or DEFAULT_WHEELBASE[obs.dynamics]


def _wrap(a: float) -> float:
    return math.remainder(a, 2.0 * math.pi)


class StanleyController:
    """delta = -psi_e - atan(k y_f / (k_soft + V)) + k_yaw (V kappa - r)  (Hoffmann 2007)."""

    name = "stanley"

    def __init__(
        self,
        gains: StanleyGains | None = None,
        wheelbase: float | None = None,
        track: Track | None = None,
    ):
        self.gains = gains or StanleyGains()
        self.wheelbase = wheelbase
        self._track = _TrackCache(track)

    def front_axle_errors(self, obs) -> tuple[float, float, float]:
        """(y_f, psi_e, kappa) at the front axle's closest path point."""
        w = _wheelbase(obs, self.wheelbase)
        track = self._track(obs.track)
        xf = obs.x + w * math.cos(obs.heading)
        yf = obs.y + w * math.sin(obs.heading)
        p = track.project(xf, yf, s_hint=obs.arc_length + w, heading=obs.heading)
        return p.lateral_offset, p.heading_error, p.curvature

    def command(self, obs) -> tuple[float, float]:
        g = self.gains
        y_f, psi_e, kappa = self.front_axle_errors(obs)
        v = max(obs.speed, 0.0)
        steering = (
            -psi_e - math.atan(g.k * y_f / (g.k_soft + v)) + g.k_yaw * (v * kappa - obs.yaw_rate)
        )
        return steering, g.k_speed * (obs.target_speed - obs.speed)


class PurePursuitController:
    """delta = atan(W gamma), gamma = 2 x_l / l^2 for the goal point L_d ahead (Coulter 1992)."""

    name = "pure_pursuit"

    def __init__(
        self,
        gains: PurePursuitGains | None = None,
        wheelbase: float | None = None,
        track: Track | None = None,
    ):
        self.gains = gains or PurePursuitGains()
        self.wheelbase = wheelbase
        self._track = _TrackCache(track)

    def lookahead(self, speed: float) -> float:
        return max(self.gains.lookahead_min, self.gains.lookahead_time * max(speed, 0.0))

    def goal_in_vehicle_frame(self, obs) -> tuple[float, float]:
        """(forward, left) coordinates of the goal point: the path point L_d of arc length
        ahead of the car's closest point (for |y| << L_d the same as the path point at
        distance L_d, Coulter's definition)."""
        track = self._track(obs.track)
        gx, gy, _ = track.pose_at(obs.arc_length + self.lookahead(obs.speed))
        dx, dy = gx - obs.x, gy - obs.y
        c, s = math.cos(obs.heading), math.sin(obs.heading)
        return dx * c + dy * s, -dx * s + dy * c

    def command(self, obs) -> tuple[float, float]:
        w = _wheelbase(obs, self.wheelbase)
        x_fwd, x_l = self.goal_in_vehicle_frame(obs)
        l2 = x_fwd * x_fwd + x_l * x_l
        gamma = 2.0 * x_l / l2 if l2 > 0.0 else 0.0  # curvature of the arc to the goal
        steering = math.atan(w * gamma)
        return steering, self.gains.k_speed * (obs.target_speed - obs.speed)


def discrete_lqr_gain(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """K of u = -K x minimising sum x'Qx + u'Ru for x_{t+1} = A x_t + B u_t (discrete Riccati)."""
    p = solve_discrete_are(a, b, q, r)
    return np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)


def lqr_gain(speed: float, wheelbase: float, dt: float, r: float, c: float) -> np.ndarray:
    """K (1x2) of the discrete LQR on x = [y, e], u = delta - delta_ff:
    x_{t+1} = A x_t + B u_t, exact zero-order hold of y' = V e, e' = (V / W) u."""
    v = max(speed, 0.1)  # the model is uncontrollable at V = 0
    a = np.array([[1.0, v * dt], [0.0, 1.0]])
    b = np.array([[v * v * dt * dt / (2.0 * wheelbase)], [v * dt / wheelbase]])
    q = np.diag([1.0, c * c]) * dt  # the reward -(y^2 + (c e)^2) dt per step
    return discrete_lqr_gain(a, b, q, np.array([[max(r, 1e-9) * dt]]))


class LQRController:
    """delta = asin(W kappa_ahead) - K(V) [y, e], K from the discrete Riccati equation."""

    name = "lqr"

    def __init__(
        self, gains: LQRGains | None = None, wheelbase: float | None = None, dt: float = 0.1
    ):
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"LQRController: dt must be > 0, got {dt!r}")
        self.gains = gains or LQRGains()
        self.wheelbase = wheelbase
        self.dt = dt
        self._k: dict[tuple[float, float], np.ndarray] = {}  # K per (speed to 0.1 m/s, W)

    def gain(self, speed: float, wheelbase: float) -> np.ndarray:
        key = (round(speed, 1), wheelbase)
        if key not in self._k:
            g = self.gains
            self._k[key] = lqr_gain(key[0], wheelbase, self.dt, g.r, g.heading_weight)
        return self._k[key]

    def command(self, obs) -> tuple[float, float]:
        g = self.gains
        w = _wheelbase(obs, self.wheelbase)
        kappa = curvature_ahead(obs, obs.speed * g.preview_time)
        k = self.gain(obs.speed, w)
        u = -(k[0, 0] * obs.lateral_offset + k[0, 1] * obs.heading_error)
        steering = math.asin(min(max(w * kappa, -1.0), 1.0)) + u
        return steering, g.k_speed * (obs.target_speed - obs.speed)


CONTROLLERS = {
    "stanley": (StanleyController, StanleyGains, ("k", "k_soft", "k_yaw")),
    "pure_pursuit": (PurePursuitController, PurePursuitGains, ("lookahead_time", "lookahead_min")),
    "lqr": (LQRController, LQRGains, ("r", "preview_time")),
}
"""name -> (controller class, gains dataclass, the gains a tuner adjusts)."""
