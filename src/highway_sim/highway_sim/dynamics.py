"""Vehicle dynamics: the paper's simple model and a realistic sedan (Section 3).

Both integrate one control step of zero-order-held commands (steering, acceleration) with a
fixed internal sub-step, so their accuracy does not depend on the control rate. The reported
position is the rear-axle reference point (as ibrl_msgs/VehicleState states).

- `simple`: the paper's idealised model, dV/dt = a, dpsi/dt = V sin(alpha) / W,
  dx/dt = V cos(psi), dy/dt = V sin(psi). With commands held, V and psi have closed forms and
  the position is their Gauss-Legendre quadrature (exact to rounding).
- `complex`: a dynamic bicycle model of a mid-size sedan (Rajamani 2012, Sec. 2.3) with
  Pacejka magic-formula lateral tyre forces saturating at mu Fz (friction circle with the
  longitudinal force), a rate-limited first-order steering actuator, first-order drive/brake
  lag, aerodynamic drag and rolling resistance, RK4 at 10 ms. Below ~3 m/s the derivatives blend
  into the kinematic bicycle model (Kabzan et al. 2019), which has no 1/vx singularity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Protocol

from highway_sim.validation import param, validate

DYNAMICS_NAMES: tuple[str, ...] = ("simple", "complex")
GRAVITY = 9.81


@dataclass(frozen=True, slots=True)
class VehicleKinematics:
    """What the simulator reports of the vehicle (rear-axle reference point, world frame)."""

    x: float  # [m]
    y: float  # [m]
    heading: float  # [rad] wrapped to (-pi, pi]
    speed: float  # [m/s] longitudinal speed along the body axis, >= 0
    yaw_rate: float  # [rad/s]
    lateral_velocity: float  # [m/s] body-frame, left positive, at the rear axle
    steering_angle: float  # [rad] actual road-wheel angle
    acceleration: float  # [m/s^2] actual rate of change of speed


class Dynamics(Protocol):
    name: str
    wheelbase: float

    def reset(
        self, x: float, y: float, heading: float, speed: float, curvature: float = 0.0
    ) -> None: ...
    def step(self, steering: float, accel: float, dt: float) -> None: ...
    @property
    def state(self) -> VehicleKinematics: ...


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


_MESSAGE = "{owner}.{name} must be {failed}, got {value!r}"


# ----------------------------------------------------------------------------------------------
# Simple dynamics (paper, Section 3)
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SimpleParams:
    wheelbase: float = param(2.8, "[m] W in the paper", gt=0.0)
    substep: float = param(
        0.05, "[s] quadrature interval; 3 Gauss points each: exact to rounding", gt=0.0
    )

    def __post_init__(self) -> None:
        validate(self, _MESSAGE)


_G3 = ((0.5 - math.sqrt(15.0) / 10.0, 5.0 / 18.0), (0.5, 8.0 / 18.0))
_G3 = (*_G3, (0.5 + math.sqrt(15.0) / 10.0, 5.0 / 18.0))


class SimpleDynamics:
    """dV/dt = a, dpsi/dt = V sin(alpha) / W, (x, y)' = V (cos psi, sin psi)."""

    name = "simple"

    def __init__(self, params: SimpleParams | None = None) -> None:
        self.params = params or SimpleParams()
        self.wheelbase = self.params.wheelbase
        self.reset(0.0, 0.0, 0.0, 0.0)

    def reset(
        self, x: float, y: float, heading: float, speed: float, curvature: float = 0.0
    ) -> None:
        """Place the car; the simple model has no state that depends on the curvature."""
        self._x, self._y, self._psi, self._v = float(x), float(y), float(heading), float(speed)
        self._alpha = self._a = 0.0

    def step(self, steering: float, accel: float, dt: float) -> None:
        w = math.sin(steering) / self.wheelbase  # yaw rate per unit speed
        v0, a = self._v, accel
        t_move = dt
        if a < 0.0 and v0 + a * dt < 0.0:  # comes to rest within the step: no reversing
            t_move = -v0 / a
        n = max(1, math.ceil(t_move / self.params.substep - 1e-9))
        h = t_move / n
        x, y, psi0 = self._x, self._y, self._psi
        for j in range(n):
            t0 = j * h
            for frac, wt in _G3:
                t = t0 + frac * h
                v = v0 + a * t
                psi = psi0 + w * (v0 * t + 0.5 * a * t * t)
                x += wt * h * v * math.cos(psi)
                y += wt * h * v * math.sin(psi)
        v_end = v0 + a * t_move
        self._x, self._y = x, y
        self._psi = _wrap(psi0 + w * (v0 * t_move + 0.5 * a * t_move * t_move))
        self._v = max(v_end, 0.0)
        self._alpha = steering
        self._a = a if t_move == dt else 0.0

    @property
    def state(self) -> VehicleKinematics:
        v = self._v
        return VehicleKinematics(
            self._x,
            self._y,
            self._psi,
            v,
            v * math.sin(self._alpha) / self.wheelbase,
            0.0,
            self._alpha,
            self._a,
        )


