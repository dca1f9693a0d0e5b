"""A plausible synthetic drive around an oval and a writer of it as a rosbag2 bag.

Test data (kept beside the tests, not in the package) for the viewer's tests, the conversion
benchmark and the documentation picture, where the simulator is not needed:
a stadium-shaped track, a noisy lane-keeping controller in Frenet coordinates (lateral offset
e, heading error psi), trials that end off road or at a time limit, and learner / planner
statistics with believable trends. Written with `rosbags` (MCAP storage, rosbag2 version 9).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ibrl_controller.viz.bagio import DEFAULT_TOPICS


@dataclass
class Road:
    """Centreline and edges sampled every `spacing` metres, as in ibrl_msgs/Road."""

    track: str
    length: float
    spacing: float
    lane_width: float
    road_half_width: float
    arc_length: np.ndarray
    centre: np.ndarray  # (n, 2) [m]
    left: np.ndarray  # (n, 2) [m]
    right: np.ndarray  # (n, 2) [m]
    heading: np.ndarray  # (n,) [rad] tangent heading
    curvature: np.ndarray  # (n,) [1/m]

    def pose_at(self, s: float, e: float) -> tuple[float, float, float]:
        """World (x, y, tangent heading) of arc length s at lateral offset e (left positive)."""
        s = float(np.mod(s, self.length))
        ref = np.r_[self.arc_length, self.length]
        cx = np.interp(s, ref, np.r_[self.centre[:, 0], self.centre[0, 0]])
        cy = np.interp(s, ref, np.r_[self.centre[:, 1], self.centre[0, 1]])
        h = np.interp(s, ref, np.unwrap(np.r_[self.heading, self.heading[0]]))
        return cx - e * np.sin(h), cy + e * np.cos(h), float(h)


@dataclass
class Drive:
    """Columns of a synthetic run: per-step arrays (n_steps,) and per-trial arrays."""

    road: Road
    step: dict[str, np.ndarray] = field(default_factory=dict)
    trial: dict[str, np.ndarray] = field(default_factory=dict)
    learner: dict[str, np.ndarray] = field(default_factory=dict)
    planner: dict[str, np.ndarray] = field(default_factory=dict)


def oval_road(
    straight: float = 120.0,
    radius: float = 40.0,
    spacing: float = 1.0,
    lane_width: float = 3.5,
    road_half_width: float = 2.5,
) -> Road:
    """A stadium: two straights joined by half circles, driven counter-clockwise."""
    length = 2 * straight + 2 * np.pi * radius
    s = np.arange(0.0, length, spacing)
    xy, heading, kappa = _oval_pose(s, straight, radius)
    normal = np.c_[-np.sin(heading), np.cos(heading)]
    return Road(
        track="oval",
        length=float(length),
        spacing=spacing,
        lane_width=lane_width,
        road_half_width=road_half_width,
        arc_length=s,
        centre=xy,
        left=xy + road_half_width * normal,
        right=xy - road_half_width * normal,
        heading=heading,
        curvature=kappa,
    )


def _oval_pose(s: np.ndarray, straight: float, radius: float):
    """Centreline point, tangent heading and curvature at arc lengths s (vectorised)."""
    length = 2 * straight + 2 * np.pi * radius
    s = np.mod(s, length)
    arc = np.pi * radius
    x, y, h, k = (np.zeros_like(s) for _ in range(4))
    seg0 = s < straight  # bottom straight, heading east
    seg1 = (s >= straight) & (s < straight + arc)  # right half circle
    seg2 = (s >= straight + arc) & (s < 2 * straight + arc)  # top straight, heading west
    seg3 = s >= 2 * straight + arc  # left half circle
    x[seg0], y[seg0], h[seg0] = s[seg0] - straight / 2, -radius, 0.0
    a = (s[seg1] - straight) / radius
    x[seg1], y[seg1] = straight / 2 + radius * np.sin(a), -radius * np.cos(a)
    h[seg1], k[seg1] = a, 1 / radius
    d = s[seg2] - straight - arc
    x[seg2], y[seg2], h[seg2] = straight / 2 - d, radius, np.pi
    a = (s[seg3] - 2 * straight - arc) / radius
    x[seg3], y[seg3] = -straight / 2 - radius * np.sin(a), radius * np.cos(a)
    h[seg3], k[seg3] = np.pi + a, 1 / radius
    return np.c_[x, y], np.angle(np.exp(1j * h)), k


def synthesize_drive(
    n_trials: int = 6,
    steps_per_trial: int = 300,
    dt: float = 0.05,
    seed: int = 0,
    road: Road | None = None,
) -> Drive:
    """Run a noisy lane keeper for `n_trials` trials of at most `steps_per_trial` steps; the
    noise shrinks over trials (as a learner improves), so early trials tend to leave the road."""
    if n_trials < 1 or steps_per_trial < 2:
        raise ValueError("n_trials must be >= 1 and steps_per_trial >= 2")
    rng = np.random.default_rng(seed)
    road = oval_road() if road is None else road
    wheelbase, max_steer = 2.7, 0.5
    cols: dict[str, list] = {k: [] for k in _STEP_KEYS}
    trials: dict[str, list] = {k: [] for k in _TRIAL_KEYS}
    t = 0.0
    for k in range(n_trials):
        noise = 0.8 * 0.6**k  # [rad/sqrt(s)] strength of a slowly wandering steering bias
        e, psi, delta, bias = rng.normal(0, 0.5), rng.normal(0, 0.05), 0.0, 0.0
        s, v, v_set = rng.uniform(0, road.length), 15.0, 15.0
        total, reason, n = 0.0, "timeout", 0
        for i in range(steps_per_trial):
            kappa = float(np.interp(np.mod(s, road.length), road.arc_length, road.curvature))
            bias += -bias * dt / 1.0 + noise * np.sqrt(dt) * rng.normal()  # Ornstein-Uhlenbeck
            command = np.clip(
                np.arctan(wheelbase * kappa) - 0.25 * e - 0.9 * psi + bias,
                -max_steer,
                max_steer,
            )
            reward = -(e**2) - 0.1 * psi**2 if i > 0 else np.nan
            off_road = abs(e) > road.road_half_width
            timeout = i == steps_per_trial - 1
            _append_step(cols, t, k, i, s, e, psi, v, delta, command, reward, kappa, v_set, road)
            total += 0.0 if i == 0 else reward
            n = i + 1
            if off_road or timeout:
                reason = "off_road" if off_road else "timeout"
                break
            # Frenet kinematics with a first-order steering actuator (tau 0.1 s).
            delta += (command - delta) * min(1.0, dt / 0.1)
            yaw_rate = v / wheelbase * np.tan(delta)
            s += v * np.cos(psi) * dt
            e += v * np.sin(psi) * dt
            psi = float(np.angle(np.exp(1j * (psi + (yaw_rate - kappa * v) * dt))))
            t += dt
        lat = np.asarray(cols["lateral_offset"][-n:])
        for key, value in zip(
            _TRIAL_KEYS,
            (t, k, total, n * dt, n, reason, float(np.sqrt(np.mean(lat**2))), n * v * dt, v_set),
        ):
            trials[key].append(value)
        t += dt  # the reset takes one step
    drive = Drive(road=road)
    drive.step = {k: np.asarray(v) for k, v in cols.items()}
    drive.trial = {k: np.asarray(v) for k, v in trials.items()}
    drive.learner, drive.planner = _stats(drive.step, rng)
    return drive


_STEP_KEYS = (
    "sim_time",
    "trial",
    "step",
    "x",
    "y",
    "heading",
    "speed",
    "yaw_rate",
    "steering_angle",
    "steering_command",
    "reward",
    "lateral_offset",
    "heading_error",
    "curvature",
    "target_speed",
    "arc_length",
)
_TRIAL_KEYS = (
    "sim_time",
    "trial",
    "total_reward",
    "duration",
    "steps",
    "termination_reason",
    "rms_lateral_error",
    "distance",
    "target_speed",
)


def _append_step(cols, t, k, i, s, e, psi, v, delta, command, reward, kappa, v_set, road):
    s_wrapped = float(np.mod(s, road.length))
    x, y, tangent = road.pose_at(s_wrapped, e)
    values = (
        t,
        k,
        i,
        x,
        y,
        float(np.angle(np.exp(1j * (tangent + psi)))),
        v,
        v / 2.7 * np.tan(delta),
        delta,
        command,
        reward,
        e,
        psi,
        kappa,
        v_set,
        s_wrapped,
    )
    for key, value in zip(_STEP_KEYS, values):
        cols[key].append(value)


def _stats(step: dict[str, np.ndarray], rng: np.random.Generator, period: int = 10):
    """Learner and planner statistics every `period` steps, with plausible trends."""
    idx = np.arange(0, len(step["sim_time"]), period)
    m = len(idx)
    count = np.minimum(50 + 3 * np.arange(m), 4000)
    learner = {
        "sim_time": step["sim_time"][idx],
        "trial": step["trial"][idx],
        "step": idx,
        "instance_count": count,
        "instance_capacity": np.full(m, 4000),
        "epsilon": 0.2 * 0.995 ** np.arange(m),
        "alpha": np.full(m, 0.3),
        "td_error": rng.normal(0, 1, m) * np.exp(-np.arange(m) / max(m, 1)),
        "q_estimate": -2.0 + 0.3 * rng.normal(0, 1, m),
        "step_time": 1e-4 + 2e-8 * count + 1e-5 * rng.random(m),
    }
    planner = {
        "sim_time": step["sim_time"][idx],
        "transitions": idx + 1,
        "rejected": np.zeros(m, dtype=np.int64),
        "updates": 20 * (idx + 1),
        "updates_last_step": rng.integers(10, 30, m),
        "queue_length": rng.integers(0, 200, m),
        "model_error": 0.5 * np.exp(-np.arange(m) / max(m / 3, 1)) + 0.02 * rng.random(m),
        "budget_used": rng.uniform(0.3, 1.0, m),
    }
    return learner, planner


def ibrl_msg_dirs() -> list[Path]:
    """Directories that may hold ibrl_msgs' .msg files: AMENT_PREFIX_PATH, then sys.prefix."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    dirs = [Path(p) / "share" / "ibrl_msgs" / "msg" for p in prefixes]
    return [d for d in dirs if d.is_dir()]


