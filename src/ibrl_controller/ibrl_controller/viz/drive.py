"""Columnar logging of a drive: road, vehicle pose and trail, per-step plots, trial results,
learner and planner statistics.

Every function takes a `rr.RecordingStream` and a dict of equal-length numpy columns (as
`bagio.read_bag` returns per topic, or as `live.LiveViz` buffers them) and sends each entity
with one `send_columns` call, never one `log` per value. Timelines:

- "sim_time": a duration timeline, the simulation clock from the header stamps [s];
- "trial":    a sequence timeline, the trial number (per-step data is on it too, so scrubbing
              it shows each trial's final pose and trail).

Fields a dict lacks are skipped, so a partial source still logs what it has.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np
import rerun as rr

SIM_TIME = "sim_time"
TRIAL = "trial"

# Entity paths (the blueprint and docs/visualisation.md refer to these).
ROAD_CENTRE = "world/road/centre"
ROAD_EDGES = "world/road/edges"
VEHICLE = "world/vehicle"
TRAIL = "world/trail"
TRIAL_PATH = "world/trial_path"
PLOTS = "plots"
TRIALS = "trials"
TRIAL_LOG = "trials/log"
LEARNER = "learner"
PLANNER = "planner"
TRAFFIC = "world/traffic"  # every vehicle of a traffic scenario (docs/traffic.md)
SUPERVISOR = "supervisor"  # the safety supervisor's decisions (ibrl_controller/supervisor.py)
SUPERVISOR_LOG = "supervisor/log"

# source field -> (entity, series name, colour) per topic kind.
STATE_PLOTS = {
    "speed": (f"{PLOTS}/speed/actual", "speed [m/s]", (31, 119, 180)),
    "steering_angle": (f"{PLOTS}/steering/actual", "steering actual [rad]", (31, 119, 180)),
}
LANE_PLOTS = {
    "lateral_offset": (f"{PLOTS}/lateral_offset", "lateral offset [m]", (214, 39, 40)),
    "heading_error": (f"{PLOTS}/heading_error", "heading error [rad]", (148, 103, 189)),
    "target_speed": (f"{PLOTS}/speed/target", "target speed [m/s]", (127, 127, 127)),
}
COMMAND_PLOTS = {
    "steering_angle": (f"{PLOTS}/steering/command", "steering command [rad]", (255, 127, 14)),
    "acceleration": (
        f"{PLOTS}/acceleration/command",
        "acceleration command [m/s²]",
        (255, 127, 14),
    ),
}
REWARD_PLOTS = {"reward": (f"{PLOTS}/reward", "reward", (44, 160, 44))}
TRIAL_PLOTS = {
    "total_reward": (f"{TRIALS}/total_reward", "total reward", (44, 160, 44)),
    "duration": (f"{TRIALS}/duration", "duration [s]", (31, 119, 180)),
    "rms_lateral_error": (f"{TRIALS}/rms_lateral_error", "RMS lateral error [m]", (214, 39, 40)),
    "success": (f"{TRIALS}/success", "success (timeout = 1)", (23, 190, 207)),
}
LEARNER_PLOTS = {
    "instance_count": (f"{LEARNER}/instances", "instances", (31, 119, 180)),
    "td_error": (f"{LEARNER}/td_error", "TD error E", (214, 39, 40)),
    "epsilon": (f"{LEARNER}/epsilon", "ε", (148, 103, 189)),
    "alpha": (f"{LEARNER}/alpha", "α", (140, 86, 75)),
    "q_estimate": (f"{LEARNER}/q_estimate", "Q(s,a)", (44, 160, 44)),
    "step_time_ms": (f"{LEARNER}/step_time_ms", "step time [ms]", (255, 127, 14)),
}
PLANNER_PLOTS = {
    "updates": (f"{PLANNER}/updates", "updates (total)", (31, 119, 180)),
    "updates_last_step": (f"{PLANNER}/updates_last_step", "updates last slice", (23, 190, 207)),
    "queue_length": (f"{PLANNER}/queue_length", "queue length", (255, 127, 14)),
    "model_error": (f"{PLANNER}/model_error", "model error (RMS)", (214, 39, 40)),
    "budget_used": (f"{PLANNER}/budget_used", "budget used", (44, 160, 44)),
}
SUPERVISOR_PLOTS = {
    "intervene": (f"{SUPERVISOR}/intervene", "fallback drives (1)", (214, 39, 40)),
    "time_to_edge": (f"{SUPERVISOR}/time_to_edge", "time to edge [s]", (31, 119, 180)),
    "trial_interventions": (f"{SUPERVISOR}/trial_interventions", "interventions this trial",
                            (255, 127, 14)),
}  # fmt: skip

TRACKING_PLOTS = {
    "gap": (f"{PLOTS}/tracking/gap", "gap to lead [m]", (31, 119, 180)),
    "desired_gap": (f"{PLOTS}/tracking/desired_gap", "desired gap [m]", (127, 127, 127)),
    "relative_speed": (f"{PLOTS}/tracking/relative_speed", "relative speed [m/s]",
                       (214, 39, 40)),
}  # fmt: skip
# body outline colour per /sim/traffic role
ROLE_COLOURS = {"ego": (230, 60, 60), "lead": (255, 165, 0), "idm": (90, 160, 230)}

FAILURE_REASONS = ("off_road", "collision", "lost_lead")


@dataclass
class DriveStyle:
    """Sizes and colours of the 2-D road view (world units are metres)."""

    arrow_length: float = 6.0  # [m] drawn length of the vehicle's heading arrow
    arrow_radius: float = 0.8  # [m]
    trail_every: int = 10  # a trail row every this many steps (each row is the path so far)
    trail_max_points: int = 300  # points per trail row at most (longer paths are thinned)
    road_colour: tuple[int, int, int] = (120, 120, 120)
    centre_colour: tuple[int, int, int] = (200, 200, 90)
    vehicle_colour: tuple[int, int, int] = (230, 60, 60)
    trail_colour: tuple[int, int, int] = (60, 140, 230)
    trial_path_colour: tuple[int, int, int] = (150, 150, 220)

    def __post_init__(self):
        if self.trail_every < 1:
            raise ValueError(f"trail_every must be >= 1, got {self.trail_every}")
        if self.trail_max_points < 2:
            raise ValueError(f"trail_max_points must be >= 2, got {self.trail_max_points}")


def indexes(cols: Mapping[str, np.ndarray], trial: bool = True) -> list[rr.TimeColumn]:
    """The time columns of a batch: sim_time [s] always, trial when the batch has it."""
    out = [rr.TimeColumn(SIM_TIME, duration=np.asarray(cols["sim_time"], dtype=np.float64))]
    if trial and "trial" in cols:
        out.append(rr.TimeColumn(TRIAL, sequence=np.asarray(cols["trial"], dtype=np.int64)))
    return out


def log_series_styles(
    rec: rr.RecordingStream, *tables: Mapping, only: Iterable[str] | None = None
) -> None:
    """Static names and colours of the plotted series: lines for per-step series, points for
    per-trial ones. `only` restricts them to the entities actually sent."""
    wanted = None if only is None else set(only)
    for table in tables:
        for entity, name, colour in table.values():
            if wanted is not None and entity not in wanted:
                continue
            if entity.startswith(f"{TRIALS}/"):
                style = rr.SeriesPoints(names=name, colors=[colour], marker_sizes=3.0)
            else:
                style = rr.SeriesLines(names=name, colors=[colour], widths=1.5)
            rec.log(entity, style, static=True)


def send_scalars(rec: rr.RecordingStream, cols: Mapping, table: Mapping) -> list[str]:
    """One Scalars column per field of `table` that `cols` has; returns the entities sent."""
    if len(cols.get("sim_time", ())) == 0:
        return []
    idx = indexes(cols)
    sent = []
    for name, (entity, _, _) in table.items():
        if name not in cols:
            continue
        values = np.asarray(cols[name], dtype=np.float64)
        rec.send_columns(entity, indexes=idx, columns=rr.Scalars.columns(scalars=values))
        sent.append(entity)
    return sent


def send_road(
    rec: rr.RecordingStream,
    centre: np.ndarray,
    left: np.ndarray,
    right: np.ndarray,
    sim_time: float | None = None,
    closed: bool = True,
    style: DriveStyle | None = None,
) -> None:
    """The centreline and the road edges ((n, 2) arrays [m]) as LineStrips2D, at `sim_time`
    (static when None). A closed road's strips are closed by repeating the first point."""
    style = style or DriveStyle()
    strips = [_as_xy(centre, "centre"), _as_xy(left, "left"), _as_xy(right, "right")]
    if closed:
        strips = [np.vstack([s, s[:1]]) for s in strips]
    log_at(
        rec,
        ROAD_CENTRE,
        rr.LineStrips2D([strips[0]], colors=[style.centre_colour], radii=0.15),
        sim_time,
    )
    log_at(
        rec,
        ROAD_EDGES,
        rr.LineStrips2D(strips[1:], colors=[style.road_colour], radii=0.25),
        sim_time,
    )


