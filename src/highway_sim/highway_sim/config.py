"""Simulator configuration and the loaders of the YAML files in config/.

config/highway_sim.yaml is a ROS 2 parameter file (highway_sim_node: ros__parameters: ...);
`load_sim_config` reads the same parameter names into SimConfig, so the node and headless code
agree. Keys the core does not know (the node's own) are returned separately, not rejected.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import yaml

from highway_sim.dynamics import DYNAMICS_NAMES, ComplexParams, SimpleParams
from highway_sim.validation import FieldError, field_specs, param, validate

NODE_NAME = "highway_sim_node"


@dataclass(frozen=True)
class SimConfig:
    """Everything that defines a trial (Section 3: lane following for at most 200 s)."""

    track: str = param("oval", "built-in name (track_library.TRACK_NAMES) or a track .yaml path")
    dynamics: str = param("simple", "'simple' | 'complex'", choices=DYNAMICS_NAMES)
    speed: float = param(25.0, "[m/s] target speed; also the initial speed", gt=0.0)
    dt: float = param(0.1, "[s] control period (10 Hz)", gt=0.0)
    max_trial_time: float = param(200.0, "[s] the paper's trial length", gt=0.0)
    seed: int = param(0, "seeds the sequence of trial seeds", ge=0)
    # reward (r = -(y^2 + (c e)^2) dt per step; off_road_penalty when |y| > road_half_width)
    heading_weight: float = param(5.0, "c in the reward -(y^2 + (c e)^2) dt", ge=0.0)
    off_road_penalty: float = param(-10.0, "reward of the step that leaves the road")
    road_half_width: float = param(
        2.0, "[m] |lateral offset| beyond which the car is off the road", gt=0.0
    )
    # initial state: centreline at a random (or fixed) arc length, small perturbation
    random_start: bool = param(True, "start at a seeded random arc length (else start_arc_length)")
    start_arc_length: float = param(0.0, "[m] used when random_start is false")
    initial_lateral_offset_max: float = param(
        0.5, "[m] y0 ~ U(-max, max); < road_half_width", ge=0.0
    )
    initial_heading_error_max: float = param(0.02, "[rad] e0 ~ U(-max, max)", ge=0.0)
    # curvature preview: distances ahead along the centreline
    preview_distance: tuple[float, ...] = param(
        (5.0, 10.0, 20.0, 40.0), "[m] distances ahead at which curvature is previewed", ge=0.0
    )
    # actuator limits the simulator clamps commands to
    max_steering: float = param(0.15, "[rad] road-wheel angle", gt=0.0)
    min_acceleration: float = param(-8.0, "[m/s^2]", le=0.0)
    max_acceleration: float = param(3.0, "[m/s^2]", ge=0.0)
    # vehicle
    wheelbase: float = param(2.8, "[m] W of the simple model", gt=0.0)
    vehicle_params_file: str = param(
        "", "complex-model YAML (config/vehicle_complex.yaml); '' = defaults"
    )
    # traffic (docs/traffic.md): opt-in; '' = lane following alone, as in Section 3
    scenario: str = param(
        "",
        "traffic scenario for vehicle tracking: a config/scenarios name or a .yaml path "
        "(its track, speed and max_trial_time replace those above); '' = no traffic",
    )

    def __post_init__(self) -> None:
        validate(self, "SimConfig.{name} must be {rule}, got {value!r}")
        if not self.track:
            raise ValueError(f"SimConfig.track must be a track name or path, got {self.track!r}")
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
    SimConfig fields (the node's own parameters) are ignored: see unknown_params. An int is
    taken for a float (ROS would reject 25 for a double)."""
    specs = {s.name: s for s in field_specs(SimConfig)}
    kwargs = {}
    for key, value in params.items():
        if key not in specs:
            continue
        if key == "preview_distance" and (not isinstance(value, list | tuple) or not value):
            raise ValueError("parameter 'preview_distance' must be a non-empty list of floats")
        try:
            kwargs[key] = specs[key].coerce(value, full=False)
        except FieldError as exc:
            raise ValueError(f"parameter {key!r} must be {exc.rule}, got {value!r}") from None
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
    try:
        return cls(**data)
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