def make_typestore():
    """rosbags' Kilted type store plus the installed ibrl_msgs definitions: the tests write
    bags and cross-check the project's reader with rosbags, an independent implementation."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_KILTED)
    types: dict = {}
    for directory in reversed(ibrl_msg_dirs()):
        for path in sorted(Path(directory).glob("*.msg")):
            types.update(get_types_from_msg(path.read_text(), f"ibrl_msgs/msg/{path.stem}"))
    store.register(types)
    return store


def write_bag(
    path: str | os.PathLike,
    drive: Drive,
    topics: Iterable[str] | None = None,
) -> dict[str, int]:
    """Write `drive` as a rosbag2 (MCAP) bag folder at `path` with the stack's topics (all of
    DEFAULT_TOPICS unless `topics` names a subset). Returns messages written per topic."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    chosen = list(DEFAULT_TOPICS if topics is None else topics)
    for topic in chosen:
        if topic not in DEFAULT_TOPICS:
            raise ValueError(f"topics: {topic!r} is not one of the stack's topics")
    store = make_typestore()
    messages = _messages(drive, store)
    counts: dict[str, int] = {}
    with Writer(Path(path), version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {t: writer.add_connection(t, DEFAULT_TOPICS[t], typestore=store) for t in chosen}
        stream = sorted(
            (stamp, order, topic, msg)
            for order, (topic, stamp, msg) in enumerate(messages)
            if topic in conns
        )
        for stamp, _, topic, msg in stream:
            data = store.serialize_cdr(msg, DEFAULT_TOPICS[topic])
            writer.write(conns[topic], round(stamp * 1e9), data)
            counts[topic] = counts.get(topic, 0) + 1
    return counts


_BASE_DEFAULTS = {"string": "", "bool": False, "float32": 0.0, "float64": 0.0}
_DTYPES = {
    "float32": np.float32,
    "float64": np.float64,
    "bool": np.bool_,
    "byte": np.uint8,
    "char": np.uint8,
}


def _default(store, node):
    """Zero value of one field type of the type store (base, nested, array or sequence)."""
    from rosbags.interfaces import Nodetype

    kind, spec = node
    if kind == Nodetype.BASE:
        return _BASE_DEFAULTS.get(spec[0], 0)
    if kind == Nodetype.NAME:
        return _build(store, spec, {})
    inner, length = spec
    if inner[0] == Nodetype.BASE and inner[1][0] != "string":
        n = length if kind == Nodetype.ARRAY else 0
        return np.zeros(n, dtype=_DTYPES.get(inner[1][0], np.dtype(inner[1][0])))
    return [_default(store, inner) for _ in range(length if kind == Nodetype.ARRAY else 0)]


def _build(store, typename: str, values: dict):
    """A message of `typename` with `values` set and every other field zero, so fixtures keep
    working when the message contract gains fields."""
    _, fields = store.fielddefs[typename]
    names = {name for name, _ in fields}
    unknown = set(values) - names
    if unknown:
        raise ValueError(f"{typename} has no field(s) {sorted(unknown)}")
    kwargs = {
        name: values[name] if name in values else _default(store, node) for name, node in fields
    }
    return store.types[typename](**kwargs)


def _messages(drive: Drive, store) -> list[tuple[str, float, object]]:
    """(topic, stamp [s], message) for every message of the drive, in generation order."""

    def make(typename):
        return lambda **values: _build(store, f"{typename}", values)

    T = {name: make(name) for name in store.fielddefs}
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]

    def header(t: float):
        ns = round(t * 1e9)
        return Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="map")

    r = drive.road
    out: list[tuple[str, float, object]] = [
        (
            "/sim/road",
            0.0,
            T["ibrl_msgs/msg/Road"](
                header=header(0.0),
                track=r.track,
                closed=True,
                length=r.length,
                spacing=r.spacing,
                lane_width=r.lane_width,
                road_half_width=r.road_half_width,
                arc_length=r.arc_length,
                centre_x=r.centre[:, 0].copy(),
                centre_y=r.centre[:, 1].copy(),
                left_x=r.left[:, 0].copy(),
                left_y=r.left[:, 1].copy(),
                right_x=r.right[:, 0].copy(),
                right_y=r.right[:, 1].copy(),
                curvature=r.curvature,
            ),
        )
    ]
    s = drive.step
    VS, LG = T["ibrl_msgs/msg/VehicleState"], T["ibrl_msgs/msg/LaneGeometry"]
    VC, RW = T["ibrl_msgs/msg/VehicleCommand"], T["ibrl_msgs/msg/Reward"]
    Clock = T["rosgraph_msgs/msg/Clock"]
    terminal = np.r_[np.diff(s["trial"]) != 0, True]
    empty = np.zeros(0)
    for i in range(len(s["sim_time"])):
        t, k, n = float(s["sim_time"][i]), int(s["trial"][i]), int(s["step"][i])
        out.append(("/clock", t, Clock(clock=header(t).stamp)))
        out.append(
            (
                "/vehicle/state",
                t,
                VS(
                    header=header(t),
                    trial=k,
                    step=n,
                    x=float(s["x"][i]),
                    y=float(s["y"][i]),
                    heading=float(s["heading"][i]),
                    speed=float(s["speed"][i]),
                    yaw_rate=float(s["yaw_rate"][i]),
                    lateral_velocity=0.0,
                    steering_angle=float(s["steering_angle"][i]),
                    acceleration=0.0,
                ),
            )
        )
        out.append(
            (
                "/lane/geometry",
                t,
                LG(
                    header=header(t),
                    trial=k,
                    step=n,
                    track=drive.road.track,
                    arc_length=float(s["arc_length"][i]),
                    track_length=drive.road.length,
                    lateral_offset=float(s["lateral_offset"][i]),
                    heading_error=float(s["heading_error"][i]),
                    lane_width=drive.road.lane_width,
                    road_half_width=drive.road.road_half_width,
                    target_speed=float(s["target_speed"][i]),
                    curvature=float(s["curvature"][i]),
                    preview_distance=empty,
                    preview_curvature=empty,
                ),
            )
        )
        out.append(
            (
                "/vehicle/command",
                t,
                VC(
                    header=header(t),
                    trial=k,
                    step=n,
                    steering_angle=float(s["steering_command"][i]),
                    acceleration=0.0,
                ),
            )
        )
        if n > 0:
            out.append(
                (
                    "/sim/reward",
                    t,
                    RW(
                        header=header(t),
                        trial=k,
                        step=n,
                        reward=float(s["reward"][i]),
                        terminal=bool(terminal[i]),
                    ),
                )
            )
    tr = drive.trial
    TR = T["ibrl_msgs/msg/TrialResult"]
    for i in range(len(tr["trial"])):
        t = float(tr["sim_time"][i])
        out.append(
            (
                "/sim/trial_result",
                t,
                TR(
                    header=header(t),
                    trial=int(tr["trial"][i]),
                    track=drive.road.track,
                    dynamics="simple",
                    target_speed=float(tr["target_speed"][i]),
                    total_reward=float(tr["total_reward"][i]),
                    duration=float(tr["duration"][i]),
                    steps=int(tr["steps"][i]),
                    termination_reason=str(tr["termination_reason"][i]),
                    rms_lateral_error=float(tr["rms_lateral_error"][i]),
                    distance=float(tr["distance"][i]),
                ),
            )
        )
    ls, ps = drive.learner, drive.planner
    LS, PS = T["ibrl_msgs/msg/LearnerStats"], T["ibrl_msgs/msg/PlannerStats"]
    for i in range(len(ls["sim_time"])):
        t = float(ls["sim_time"][i])
        out.append(
            (
                "/ibrl/stats",
                t,
                LS(
                    header=header(t),
                    trial=int(ls["trial"][i]),
                    step=int(ls["step"][i]),
                    instance_count=int(ls["instance_count"][i]),
                    instance_capacity=int(ls["instance_capacity"][i]),
                    epsilon=float(ls["epsilon"][i]),
                    alpha=float(ls["alpha"][i]),
                    td_error=float(ls["td_error"][i]),
                    q_estimate=float(ls["q_estimate"][i]),
                    step_time=float(ls["step_time"][i]),
                    mode="learn",
                ),
            )
        )
        out.append(
            (
                "/ibrl/planner/stats",
                t,
                PS(
                    header=header(t),
                    strategy="prioritized_sweeping",
                    transitions=int(ps["transitions"][i]),
                    rejected=int(ps["rejected"][i]),
                    updates=int(ps["updates"][i]),
                    updates_last_step=int(ps["updates_last_step"][i]),
                    queue_length=int(ps["queue_length"][i]),
                    model_error=float(ps["model_error"][i]),
                    budget_used=float(ps["budget_used"][i]),
                ),
            )
        )
    return out


