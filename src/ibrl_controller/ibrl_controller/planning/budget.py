"""Figure 2 step (5), "while there is available computation time": the planning budget.

mode 'time'     a wall-clock slice per control step (seconds, time.perf_counter). Before each
                update the budget checks that the elapsed time plus the expected cost of one
                more update (running mean of measured update costs) fits, so a slice does not
                overrun by a whole update (a slice that could afford none halves the estimate,
                so a stale, too high estimate is measured again).
                Deferred bookkeeping (successor-index shards, model-change batches) runs in
                pieces under the same rule (`affords`, a running mean cost per kind), so
                every slice ends within the budget plus the overrun of at most one piece or
                update whose cost exceeded its running mean.
mode 'updates'  a fixed number of value-propagation updates per step: deterministic, for
                reproducible runs and learning curves (the deferred work runs whole).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from highway_sim.validation import param, validate

BUDGET_MODES = ("time", "updates")


@dataclass
class BudgetConfig:
    mode: str = param("updates", "time | updates", choices=BUDGET_MODES)
    time: float = param(0.005, "[s] per control step (mode time)", ge=0.0, finite=False)
    updates: int = param(5, "updates per control step (mode updates)", ge=0)
    max_updates: int = param(10000, "hard cap per slice in time mode", ge=1)

    def __post_init__(self) -> None:
        # the planner's parameters are budget_mode, budget_time, budget_updates
        validate(self, "budget_{name}={value!r}: must be {rule}")


class Budget:
    """One slice at a time: start(), then `allows(n_done)` before every update."""

    def __init__(self, config: BudgetConfig, clock: Callable[[], float] = time.perf_counter):
        self.cfg = config
        self.clock = clock
        self.update_cost = 0.0  # running mean of one update's cost [s]
        self.piece_cost: dict[str, float] = {}  # running mean cost of a deferred-work piece
        self._t0 = self._last = 0.0
        self._n = 0
        self._refused: set[str] = set()  # kinds that did not fit even an empty slice

    def start(self) -> None:
        if self.cfg.mode == "time" and self._n == 0 and self.update_cost > 0.0:
            self.update_cost *= 0.5  # the last slice did nothing: re-measure eventually
        for kind in self._refused:  # likewise for a piece that never fits
            self.piece_cost[kind] *= 0.5
        self._refused = set()
        self._t0 = self._last = self.clock()
        self._n = 0

    def affords(self, kind: str, limit: float | None = None, extra: float = 0.0) -> bool:
        """May one more piece of deferred work of `kind` run: does the elapsed time plus its
        running mean cost (plus `extra` seconds of work it must be followed by) fit `limit`
        seconds (default the whole budget)? Always in updates mode (not budgeted there)."""
        if self.cfg.mode == "updates":
            return True
        limit = self.cfg.time if limit is None else min(limit, self.cfg.time)
        ok = self.elapsed() + self.piece_cost.get(kind, 0.0) + extra <= limit
        if not ok and limit >= self.cfg.time and kind in self.piece_cost:
            self._refused.add(kind)
        return ok

    def measure(self, kind: str, seconds: float) -> None:
        """A piece of `kind` took `seconds`: update its running mean cost."""
        old = self.piece_cost.get(kind, 0.0)
        self.piece_cost[kind] = seconds if old == 0.0 else 0.8 * old + 0.2 * seconds
        self._refused.discard(kind)

    def allows(self, n_done: int) -> bool:
        now = self.clock()
        if n_done > self._n:  # measure the update(s) just done
            cost = (now - self._last) / (n_done - self._n)
            ema = 0.8 * self.update_cost + 0.2 * cost
            self.update_cost = cost if self.update_cost == 0.0 else ema
            self._n = n_done
        self._last = now
        if self.cfg.mode == "updates":
            return n_done < self.cfg.updates
        if n_done >= self.cfg.max_updates:
            return False
        return (now - self._t0) + self.update_cost <= self.cfg.time

    def mark(self) -> None:
        """The next update's cost is measured from now (work in between is not an update)."""
        self._last = self.clock()

    @property
    def deadline(self) -> float:
        """When this slice's time budget runs out (time mode), on this budget's clock."""
        return self._t0 + self.cfg.time

    def elapsed(self) -> float:
        return self.clock() - self._t0

    def used(self, n_done: int, elapsed: float | None = None) -> float:
        """Share of this slice's budget used, in [0, 1] (PlannerStats.budget_used)."""
        if self.cfg.mode == "updates":
            return 1.0 if self.cfg.updates == 0 else min(1.0, n_done / self.cfg.updates)
        if self.cfg.time <= 0.0:
            return 1.0
        e = self.elapsed() if elapsed is None else elapsed
        return min(1.0, e / self.cfg.time)
