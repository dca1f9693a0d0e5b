"""Bag -> Rerun recording (`.rrd`), columnar: one `send_columns` per entity and topic.

report = convert_bag("bags/run1", "run1.rrd")
report.missing   # expected topics the bag lacks; what is there is still converted
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rerun as rr

from ibrl_controller.viz import drive
from ibrl_controller.viz.bagio import DEFAULT_TOPICS, OPTIONAL_TOPICS, read_bag
from ibrl_controller.viz.blueprint import default_blueprint, log_world_frame

# What is lost from the recording when a topic is missing (for the note to the user).
SHOWS = {
    "/sim/road": "road centreline and edges",
    "/vehicle/state": "vehicle pose, trail, speed and actual steering",
    "/lane/geometry": "lateral offset, heading error and target speed",
    "/vehicle/command": "commanded steering",
    "/sim/reward": "per-step reward",
    "/sim/trial_result": "trial results",
    "/ibrl/stats": "learner statistics",
    "/ibrl/planner/stats": "planner statistics",
    "/ibrl/supervisor": "safety supervisor decisions",
    "/clock": "nothing (the clock only; header stamps give sim_time)",
    "/sim/traffic": "other vehicles",
    "/sim/tracking": "gap to the lead vehicle",
}


@dataclass
class ConvertReport:
    """What a conversion did: messages read per topic, expected topics missing, topics in the
    bag that were not converted, entities written, and the time taken."""

    output: Path
    counts: dict[str, int] = field(default_factory=dict)
    missing: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    entities: list[str] = field(default_factory=list)
    read_s: float = 0.0
    write_s: float = 0.0

    @property
    def messages(self) -> int:
        return sum(self.counts.values())

    def notes(self) -> list[str]:
        """One line per missing topic, saying what the recording lacks because of it."""
        return [f"bag has no {t}: no {SHOWS.get(t, 'data from it')}" for t in self.missing]


def convert_bag(
    bag: str | os.PathLike,
    output: str | os.PathLike,
    *,
    topics: Mapping[str, str] | None = None,
    style: drive.DriveStyle | None = None,
    app_id: str = "ibrl",
    recording_name: str | None = None,
) -> ConvertReport:
    """Convert the bag folder `bag` to the recording `output` (.rrd), with the default
    blueprint. `topics` maps topic -> type (default: the stack's topics, bagio.DEFAULT_TOPICS)."""
    out = Path(output)
    if out.suffix != ".rrd":
        raise ValueError(f"output: expected a .rrd path, got {str(out)!r}")
    out.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    cols = read_bag(bag, topics)
    t1 = time.perf_counter()
    report = ConvertReport(
        output=out, counts=cols.counts, missing=cols.missing, skipped=cols.skipped
    )
    rec = drive.new_recording(app_id, recording_name or Path(bag).name)
    rec.save(out, default_blueprint=default_blueprint())
    try:
        report.entities = log_columns(rec, cols.topics, style, topics)
    finally:
        rec.flush()
        rec.disconnect()
    report.read_s, report.write_s = t1 - t0, time.perf_counter() - t1
    return report


def log_columns(
    rec: rr.RecordingStream,
    columns: Mapping[str, Mapping],
    style: drive.DriveStyle | None = None,
    topics: Mapping[str, str] | None = None,
) -> list[str]:
    """Send every topic's columns (bagio.read_bag's `topics`) to `rec`; returns the entities.
    Topics are recognised by type, so remapped topic names work through `topics`."""
    style = style or drive.DriveStyle()
    types = dict({**DEFAULT_TOPICS, **OPTIONAL_TOPICS} if topics is None else topics)
    by_type = {types[t]: c for t, c in columns.items() if t in types}
    log_world_frame(rec)
    sent: list[str] = []
    road = by_type.get("ibrl_msgs/msg/Road")
    if road is not None:
        for i, t in enumerate(road["sim_time"]):
            drive.send_road(
                rec,
                np.c_[road["centre_x"][i], road["centre_y"][i]],
                np.c_[road["left_x"][i], road["left_y"][i]],
                np.c_[road["right_x"][i], road["right_y"][i]],
                sim_time=float(t),
                closed=bool(road["closed"][i]),
                style=style,
            )
        sent += [drive.ROAD_CENTRE, drive.ROAD_EDGES]
    state = by_type.get("ibrl_msgs/msg/VehicleState")
    if state is not None:
        trail = drive.TrailBuilder(style)
        drive.send_vehicle(rec, state, style, trail)
        trail.finish(rec)
        drive.log_vehicle_style(rec, style)
        sent += [drive.VEHICLE, drive.TRAIL, drive.TRIAL_PATH]
        sent += [e for f, (e, _, _) in drive.STATE_PLOTS.items() if f in state]
    senders = (
        ("ibrl_msgs/msg/LaneGeometry", drive.send_lane),
        ("ibrl_msgs/msg/VehicleCommand", drive.send_command),
        ("ibrl_msgs/msg/Reward", drive.send_reward),
        ("ibrl_msgs/msg/TrialResult", drive.send_trials),
        ("ibrl_msgs/msg/LearnerStats", drive.send_learner),
        ("ibrl_msgs/msg/PlannerStats", drive.send_planner),
        ("ibrl_msgs/msg/Traffic", drive.send_traffic),
        ("ibrl_msgs/msg/Tracking", drive.send_tracking),
        ("ibrl_msgs/msg/SupervisorEvent", drive.send_supervisor),
    )
    for msgtype, send in senders:
        if msgtype in by_type:
            sent += send(rec, by_type[msgtype])
    drive.log_series_styles(rec, *drive.ALL_PLOTS, only=sent)
    return sent
