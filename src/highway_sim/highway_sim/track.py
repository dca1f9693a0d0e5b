"""Road centrelines built from straights, circular arcs and clothoids, parametrised by arc length.

A track is a sequence of segments whose curvature is linear in arc length s (constant for
straights and arcs, linear for clothoids), so the heading is piecewise quadratic in s and the
position is its exact integral. The centreline is tabulated once (every ~0.5 m, positions by
5-point Gauss-Legendre quadrature per table interval, exact to rounding); between table nodes
it is evaluated exactly (a circle chord on arcs, 3-point Gauss-Legendre on clothoids).

Projection (closest point) is a local search: starting from the node at the hint arc length,
the point is projected onto that node's osculating circle in closed form and the search moves
to the node the projection lands in, so one projection costs a few scalar evaluations whatever
the track length. Only a projection without a hint (the first one) scans the whole table.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from highway_sim.validation import FieldError, check

SEGMENT_TYPES = ("straight", "arc", "clothoid")
DEFAULT_LANE_WIDTH = 3.7  # [m] a US interstate lane
_GL_X, _GL_W = np.polynomial.legendre.leggauss(5)
_G3 = tuple((0.5 * (1.0 + xg), 0.5 * wg) for xg, wg in zip(*np.polynomial.legendre.leggauss(3)))


def wrap_angle(a: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    a = math.fmod(a, 2.0 * math.pi)
    if a > math.pi:
        a -= 2.0 * math.pi
    elif a <= -math.pi:
        a += 2.0 * math.pi
    return a


@dataclass(frozen=True, slots=True)
class Segment:
    """One resolved piece of centreline: curvature goes linearly from k0 to k1 over length."""

    kind: str
    length: float  # [m]
    k0: float  # [1/m] curvature at the start, left turn positive
    k1: float  # [1/m] curvature at the end


@dataclass(frozen=True, slots=True)
class Projection:
    """Closest centreline point of a query point."""

    s: float  # [m] arc length of the closest point
    lateral_offset: float  # [m] signed distance, left of the travel direction positive
    heading_error: float  # [rad] query heading minus tangent heading, wrapped; nan if no heading
    curvature: float  # [1/m] curvature at s, left turn positive
    tangent_heading: float  # [rad] heading of the centreline at s, wrapped


def _number(spec: Mapping, field: str, index: int, kind: str, *, positive: bool = False) -> float:
    where = f"segment {index} ({kind})"
    if field not in spec:
        raise ValueError(f"{where}: missing field '{field}'")
    value = spec[field]
    try:
        return check(value, gt=0.0 if positive else None)
    except FieldError as exc:
        raise ValueError(f"{where}: field '{field}' must be {exc.failed}, got {value!r}") from None


def segments_from_specs(specs: Sequence[Mapping], start_curvature: float = 0.0) -> list[Segment]:
    """Resolve segment specs ({type: straight, length}, {type: arc, radius, angle_deg},
    {type: clothoid, length, curvature_end}) into Segments, validating every field.

    Arc: turn direction is the sign of radius * angle_deg (left positive); its length is
    |radius * angle|. Clothoid: curvature runs linearly from the previous segment's end
    curvature (or `curvature_start` if given) to `curvature_end`.
    """
    if isinstance(specs, str | bytes) or not isinstance(specs, Sequence) or len(specs) == 0:
        raise ValueError("track: 'segments' must be a non-empty list of segment mappings")
    segments: list[Segment] = []
    k_prev = start_curvature
    for i, spec in enumerate(specs):
        if not isinstance(spec, Mapping):
            raise ValueError(f"segment {i}: must be a mapping with a 'type' field, got {spec!r}")
        kind = spec.get("type")
        if kind not in SEGMENT_TYPES:
            raise ValueError(
                f"segment {i}: field 'type' must be one of {', '.join(SEGMENT_TYPES)}, got {kind!r}"
            )
        allowed = {
            "straight": {"type", "length"},
            "arc": {"type", "radius", "angle_deg"},
            "clothoid": {"type", "length", "curvature_end", "curvature_start"},
        }[kind]
        unknown = sorted(set(spec) - allowed)
        if unknown:
            raise ValueError(
                f"segment {i} ({kind}): unknown field(s) {unknown}; allowed: {sorted(allowed)}"
            )
        if kind == "straight":
            seg = Segment("straight", _number(spec, "length", i, kind, positive=True), 0.0, 0.0)
        elif kind == "arc":
            radius = _number(spec, "radius", i, kind)
            angle = math.radians(_number(spec, "angle_deg", i, kind))
            if radius == 0.0:
                raise ValueError(f"segment {i} (arc): field 'radius' must be non-zero")
            if angle == 0.0:
                raise ValueError(f"segment {i} (arc): field 'angle_deg' must be non-zero")
            k = math.copysign(1.0 / abs(radius), radius * angle)
            seg = Segment("arc", abs(radius * angle), k, k)
        else:
            length = _number(spec, "length", i, kind, positive=True)
            k0 = _number(spec, "curvature_start", i, kind) if "curvature_start" in spec else k_prev
            seg = Segment("clothoid", length, k0, _number(spec, "curvature_end", i, kind))
        segments.append(seg)
        k_prev = seg.k1
    return segments


class Track:
    """A centreline of segments with lane geometry, arc-length lookups and projection."""

    def __init__(
        self,
        name: str,
        segments: Sequence[Segment | Mapping],
        *,
        closed: bool = True,
        lane_width: float = DEFAULT_LANE_WIDTH,
        start_pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
        table_step: float = 0.5,
        closure_tolerance: tuple[float, float] = (1.0, 0.01),
    ) -> None:
        if not (math.isfinite(lane_width) and lane_width > 0.0):
            raise ValueError(f"track {name!r}: 'lane_width' must be > 0, got {lane_width!r}")
        if not (math.isfinite(table_step) and table_step > 0.0):
            raise ValueError(f"track {name!r}: 'table_step' must be > 0, got {table_step!r}")
        if all(isinstance(s, Segment) for s in segments) and len(segments) > 0:
            self.segments: tuple[Segment, ...] = tuple(segments)  # type: ignore[arg-type]
        else:
            self.segments = tuple(segments_from_specs(segments))  # type: ignore[arg-type]
        self.name = name
        self.closed = bool(closed)
        self.lane_width = float(lane_width)
        self._build_table(start_pose, table_step)
        self.length = self._s[-1]
        self._seg_s0 = [0.0]
        for seg in self.segments:
            self._seg_s0.append(self._seg_s0[-1] + seg.length)
        self._seg_s0.pop()
        if self.closed:
            self._check_closure(*closure_tolerance)

    # ----- construction ---------------------------------------------------------------------
    def _build_table(self, start_pose: tuple[float, float, float], step: float) -> None:
        """Tabulate x, y, heading, curvature at nodes <= step apart, exactly integrated."""
        x0, y0, psi0 = (float(v) for v in start_pose)
        s_all, x_all, y_all, psi_all, k_all, dk_all = [0.0], [x0], [y0], [psi0], [], []
        s0 = 0.0
        for seg in self.segments:
            n = max(1, math.ceil(seg.length / step - 1e-9))
            h = seg.length / n
            dk = (seg.k1 - seg.k0) / seg.length
            u = np.arange(n + 1) * h  # node positions within the segment
            # Gauss-Legendre nodes within each interval [u_j, u_j + h]
            q = u[:-1, None] + 0.5 * h * (_GL_X[None, :] + 1.0)
            psi_q = psi0 + seg.k0 * q + 0.5 * dk * q * q
            dx = 0.5 * h * (np.cos(psi_q) @ _GL_W)
            dy = 0.5 * h * (np.sin(psi_q) @ _GL_W)
            xs = x0 + np.cumsum(dx)
            ys = y0 + np.cumsum(dy)
            psis = psi0 + seg.k0 * u[1:] + 0.5 * dk * u[1:] ** 2
            s_all.extend((s0 + u[1:]).tolist())
            x_all.extend(xs.tolist())
            y_all.extend(ys.tolist())
            psi_all.extend(psis.tolist())
            k_all.extend((seg.k0 + dk * u[:-1]).tolist())
            dk_all.extend([dk] * n)
            s0 += seg.length
            x0, y0, psi0 = float(xs[-1]), float(ys[-1]), float(psis[-1])
        k_all.append(self.segments[-1].k1)
        dk_all.append(dk_all[-1])
        # plain lists: scalar indexing of lists is much faster than of numpy arrays
        self._s, self._x, self._y, self._psi = s_all, x_all, y_all, psi_all
        self._k, self._dk = k_all, dk_all
        self._xy = np.column_stack([x_all, y_all])
        self._n = len(s_all) - 1  # number of intervals

    def _check_closure(self, tol_pos: float, tol_heading: float) -> None:
        gap = math.hypot(self._x[-1] - self._x[0], self._y[-1] - self._y[0])
        dpsi = wrap_angle(self._psi[-1] - self._psi[0])
        if gap > tol_pos or abs(dpsi) > tol_heading:
            raise ValueError(
                f"track {self.name!r} is closed but its end is {gap:.3f} m and "
                f"{math.degrees(dpsi):.3f} deg from its start (tolerance {tol_pos} m, "
                f"{math.degrees(tol_heading):.3f} deg); fix the segments or set closed: false"
            )

    # ----- arc-length lookups ---------------------------------------------------------------
    def wrap_s(self, s: float) -> float:
        """Arc length mapped into [0, length) on a closed track; unchanged on an open one."""
        if self.closed:
            s = math.fmod(s, self.length)
            if s < 0.0:
                s += self.length
            if s >= self.length:
                s = 0.0
        return s

    def _node(self, s: float) -> int:
        i = bisect_right(self._s, s) - 1
        return min(max(i, 0), self._n - 1)

    def curvature_at(self, s: float) -> float:
        """Curvature [1/m] at arc length s (exact, from the segment definitions)."""
        s = self.wrap_s(s)
        j = bisect_right(self._seg_s0, s) - 1
        j = min(max(j, 0), len(self.segments) - 1)
        seg = self.segments[j]
        u = min(max(s - self._seg_s0[j], 0.0), seg.length)
        return seg.k0 + (seg.k1 - seg.k0) * u / seg.length

    def curvature_preview(self, s: float, distances: Sequence[float]) -> tuple[float, ...]:
        """Curvature at each distance ahead of arc length s."""
        return tuple(self.curvature_at(s + d) for d in distances)

    def pose_at(self, s: float) -> tuple[float, float, float]:
        """(x, y, heading) of the centreline at arc length s; heading wrapped to (-pi, pi]."""
        s = self.wrap_s(s)
        i = self._node(s)
        x, y, psi = self._advance(i, s - self._s[i])
        return x, y, wrap_angle(psi)

    def _advance(self, i: int, d: float) -> tuple[float, float, float]:
        """Pose a distance d past node i: exact on arcs and straights (chord of the circle),
        3-point Gauss-Legendre of the quadratic heading on clothoids (error ~1e-12 m)."""
        psi, k, dk = self._psi[i], self._k[i], self._dk[i]
        if dk == 0.0:
            half = 0.5 * k * d
            chord = d * (math.sin(half) / half if abs(half) > 1e-7 else 1.0 - half * half / 6.0)
            return (
                self._x[i] + chord * math.cos(psi + half),
                self._y[i] + chord * math.sin(psi + half),
                psi + 2.0 * half,
            )
        x, y = self._x[i], self._y[i]
        for frac, w in _G3:
            u = frac * d
            a = psi + k * u + 0.5 * dk * u * u
            x += w * d * math.cos(a)
            y += w * d * math.sin(a)
        return x, y, psi + k * d + 0.5 * dk * d * d

    # ----- projection -----------------------------------------------------------------------
    def _nearest_node(self, x: float, y: float) -> int:
        d2 = np.sum((self._xy[:-1] - (x, y)) ** 2, axis=1)
        return int(np.argmin(d2))

    def _local(self, i: int, x: float, y: float) -> tuple[float, float]:
        """(distance along, lateral offset) of (x, y) on node i's osculating circle."""
        psi = self._psi[i]
        c, s = math.cos(psi), math.sin(psi)
        dx, dy = x - self._x[i], y - self._y[i]
        a = dx * c + dy * s
        lat = dy * c - dx * s
        k = self._k[i]
        if abs(k) < 1e-9:
            return a, lat
        # point seen from the centre of curvature: angle theta along the circle, radius r/|k|
        ka, kl = k * a, 1.0 - k * lat
        theta = math.atan2(ka, kl)
        r = math.hypot(ka, kl)
        return theta / k, (1.0 - r) / k

    def project(
        self, x: float, y: float, s_hint: float | None = None, heading: float | None = None
    ) -> Projection:
        """Closest centreline point to (x, y).

        With s_hint (the last arc length), a local search from there: it stays on the branch
        being driven where the track crosses itself, and costs O(1). Without, a full scan.
        """
        if s_hint is None:
            i = self._nearest_node(x, y)
        else:
            i = self._node(self.wrap_s(s_hint))
        prev = -1
        for _ in range(50):
            d, lat = self._local(i, x, y)
            h = self._s[i + 1] - self._s[i]
            if 0.0 <= d <= h:
                break
            if not self.closed and ((d < 0.0 and i == 0) or (d > h and i == self._n - 1)):
                break  # beyond an open end: extrapolate along the end tangent circle
            j = self._node(self.wrap_s(self._s[i] + d))
            if j == i:  # rounding at an interval edge
                j = i + 1 if d > h else i - 1
                if self.closed:
                    j %= self._n
                elif not 0 <= j < self._n:
                    break
            if j == prev:  # oscillating across a corner: stay here, clamped
                d = min(max(d, 0.0), h)
                lat = self._local_lateral(i, d, x, y)
                break
            prev, i = i, j
        if self._dk[i] != 0.0:  # clothoid: the osculating circle is off by ~dk d^3 / 6
            lat = self._local_lateral(i, d, x, y)
        s = self._s[i] + d
        psi_t = self._psi[i] + self._k[i] * d + 0.5 * self._dk[i] * d * d
        k = self._k[i] + self._dk[i] * min(max(d, 0.0), self._s[i + 1] - self._s[i])
        s = self.wrap_s(s)
        err = math.nan if heading is None else wrap_angle(heading - psi_t)
        return Projection(s, lat, err, k, wrap_angle(psi_t))

    def _local_lateral(self, i: int, d: float, x: float, y: float) -> float:
        px, py, psi = self._advance(i, d)
        return (y - py) * math.cos(psi) - (x - px) * math.sin(psi)

    # ----- drawing --------------------------------------------------------------------------
    def polyline(self, step: float = 1.0) -> np.ndarray:
        """(n, 3) array of x, y, heading along the centreline, about `step` metres apart."""
        n = max(2, math.ceil(self.length / step) + 1)
        pts = [self.pose_at(s) for s in np.linspace(0.0, self.length, n)[:-1]]
        if self.closed:
            pts.append(pts[0])
        else:
            i = self._n - 1
            x, y, psi = self._advance(i, self._s[-1] - self._s[i])
            pts.append((x, y, wrap_angle(psi)))
        return np.asarray(pts, dtype=float)

    def edges(
        self, half_width: float | None = None, step: float = 1.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """(left, right) road edges as (n, 2) arrays at +/- half_width (default lane_width/2)."""
        hw = self.lane_width / 2.0 if half_width is None else float(half_width)
        p = self.polyline(step)
        normal = np.column_stack([-np.sin(p[:, 2]), np.cos(p[:, 2])])
        return p[:, :2] + hw * normal, p[:, :2] - hw * normal

    def __repr__(self) -> str:
        return (
            f"Track({self.name!r}, length={self.length:.1f} m, closed={self.closed}, "
            f"segments={len(self.segments)})"
        )


def _top_field(value, key: str, kind: type = float, **rules):
    try:
        return check(value, kind, **rules)
    except FieldError as exc:
        raise ValueError(f"track file: field '{key}' must be {exc.failed}, got {value!r}") from None


def track_from_mapping(data: Mapping, default_name: str = "custom") -> Track:
    """Build a Track from a parsed YAML mapping (see load_track_yaml for the format)."""
    if not isinstance(data, Mapping):
        raise ValueError("track file: top level must be a mapping with a 'segments' list")
    allowed = {"name", "closed", "lane_width", "start", "segments"}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ValueError(f"track file: unknown top-level field(s) {unknown}; allowed {allowed}")
    if "segments" not in data:
        raise ValueError("track file: missing field 'segments'")
    name = str(data.get("name", default_name))
    closed = _top_field(data.get("closed", True), "closed", bool)
    lane_width = _top_field(data.get("lane_width", DEFAULT_LANE_WIDTH), "lane_width", finite=False)
    start = data.get("start", {}) or {}
    if not isinstance(start, Mapping) or set(start) - {"x", "y", "heading_deg"}:
        raise ValueError("track file: field 'start' must be a mapping of x, y, heading_deg")
    pose = [_top_field(start.get(key, 0.0), f"start.{key}") for key in ("x", "y", "heading_deg")]
    pose[2] = math.radians(pose[2])
    return Track(
        name,
        segments_from_specs(data["segments"]),
        closed=closed,
        lane_width=float(lane_width),
        start_pose=(pose[0], pose[1], pose[2]),
    )


def load_track_yaml(path: str | Path) -> Track:
    """Load a custom track from YAML:

    name: my_track          # optional, default: file stem
    closed: true            # optional, default true; a closed track must end where it starts
    lane_width: 3.7         # optional [m]
    start: {x: 0, y: 0, heading_deg: 0}   # optional
    segments:
      - {type: straight, length: 200}
      - {type: clothoid, length: 40, curvature_end: 0.01}
      - {type: arc, radius: 100, angle_deg: 90}     # left positive
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"track file {path}: not valid YAML: {exc}") from exc
    try:
        return track_from_mapping(data, default_name=path.stem)
    except ValueError as exc:
        raise ValueError(f"track file {path}: {exc}") from exc