def new_recording(app_id: str = "ibrl", recording_name: str | None = None) -> rr.RecordingStream:
    """A recording whose only timelines are ours (no automatic log_time / log_tick)."""
    rec = rr.RecordingStream(app_id)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    if recording_name:
        rec.send_recording_name(recording_name)
    return rec


def log_at(
    rec: rr.RecordingStream, entity: str, archetype, sim_time: float | None, trial=None
) -> None:
    """Log one archetype at (sim_time, trial), or static when sim_time is None; the stream's
    time cursor is reset afterwards so nothing else inherits it."""
    if sim_time is None and trial is None:
        rec.log(entity, archetype, static=True)
        return
    if sim_time is not None:
        rec.set_time(SIM_TIME, duration=float(sim_time))
    if trial is not None:
        rec.set_time(TRIAL, sequence=int(trial))
    try:
        rec.log(entity, archetype)
    finally:
        rec.reset_time()


def _as_xy(points, name: str) -> np.ndarray:
    xy = np.asarray(points, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) < 2:
        raise ValueError(f"road {name}: expected an (n >= 2, 2) array, got shape {xy.shape}")
    return xy


def send_vehicle(
    rec: rr.RecordingStream,
    cols: Mapping[str, np.ndarray],
    style: DriveStyle | None = None,
    trail: TrailBuilder | None = None,
) -> None:
    """The vehicle's pose as an Arrows2D per step (origin at (x, y), along the heading), its
    trail, and the plots of the state's own fields (speed, actual steering)."""
    style = style or DriveStyle()
    n = len(cols.get("sim_time", ()))
    if n == 0:
        return
    x, y, heading = (np.asarray(cols[k], dtype=np.float64) for k in ("x", "y", "heading"))
    vectors = style.arrow_length * np.c_[np.cos(heading), np.sin(heading)]
    rec.send_columns(
        VEHICLE,
        indexes=indexes(cols),
        columns=rr.Arrows2D.columns(origins=np.c_[x, y], vectors=vectors),
    )
    send_scalars(rec, cols, STATE_PLOTS)
    trail = trail or TrailBuilder(style)
    trail.send(rec, cols)


