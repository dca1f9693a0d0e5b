"""Traffic scenarios: config/scenarios/*.yaml, validated before anything runs (docs/traffic.md).

    name: braking                 # optional, defaults to the file name
    track: straight               # built-in track name or a track .yaml path
    speed: 25.0                   # [m/s] the controlled vehicle's initial (and target) speed
    max_trial_time: 60.0          # [s]
    lanes: 3                      # lanes, numbered 0 (rightmost) .. lanes-1
    ego_lane: 1                   # the controlled vehicle's lane: the track centreline
    vehicle: {length: 5.0, width: 1.8}   # every body (Treiber et al.: 5 m)
    lead:                         # in the controlled vehicle's lane, ahead of it
      gap: 40.0                   # [m] initial bumper-to-bumper gap
      profile: {kind: braking, speed: 25.0,
                events: [{time: 20, deceleration: 4, to_speed: 10}]}
    traffic:                      # IDM vehicles, each keeps its lane
      # offset [m]: centre to centre along the road, ahead > 0
      - {lane: 0, offset: 30.0, speed: 24.0, desired_speed: 30.0}
    idm: {}                       # overrides of Treiber's parameters (highway_sim.traffic.idm)
    tracking: {time_gap: 1.5}     # overrides of the task (highway_sim.traffic.tracking)

Refused, with a message naming the problem: unknown fields, vehicles that overlap, a lead
vehicle behind (or overlapping) the controlled one, traffic between the controlled vehicle and
its lead, lanes out of range, non-finite or out-of-range numbers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import yaml

from highway_sim.config import check_fields
from highway_sim.traffic.idm import IDMParams
from highway_sim.traffic.lead_profile import LeadProfile, _num, profile_from_mapping
from highway_sim.traffic.tracking import TrackingConfig
from highway_sim.validation import FieldError, check

# config/scenarios of the workspace (this file: src/highway_sim/highway_sim/traffic/)
SCENARIO_DIR = Path(__file__).resolve().parents[4] / "config" / "scenarios"
_TOP = {"name", "track", "speed", "max_trial_time", "lanes", "ego_lane", "vehicle", "lead",
        "traffic", "idm", "tracking"}  # fmt: skip
_VEHICLE = {"lane", "offset", "speed", "desired_speed"}


@dataclass(frozen=True)
class VehicleSpec:
    """One IDM vehicle at the start of a trial."""

    lane: int
    offset: float  # [m] its centre's arc length minus the controlled vehicle's, ahead positive
    speed: float  # [m/s] initial speed
    desired_speed: float  # [m/s] its IDM v0


@dataclass(frozen=True)
class Scenario:
    name: str
    track: str
    speed: float
    max_trial_time: float
    lanes: int
    ego_lane: int
    length: float  # [m] every vehicle's body length
    width: float  # [m] every vehicle's body width
    lead_gap: float  # [m] initial bumper-to-bumper gap to the lead
    lead_profile: LeadProfile
    vehicles: tuple[VehicleSpec, ...]
    idm: IDMParams
    tracking: TrackingConfig

    @property
    def lead_offset(self) -> float:
        """[m] the lead's centre ahead of the controlled vehicle's."""
        return self.lead_gap + self.length


def _int(data: Mapping, key: str, where: str, default: int, low: int) -> int:
    v = data.get(key, default)
    try:
        return check(v, int, ge=low)
    except FieldError as exc:
        raise ValueError(f"{where}.{key} must be {exc.rule}, got {v!r}") from None


def _dataclass_overrides(cls, data, where: str):
    if data is None:
        return cls()
    check_fields(data, {f.name for f in fields(cls)}, where)
    for k, _v in data.items():
        _num(data, k, where)  # finite numbers only
    try:
        return cls(**{k: float(v) for k, v in data.items()})
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None


def scenario_from_mapping(data: Any, name: str = "scenario") -> Scenario:
    """Build and validate a Scenario; ValueError naming the first problem."""
    check_fields(data, _TOP, f"scenario {name!r}")
    where = f"scenario {data.get('name', name)!r}"
    track = data.get("track", "straight")
    if not isinstance(track, str) or not track:
        raise ValueError(f"{where}.track must be a track name or path, got {track!r}")
    speed = _num(data, "speed", where, positive=True)
    max_time = _num(data, "max_trial_time", where, 60.0, positive=True)
    lanes = _int(data, "lanes", where, 1, 1)
    ego_lane = _int(data, "ego_lane", where, 0, 0)
    if ego_lane >= lanes:
        raise ValueError(f"{where}.ego_lane {ego_lane} is not a lane (lanes 0..{lanes - 1})")
    body = data.get("vehicle") or {}
    if not isinstance(body, Mapping) or set(body) - {"length", "width"}:
        raise ValueError(f"{where}.vehicle: expected a mapping with fields length, width; "
                         f"got {body!r}")  # fmt: skip
    length = _num(body, "length", f"{where}.vehicle", 5.0, positive=True)
    width = _num(body, "width", f"{where}.vehicle", 1.8, positive=True)

    lead = data.get("lead")
    if lead is None:
        raise ValueError(f"{where}.lead: missing (a tracking scenario needs a lead vehicle)")
    check_fields(lead, {"gap", "profile"}, f"{where}.lead")
    gap = _num(lead, "gap", f"{where}.lead")
    if gap <= -length:
        raise ValueError(f"{where}.lead: the lead vehicle is behind the controlled vehicle "
                         f"(gap {gap:g} m); it must start ahead of it (gap > 0)")  # fmt: skip
    if gap <= 0.0:
        raise ValueError(f"{where}.lead: the lead vehicle overlaps the controlled vehicle "
                         f"(gap {gap:g} m <= 0)")  # fmt: skip
    profile = profile_from_mapping(lead.get("profile"), f"{where}.lead.profile")

    raw = data.get("traffic") or []
    if not isinstance(raw, list):
        raise ValueError(f"{where}.traffic: expected a list of vehicles")
    idm = _dataclass_overrides(IDMParams, data.get("idm"), f"{where}.idm")
    vehicles = []
    for i, v in enumerate(raw):
        w = f"{where}.traffic[{i}]"
        check_fields(v, _VEHICLE, w)
        lane = _int(v, "lane", w, -1, 0) if "lane" in v else None
        if lane is None:
            raise ValueError(f"{w}: missing field 'lane'")
        if lane >= lanes:
            raise ValueError(f"{w}.lane {lane} is not a lane (lanes 0..{lanes - 1})")
        vehicles.append(VehicleSpec(
            lane, _num(v, "offset", w), _num(v, "speed", w, nonneg=True),
            _num(v, "desired_speed", w, idm.desired_speed, positive=True),
        ))  # fmt: skip
    tracking = _dataclass_overrides(TrackingConfig, data.get("tracking"), f"{where}.tracking")
    sc = Scenario(str(data.get("name", name)), track, speed, max_time, lanes, ego_lane, length,
                  width, gap, profile, tuple(vehicles), idm, tracking)  # fmt: skip
    _check_layout(sc, where)
    return sc


def _check_layout(sc: Scenario, where: str) -> None:
    """No two bodies overlap in a lane; nothing between the controlled vehicle and its lead."""
    from highway_sim.track_library import resolve_track

    track = resolve_track(sc.track)  # also: an unknown track is refused here, by name
    if sc.lanes > 12:
        raise ValueError(f"{where}.lanes: at most 12 lanes")
    # (name, lane, offset) of every body, the controlled vehicle's centre at offset 0
    bodies = [("the controlled vehicle", sc.ego_lane, 0.0), ("the lead vehicle", sc.ego_lane,
              sc.lead_offset)]  # fmt: skip
    bodies += [(f"traffic[{i}]", v.lane, v.offset) for i, v in enumerate(sc.vehicles)]
    for i, (na, la, oa) in enumerate(bodies):
        for nb, lb, ob in bodies[i + 1 :]:
            d = ob - oa
            if track.closed:
                d = math.remainder(d, track.length)
            if la == lb and abs(d) < sc.length:
                raise ValueError(f"{where}: {na} and {nb} overlap in lane {la} "
                                 f"({abs(d):.2f} m apart, centre to centre; need >= "
                                 f"{sc.length:g} m)")  # fmt: skip
    for i, v in enumerate(sc.vehicles):
        if v.lane == sc.ego_lane and 0.0 < v.offset < sc.lead_offset:
            raise ValueError(
                f"{where}: traffic[{i}] is between the controlled vehicle and the "
                "lead (the lead must be the first vehicle ahead in its lane)"
            )
    if track.closed and sc.lead_offset >= track.length / 2:
        raise ValueError(f"{where}.lead.gap: {sc.lead_gap} m is more than half the track")


def resolve_scenario_path(name_or_path: str) -> Path:
    """A scenario .yaml path, or the name of one in config/scenarios."""
    if name_or_path.endswith((".yaml", ".yml")):
        return Path(name_or_path)
    path = SCENARIO_DIR / f"{name_or_path}.yaml"
    if not path.exists():
        names = sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))
        raise ValueError(f"unknown scenario {name_or_path!r}; built-in: {', '.join(names)} "
                         "(or a .yaml path)")  # fmt: skip
    return path


def load_scenario(name_or_path: str) -> Scenario:
    """A validated Scenario from config/scenarios/<name>.yaml or a .yaml path."""
    path = resolve_scenario_path(name_or_path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ValueError(f"scenario {name_or_path!r}: cannot read {path}: {exc}") from None
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML: {exc}") from None
    return scenario_from_mapping(data, path.stem)


def scenario_names() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def apply_scenario(config, scenario: Scenario):
    """The SimConfig a scenario runs with: its track, speed and trial length."""
    return config.replace(track=scenario.track, speed=scenario.speed,
                          max_trial_time=scenario.max_trial_time)  # fmt: skip
