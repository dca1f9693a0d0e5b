"""Which track and speed each trial runs on: a seeded schedule shared by the simulator node
and the headless trainer, so both run the same sequence of trials.

    cycle   trial i runs combination i mod n of tracks x speeds (tracks vary fastest)
    random  each trial draws a combination uniformly (seeded)
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from highway_sim.track_library import resolve_track


@dataclass(frozen=True)
class TrialSchedule:
    tracks: tuple[str, ...]
    speeds: tuple[float, ...]
    order: str = "cycle"
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "tracks", tuple(self.tracks))
        object.__setattr__(self, "speeds", tuple(float(v) for v in self.speeds))
        if not self.tracks or not self.speeds:
            raise ValueError("schedule: need at least one track and one speed")
        if any(not (v > 0) for v in self.speeds):
            raise ValueError(f"schedule: speeds must be > 0, got {self.speeds}")
        if self.order not in ("cycle", "random"):
            raise ValueError(f"schedule: order must be 'cycle' or 'random', got {self.order!r}")
        for name in self.tracks:
            resolve_track(name)  # an unknown name fails here, listing the valid ones

    @property
    def combinations(self) -> list[tuple[str, float]]:
        return [(t, v) for v, t in itertools.product(self.speeds, self.tracks)]

    def trial(self, i: int) -> tuple[str, float]:
        """(track, speed) of trial i (0-based)."""
        combos = self.combinations
        if self.order == "cycle":
            return combos[i % len(combos)]
        rng = np.random.default_rng([self.seed, i])
        return combos[int(rng.integers(len(combos)))]

    @classmethod
    def single(cls, track: str, speed: float) -> TrialSchedule:
        return cls((track,), (speed,))

    @classmethod
    def of(cls, tracks: Sequence[str], speeds: Sequence[float], order="cycle", seed=0):
        return cls(tuple(tracks), tuple(speeds), order, seed)
