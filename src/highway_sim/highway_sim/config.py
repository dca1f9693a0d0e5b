"""Simulator configuration and the loaders of the YAML files in config/.

config/highway_sim.yaml is a ROS 2 parameter file (highway_sim_node: ros__parameters: ...);
`load_sim_config` reads the same parameter names into SimConfig, so the node and headless code
agree. Keys the core does not know (the node's own) are returned separately, not rejected.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import yaml

from highway_sim.dynamics import DYNAMICS_NAMES, ComplexParams, SimpleParams

NODE_NAME = "highway_sim_node"


def _f(default: Any, doc: str) -> Any:
    """A dataclass field with its description (the node's ROS parameter descriptions)."""
    return field(default=default, metadata={"doc": doc})


@dataclass(frozen=True)
class SimConfig:
    """Everything that defines a trial (Section 3: lane following for at most 200 s)."""

    track: str = _f("oval", "built-in name (track_library.TRACK_NAMES) or a track .yaml path")
    dynamics: str = _f("simple", "'simple' | 'complex'")
    speed: float = _f(25.0, "[m/s] target speed; also the initial speed")
    dt: float = _f(0.1, "[s] control period (10 Hz)")
    max_trial_time: float = _f(200.0, "[s] the paper's trial length")
    seed: int = _f(0, "seeds the sequence of trial seeds")
    # reward (r = -(y^2 + (c e)^2) dt per step; off_road_penalty when |y| > road_half_width)
    heading_weight: float = _f(5.0, "c in the reward -(y^2 + (c e)^2) dt")
    off_road_penalty: float = _f(-10.0, "reward of the step that leaves the road")
    road_half_width: float = _f(2.0, "[m] |lateral offset| beyond which the car is off the road")
    # initial state: centreline at a random (or fixed) arc length, small perturbation
    random_start: bool = _f(True, "start at a seeded random arc length (else start_arc_length)")
    start_arc_length: float = _f(0.0, "[m] used when random_start is false")
    initial_lateral_offset_max: float = _f(0.5, "[m] y0 ~ U(-max, max)")
    initial_heading_error_max: float = _f(0.02, "[rad] e0 ~ U(-max, max)")
    # curvature preview: distances ahead along the centreline
    preview_distance: tuple[float, ...] = _f(
        (5.0, 10.0, 20.0, 40.0), "[m] distances ahead at which curvature is previewed"
    )
    # actuator limits the simulator clamps commands to
    max_steering: float = _f(0.15, "[rad] road-wheel angle")
    min_acceleration: float = _f(-8.0, "[m/s^2]")
    max_acceleration: float = _f(3.0, "[m/s^2]")
    # vehicle
    wheelbase: float = _f(2.8, "[m] W of the simple model")
    vehicle_params_file: str = _f(
        "", "complex-model YAML (config/vehicle_complex.yaml); '' = defaults"
    )
    # traffic (docs/traffic.md): opt-in; '' = lane following alone, as in Section 3
    scenario: str = _f(
        "", "traffic scenario for vehicle tracking: a config/scenarios name or a .yaml path "
        "(its track, speed and max_trial_time replace those above); '' = no traffic"
    )

    def __post_init__(self) -> None:
        object.__setattr__(self, "preview_distance", tuple(float(d) for d in self.preview_distance))
        positive = ("speed", "dt", "max_trial_time", "road_half_width", "max_steering", "wheelbase")
        for name in positive:
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float)
                or not (math.isfinite(v) and v > 0.0)
            ):
                raise ValueError(f"SimConfig.{name} must be a finite number > 0, got {v!r}")
        nonneg = ("heading_weight", "initial_lateral_offset_max", "initial_heading_error_max")
        for name in (*nonneg, "off_road_penalty", "start_arc_length"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"SimConfig.{name} must be a finite number, got {v!r}")
            if name in nonneg and v < 0.0:
                raise ValueError(f"SimConfig.{name} must be >= 0, got {v!r}")
        if not (self.min_acceleration <= 0.0 <= self.max_acceleration):
            raise ValueError("SimConfig: need min_acceleration <= 0 <= max_acceleration")
        if self.dynamics not in DYNAMICS_NAMES:
            raise ValueError(
                f"SimConfig.dynamics: unknown {self.dynamics!r}; valid: {', '.join(DYNAMICS_NAMES)}"
            )
        if not isinstance(self.scenario, str):
            raise ValueError(f"SimConfig.scenario must be a string, got {self.scenario!r}")
        if not isinstance(self.track, str) or not self.track:
            raise ValueError(f"SimConfig.track must be a track name or path, got {self.track!r}")
        if any(not math.isfinite(d) or d < 0.0 for d in self.preview_distance):
            raise ValueError("SimConfig.preview_distance must hold finite distances >= 0")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ValueError(f"SimConfig.seed must be an int >= 0, got {self.seed!r}")
        if self.initial_lateral_offset_max >= self.road_half_width:
            raise ValueError("SimConfig.initial_lateral_offset_max must be < road_half_width")

    def replace(self, **changes: Any) -> SimConfig:
        return replace(self, **changes)


