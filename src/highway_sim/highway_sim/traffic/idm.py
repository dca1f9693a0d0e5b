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
from dataclasses import dataclass

import numpy as np

from highway_sim.validation import param, validate


@dataclass(frozen=True)
class IDMParams:
    """Treiber et al. (2000), Table 1."""

    desired_speed: float = param(120.0 / 3.6, "[m/s] v0 (120 km/h)", gt=0.0)
    time_gap: float = param(1.6, "[s] T, safe time headway", ge=0.0)
    max_acceleration: float = param(0.73, "[m/s^2] a", gt=0.0)
    comfortable_deceleration: float = param(1.67, "[m/s^2] b", gt=0.0)
    exponent: float = param(4.0, "delta [1]", gt=0.0)
    min_gap: float = param(2.0, "[m] s0, jam distance", ge=0.0)
    # not in the model: a physical braking limit, so a follower cannot stop in zero distance
    max_deceleration: float = param(9.0, "[m/s^2] |dv/dt| when braking is clipped to this", gt=0.0)

    def __post_init__(self) -> None:
        validate(self, "idm.{name} must be {failed}, got {value!r}")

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