# -- a synthetic Q function (for the Q views' tests and the demo) ---------------------------

Q_FEATURES = ("lateral_offset", "heading_error", "curvature", "steering")


def synthetic_greedy(states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A lane keeper's greedy policy and value on states (m, 3) = (e, psi, kappa):
    a* = atan(L kappa) - 0.25 e - 0.9 psi (clipped), max_a Q = -(e^2 + 0.1 psi^2) / (1 - gamma)."""
    s = np.asarray(states, dtype=np.float64)
    action = np.clip(np.arctan(2.7 * s[:, 2]) - 0.25 * s[:, 0] - 0.9 * s[:, 1], -0.5, 0.5)
    return action[:, None], -(s[:, 0] ** 2 + 0.1 * s[:, 1] ** 2) / (1 - 0.9)


def synthetic_memory(n: int = 2000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Instances X (n, 4) = (e, psi, kappa, steering) and values Q (n,) of synthetic_greedy's
    Q(s, a) = max_a Q(s, a) - 20 (a - a*(s))^2, states drawn around the lane centre."""
    rng = np.random.default_rng(seed)
    s = np.c_[rng.normal(0, 0.7, n), rng.normal(0, 0.15, n), rng.choice([0.0, 1 / 40], n)]
    greedy, value = synthetic_greedy(s)
    a = np.clip(greedy[:, 0] + rng.normal(0, 0.15, n), -0.5, 0.5)
    return np.c_[s, a], value - 20 * (a - greedy[:, 0]) ** 2


def write_demo_recording(
    rrd: str | os.PathLike,
    n_trials: int = 8,
    steps_per_trial: int = 400,
    seed: int = 0,
    active_tab: str = "Per step",
    bag: str | os.PathLike | None = None,
) -> Path:
    """A synthetic drive written as a bag, converted like `ibrl rerun`, plus the Q views
    (instance memory and policy slice) at the end of every second trial, in one recording."""
    import tempfile

    from ibrl_controller.viz import drive as drive_mod
    from ibrl_controller.viz import qviz
    from ibrl_controller.viz.bagio import read_bag
    from ibrl_controller.viz.blueprint import default_blueprint
    from ibrl_controller.viz.convert import log_columns

    data = synthesize_drive(n_trials, steps_per_trial, seed=seed)
    with tempfile.TemporaryDirectory() as tmp:
        bag_path = Path(bag) if bag is not None else Path(tmp) / "demo_bag"
        write_bag(bag_path, data)
        cols = read_bag(bag_path)
    rec = drive_mod.new_recording("ibrl", "synthetic demo")
    rec.save(str(rrd), default_blueprint=default_blueprint(active_tab=active_tab))
    log_columns(rec, cols.topics)
    X, Q = synthetic_memory(4000, seed)
    for k in range(1, n_trials, 2):
        t, n = float(data.trial["sim_time"][k]), int(len(X) * (k + 1) / n_trials)
        qviz.log_q_memory(rec, X[:n], Q[:n], Q_FEATURES, (0, 1, 3), t, trial=k)
        qviz.log_policy_slice(
            rec,
            synthetic_greedy,
            (0, 1),
            ((-2.5, 2.5), (-0.5, 0.5)),
            np.array([0.0, 0.0, 0.0]),
            t,
            trial=k,
            resolution=(96, 64),
            axis_names=Q_FEATURES[:3],
            action_names=["steering"],
            action_limits=[0.5],
        )
    rec.flush()
    rec.disconnect()
    return Path(rrd)


def main(argv: list[str] | None = None) -> int:
    """python test/synthetic_drive.py OUT.rrd [--bag DIR] [--trials N] [--steps N]"""
    import argparse

    p = argparse.ArgumentParser(description="Write a synthetic drive as a bag and a recording.")
    p.add_argument("rrd", type=Path)
    p.add_argument("--bag", type=Path, help="also keep the bag here")
    p.add_argument("--trials", type=int, default=8)
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tab", default="Per step", help="right-hand tab shown first")
    args = p.parse_args(argv)
    out = write_demo_recording(args.rrd, args.trials, args.steps, args.seed, args.tab, args.bag)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
