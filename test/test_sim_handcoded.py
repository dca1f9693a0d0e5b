"""The hand-coded baseline completes every built-in track at 15/25/35 m/s (simple dynamics)
within measured RMS bounds, and behaves as the paper reports on the complex dynamics."""

import math
from pathlib import Path

import pytest

from highway_sim.handcoded import (
    HandcodedController,
    HandcodedGains,
    default_gains,
    gains_from_params,
    load_handcoded_gains,
)
from highway_sim.simulator import SimConfig, Simulator
from highway_sim.track_library import TRACK_NAMES

CONFIG = Path(__file__).resolve().parents[1] / "config" / "handcoded.yaml"

# Measured (docs/simulator.md), two 200 s trials from Simulator(seed=0), worst of the two:
# whole-trial RMS lateral error is the recovery from the initial offset (|y0| <= 0.5 m) and the
# same on every track: 0.0111 / 0.0074 / 0.0050 m at 15 / 25 / 35 m/s. After the first 10 s
# (tracking the curves) it is at most 1.1e-4 / 5.4e-5 / 2.5e-4 / ~0 / 2.0e-5 m at 15 m/s on
# figure_eight / oval / winding / straight / winding_highway, growing to 1.6e-4 / 8.7e-5 /
# 3.8e-4 / ~0 / 3.9e-5 m at 35 m/s. Bounds: 1.5x measured (1e-6 m floor).
RMS_BOUND = {15.0: 0.0167, 25.0: 0.0111, 35.0: 0.0075}
TRACKING_BOUND = {  # RMS after 10 s, at (15, 25, 35) m/s
    "figure_eight": (1.6e-4, 1.9e-4, 2.5e-4),
    "oval": (8.1e-5, 9.9e-5, 1.3e-4),
    "winding": (3.7e-4, 4.2e-4, 5.7e-4),
    "straight": (1e-6, 1e-6, 1e-6),
    "winding_highway": (3.0e-5, 3.9e-5, 5.8e-5),
}


def run(sim: Simulator, ctrl: HandcodedController) -> tuple:
    obs, late = sim.reset(), []
    while True:
        res = sim.step(*ctrl.command(obs))
        obs = res.observation
        if obs.time > 10.0:
            late.append(obs.lateral_offset)
        if res.terminal:
            return res.summary, math.sqrt(sum(y * y for y in late) / max(len(late), 1))


@pytest.mark.parametrize("track", TRACK_NAMES)
def test_completes_every_track_within_measured_rms(track):
    for i, speed in enumerate((15.0, 25.0, 35.0)):
        sim = Simulator(SimConfig(track=track, speed=speed), seed=0)
        ctrl = HandcodedController.for_simulator(sim)
        for _ in range(2):
            summary, tracking = run(sim, ctrl)
            assert summary.termination_reason == "timeout", (track, speed)
            assert summary.duration == pytest.approx(200.0)
            assert summary.rms_lateral_error < RMS_BOUND[speed], (track, speed)
            assert tracking < TRACKING_BOUND[track][i], (track, speed, tracking)


def test_feedforward_alone_follows_a_curve_on_the_simple_model():
    # alpha = asin(W kappa) keeps the car on an arc without any feedback (paper, Section 3)
    sim = Simulator(SimConfig(track="oval", speed=25.0, random_start=False,
                              start_arc_length=870.0, initial_lateral_offset_max=0.0,
                              initial_heading_error_max=0.0), seed=0)  # fmt: skip
    ctrl = HandcodedController(HandcodedGains(0.0, 0.0, 0.0, 0.0))
    obs = sim.reset()
    assert obs.curvature == pytest.approx(1.0 / 150.0)
    for _ in range(40):  # 100 m, inside the 150 m arc
        obs = sim.step(*ctrl.command(obs)).observation
    assert abs(obs.lateral_offset) < 1e-6


def test_complex_dynamics_hand_coded_drives_slowly_and_fails_fast_on_curves():
    sim = Simulator(SimConfig(track="oval", dynamics="complex", speed=15.0), seed=0)
    ctrl = HandcodedController.for_simulator(sim)
    assert ctrl.wheelbase == pytest.approx(2.68)
    summary, _ = run(sim, ctrl)
    assert summary.termination_reason == "timeout"
    # the paper's Table 1 story: at 45 m/s the curves are beyond the tyres (and the controller)
    sim = Simulator(SimConfig(track="winding", dynamics="complex", speed=45.0), seed=0)
    summary, _ = run(sim, HandcodedController.for_simulator(sim))
    assert summary.termination_reason == "off_road"


def test_config_file_holds_the_default_gains():
    assert load_handcoded_gains(CONFIG) == default_gains("simple") == HandcodedGains()
    assert load_handcoded_gains(CONFIG, "complex") == default_gains("complex")
    with pytest.raises(ValueError, match="valid names"):
        default_gains("quantum")


def test_controller_picks_gains_and_wheelbase_from_the_observation():
    sim = Simulator(SimConfig(track="winding", dynamics="complex", speed=20.0), seed=0)
    obs = sim.reset()
    assert HandcodedController().command(obs) == HandcodedController.for_simulator(sim).command(obs)
    assert gains_from_params({"k_lateral": 1, "other": 3}) == HandcodedGains(k_lateral=1.0)


def test_gains_validation():
    with pytest.raises(ValueError, match=r"HandcodedGains\.k_lateral must be a finite number"):
        HandcodedGains(k_lateral=math.nan)
    with pytest.raises(ValueError, match="wheelbase must be > 0"):
        HandcodedController(wheelbase=0.0)
