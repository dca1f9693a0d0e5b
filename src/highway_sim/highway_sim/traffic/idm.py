"""The Intelligent Driver Model (Treiber, Hennecke & Helbing 2000, Phys. Rev. E 62, 1805).

    dv/dt = a [ 1 - (v / v0)^delta - (s*(v, dv) / s)^2 ]                        (IDM, eq. 2)
    s*(v, dv) = s0 + max(0, v T + v dv / (2 sqrt(a b)))                         (eq. 3)

v own speed, s gap to the leader (bumper to bumper), dv = v - v_leader the approach rate.
At a constant leader speed v_l < v0 the follower settles at v = v_l and the equilibrium gap

    s_e(v) = (s0 + v T) / sqrt(1 - (v / v0)^delta)                               (eq. 4)

Defaults are the paper's published highway parameters (its Table 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np


@dataclass(frozen=True)
class IDMParams:
    """Treiber et al. (2000), Table 1."""

    desired_speed: float = 120.0 / 3.6  # v0 [m/s] (120 km/h)
    time_gap: float = 1.6  # T [s] safe time headway
    max_acceleration: float = 0.73  # a [m/s^2]
    comfortable_deceleration: float = 1.67  # b [m/s^2]
    exponent: float = 4.0  # delta [1]
    min_gap: float = 2.0  # s0 [m] jam distance
    # not in the model: a physical braking limit, so a follower cannot stop in zero distance
    max_deceleration: float = 9.0  # [m/s^2] |dv/dt| when braking is clipped to this

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"idm.{f.name} must be a finite number, got {v!r}")
            if v < 0.0 or (v == 0.0 and f.name != "min_gap" and f.name != "time_gap"):
                raise ValueError(f"idm.{f.name} must be > 0, got {v!r}")

    def replace(self, **changes) -> IDMParams:
        from dataclasses import replace

        return replace(self, **changes)


def desired_gap(p: IDMParams, v, dv, time_gap=None):
    """s*(v, dv) (eq. 3); arrays broadcast. `time_gap` overrides T (arrays allowed)."""
    t = p.time_gap if time_gap is None else time_gap
    dyn = v * t + v * dv / (2.0 * math.sqrt(p.max_acceleration * p.comfortable_deceleration))
    return p.min_gap + np.maximum(0.0, dyn)


def idm_acceleration(p: IDMParams, v, gap, dv, desired_speed=None, time_gap=None):
    """dv/dt of the IDM (eq. 2), vectorised over vehicles. gap = inf means a free road.
    `desired_speed` / `time_gap` override v0 / T per vehicle. Clipped at -max_deceleration."""
    v = np.asarray(v, dtype=float)
    v0 = p.desired_speed if desired_speed is None else np.asarray(desired_speed, dtype=float)
    s_star = desired_gap(p, v, np.asarray(dv, dtype=float), time_gap)
    with np.errstate(divide="ignore"):
        interaction = np.where(np.isinf(gap), 0.0, (s_star / np.maximum(gap, 1e-3)) ** 2)
    acc = p.max_acceleration * (1.0 - (v / v0) ** p.exponent - interaction)
    return np.maximum(acc, -p.max_deceleration)


def equilibrium_gap(p: IDMParams, v: float, desired_speed: float | None = None,
                    time_gap: float | None = None) -> float:  # fmt: skip
    """s_e(v) (eq. 4): the gap at which a follower at speed v behind a leader at v stays."""
    v0 = p.desired_speed if desired_speed is None else desired_speed
    t = p.time_gap if time_gap is None else time_gap
    if not 0.0 <= v < v0:
        raise ValueError(f"equilibrium_gap: need 0 <= v < v0 = {v0}, got v = {v}")
    return (p.min_gap + v * t) / math.sqrt(1.0 - (v / v0) ** p.exponent)
