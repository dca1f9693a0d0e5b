"""Vehicle models: the paper's simple model, the complex sedan's low-speed limit and friction."""

import math

import pytest

from highway_sim.dynamics import (
    DYNAMICS_NAMES,
    ComplexDynamics,
    ComplexParams,
    SimpleParams,
    make_dynamics,
)


@pytest.mark.parametrize("alpha", [0.02, -0.047, 0.15])
def test_simple_constant_steering_traces_circle_of_radius_w_over_sin_alpha(alpha):
    d = make_dynamics("simple")
    d.reset(0.0, 0.0, 0.0, 25.0)
    radius = 2.8 / math.sin(alpha)
    for _ in range(300):
        d.step(alpha, 0.0, 0.1)
        s = d.state
        assert math.hypot(s.x, s.y - radius) == pytest.approx(abs(radius), abs=1e-8)
    assert s.yaw_rate == pytest.approx(25.0 * math.sin(alpha) / 2.8)
    assert s.speed == 25.0 and s.lateral_velocity == 0.0


def test_simple_speed_integrates_acceleration_and_never_reverses():
    d = make_dynamics("simple", SimpleParams(wheelbase=3.0))
    d.reset(0.0, 0.0, 0.0, 10.0)
    d.step(0.0, 2.0, 1.0)
    assert d.state.speed == pytest.approx(12.0)
    assert d.state.x == pytest.approx(11.0)  # 10 t + t^2
    d.step(0.0, -8.0, 2.0)  # stops after 1.5 s
    assert d.state.speed == 0.0
    assert d.state.x == pytest.approx(11.0 + 12.0 * 1.5 - 4.0 * 1.5**2)


@pytest.mark.parametrize("name", DYNAMICS_NAMES)
def test_accuracy_does_not_depend_on_the_control_rate(name):
    a, b = make_dynamics(name), make_dynamics(name)
    for d in (a, b):
        d.reset(0.0, 0.0, 0.3, 20.0)
    for k in range(40):
        steer, acc = 0.03 * math.sin(0.2 * k), 0.5 * math.cos(0.1 * k)
        a.step(steer, acc, 0.1)
        b.step(steer, acc, 0.05)
        b.step(steer, acc, 0.05)
    sa, sb = a.state, b.state
    assert sa.x == pytest.approx(sb.x, abs=1e-6)
    assert sa.y == pytest.approx(sb.y, abs=1e-6)
    assert sa.heading == pytest.approx(sb.heading, abs=1e-8)


def test_complex_reduces_to_simple_at_low_speed():
    d = make_dynamics("complex")
    p = d.params
    v, alpha = 5.0, 0.03
    d.reset(0.0, 0.0, 0.0, v)
    hold = (p.drag_coefficient * 0.5 * p.air_density * p.frontal_area * v * v) / p.mass
    hold += p.rolling_resistance * 9.81
    for _ in range(100):
        d.step(alpha, hold, 0.1)
    s = d.state
    assert s.speed == pytest.approx(v, rel=0.01)
    kinematic = s.speed * math.sin(alpha) / d.wheelbase
    assert s.yaw_rate == pytest.approx(kinematic, rel=0.03)  # understeer is ~1 % at 5 m/s
    assert s.steering_angle == pytest.approx(alpha, abs=1e-6)


def test_complex_low_speed_has_no_singularity():
    d = make_dynamics("complex")
    d.reset(0.0, 0.0, 0.0, 6.0)
    for _ in range(50):
        d.step(0.15, -8.0, 0.1)  # brake to a stop with full lock
    assert d.state.speed == 0.0 and d.state.yaw_rate == 0.0
    for _ in range(30):
        d.step(0.15, 1.0, 0.1)  # pull away from rest
    s = d.state
    assert all(math.isfinite(v) for v in (s.x, s.y, s.heading, s.yaw_rate, s.lateral_velocity))
    assert 0.0 < s.speed < 4.0
    assert s.yaw_rate == pytest.approx(s.speed * math.tan(0.15) / d.wheelbase, rel=0.05)


def test_complex_saturates_near_mu_g_and_slides_off_a_tight_curve():
    p = ComplexParams()
    d = ComplexDynamics(p)
    v, radius = 35.0, 60.0  # needs 20 m/s^2, about 2 g
    d.reset(0.0, 0.0, 0.0, v)
    steer = math.asin(d.wheelbase / radius)
    lat_acc = []
    prev = d.state
    for _ in range(30):
        d.step(steer * 1.5, 0.0, 0.1)
        s = d.state
        # lateral acceleration of the CG in the body frame: dvy/dt + vx r
        vy_cg, vy_prev = s.lateral_velocity + p.lr * s.yaw_rate, prev.lateral_velocity
        vy_prev += p.lr * prev.yaw_rate
        lat_acc.append((vy_cg - vy_prev) / 0.1 + s.speed * s.yaw_rate)
        prev = s
    assert max(abs(a) for a in lat_acc) < 1.1 * p.mu * 9.81
    assert max(abs(a) for a in lat_acc) > 0.8 * p.mu * 9.81
    # the car does not follow the 60 m circle: it ends far outside it
    cx, cy = 0.0, radius
    assert math.hypot(s.x - cx, s.y - cy) > radius + 10.0


def test_complex_understeers_like_the_linear_bicycle_model():
    p = ComplexParams()
    d = ComplexDynamics(p)
    v, delta = 20.0, 0.02
    d.reset(0.0, 0.0, 0.0, v)
    for _ in range(80):
        d.step(delta, 0.0, 0.1)
    s = d.state
    # steady state: r = V delta / (L + K_us V^2), K_us = m / L (lr / Cf - lf / Cr)  (Rajamani)
    wb = p.lf + p.lr
    kus = p.mass / wb * (p.lr / p.cornering_stiffness_front - p.lf / p.cornering_stiffness_rear)
    assert s.yaw_rate == pytest.approx(s.speed * delta / (wb + kus * s.speed**2), rel=0.02)


def test_make_dynamics_rejects_bad_names_and_params():
    with pytest.raises(ValueError, match="valid names: simple, complex"):
        make_dynamics("pacejka")
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) \['mas'\]"):
        make_dynamics("complex", {"mas": 1500.0})
    with pytest.raises(ValueError, match=r"ComplexParams\.mass must be a finite number"):
        make_dynamics("complex", {"mass": float("nan")})
    with pytest.raises(ValueError, match="needs SimpleParams"):
        make_dynamics("simple", ComplexParams())