def log_vehicle_style(rec: rr.RecordingStream, style: DriveStyle | None = None) -> None:
    """Static colours and radii for the vehicle, trail and trial path entities."""
    style = style or DriveStyle()
    rec.log(
        VEHICLE,
        rr.Arrows2D.from_fields(colors=[style.vehicle_colour], radii=style.arrow_radius),
        static=True,
    )
    rec.log(TRAIL, rr.LineStrips2D.from_fields(colors=[style.trail_colour], radii=0.3), static=True)
    rec.log(
        TRIAL_PATH,
        rr.LineStrips2D.from_fields(colors=[style.trial_path_colour], radii=0.2),
        static=True,
    )


@dataclass
class TrailBuilder:
    """Turns per-step positions into trail rows, batch by batch.

    Every `style.trail_every` steps of a trial a row of TRAIL holds the trial's path so far
    (thinned to at most `trail_max_points`); when a trial ends (the next batch starts another
    trial, or `finish` is called) a row of TRIAL_PATH holds its whole path. The state of the
    current trial carries over between batches, so the live logger can feed it per flush.
    """

    style: DriveStyle = field(default_factory=DriveStyle)
    _trial: int | None = None
    _path: list[np.ndarray] = field(default_factory=list)  # (k, 2) pieces of the current trial
    _count: int = 0  # steps seen in the current trial
    _last_time: float = 0.0

    def send(self, rec: rr.RecordingStream, cols: Mapping[str, np.ndarray]) -> None:
        t = np.asarray(cols["sim_time"], dtype=np.float64)
        if len(t) == 0:
            return
        trial = np.asarray(cols.get("trial", np.zeros(len(t))), dtype=np.int64)
        xy = np.c_[np.asarray(cols["x"], dtype=np.float64), np.asarray(cols["y"], np.float64)]
        rows_t, rows_k, rows_strip = [], [], []
        done_t, done_k, done_strip = [], [], []
        starts = np.r_[0, np.flatnonzero(np.diff(trial)) + 1]
        ends = np.r_[starts[1:], len(t)]
        for a, b in zip(starts, ends):  # one pass per trial segment of the batch
            if self._trial is not None and trial[a] != self._trial:
                done_t.append(self._last_time)
                done_k.append(self._trial)
                done_strip.append(
                    self._thin(np.vstack(self._path), 4 * self.style.trail_max_points)
                )
                self._path, self._count = [], 0
            self._trial = int(trial[a])
            base = np.vstack(self._path) if self._path else np.zeros((0, 2))
            self._path.append(xy[a:b])
            # steps (within the trial) that get a trail row: every trail_every-th
            local = np.arange(self._count, self._count + b - a)
            for j in np.flatnonzero(local % self.style.trail_every == self.style.trail_every - 1):
                path = np.vstack([base, xy[a : a + j + 1]])
                rows_t.append(t[a + j])
                rows_k.append(self._trial)
                rows_strip.append(self._thin(path, self.style.trail_max_points))
            self._count += b - a
            self._last_time = float(t[b - 1])
        _send_strips(rec, TRAIL, rows_t, rows_k, rows_strip)
        _send_strips(rec, TRIAL_PATH, done_t, done_k, done_strip)

    def finish(self, rec: rr.RecordingStream) -> None:
        """Send the path of the trial in progress as its TRIAL_PATH row."""
        if self._trial is None or not self._path:
            return
        path = self._thin(np.vstack(self._path), 4 * self.style.trail_max_points)
        _send_strips(rec, TRIAL_PATH, [self._last_time], [self._trial], [path])
        self._trial, self._path, self._count = None, [], 0

    @staticmethod
    def _thin(path: np.ndarray, limit: int) -> np.ndarray:
        if len(path) <= limit:
            return path
        return path[np.linspace(0, len(path) - 1, limit).round().astype(np.int64)]


