"""Compile (and cache on disk) every numba kernel of the learner once, e.g. after install:

    python -m ibrl_controller.learner.compile_cache

A process that finds the kernels in numba's cache starts its first control step in about a
second; without the cache the first step compiles them (tens of seconds on a busy machine).
The warm-up runs a small learner through action selection, TD updates, storage, averaging
merges, an incremental kd-tree rebuild and a checkpoint round trip.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np


def warm_up() -> float:
    """Run every kernel once; returns the seconds it took."""
    from .agent import IBRLLearner

    t0 = time.perf_counter()
    cfg = {"max_instances": 200, "rebuild_every": 16, "tau_d": 0.05}
    for low, high in (([-1.0], [1.0]), ([-1.0, -1.0], [1.0, 1.0])):
        for mode in ("diagonal", "full"):  # one tree / a second tree for candidates
            ag = IBRLLearner(2, low, high, {**cfg, "sigma_mode": mode}, -np.ones(2), np.ones(2))
            rng = np.random.default_rng(0)
            ag.begin_episode()
            s = np.zeros(2)
            for _ in range(300):
                a = ag.step(s, -float(s @ s))
                s = np.clip(0.9 * s + 0.3 * a[0] + rng.normal(0, 0.3, 2), -1, 1)
            ag.q.predict(np.zeros((3, 2 + len(low))))
            ag.q.index.candidates(np.zeros(2 + len(low)), np.inf, 1)  # a capped candidate set
            with tempfile.TemporaryDirectory() as tmp:
                ag.save(Path(tmp) / "w.npz")
                IBRLLearner.load(Path(tmp) / "w.npz")
    return time.perf_counter() - t0


if __name__ == "__main__":
    print(f"learner kernels ready in {warm_up():.1f} s")