# ----------------------------------------------------------------------------------------------
# Complex dynamics: dynamic bicycle model with saturating tyres and actuator lags
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ComplexParams:
    """Mid-size sedan; sources of each value in config/vehicle_complex.yaml."""

    mass: float = param(1573.0, "[kg]", gt=0.0)
    yaw_inertia: float = param(2873.0, "[kg m^2]", gt=0.0)
    lf: float = param(1.10, "[m] CG to front axle", gt=0.0)
    lr: float = param(1.58, "[m] CG to rear axle", gt=0.0)
    cornering_stiffness_front: float = param(160000.0, "[N/rad] per axle (2 x 80000)")
    cornering_stiffness_rear: float = param(160000.0, "[N/rad] per axle")
    mu: float = param(1.0, "[-] peak tyre-road friction, dry asphalt", gt=0.0)
    pacejka_c: float = param(1.9, "[-] magic formula shape factor")
    pacejka_e: float = param(0.97, "[-] magic formula curvature factor")
    steering_time_constant: float = param(0.1, "[s] first-order steering actuator lag", gt=0.0)
    steering_rate_limit: float = param(0.35, "[rad/s] road-wheel angle rate")
    drive_time_constant: float = param(0.3, "[s] powertrain lag", gt=0.0)
    brake_time_constant: float = param(0.15, "[s] brake hydraulics lag", gt=0.0)
    max_drive_power: float = param(150000.0, "[W]")
    brake_bias_front: float = param(0.6, "[-] share of braking force on the front axle")
    drag_coefficient: float = param(0.30, "[-] Cd")
    frontal_area: float = param(2.2, "[m^2]")
    air_density: float = param(1.225, "[kg/m^3]")
    rolling_resistance: float = param(0.015, "[-]")
    blend_speed_low: float = param(3.0, "[m/s] purely kinematic below", gt=0.0)
    blend_speed_high: float = param(5.0, "[m/s] purely dynamic above (> blend_speed_low)")
    substep: float = param(0.01, "[s] RK4 step", gt=0.0)

    def __post_init__(self) -> None:
        validate(self, _MESSAGE)
        if not self.blend_speed_high > self.blend_speed_low:
            raise ValueError("ComplexParams: need blend_speed_high > blend_speed_low > 0")

    @property
    def wheelbase(self) -> float:
        return self.lf + self.lr


