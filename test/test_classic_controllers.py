"""highway_sim.classic: Stanley, pure pursuit and LQR on their textbook geometry, signs, the
zero command on the centreline, and closed-loop behaviour on the simulator."""

import math
from dataclasses import replace

import numpy as np
import pytest

from highway_sim.classic import (
    LQRController,
    LQRGains,
    PurePursuitController,
    PurePursuitGains,
    StanleyController,
    StanleyGains,
    lqr_gain,
)
from highway_sim.simulator import SimConfig, Simulator
from highway_sim.track import Track

W = 2.8


def placed(sim: Simulator, s: float, y: float, e: float, speed: float = 25.0):
    """The simulator's observation with the rear axle moved to arc length s, lateral offset y
    (left +) and heading error e, on the straight track (all fields consistent)."""
    obs = sim.reset(speed=speed, seed=0)
    cx, cy, psi = sim.track.pose_at(s)
    return replace(
        obs,
        x=cx - y * math.sin(psi),
        y=cy + y * math.cos(psi),
        heading=psi + e,
        arc_length=s,
        lateral_offset=y,
        heading_error=e,
        speed=speed,
        target_speed=speed,
        yaw_rate=0.0,
        curvature=0.0,
        preview_curvature=tuple(0.0 for _ in obs.preview_curvature),
    )


@pytest.fixture(scope="module")
def straight_sim():
    return Simulator(SimConfig(track="straight", dynamics="simple"))


CONTROLLERS = [StanleyController, PurePursuitController, LQRController]


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_zero_command_on_the_centreline_of_a_straight(cls, straight_sim):
    ctrl = cls()
    steering, accel = ctrl.command(placed(straight_sim, 500.0, 0.0, 0.0))
    assert abs(steering) < 1e-9
    assert accel == 0.0  # at the target speed


@pytest.mark.parametrize("cls", CONTROLLERS)
@pytest.mark.parametrize("y, e", [(0.5, 0.0), (0.0, 0.02), (0.3, 0.01)])
def test_steers_back_towards_the_centreline(cls, y, e, straight_sim):
    """Left of the line or heading left: steer right (negative); mirrored: steer left."""
    ctrl = cls()
    left, _ = ctrl.command(placed(straight_sim, 500.0, y, e))
    right, _ = ctrl.command(placed(straight_sim, 500.0, -y, -e))
    assert left < 0.0 < right
    assert math.isclose(left, -right, rel_tol=1e-6)


def test_stanley_is_hoffmanns_law_at_the_front_axle(straight_sim):
    """delta = -psi_e - atan(k y_f / (k_soft + V)); on a straight with no yaw rate the yaw
    damping term is zero. Parallel to the line the front axle has the rear axle's offset."""
    g = StanleyGains(k=2.0, k_soft=1.5, k_yaw=0.3)
    ctrl = StanleyController(g)
    v, y = 20.0, 0.4
    steering, _ = ctrl.command(placed(straight_sim, 500.0, y, 0.0, speed=v))
    assert math.isclose(steering, -math.atan(g.k * y / (g.k_soft + v)), rel_tol=1e-9)
    # heading error only, front axle on the line: the rear axle sits W sin(e) to the other side
    e = 0.03
    steering, _ = ctrl.command(placed(straight_sim, 500.0, -W * math.sin(e), e, speed=v))
    assert math.isclose(steering, -e, rel_tol=1e-6, abs_tol=1e-9)


def test_pure_pursuit_tracks_a_circle_exactly():
    """On a circle, a goal point on the circle and the car tangent to it: Coulter's arc is the
    circle itself, gamma = 2 x_l / l^2 = 1 / R, delta = atan(W / R)."""
    radius = 80.0
    track = Track("circle", [{"type": "arc", "radius": radius, "angle_deg": 360.0}])
    sim = Simulator(SimConfig(track="oval", dynamics="simple"))
    obs = sim.reset(speed=20.0, seed=0)
    x, y, psi = track.pose_at(100.0)
    obs = replace(obs, x=x, y=y, heading=psi, arc_length=100.0, lateral_offset=0.0)
    for gains in (PurePursuitGains(1.0, 5.0), PurePursuitGains(0.3, 3.0)):
        ctrl = PurePursuitController(gains, track=track)
        steering, _ = ctrl.command(obs)
        assert math.isclose(steering, math.atan(W / radius), rel_tol=1e-6)


def test_pure_pursuit_lookahead_is_speed_scheduled_with_a_floor():
    ctrl = PurePursuitController(PurePursuitGains(lookahead_time=0.8, lookahead_min=6.0))
    assert ctrl.lookahead(30.0) == pytest.approx(24.0)
    assert ctrl.lookahead(2.0) == 6.0


@pytest.mark.parametrize("speed", [5.0, 15.0, 25.0, 45.0])
def test_lqr_gain_stabilises_the_discrete_error_model(speed):
    dt = 0.1
    k = lqr_gain(speed, W, dt, r=1.0, c=5.0)
    a = np.array([[1.0, speed * dt], [0.0, 1.0]])
    b = np.array([[speed**2 * dt**2 / (2 * W)], [speed * dt / W]])
    assert k.shape == (1, 2) and np.all(k > 0.0)
    assert np.max(np.abs(np.linalg.eigvals(a - b @ k))) < 1.0
    # a dearer steering weight gives gentler gains
    assert np.all(lqr_gain(speed, W, dt, r=100.0, c=5.0) < k)


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_closed_loop_stays_on_the_road_and_settles(cls):
    """Oval at 25 m/s, simple dynamics, default gains: no off-road, and the error after the
    start transient is well inside the lane."""
    sim = Simulator(SimConfig(track="oval", dynamics="simple", max_trial_time=40.0), seed=3)
    ctrl = cls()
    obs = sim.reset(speed=25.0)
    late = []
    while True:
        steering, accel = ctrl.command(obs)
        assert math.isfinite(steering) and math.isfinite(accel)
        res = sim.step(steering, accel)
        obs = res.observation
        if obs.time > 10.0:
            late.append(obs.lateral_offset)
        if res.terminal:
            break
    assert res.summary.termination_reason == "timeout"
    assert math.sqrt(np.mean(np.square(late))) < 0.3


def test_lqr_beats_pure_pursuit_on_the_task_cost():
    """LQR minimises the task's own quadratic cost on the (linearised) simple model; pure
    pursuit has no cost on heading error: on the oval it must cost more."""
    costs = {}
    for cls in (LQRController, PurePursuitController):
        sim = Simulator(SimConfig(track="oval", dynamics="simple", max_trial_time=40.0), seed=3)
        ctrl, obs = cls(), sim.reset(speed=25.0)
        while True:
            res = sim.step(*ctrl.command(obs))
            obs = res.observation
            if res.terminal:
                costs[cls.name] = -res.summary.total_reward
                break
    assert costs["lqr"] < costs["pure_pursuit"]


@pytest.mark.parametrize(
    "make",
    [
        lambda: StanleyGains(k=-1.0),
        lambda: PurePursuitGains(lookahead_time=math.nan),
        lambda: LQRGains(r=math.inf),
        lambda: LQRController(dt=0.0),
    ],
)
def test_bad_gains_are_refused(make):
    with pytest.raises(ValueError):
        make()
