"""Schedules for the learning rate alpha(t) and the exploration rate epsilon(t) (Figure 1)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import LearnerConfig


@dataclass(frozen=True)
class Schedule:
    """value(t) = max(floor, f(t)), f constant, exponential a0*exp(-decay*t) or harmonic
    a0/(1 + decay*t); t counts steps or episodes (``unit``)."""

    kind: str
    initial: float
    floor: float
    decay: float
    unit: str

    @classmethod
    def from_config(cls, cfg: LearnerConfig, prefix: str) -> Schedule:
        return cls(
            kind=getattr(cfg, f"{prefix}_schedule"),
            initial=getattr(cfg, f"{prefix}_initial"),
            floor=getattr(cfg, f"{prefix}_floor"),
            decay=getattr(cfg, f"{prefix}_decay"),
            unit=getattr(cfg, f"{prefix}_unit"),
        )

    def value(self, step: int, episode: int) -> float:
        t = step if self.unit == "step" else episode
        if self.kind == "constant":
            v = self.initial
        elif self.kind == "exponential":
            v = self.initial * math.exp(-self.decay * t)
        else:
            v = self.initial / (1.0 + self.decay * t)
        return max(self.floor, v)


def per_instance_alpha(
    alpha_t: float, visits: np.ndarray, exponent: float, floor: float
) -> np.ndarray:
    """alpha_i = alpha(t) / (1 + n_i)^p with n_i the instance's accumulated credit
    (sum of w_i / sum_j w_j over past updates): a step size that falls per instance, which
    averages out TD noise where data is dense, against over-estimation."""
    if exponent == 0.0:
        return np.full(visits.shape, alpha_t)
    return np.maximum(min(floor, alpha_t), alpha_t / np.power(1.0 + visits, exponent))
