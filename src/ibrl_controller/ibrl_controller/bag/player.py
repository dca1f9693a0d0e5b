"""Replay core: publish a bag's messages with their recorded timing. No ROS import: the
publish functions are injected (player_node gives rclpy publishers, tests give lists).

Timing: a message logged at time t is published at wall time
    wall_0 + (t - t_first) / rate,    t_first = bag start + start_offset,
so gaps between messages are kept (scaled by 1/rate); a publisher that falls behind publishes
immediately and catches up. With `clock`, the bag time is published at clock_hz as
rosgraph_msgs/Clock (nodes with use_sim_time follow the bag); a /clock topic recorded in the
bag is then not replayed (two clocks would fight). With `loop`, playback restarts from
t_first when it ends (the published clock jumps back, as with `ros2 bag play --loop`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from highway_sim.validation import param, validate
from ibrl_controller.bag.reader import BagMessage, BagReader

CLOCK_TOPIC = "/clock"


@dataclass(frozen=True)
class PlayConfig:
    rate: float = param(
        1.0, "playback speed factor (2 = twice as fast; inf: no waiting)", gt=0.0, finite=False
    )
    start_offset: float = param(0.0, "[s] skip this much of the bag's beginning", ge=0.0)
    topics: tuple[str, ...] | None = param(None, "None = every topic")
    loop: bool = param(False, "start again at the end")
    clock: bool = param(False, "publish /clock from the bag's time")
    clock_hz: float = param(100.0, "/clock publishing rate", gt=0.0)

    def __post_init__(self) -> None:
        validate(self, "{name} must be {failed}, got {value!r}")


@dataclass
class PlayStats:
    published: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    loops: int = 0  # complete passes through the bag
    max_lateness: float = 0.0  # [s, wall] worst delay of a message past its due time
    wall_time: float = 0.0  # [s]
    interrupted: bool = False


class Player:
    """Replays `bag` through `publish(msg)` (and `publish_clock(ns)` when config.clock)."""

    def __init__(
        self,
        bag: BagReader,
        config: PlayConfig,
        publish: Callable[[BagMessage], None],
        publish_clock: Callable[[int], None] | None = None,
        *,
        now: Callable[[], float] = time.monotonic,
    ):
        self.bag, self.config = bag, config
        self._publish, self._publish_clock, self._now = publish, publish_clock, now
        if config.clock and publish_clock is None:
            raise ValueError("config.clock needs a publish_clock function")
        if config.start_offset > bag.duration and bag.message_count:
            raise ValueError(
                f"start_offset {config.start_offset} s is past the bag's end ({bag.duration:.3f} s)"
            )
        self.topics = self.selected_topics(config.topics)

    def selected_topics(self, wanted: Sequence[str] | None) -> list[str]:
        """Topics that will be published (ValueError naming any topic not in the bag)."""
        if wanted:
            missing = [t for t in wanted if t not in self.bag.topics]
            if missing:
                raise ValueError(
                    f"topics not in the bag: {', '.join(missing)} "
                    f"(it has {', '.join(sorted(self.bag.topics))})"
                )
            names = list(dict.fromkeys(wanted))
        else:
            names = sorted(self.bag.topics)
        if self.config.clock:
            names = [t for t in names if t != CLOCK_TOPIC]
        return names

    @property
    def first_time(self) -> int:
        return self.bag.start_time + round(self.config.start_offset * 1e9)

    def run(self, stop: threading.Event | None = None) -> PlayStats:
        """Play (loop until `stop` is set if config.loop); returns what was published."""
        stop = stop or threading.Event()
        stats = PlayStats(counts=dict.fromkeys(self.topics, 0))
        started = self._now()
        while not stop.is_set():
            self._one_pass(stop, stats)
            if stop.is_set():
                stats.interrupted = True
                break
            stats.loops += 1
            if not self.config.loop or not self.topics:
                break
        stats.wall_time = self._now() - started
        return stats

    def _one_pass(self, stop: threading.Event, stats: PlayStats) -> None:
        cfg = self.config
        first = self.first_time
        wall0 = self._now()
        clock_period = 1.0 / cfg.clock_hz
        next_clock = wall0
        if cfg.clock:
            self._publish_clock(first)
        for msg in self.bag.messages(self.topics, start_time=first):
            due = wall0 + (msg.log_time - first) / 1e9 / cfg.rate
            while True:
                now = self._now()
                if cfg.clock and now >= next_clock:
                    self._publish_clock(first + round((now - wall0) * cfg.rate * 1e9))
                    late = now - next_clock > clock_period
                    next_clock = now + clock_period if late else next_clock + clock_period
                if now >= due:
                    break
                wait = due - now
                if cfg.clock:
                    wait = min(wait, max(0.0, next_clock - now))
                if wait > 0.002:
                    if stop.wait(wait):
                        return
                else:
                    time.sleep(wait)
            if stop.is_set():
                return
            self._publish(msg)
            stats.published += 1
            stats.counts[msg.topic] += 1
            stats.max_lateness = max(stats.max_lateness, self._now() - due)