class ComplexDynamics:
    """Dynamic bicycle model (Rajamani 2012, eqs. 2.27-2.31 with nonlinear tyres).

    State: CG position (x, y), heading psi, body velocities vx, vy, yaw rate r, road-wheel
    angle delta and longitudinal tyre force F (both actuator outputs).
    """

    name = "complex"

    def __init__(self, params: ComplexParams | None = None) -> None:
        p = self.params = params or ComplexParams()
        self.wheelbase = p.wheelbase
        self._fzf = p.mass * GRAVITY * p.lr / p.wheelbase  # static axle loads
        self._fzr = p.mass * GRAVITY * p.lf / p.wheelbase
        # B chosen so the magic formula's slope at zero slip is the cornering stiffness
        self._bf = p.cornering_stiffness_front / (p.pacejka_c * p.mu * self._fzf)
        self._br = p.cornering_stiffness_rear / (p.pacejka_c * p.mu * self._fzr)
        self._drag = 0.5 * p.air_density * p.drag_coefficient * p.frontal_area
        self._roll = p.rolling_resistance * p.mass * GRAVITY
        self._deriv = self._make_deriv()
        self.reset(0.0, 0.0, 0.0, 0.0)

    def reset(
        self, x: float, y: float, heading: float, speed: float, curvature: float = 0.0
    ) -> None:
        """Place the car (rear axle at x, y) cruising at `speed`, in steady-state cornering on
        a road of the given curvature (linear bicycle model, Rajamani 2012 Sec. 3.2): yaw rate
        V kappa, steering L kappa + K_us V^2 kappa, rear slip m V^2 kappa lf / (L C_r)."""
        p = self.params
        v, k = float(speed), float(curvature)
        r = v * k
        ay = v * v * k
        wb = p.wheelbase
        k_us = (
            p.mass / wb * (p.lr / p.cornering_stiffness_front - p.lf / p.cornering_stiffness_rear)
        )
        delta = wb * k + k_us * ay
        vy = p.lr * r - v * p.mass * ay * p.lf / (wb * p.cornering_stiffness_rear)
        self._s = (
            x + p.lr * math.cos(heading),
            y + p.lr * math.sin(heading),
            float(heading),
            v,
            vy,
            r,
            delta,
            self._drag * v * v + self._roll * min(1.0, v / 0.5),  # cruising: throttle open
        )
        self._dvx = 0.0

    def _make_deriv(self):
        """The state derivative as a closure over the constants (scalar math: the hot path)."""
        p = self.params
        m, iz, lf, lr, wb, mu = p.mass, p.yaw_inertia, p.lf, p.lr, p.wheelbase, p.mu
        pc, pe, bias = p.pacejka_c, p.pacejka_e, p.brake_bias_front
        t_steer, rate = p.steering_time_constant, p.steering_rate_limit
        t_drive, t_brake = p.drive_time_constant, p.brake_time_constant
        v_lo, v_span = p.blend_speed_low, p.blend_speed_high - p.blend_speed_low
        fmax_f, fmax_r = mu * self._fzf, mu * self._fzr
        ff2, fr2 = fmax_f * fmax_f, fmax_r * fmax_r
        bf, br, drag, roll = self._bf, self._br, self._drag, self._roll
        sin, cos, atan, atan2, sqrt = math.sin, math.cos, math.atan, math.atan2, math.sqrt

        def deriv(s: tuple, delta_cmd: float, f_cmd: float) -> tuple:
            _, _, psi, vx, vy, r, delta, f = s
            # actuators: rate-limited first-order steering lag; drive/brake first-order lag
            dd = (delta_cmd - delta) / t_steer
            dd = rate if dd > rate else (-rate if dd < -rate else dd)
            df = (f_cmd - f) / (t_drive if f_cmd >= f else t_brake)
            # longitudinal tyre forces: drive on the rear axle (RWD), braking split by bias,
            # each within its axle's friction
            if f >= 0.0:
                fxf, fxr = 0.0, (f if f < fmax_r else fmax_r)
            else:
                fxf, fxr = bias * f, (1.0 - bias) * f
                fxf = fxf if fxf > -fmax_f else -fmax_f
                fxr = fxr if fxr > -fmax_r else -fmax_r
            f_res = (drag * vx * vx + roll * (vx / 0.5 if vx < 0.5 else 1.0)) if vx > 0 else 0
            cd, sd = cos(delta), sin(delta)
            lam = (vx - v_lo) / v_span
            if lam > 0.0:  # dynamic bicycle model (vx > v_lo > 0 here)
                # Pacejka magic formula; the friction circle shrinks the peak D, and B grows
                # with it so the cornering stiffness stays the initial slope
                d = fmax_f if fxf == 0.0 else sqrt(max(ff2 - fxf * fxf, 0.0025 * ff2))
                bx = bf * fmax_f / d * (delta - atan2(vy + lf * r, vx))
                fyf = d * sin(pc * atan(bx - pe * (bx - atan(bx))))
                d = fmax_r if fxr == 0.0 else sqrt(max(fr2 - fxr * fxr, 0.0025 * fr2))
                bx = -br * fmax_r / d * atan2(vy - lr * r, vx)
                fyr = d * sin(pc * atan(bx - pe * (bx - atan(bx))))
                fy_front = fyf * cd + fxf * sd
                dvx = (fxf * cd - fyf * sd + fxr - f_res) / m + vy * r
                dvy = (fy_front + fyr) / m - vx * r
                dr = (lf * fy_front - lr * fyr) / iz
                if lam >= 1.0:
                    c, s_ = cos(psi), sin(psi)
                    return (vx * c - vy * s_, vx * s_ + vy * c, r, dvx, dvy, dr, dd, df)
            else:
                lam, dvx, dvy, dr = 0.0, 0.0, 0.0, 0.0
            # kinematic bicycle at the CG (r = vx tan(delta) / L, vy = lr r), blended in
            tan_d = sd / cd
            dvx_kin = (fxf + fxr - f_res) / m
            r_kin = vx * tan_d / wb
            dr_kin = (dvx_kin * tan_d + vx * dd / (cd * cd)) / wb
            dvy_kin = lr * dr_kin + (lr * r_kin - vy) / 0.05  # relax onto the constraint
            dr_kin += (r_kin - r) / 0.05
            dvx = lam * dvx + (1.0 - lam) * dvx_kin
            dvy = lam * dvy + (1.0 - lam) * dvy_kin
            dr = lam * dr + (1.0 - lam) * dr_kin
            c, s_ = cos(psi), sin(psi)
            return (vx * c - vy * s_, vx * s_ + vy * c, r, dvx, dvy, dr, dd, df)

        return deriv

    def step(self, steering: float, accel: float, dt: float) -> None:
        """Advance dt with the commands held, RK4 at the fixed sub-step."""
        p = self.params
        s = self._s
        n = max(1, math.ceil(dt / p.substep - 1e-9))
        h = dt / n
        h2, h6 = 0.5 * h, h / 6.0
        deriv = self._deriv
        f_cmd = p.mass * accel  # commanded tyre force; drag and rolling act on top
        for _ in range(n):
            f = f_cmd
            if f > 0.0:  # engine power limit
                f = min(f, p.max_drive_power / max(s[3], 1.0))
            x, y, psi, vx, vy, r, de, fx = s
            a1, b1, c1, d1, e1, g1, h1, i1 = deriv(s, steering, f)
            a2, b2, c2, d2, e2, g2, h2_, i2 = deriv(
                (x + h2 * a1, y + h2 * b1, psi + h2 * c1, vx + h2 * d1, vy + h2 * e1,
                 r + h2 * g1, de + h2 * h1, fx + h2 * i1), steering, f)  # fmt: skip
            a3, b3, c3, d3, e3, g3, h3, i3 = deriv(
                (x + h2 * a2, y + h2 * b2, psi + h2 * c2, vx + h2 * d2, vy + h2 * e2,
                 r + h2 * g2, de + h2 * h2_, fx + h2 * i2), steering, f)  # fmt: skip
            k4 = deriv(
                (x + h * a3, y + h * b3, psi + h * c3, vx + h * d3, vy + h * e3,
                 r + h * g3, de + h * h3, fx + h * i3), steering, f)  # fmt: skip
            a4, b4, c4, d4, e4, g4, h4, i4 = k4
            s = (
                x + h6 * (a1 + 2.0 * (a2 + a3) + a4),
                y + h6 * (b1 + 2.0 * (b2 + b3) + b4),
                psi + h6 * (c1 + 2.0 * (c2 + c3) + c4),
                vx + h6 * (d1 + 2.0 * (d2 + d3) + d4),
                vy + h6 * (e1 + 2.0 * (e2 + e3) + e4),
                r + h6 * (g1 + 2.0 * (g2 + g3) + g4),
                de + h6 * (h1 + 2.0 * (h2_ + h3) + h4),
                fx + h6 * (i1 + 2.0 * (i2 + i3) + i4),
            )
            if s[3] < 0.0:  # the brakes hold the car at rest: no reversing
                s = (s[0], s[1], s[2], 0.0, 0.0, 0.0, s[6], min(s[7], 0.0))
        self._dvx = k4[3]
        self._s = (s[0], s[1], _wrap(s[2]), *s[3:])

    @property
    def state(self) -> VehicleKinematics:
        x, y, psi, vx, vy, r, delta, _ = self._s
        lr = self.params.lr
        return VehicleKinematics(
            x - lr * math.cos(psi),
            y - lr * math.sin(psi),
            psi,
            vx,
            r,
            vy - lr * r,
            delta,
            self._dvx if vx > 0.0 else 0.0,
        )


def make_dynamics(
    name: str, params: SimpleParams | ComplexParams | dict | None = None
) -> SimpleDynamics | ComplexDynamics:
    """Dynamics by name ('simple' or 'complex'); params as the dataclass or a dict of fields."""
    if name == "simple":
        cls, pcls = SimpleDynamics, SimpleParams
    elif name == "complex":
        cls, pcls = ComplexDynamics, ComplexParams
    else:
        raise ValueError(f"unknown dynamics {name!r}; valid names: {', '.join(DYNAMICS_NAMES)}")
    if isinstance(params, dict):
        known = {f.name for f in fields(pcls)}
        unknown = sorted(set(params) - known)
        if unknown:
            raise ValueError(f"{pcls.__name__}: unknown parameter(s) {unknown}")
        params = pcls(**params)
    elif params is not None and not isinstance(params, pcls):
        raise ValueError(f"dynamics {name!r} needs {pcls.__name__}, got {type(params).__name__}")
    return cls(params)  # type: ignore[arg-type]
