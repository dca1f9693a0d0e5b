"""The hand-coded lane-following baseline of Section 3.

"For a curve with a radius of curvature rho, the correct tire angle alpha = arcsin(W / rho) and a
PD controller can be used to correct the vehicle within the lane": steering is the curvature
feed-forward asin(W kappa), with kappa previewed a short time ahead (to cover the step's
zero-order hold and, for the complex car, actuator lag), plus a PD correction on the lateral
offset y (its derivative is V sin e, so the heading error e is the D term). Speed is held by a
P controller. Gains were tuned by hill climbing (highway_sim.tune), as in the paper.

Closed loop on the simple model (small angles): y'' = -(V^2 k_y / W) y - (V k_e / W) y', so
fixed gains give a damping ratio k_e / (2 sqrt(k_y W)) that does not depend on speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path

import yaml

from highway_sim.dynamics import ComplexParams, SimpleParams
from highway_sim.observation import curvature_ahead
from highway_sim.validation import param, validate


@dataclass(frozen=True)
class HandcodedGains:
    """Defaults: tuned by `python -m highway_sim.tune` on all built-in tracks at 15/25/35 m/s
    with simple dynamics (docs/simulator.md); `default_gains("complex")` for the complex car."""

    k_lateral: float = param(0.1657, "[rad/m] steering per metre of lateral offset", ge=0.0)
    k_heading: float = param(1.167, "[rad/rad] steering per radian of heading error", ge=0.0)
    preview_time: float = param(
        0.0403, "[s] curvature feed-forward taken speed * preview_time ahead", ge=0.0
    )
    k_speed: float = param(1.0, "[1/s] acceleration per m/s of speed error", ge=0.0)

    def __post_init__(self) -> None:
        validate(self, "HandcodedGains.{name} must be {failed}, got {value!r}")

    def as_dict(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}


# The complex car's actuator lags make the simple model's gains unstable above ~20 m/s, so it
# has its own set, tuned the same way (python -m highway_sim.tune --dynamics complex ...).
_COMPLEX_GAINS = HandcodedGains(
    k_lateral=0.02391, k_heading=0.3446, preview_time=0.4045, k_speed=1.0
)
_SIMPLE_GAINS = HandcodedGains()  # built once: a controller asks for its gains every step
GAIN_KEYS = {"simple": "gains", "complex": "gains_complex"}  # sections of config/handcoded.yaml


def default_gains(dynamics: str = "simple") -> HandcodedGains:
    """The tuned gains for a dynamics model ('simple' or 'complex')."""
    if dynamics not in GAIN_KEYS:
        raise ValueError(f"unknown dynamics {dynamics!r}; valid names: {', '.join(GAIN_KEYS)}")
    return _SIMPLE_GAINS if dynamics == "simple" else _COMPLEX_GAINS


def gains_from_params(params) -> HandcodedGains:
    """HandcodedGains from a mapping of gain names (e.g. ROS parameters); other keys ignored,
    missing gains keep the simple model's defaults."""
    known = {f.name for f in fields(HandcodedGains)}
    return HandcodedGains(**{k: v for k, v in params.items() if k in known})


def load_handcoded_gains(path: str | Path, dynamics: str = "simple") -> HandcodedGains:
    """Gains for `dynamics` from config/handcoded.yaml (sections `gains:`, `gains_complex:`)."""
    key = GAIN_KEYS.get(dynamics)
    if key is None:
        raise ValueError(f"unknown dynamics {dynamics!r}; valid names: {', '.join(GAIN_KEYS)}")
    data = yaml.safe_load(Path(path).read_text())
    if not isinstance(data, dict) or not isinstance(data.get(key), dict):
        raise ValueError(f"{path}: expected a top-level '{key}:' mapping")
    known = {f.name for f in fields(HandcodedGains)}
    unknown = sorted(set(data[key]) - known)
    if unknown:
        raise ValueError(f"{path}: {key}: unknown gain(s) {unknown}; known: {sorted(known)}")
    return HandcodedGains(**data[key])


def save_handcoded_gains(
    path: str | Path, gains: HandcodedGains, dynamics: str = "simple", comment: str = ""
) -> None:
    """Write one dynamics model's section, keeping the file's other section."""
    path = Path(path)
    data = yaml.safe_load(path.read_text()) if path.exists() else None
    data = data if isinstance(data, dict) else {}
    data[GAIN_KEYS[dynamics]] = gains.as_dict()
    lines = [line for line in (path.read_text().splitlines() if path.exists() else [])
             if line.startswith("#") and not line.startswith(f"# [{dynamics}]")]  # fmt: skip
    lines += [f"# [{dynamics}] {line}" for line in comment.splitlines()]
    path.write_text("\n".join(lines) + "\n" + yaml.safe_dump(data, sort_keys=False))


# wheelbase the feed-forward uses for each dynamics model (simple: W; complex: lf + lr)
DEFAULT_WHEELBASE = {"simple": SimpleParams().wheelbase, "complex": ComplexParams().wheelbase}


class HandcodedController:
    """steering = asin(W kappa_ahead) - k_y y - k_e e;  acceleration = k_v (V* - V).

    gains / wheelbase left None are taken per observation from its `dynamics` field
    (default_gains and DEFAULT_WHEELBASE), so one controller serves both models.
    """

    def __init__(self, gains: HandcodedGains | None = None, wheelbase: float | None = None) -> None:
        if wheelbase is not None and not (math.isfinite(wheelbase) and wheelbase > 0.0):
            raise ValueError(f"HandcodedController: wheelbase must be > 0, got {wheelbase!r}")
        self.gains = gains
        self.wheelbase = wheelbase

    @classmethod
    def for_simulator(cls, sim, gains: HandcodedGains | None = None) -> HandcodedController:
        """A controller with the tuned gains and wheelbase of the simulator's dynamics."""
        return cls(gains or default_gains(sim.dynamics.name), wheelbase=sim.wheelbase)

    def command(self, obs) -> tuple[float, float]:
        """(steering [rad], acceleration [m/s^2]) for an Observation (or anything with its
        fields: lateral_offset, heading_error, curvature, preview_*, speed, target_speed)."""
        g = self.gains or default_gains(obs.dynamics)
        w = self.wheelbase or DEFAULT_WHEELBASE[obs.dynamics]
        kappa = curvature_ahead(obs, obs.speed * g.preview_time)
        wk = min(max(w * kappa, -1.0), 1.0)
        steering = (
            math.asin(wk) - g.k_lateral * obs.lateral_offset - g.k_heading * obs.heading_error
        )
        return steering, g.k_speed * (obs.target_speed - obs.speed)
