"""The whitened coordinates z = L . scale(x) the neighbour index works in (Sections 1.2, 1.4).

QFunction owns one ``Coordinates`` and hands it to its components (argsup, size bound): a
re-index changes the scale and L in place and bumps ``epoch``, so every holder sees the current
coordinates and index without a reference to the Q-function.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .metric import InputScaler, Metric
from .neighbours import BruteIndex, NeighbourIndex


@dataclass(eq=False)
class Coordinates:
    scaler: InputScaler  # u = (x - offset) / scale
    metric: Metric  # z = L u, Sigma = L^T L
    index: NeighbourIndex | BruteIndex  # exact neighbours in z
    epoch: int = 0  # bumped when every z changes (re-index): cached candidates expire

    def to_z(self, x: np.ndarray) -> np.ndarray:
        """Whitened coordinates z = L . scale(x): Euclidean distance = kernel metric."""
        return self.scaler.transform(x) @ self.metric.L.T
