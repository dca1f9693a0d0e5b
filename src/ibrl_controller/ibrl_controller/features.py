"""State features: the Observation (highway_sim.observation, the contract the simulator and
the controllers share) -> the learner's state vector s_t.

Each feature is a named function of one Observation with a unit and a nominal range (used to
seed the learner's input scaling, Section 1.4, before running statistics take over). Which
features the controller uses is configuration (`features` in config/ibrl_controller.yaml).

The curvature preview matters: at 35 m/s a curve 20 m ahead arrives in 0.6 s, and a learner
that only sees the curvature under the car reacts late.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from highway_sim.observation import Observation

# [m] look-ahead of `lookahead_offset`: the ratio k_e / k_y of the tuned hand-coded PD gains
# (config/handcoded.yaml: 1.167 / 0.1657 = 7.04 m), so one feature orders states the way a PD
# law does and the kernel can be narrow along it and wide across it.
LOOKAHEAD_DISTANCE = 7.0
# [m] the same ratio for the complex car's gains (handcoded._COMPLEX_GAINS: 0.3446 / 0.02391 =
# 14.4 m): with its steering lag no fixed gain on the 7 m point keeps the complex car on the oval
# at 25 m/s, on the 14.4 m point one does (docs/results.md, "Table 1").
LOOKAHEAD_DISTANCE_COMPLEX = 14.4


@dataclass(frozen=True)
class Feature:
    name: str
    unit: str
    nominal_range: tuple[float, float]  # typical values, for the initial input scaling
    doc: str
    fn: Callable[[Observation], float]


def _lookahead(obs, distance: float = LOOKAHEAD_DISTANCE) -> float:
    """xi = y + d sin(e): where the car would be d metres ahead on its current heading."""
    return obs.lateral_offset + distance * math.sin(obs.heading_error)


def lane_lateral_rate(obs) -> float:
    """dy/dt in the lane frame [m/s], the car's velocity across the lane: v sin(e) + v_lat cos(e)
    (v_lat is 0 on the simple model)."""
    e = obs.heading_error
    return obs.speed * math.sin(e) + obs.lateral_velocity * math.cos(e)


def _signed_sqrt(v: float) -> float:
    return math.copysign(math.sqrt(abs(v)), v)


def _preview(i: int) -> Callable:
    def fn(obs) -> float:
        return obs.preview_curvature[i]

    return fn


def _noise(i: int) -> Callable:
    """Pure noise in [-1, 1], a hash of (trial, step, i): irrelevant to the task, the same for
    the same trial and step (the automatic-dimension-weighting ablation, docs/results.md)."""

    def fn(obs) -> float:
        h = math.sin(12.9898 * obs.step + 78.233 * obs.trial + 37.719 * (i + 1)) * 43758.5453
        return 2.0 * (h - math.floor(h)) - 1.0

    return fn


def _tracking(name: str) -> Callable:
    """A field of the observation's TrackingObservation (traffic scenarios, docs/traffic.md)."""

    def fn(obs) -> float:
        if obs.tracking is None:
            raise ValueError(f"feature {name!r} needs a lead vehicle: run a traffic scenario "
                             "(simulator parameter 'scenario')")  # fmt: skip
        return getattr(obs.tracking, name)

    return fn


FEATURES: dict[str, Feature] = {
    f.name: f
    for f in [
        Feature("lateral_offset", "m", (-2.0, 2.0), "y, left of the lane centre positive",
                lambda o: o.lateral_offset),
        Feature("heading_error", "rad", (-0.1, 0.1), "vehicle heading minus lane heading",
                lambda o: o.heading_error),
        Feature("curvature", "1/m", (-0.02, 0.02), "centreline curvature under the car",
                lambda o: o.curvature),
        *[
            Feature(f"preview_curvature_{i}", "1/m", (-0.02, 0.02),
                    f"curvature at the {i}-th preview distance ahead", _preview(i))
            for i in range(8)
        ],
        Feature("offset_rate", "m/s", (-1.0, 1.0),
                "rate of change of the lateral offset, v sin(e) + v_lat cos(e) (lane frame)",
                lane_lateral_rate),
        Feature("speed", "m/s", (15.0, 45.0), "longitudinal speed", lambda o: o.speed),
        Feature("speed_error", "m/s", (-5.0, 5.0), "speed minus target speed",
                lambda o: o.speed - o.target_speed),
        Feature("yaw_rate", "rad/s", (-0.5, 0.5), "yaw rate", lambda o: o.yaw_rate),
        Feature("lateral_velocity", "m/s", (-1.0, 1.0), "body-frame lateral velocity",
                lambda o: o.lateral_velocity),
        Feature("lookahead_offset", "m", (-0.5, 0.5),
                f"lateral offset {LOOKAHEAD_DISTANCE:g} m ahead along the current heading, "
                "y + d sin(e) (a look-ahead point)",
                _lookahead),
        Feature("lookahead_offset_sqrt", "m^0.5", (-0.5, 0.5),
                "sign(xi) sqrt(|xi|) of lookahead_offset xi: the same kernel width is a fine "
                "resolution near the lane centre (0.6 cm at 0) and a coarse one far off it",
                lambda o: _signed_sqrt(_lookahead(o))),
        Feature("lookahead_offset_long_sqrt", "m^0.5", (-0.7, 0.7),
                f"sign(xi) sqrt(|xi|), xi = y + {LOOKAHEAD_DISTANCE_COMPLEX:g} m sin(e): the "
                "look-ahead point of the complex car's hand-coded gains",
                lambda o: _signed_sqrt(_lookahead(o, LOOKAHEAD_DISTANCE_COMPLEX))),
        Feature("steering_angle", "rad", (-0.1, 0.1), "actual road-wheel angle (actuator lag)",
                lambda o: o.steering_angle),
        *[
            Feature(f"noise_{i}", "1", (-1.0, 1.0),
                    "pure noise (a hash of trial and step): a dimension the learner should "
                    "learn to ignore", _noise(i))
            for i in range(8)
        ],
        # vehicle tracking (docs/traffic.md)
        Feature("gap_error", "m", (-20.0, 20.0), "gap to the lead minus the desired gap "
                "g0 + T v", _tracking("gap_error")),
        Feature("relative_speed", "m/s", (-5.0, 5.0), "lead speed minus own speed",
                _tracking("relative_speed")),
        Feature("gap", "m", (0.0, 80.0), "bumper-to-bumper gap to the lead", _tracking("gap")),
        Feature("lead_acceleration", "m/s^2", (-4.0, 2.0), "the lead's acceleration",
                _tracking("lead_acceleration")),
    ]
}  # fmt: skip


# the features that read the gap to a lead vehicle (a controller using one needs /sim/tracking)
TRACKING_FEATURES = ("gap_error", "relative_speed", "gap", "lead_acceleration")


class FeatureMap:
    """The configured features, in order: obs -> np.ndarray of float64."""

    def __init__(self, names: Sequence[str]):
        unknown = [n for n in names if n not in FEATURES]
        if unknown:
            raise ValueError(f"unknown feature(s) {unknown}; valid: {', '.join(FEATURES)}")
        if not names:
            raise ValueError("features: at least one feature is needed")
        self.names = tuple(names)
        self._fns = [FEATURES[n].fn for n in names]

    def __len__(self) -> int:
        return len(self.names)

    def __call__(self, obs) -> np.ndarray:
        return np.array([fn(obs) for fn in self._fns], dtype=np.float64)

    def nominal_ranges(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.array([FEATURES[n].nominal_range[0] for n in self.names])
        hi = np.array([FEATURES[n].nominal_range[1] for n in self.names])
        return lo, hi
