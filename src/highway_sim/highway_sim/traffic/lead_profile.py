"""The lead vehicle's speed profile v_lead(t) for the tracking task (docs/traffic.md).

    steady       v(t) = v_base
    sinusoidal   v(t) = v_base + amplitude sin(2 pi t / period)
    braking      v(t) = v_base - sum of the events' speed dips; each event brakes at
                 `deceleration` from v_base to `to_speed` at `time`, holds `hold` s, and
                 accelerates back at `acceleration` (trapezoidal dips, events may not overlap)

The lead ignores other traffic: it is the disturbance the controlled vehicle must track.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from highway_sim.config import check_fields
from highway_sim.validation import FieldError, check

PROFILE_KINDS = ("steady", "sinusoidal", "braking")
_FIELDS = {
    "steady": {"kind", "speed"},
    "sinusoidal": {"kind", "speed", "amplitude", "period"},
    "braking": {"kind", "speed", "events"},
}
_EVENT_FIELDS = {"time", "deceleration", "to_speed", "hold", "acceleration"}


@dataclass(frozen=True)
class BrakingEvent:
    time: float  # [s] when braking starts (trial time)
    deceleration: float  # [m/s^2] > 0
    to_speed: float  # [m/s] speed braked down to, >= 0
    hold: float = 0.0  # [s] time held at to_speed
    acceleration: float = 1.0  # [m/s^2] > 0, back to the base speed

    def dip(self, base: float, t: float) -> float:
        """How far below `base` this event holds the speed at time t (>= 0)."""
        dv = base - self.to_speed
        u = t - self.time
        t_dec, t_acc = dv / self.deceleration, dv / self.acceleration
        if u <= 0.0:
            return 0.0
        if u < t_dec:
            return self.deceleration * u
        if u < t_dec + self.hold:
            return dv
        if u < t_dec + self.hold + t_acc:
            return dv - self.acceleration * (u - t_dec - self.hold)
        return 0.0

    def end(self, base: float) -> float:
        dv = base - self.to_speed
        return self.time + dv / self.deceleration + self.hold + dv / self.acceleration


@dataclass(frozen=True)
class LeadProfile:
    kind: str = "steady"
    speed: float = 25.0  # [m/s] base speed
    amplitude: float = 0.0  # [m/s] sinusoidal
    period: float = 20.0  # [s] sinusoidal
    events: tuple[BrakingEvent, ...] = field(default_factory=tuple)

    def speed_at(self, t: float) -> float:
        """v_lead(t) [m/s], never negative."""
        v = self.speed
        if self.kind == "sinusoidal":
            v += self.amplitude * math.sin(2.0 * math.pi * t / self.period)
        elif self.kind == "braking":
            v -= sum(e.dip(self.speed, t) for e in self.events)
        return max(v, 0.0)


def _num(data: Mapping, key: str, where: str, default=None, *, positive=False, nonneg=False):
    if key not in data:
        if default is None:
            raise ValueError(f"{where}: missing field '{key}'")
        return default
    v = data[key]
    try:
        return check(v, gt=0.0 if positive else None, ge=0.0 if nonneg else None)
    except FieldError as exc:
        raise ValueError(f"{where}.{key} must be {exc.failed}, got {v!r}") from None


def profile_from_mapping(data, where: str = "lead.profile") -> LeadProfile:
    """A LeadProfile from a scenario's `lead: profile:` mapping; ValueError naming the problem."""
    if not isinstance(data, Mapping):
        raise ValueError(f"{where}: expected a mapping with 'kind' ({', '.join(PROFILE_KINDS)})")
    kind = data.get("kind", "steady")
    if kind not in PROFILE_KINDS:
        raise ValueError(f"{where}.kind: unknown {kind!r}; valid: {', '.join(PROFILE_KINDS)}")
    check_fields(data, _FIELDS[kind], f"{where} (kind {kind!r})")
    speed = _num(data, "speed", where, positive=True)
    if kind == "steady":
        return LeadProfile(kind, speed)
    if kind == "sinusoidal":
        amp = _num(data, "amplitude", where, nonneg=True)
        period = _num(data, "period", where, positive=True)
        if amp >= speed:
            raise ValueError(f"{where}: amplitude {amp} must be < speed {speed} (no reversing)")
        return LeadProfile(kind, speed, amp, period)
    raw = data.get("events")
    if not isinstance(raw, list) or not raw:
        raise ValueError(f"{where}.events: expected a non-empty list of braking events")
    events = []
    for i, ev in enumerate(raw):
        w = f"{where}.events[{i}]"
        check_fields(ev, _EVENT_FIELDS, w)
        e = BrakingEvent(
            _num(ev, "time", w, nonneg=True),
            _num(ev, "deceleration", w, positive=True),
            _num(ev, "to_speed", w, nonneg=True),
            _num(ev, "hold", w, 0.0, nonneg=True),
            _num(ev, "acceleration", w, 1.0, positive=True),
        )
        if e.to_speed >= speed:
            raise ValueError(f"{w}: to_speed {e.to_speed} must be < the base speed {speed}")
        if events and e.time < events[-1].end(speed):
            raise ValueError(f"{w}: starts at {e.time} s, before the previous event ends "
                             f"({events[-1].end(speed):.1f} s)")  # fmt: skip
        events.append(e)
    return LeadProfile(kind, speed, events=tuple(events))