def _send_strips(rec, entity: str, times, trials, strips) -> None:
    if not times:
        return
    single = [s if len(s) >= 2 else np.vstack([s, s]) for s in strips]
    rec.send_columns(
        entity,
        indexes=[
            rr.TimeColumn(SIM_TIME, duration=np.asarray(times, dtype=np.float64)),
            rr.TimeColumn(TRIAL, sequence=np.asarray(trials, dtype=np.int64)),
        ],
        columns=rr.LineStrips2D.columns(strips=single),
    )


def send_lane(rec: rr.RecordingStream, cols: Mapping[str, np.ndarray]) -> list[str]:
    """Lateral offset, heading error (and target speed) per /lane/geometry message."""
    return send_scalars(rec, cols, LANE_PLOTS)


def send_command(rec: rr.RecordingStream, cols: Mapping[str, np.ndarray]) -> list[str]:
    """Commanded steering (and acceleration) per /vehicle/command message."""
    return send_scalars(rec, cols, COMMAND_PLOTS)


def send_reward(rec: rr.RecordingStream, cols: Mapping[str, np.ndarray]) -> list[str]:
    """Per-step reward r per /sim/reward message."""
    return send_scalars(rec, cols, REWARD_PLOTS)


def send_trials(rec: rr.RecordingStream, cols: Mapping[str, np.ndarray]) -> list[str]:
    """Trial results: scalars (total reward, duration, RMS lateral error, success) and the
    termination as a TextLog line (WARN for failures), on the trial and sim_time timelines."""
    n = len(cols.get("sim_time", ()))
    if n == 0:
        return []
    reasons = [str(r) for r in cols.get("termination_reason", [""] * n)]
    derived = dict(cols)
    if "termination_reason" in cols:
        derived["success"] = np.array([r == "timeout" for r in reasons], dtype=np.float64)
    sent = send_scalars(rec, derived, TRIAL_PLOTS)
    rec.send_columns(
        TRIAL_LOG,
        indexes=indexes(cols),
        columns=rr.TextLog.columns(
            text=[_trial_line(cols, i, reasons[i]) for i in range(n)],
            level=["WARN" if r in FAILURE_REASONS else "INFO" for r in reasons],
        ),
    )
    return [*sent, TRIAL_LOG]


def _trial_line(cols: Mapping, i: int, reason: str) -> str:
    k = f" {int(cols['trial'][i])}" if "trial" in cols else ""
    details = []
    if "steps" in cols:
        details.append(f"after {int(cols['steps'][i])} steps")
    if "duration" in cols:
        details.append(f"({float(cols['duration'][i]):.1f} s)")
    if "total_reward" in cols:
        details.append(f"total reward {float(cols['total_reward'][i]):.2f}")
    if "rms_lateral_error" in cols:
        details.append(f"RMS lateral {float(cols['rms_lateral_error'][i]):.3f} m")
    return f"trial{k} ended: {reason or 'unknown'}" + (" " + ", ".join(details) if details else "")


