"""`ibrl bag info`: what a bag holds (topics, types, counts, rates) and, when the bag has
/sim/trial_result messages (ibrl_msgs/msg/TrialResult, found by type), one line per trial."""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime

from ibrl_controller.bag.reader import BagReader

TRIAL_RESULT_TYPE = "ibrl_msgs/msg/TrialResult"


@dataclass(frozen=True)
class TopicSummary:
    name: str
    type: str
    count: int
    rate_hz: float  # count / bag duration (0 for a bag of one instant)
    qos: str  # "reliable/volatile" as offered by the recorded publishers


@dataclass(frozen=True)
class TrialSummary:
    trial: int
    track: str
    dynamics: str
    target_speed: float  # [m/s]
    total_reward: float
    duration: float  # [s] simulated
    steps: int
    termination_reason: str
    rms_lateral_error: float  # [m]
    distance: float  # [m]


@dataclass
class BagInfo:
    path: str
    files: list[str]
    size_bytes: int
    start_time: int  # ns
    end_time: int  # ns
    duration: float  # s
    message_count: int
    ros_distro: str
    topics: list[TopicSummary] = field(default_factory=list)
    trials: list[TrialSummary] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return asdict(self)


def _qos_text(profiles: list[dict]) -> str:
    if not profiles:
        return "-"
    p = profiles[0]
    return f"{p.get('reliability', '?')}/{p.get('durability', '?')}"


def bag_info(path: str | os.PathLike) -> BagInfo:
    """Read a bag's summary and its trial results (raises BagError for an unreadable bag)."""
    with BagReader(path) as bag:
        duration = bag.duration
        topics = [
            TopicSummary(
                t.name,
                t.type,
                t.message_count,
                t.message_count / duration if duration > 0 else 0.0,
                _qos_text(t.offered_qos_profiles),
            )
            for t in sorted(bag.topics.values(), key=lambda t: t.name)
        ]
        trial_topics = [t.name for t in bag.topics.values() if t.type == TRIAL_RESULT_TYPE]
        trials = []
        if trial_topics and any(bag.topics[t].message_count for t in trial_topics):
            trials = [_trial(obj) for _, obj in bag.decoded(trial_topics)]
        notes = []
        if bag.metadata is None:
            notes.append("no metadata.yaml (ibrl bag recover <bag> writes one)")
        return BagInfo(
            path=str(bag.path),
            files=[f.name for f in bag.files],
            size_bytes=sum(f.stat().st_size for f in bag.files),
            start_time=bag.start_time,
            end_time=bag.end_time,
            duration=duration,
            message_count=bag.message_count,
            ros_distro=str((bag.metadata or {}).get("ros_distro", "")),
            topics=topics,
            trials=trials,
            notes=notes,
        )


def _trial(msg) -> TrialSummary:
    return TrialSummary(
        trial=int(msg.trial),
        track=str(msg.track),
        dynamics=str(getattr(msg, "dynamics", "")),
        target_speed=float(msg.target_speed),
        total_reward=float(msg.total_reward),
        duration=float(msg.duration),
        steps=int(msg.steps),
        termination_reason=str(msg.termination_reason),
        rms_lateral_error=float(msg.rms_lateral_error),
        distance=float(getattr(msg, "distance", 0.0)),
    )


def _stamp(ns: int) -> str:
    if ns <= 0:
        return "-"
    if ns < 10**17:  # sim time (seconds since the simulation started), not an epoch time
        return f"{ns / 1e9:.3f} s (sim time)"
    return datetime.fromtimestamp(ns / 1e9, tz=UTC).strftime("%Y-%m-%d %H:%M:%S.%f UTC")


def format_info(info: BagInfo) -> str:
    """Human-readable report, in the spirit of `ros2 bag info`."""
    size = info.size_bytes
    lines = [
        f"Bag:          {info.path}",
        f"Files:        {', '.join(info.files)}",
        f"Size:         {size / 1e6:.3f} MB",
        "Storage:      mcap" + (f" (ros_distro {info.ros_distro})" if info.ros_distro else ""),
        f"Duration:     {info.duration:.3f} s",
        f"Start:        {_stamp(info.start_time)}",
        f"End:          {_stamp(info.end_time)}",
        f"Messages:     {info.message_count}",
        f"Topics:       {len(info.topics)}",
    ]
    if info.topics:
        wt = max(len(t.name) for t in info.topics)
        wy = max(len(t.type) for t in info.topics)
        lines.append(f"  {'topic':<{wt}}  {'type':<{wy}}  {'count':>8}  {'msg/s':>9}  qos")
        for t in info.topics:
            lines.append(
                f"  {t.name:<{wt}}  {t.type:<{wy}}  {t.count:>8}  {t.rate_hz:>9.2f}  {t.qos}"
            )
    if info.trials:
        lines.append(f"Trials:       {len(info.trials)}")
        lines.append(
            f"  {'trial':>5}  {'track':<12} {'speed':>6}  {'reward':>10}  {'duration':>8}  "
            f"{'steps':>6}  {'reason':<10} {'rms_lat':>7}"
        )
        for r in info.trials:
            lines.append(
                f"  {r.trial:>5}  {r.track:<12} {r.target_speed:>6.2f}  {r.total_reward:>10.3f}  "
                f"{r.duration:>8.2f}  {r.steps:>6}  {r.termination_reason:<10} "
                f"{r.rms_lateral_error:>7.3f}"
            )
    for note in info.notes:
        lines.append(f"Note: {note}")
    return "\n".join(lines)