def _read_yaml(path: str | Path) -> Any:
    path = Path(path)
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML: {exc}") from exc


def ros_parameters(data: Any, node: str = NODE_NAME) -> dict:
    """The `ros__parameters` mapping of `node` in a parsed ROS 2 parameter file."""
    try:
        params = data[node]["ros__parameters"]
    except (KeyError, TypeError):
        raise ValueError(f"parameter file: expected '{node}: ros__parameters: ...'") from None
    if not isinstance(params, Mapping):
        raise ValueError(f"parameter file: {node}.ros__parameters must be a mapping")
    return dict(params)


def sim_config_from_params(params: Mapping[str, Any]) -> SimConfig:
    """SimConfig from ROS-style parameters (names = SimConfig fields); keys that are not
    SimConfig fields (the node's own parameters) are ignored: see unknown_params."""
    known = {f.name for f in fields(SimConfig)}
    kwargs = {}
    for key, value in params.items():
        if key not in known:
            continue
        default = SimConfig.__dataclass_fields__[key].default
        if key == "preview_distance":
            if not isinstance(value, list | tuple) or not value:
                raise ValueError("parameter 'preview_distance' must be a non-empty list of floats")
            value = tuple(value)
        elif isinstance(default, bool):
            if not isinstance(value, bool):
                raise ValueError(f"parameter {key!r} must be true or false, got {value!r}")
        elif isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)  # ROS would reject 25 for a double; be lenient here
        elif isinstance(default, str) and not isinstance(value, str):
            raise ValueError(f"parameter {key!r} must be a string, got {value!r}")
        kwargs[key] = value
    return SimConfig(**kwargs)


def unknown_params(params: Mapping[str, Any]) -> dict[str, Any]:
    """The entries of `params` that are not SimConfig fields."""
    known = {f.name for f in fields(SimConfig)}
    return {k: v for k, v in params.items() if k not in known}


def load_sim_config(path: str | Path, node: str = NODE_NAME) -> SimConfig:
    """SimConfig from config/highway_sim.yaml (ROS 2 parameter file)."""
    try:
        return sim_config_from_params(ros_parameters(_read_yaml(path), node))
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc


def check_fields(data: Any, known, where: str) -> Mapping:
    """``data`` if it is a mapping whose keys are all in ``known``; else ValueError naming
    ``where`` and the unknown fields (every YAML section: parameter and scenario files)."""
    if not isinstance(data, Mapping):
        raise ValueError(f"{where}: expected a mapping with fields {sorted(known)}")
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ValueError(f"{where}: unknown field(s) {unknown}; known: {sorted(known)}")
    return data


def _dataclass_from_mapping(cls: type, data: Any, where: str) -> Any:
    data = check_fields({} if data is None else data, {f.name for f in fields(cls)}, where)
    values = {k: float(v) if isinstance(v, int) and not isinstance(v, bool) else v
              for k, v in data.items()}  # fmt: skip
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: {exc}") from exc


def load_vehicle_params(path: str | Path) -> ComplexParams:
    """ComplexParams from config/vehicle_complex.yaml (top-level key `vehicle:`)."""
    data = _read_yaml(path)
    if not isinstance(data, Mapping) or "vehicle" not in data:
        raise ValueError(f"{path}: expected a top-level 'vehicle:' mapping")
    return _dataclass_from_mapping(ComplexParams, data["vehicle"], str(path))


def simple_params(config: SimConfig) -> SimpleParams:
    return SimpleParams(wheelbase=config.wheelbase)
