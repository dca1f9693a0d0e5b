"""Built-in tracks: the paper's figure-eight, oval and winding road (Section 3, Figure 3), a long
straight for forgetting experiments, and a fast winding highway for the complex dynamics.

Every curve is entered and left through clothoids, so curvature is continuous.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from highway_sim.track import Segment, Track

# A lap of each closed track is 2.4-5.9 km; a 200 s trial at 35 m/s drives 7 km.


def turn(angle_deg: float, radius: float, clothoid_length: float) -> list[Segment]:
    """A curve of total heading change angle_deg (left positive): clothoid in, arc, clothoid out."""
    k = math.copysign(1.0 / radius, angle_deg)
    angle = math.radians(abs(angle_deg))
    arc_angle = angle - clothoid_length / radius  # each clothoid turns by L k / 2
    if arc_angle <= 0.0:
        raise ValueError(f"turn of {angle_deg} deg at R={radius} m is too short for its clothoids")
    return [
        Segment("clothoid", clothoid_length, 0.0, k),
        Segment("arc", arc_angle * radius, k, k),
        Segment("clothoid", clothoid_length, k, 0.0),
    ]


def _end_pose(segments: list[Segment]) -> tuple[float, float, float]:
    t = Track("probe", segments, closed=False)
    x, y, _ = t.pose_at(t.length)
    return x, y, t._psi[-1]


def close_loop(segments: list[Segment], adjust: tuple[int, int]) -> list[Segment]:
    """Lengthen or shorten the two straights at indices `adjust` so the loop closes.

    The straights' headings do not depend on their lengths, so closing the position gap is a
    2x2 linear solve (the turns must already sum to 360 deg).
    """
    x, y, psi = _end_pose(segments)
    if abs(math.remainder(psi, 2.0 * math.pi)) > 1e-9:
        raise ValueError("close_loop: turns do not sum to a multiple of 360 deg")
    headings = []
    for j in adjust:
        before = segments[:j] or [Segment("straight", 1e-9, 0.0, 0.0)]
        headings.append(_end_pose(before)[2])
    a = np.array([[math.cos(h) for h in headings], [math.sin(h) for h in headings]])
    dl = np.linalg.solve(a, [-x, -y])
    out = list(segments)
    for j, d in zip(adjust, dl):
        new = out[j].length + float(d)
        if new <= 1.0:
            raise ValueError(f"close_loop: straight {j} would get length {new:.1f} m")
        out[j] = Segment("straight", new, 0.0, 0.0)
    return out


def straight(length: float) -> Segment:
    return Segment("straight", length, 0.0, 0.0)


def oval() -> Track:
    """Two 800 m straights joined by 180 deg turns of radius 150 m (the default track)."""
    half = [straight(800.0), *turn(180.0, 150.0, 60.0)]
    return Track("oval", half + half, closed=True)


def figure_eight() -> Track:
    """Two 270 deg lobes (R = 120 m), crossing at the origin at right angles.

    Each lobe's straights are as long as the distance from the crossing to where its turn
    starts, so the symmetric layout closes exactly.
    """
    right, left = turn(-270.0, 120.0, 50.0), turn(270.0, 120.0, 50.0)
    x, y, psi = _end_pose(right)
    # distance from the turn's start back to where its entry and exit lines cross
    t = x - y * math.cos(psi) / math.sin(psi)
    d = abs(t)
    return Track(
        "figure_eight",
        [straight(d), *right, straight(2.0 * d), *left, straight(d)],
        closed=True,
        start_pose=(0.0, 0.0, math.radians(45.0)),
    )


def winding() -> Track:
    """A closed road with a variety of sharp curves, radii 60-250 m, turning both ways.

    At W = 2.8 m the tightest curve needs asin(2.8 / 60) = 0.047 rad of steering (simple
    dynamics). With tyre limits (mu = 1) the 60 m curve cannot be taken faster than
    sqrt(mu g R) = 24 m/s: the complex dynamics are meant to fail here at speed.
    """
    segs = [
        straight(300.0),
        *turn(90.0, 150.0, 40.0),
        straight(150.0),
        *turn(-60.0, 80.0, 30.0),
        straight(120.0),
        *turn(120.0, 100.0, 40.0),
        straight(100.0),
        *turn(45.0, 250.0, 50.0),
        straight(200.0),
        *turn(-75.0, 60.0, 30.0),
        straight(120.0),
        *turn(150.0, 90.0, 40.0),
        straight(250.0),
        *turn(-30.0, 200.0, 40.0),
        straight(150.0),
        *turn(120.0, 120.0, 40.0),
        straight(100.0),
    ]
    return Track("winding", close_loop(segs, adjust=(0, 24)), closed=True)


def winding_highway() -> Track:
    """The winding layout with highway radii (230-600 m): feasible at 45 m/s with mu = 1 but
    close to the tyre limit in the tightest curve (45^2 / 230 = 8.8 m/s^2 ~ 0.9 g)."""
    segs = [
        straight(600.0),
        *turn(90.0, 400.0, 80.0),
        straight(300.0),
        *turn(-60.0, 300.0, 80.0),
        straight(250.0),
        *turn(120.0, 250.0, 80.0),
        straight(200.0),
        *turn(45.0, 600.0, 100.0),
        straight(400.0),
        *turn(-75.0, 230.0, 80.0),
        straight(250.0),
        *turn(150.0, 240.0, 80.0),
        straight(500.0),
        *turn(-30.0, 500.0, 80.0),
        straight(300.0),
        *turn(120.0, 300.0, 80.0),
        straight(200.0),
    ]
    return Track("winding_highway", close_loop(segs, adjust=(0, 24)), closed=True)


def long_straight(length: float = 10_000.0) -> Track:
    """A 10 km straight (not a loop) for forgetting experiments: 200 s at 35 m/s needs 7 km."""
    return Track("straight", [straight(length)], closed=False)


_BUILDERS: dict[str, Callable[[], Track]] = {
    "figure_eight": figure_eight,
    "oval": oval,
    "winding": winding,
    "straight": long_straight,
    "winding_highway": winding_highway,
}
TRACK_NAMES: tuple[str, ...] = tuple(_BUILDERS)


def make_track(name: str) -> Track:
    """Build a built-in track by name; ValueError listing the valid names if unknown."""
    if name not in _BUILDERS:
        raise ValueError(f"unknown track {name!r}; valid names: {', '.join(TRACK_NAMES)}")
    return _BUILDERS[name]()


def resolve_track(name_or_path: str) -> Track:
    """A built-in track by name, or a custom one from a .yaml/.yml file path."""
    if name_or_path.endswith((".yaml", ".yml")):
        from highway_sim.track import load_track_yaml

        return load_track_yaml(name_or_path)
    return make_track(name_or_path)