def send_learner(rec: rr.RecordingStream, cols: Mapping[str, np.ndarray]) -> list[str]:
    """Learner statistics: instances, TD error, ε, α, Q estimate, step time [ms]."""
    derived = dict(cols)
    if "step_time" in cols:
        derived["step_time_ms"] = np.asarray(cols["step_time"], dtype=np.float64) * 1e3
    return send_scalars(rec, derived, LEARNER_PLOTS)


def send_supervisor(rec: rr.RecordingStream, cols: Mapping) -> list[str]:
    """Supervisor decisions: whether the fallback drove, the predicted time to the road edge
    (capped for the plot's scale) and the take-overs so far, plus a WARN line per take-over
    saying why."""
    n = len(cols.get("sim_time", ()))
    if n == 0:
        return []
    derived = dict(cols)
    if "time_to_edge" in cols:
        derived["time_to_edge"] = np.minimum(np.asarray(cols["time_to_edge"], float), 10.0)
    sent = send_scalars(rec, derived, SUPERVISOR_PLOTS)
    take = np.flatnonzero(np.asarray(cols.get("takeover", np.zeros(n)), dtype=bool))
    if len(take):
        times = {k: np.asarray(cols[k])[take] for k in ("sim_time", "trial") if k in cols}
        trial = times.get("trial", np.full(len(take), -1))
        lines = [f"trial {int(k)}: fallback takes over, {cols['reason'][i]}"
                 for k, i in zip(trial, take, strict=True)]  # fmt: skip
        rec.send_columns(
            SUPERVISOR_LOG,
            indexes=indexes(times),
            columns=rr.TextLog.columns(text=lines, level=["WARN"] * len(take)),
        )
        sent.append(SUPERVISOR_LOG)
    return sent


def send_planner(rec: rr.RecordingStream, cols: Mapping[str, np.ndarray]) -> list[str]:
    """Planner statistics: updates, queue length, model error, budget used."""
    return send_scalars(rec, cols, PLANNER_PLOTS)


def _outline(x, y, heading, length, width) -> np.ndarray:
    """(n, 5, 2) closed rectangles: bodies centred at (x, y), rotated by heading."""
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    u = np.array([0.5, 0.5, -0.5, -0.5, 0.5])[None, :] * np.asarray(length)[:, None]
    v = np.array([0.5, -0.5, -0.5, 0.5, 0.5])[None, :] * np.asarray(width)[:, None]
    return np.stack([x[:, None] + c * u - s * v, y[:, None] + s * u + c * v], axis=-1)


def send_traffic(rec: rr.RecordingStream, cols: Mapping) -> list[str]:
    """Every vehicle's body outline per /sim/traffic message (a variable number per step),
    coloured by role (controlled vehicle red, lead orange, IDM traffic blue)."""
    n = len(cols.get("sim_time", ()))
    if n == 0:
        return []
    strips, colours, lengths = [], [], []
    for i in range(n):
        arr = {k: np.asarray(cols[k][i], dtype=np.float64)
               for k in ("x", "y", "heading", "length", "width")}  # fmt: skip
        boxes = _outline(arr["x"], arr["y"], arr["heading"], arr["length"], arr["width"])
        strips.extend(boxes)
        colours.extend(ROLE_COLOURS.get(str(r), (200, 200, 200)) for r in cols["role"][i])
        lengths.append(len(boxes))
    rec.send_columns(
        TRAFFIC,
        indexes=indexes(cols),
        columns=rr.LineStrips2D.columns(strips=strips, colors=colours).partition(lengths),
    )
    rec.log(TRAFFIC, rr.LineStrips2D.from_fields(radii=0.2), static=True)
    return [TRAFFIC]


def send_tracking(rec: rr.RecordingStream, cols: Mapping[str, np.ndarray]) -> list[str]:
    """Gap, desired gap and relative speed per /sim/tracking message."""
    return send_scalars(rec, cols, TRACKING_PLOTS)


ALL_PLOTS = (
    TRACKING_PLOTS,
    STATE_PLOTS,
    LANE_PLOTS,
    COMMAND_PLOTS,
    REWARD_PLOTS,
    TRIAL_PLOTS,
    LEARNER_PLOTS,
    PLANNER_PLOTS,
    SUPERVISOR_PLOTS,
)
