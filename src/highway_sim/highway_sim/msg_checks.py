"""What a receiving node accepts from each message: physically meaningful bounds per field and
the step protocol's rules (no reward for a trial's first state).

Every subscriber checks a message with `problem(msg)` before it reaches a core; a message with
a problem is dropped (a throttled one-line warning, a counter in the node's stats). The bounds
are wide (a real car never comes near them) and finite, so nothing downstream can overflow:
the same bounds are written beside each field in the .msg files (a test keeps them equal).
"""

from __future__ import annotations

import math

from highway_sim.dynamics import DYNAMICS_NAMES

PREVIEW_MAX = 64  # most preview samples in a LaneGeometry
VECTOR_MAX = 256  # most entries of a Transition's state / action
STRING_MAX = 256  # longest name (track, dynamics) accepted
HEADING = 7.0  # [rad] a yaw is meaningful mod 2 pi (> 2 pi: not every sender wraps it)
ANGLE_ERROR = 3.2  # [rad] heading errors are wrapped to (-pi, pi]

# message type -> field -> (low, high); arrays: every entry
BOUNDS: dict[str, dict[str, tuple[float, float]]] = {
    "VehicleState": {
        "trial_time": (0.0, 1e6), "x": (-1e6, 1e6), "y": (-1e6, 1e6),
        "heading": (-HEADING, HEADING), "speed": (0.0, 100.0), "yaw_rate": (-10.0, 10.0),
        "lateral_velocity": (-50.0, 50.0), "steering_angle": (-1.0, 1.0),
        "acceleration": (-50.0, 50.0),
    },
    "LaneGeometry": {
        "arc_length": (0.0, 1e7), "track_length": (1e-3, 1e7), "lateral_offset": (-100.0, 100.0),
        "heading_error": (-ANGLE_ERROR, ANGLE_ERROR), "lane_width": (0.5, 50.0),
        "road_half_width": (0.25, 100.0), "target_speed": (0.0, 100.0),
        "curvature": (-1.0, 1.0), "preview_distance": (0.0, 1e4),
        "preview_curvature": (-1.0, 1.0),
    },
    "Reward": {"reward": (-1e6, 1e6)},
    "VehicleCommand": {"steering_angle": (-0.6, 0.6), "acceleration": (-20.0, 20.0)},
    "Tracking": {
        "gap": (-1e4, 1e4), "relative_speed": (-200.0, 200.0), "lead_speed": (0.0, 100.0),
        "lead_acceleration": (-50.0, 50.0), "desired_gap": (0.0, 1e4),
        "gap_error": (-1e4, 1e4), "time_gap": (0.0, 100.0), "standstill_distance": (0.0, 1e3),
    },
    "Transition": {
        "state": (-1e6, 1e6), "action": (-1e6, 1e6), "reward": (-1e6, 1e6),
        "next_state": (-1e6, 1e6),
    },
}  # fmt: skip


def clamp_command(steering: float, acceleration: float) -> tuple[float, float, bool]:
    """(steering, acceleration) within VehicleCommand's bounds; the flag says a value was not
    finite (then the command is (0, 0): no bound makes a NaN safe)."""
    if not (math.isfinite(steering) and math.isfinite(acceleration)):
        return 0.0, 0.0, True
    (s_lo, s_hi), (a_lo, a_hi) = BOUNDS["VehicleCommand"].values()
    return min(max(steering, s_lo), s_hi), min(max(acceleration, a_lo), a_hi), False


def _out_of_bounds(msg, bounds: dict[str, tuple[float, float]]) -> list[str]:
    bad = []
    for name, (lo, hi) in bounds.items():
        value = getattr(msg, name)
        values = value if hasattr(value, "__len__") else (value,)
        if not all(math.isfinite(v) and lo <= v <= hi for v in values):
            bad.append(name)
    return bad


def problem(msg) -> str:
    """'' when every checked field of msg is within its bounds, else what is wrong (one line)."""
    kind = type(msg).__name__
    structure = _structure_problem(kind, msg)  # first: a 10,000-entry array is not scanned
    if structure:
        return structure
    bad = _out_of_bounds(msg, BOUNDS.get(kind, {}))
    if bad:
        text = ", ".join(f"{n}={_short(getattr(msg, n))}" for n in bad)
        return f"non-finite or out of bounds: {text}"
    return _protocol_problem(kind, msg)


def _protocol_problem(kind: str, msg) -> str:
    """What the step protocol rules out (docs/architecture.md, 'The message contract')."""
    if kind == "Reward" and msg.step == 0:
        return "a reward for a trial's first state (it has none)"
    return ""


def _structure_problem(kind: str, msg) -> str:
    if kind == "VehicleState" and msg.dynamics not in DYNAMICS_NAMES:
        return f"unknown dynamics {_short(msg.dynamics)}; valid: {', '.join(DYNAMICS_NAMES)}"
    if kind == "LaneGeometry":
        n = len(msg.preview_curvature)
        if n != len(msg.preview_distance) or n > PREVIEW_MAX:
            return (f"preview arrays of {n} and {len(msg.preview_distance)} entries "
                    f"(equal, at most {PREVIEW_MAX})")  # fmt: skip
        if len(msg.track) > STRING_MAX:
            return f"track name of {len(msg.track)} characters"
    if kind == "Reward" and msg.truncated and not msg.terminal:
        return "truncated without terminal"
    if kind == "Transition":
        if len(msg.state) != len(msg.next_state) or len(msg.state) > VECTOR_MAX:
            return f"state of {len(msg.state)} and next_state of {len(msg.next_state)} entries"
        if len(msg.action) > VECTOR_MAX:
            return f"action of {len(msg.action)} entries"
    return ""


def _short(value) -> str:
    """A bounded repr: a hostile value may be a 100,000-character string or a huge array."""
    if isinstance(value, str):
        text = repr(value)
    elif hasattr(value, "__len__"):
        text = repr([float(v) for v in list(value)[:4]]) + ("..." if len(value) > 4 else "")
    else:
        text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
