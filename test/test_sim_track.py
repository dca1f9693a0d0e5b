"""Track geometry: arcs and clothoids against closed forms, projection, built-in tracks."""

import math

import numpy as np
import pytest
from scipy.special import fresnel

from highway_sim.track import Segment, Track, wrap_angle
from highway_sim.track_library import TRACK_NAMES, make_track, resolve_track


def offset_point(track: Track, s: float, y: float) -> tuple[float, float]:
    cx, cy, psi = track.pose_at(s)
    return cx - y * math.sin(psi), cy + y * math.cos(psi)


def test_arc_pose_matches_circle():
    r, angle = 120.0, 90.0
    t = Track("arc", [{"type": "arc", "radius": r, "angle_deg": angle}], closed=False)
    assert t.length == pytest.approx(r * math.pi / 2)
    for s in np.linspace(0.0, t.length, 37):
        x, y, psi = t.pose_at(s)
        phi = s / r  # left turn from the origin heading +x: centre at (0, r)
        assert x == pytest.approx(r * math.sin(phi), abs=1e-9)
        assert y == pytest.approx(r - r * math.cos(phi), abs=1e-9)
        assert psi == pytest.approx(wrap_angle(phi), abs=1e-12)
        assert t.curvature_at(s) == pytest.approx(1.0 / r)


def test_right_arc_by_negative_angle_or_radius():
    a = Track("a", [{"type": "arc", "radius": 80.0, "angle_deg": -45.0}], closed=False)
    b = Track("b", [{"type": "arc", "radius": -80.0, "angle_deg": 45.0}], closed=False)
    for t in (a, b):
        assert t.curvature_at(10.0) == pytest.approx(-1.0 / 80.0)
        assert t.pose_at(t.length)[2] == pytest.approx(-math.pi / 4)


@pytest.mark.parametrize("y_off", [-1.7, -0.3, 0.0, 0.4, 1.9])
def test_projection_of_point_at_known_offset_from_arc(y_off):
    r = 60.0
    t = Track(
        "t",
        [{"type": "straight", "length": 50.0}, {"type": "arc", "radius": r, "angle_deg": 120.0}],
        closed=False,
    )
    for s in (55.0, 80.3, 150.0):
        # closed form: the arc starts at (50, 0) heading +x, centre (50, r)
        phi = (s - 50.0) / r
        px = 50.0 + (r - y_off) * math.sin(phi)
        py = r - (r - y_off) * math.cos(phi)
        p = t.project(px, py, s_hint=s - 3.0, heading=phi + 0.01)
        assert p.s == pytest.approx(s, abs=1e-9)
        assert p.lateral_offset == pytest.approx(y_off, abs=1e-9)
        assert p.heading_error == pytest.approx(0.01, abs=1e-12)
        assert p.curvature == pytest.approx(1.0 / r)


def test_clothoid_curvature_linear_heading_integral_and_fresnel_position():
    length, k1 = 80.0, 1.0 / 100.0
    t = Track("c", [{"type": "clothoid", "length": length, "curvature_end": k1}], closed=False)
    a = math.sqrt(math.pi * length / k1)  # clothoid scale: x + i y = a (C + i S)(s / a)
    for s in np.linspace(0.0, length, 17):
        assert t.curvature_at(s) == pytest.approx(k1 * s / length, abs=1e-15)
        _, _, psi = t.pose_at(s)
        assert psi == pytest.approx(k1 * s * s / (2.0 * length), abs=1e-12)  # integral of kappa
        fs, fc = fresnel(s / a)
        x, y, _ = t.pose_at(s)
        assert x == pytest.approx(a * fc, abs=1e-6)
        assert y == pytest.approx(a * fs, abs=1e-6)


def test_projection_on_clothoid_at_offset():
    t = Track(
        "c",
        [
            {"type": "straight", "length": 20.0},
            {"type": "clothoid", "length": 60.0, "curvature_end": -1.0 / 70.0},
        ],
        closed=False,
    )
    for s in (25.0, 47.77, 79.0):
        for y in (-1.5, 0.8):
            px, py = offset_point(t, s, y)
            p = t.project(px, py, s_hint=s + 4.0)
            assert p.s == pytest.approx(s, abs=1e-4)
            assert p.lateral_offset == pytest.approx(y, abs=1e-4)
            assert math.isnan(p.heading_error)  # no heading given


@pytest.mark.parametrize("name", TRACK_NAMES)
def test_builtin_track_is_continuous_and_closes(name):
    t = make_track(name)
    s = np.arange(0.0, t.length, 0.5)
    k = np.array([t.curvature_at(v) for v in s])
    # clothoid transitions: curvature changes by far less than a jump onto a 60 m arc per 0.5 m
    assert np.max(np.abs(np.diff(k))) < 1e-3 / 3
    assert t.closed == (name != "straight")
    if t.closed:
        x0, y0, h0 = t.pose_at(0.0)
        x1, y1, h1 = t.pose_at(t.length - 1e-6)
        assert math.hypot(x1 - x0, y1 - y0) < 1e-4
        assert abs(wrap_angle(h1 - h0)) < 1e-6


def test_track_sizes_match_the_issue():
    assert make_track("straight").length >= 7000.0  # 200 s at 35 m/s
    w = make_track("winding")
    k_max = max(abs(seg.k0) for seg in w.segments)
    assert 1.0 / k_max == pytest.approx(60.0)
    # all of the built-in curves are within a 0.15 rad steering limit at W = 2.8 m
    for name in TRACK_NAMES:
        kmax = max(abs(seg.k0) for seg in make_track(name).segments)
        assert math.asin(2.8 * kmax) < 0.15


@pytest.mark.parametrize("name", TRACK_NAMES)
def test_local_projection_agrees_with_full_scan(name):
    t = make_track(name)
    rng = np.random.default_rng(4)
    for s in rng.uniform(0.0, t.length, 40):
        y = rng.uniform(-2.0, 2.0)
        px, py = offset_point(t, s, y)
        local = t.project(px, py, s_hint=s - rng.uniform(-5.0, 5.0))
        assert local.lateral_offset == pytest.approx(y, abs=1e-4)
        assert (
            t.wrap_s(local.s) == pytest.approx(t.wrap_s(s), abs=1e-4)
            or abs(abs(local.s - s) - t.length) < 1e-4
        )
        if name != "figure_eight":  # the crossing is ambiguous without a hint
            full = t.project(px, py)
            assert full.lateral_offset == pytest.approx(y, abs=1e-4)


def test_figure_eight_projection_stays_on_its_branch_at_the_crossing():
    t = make_track("figure_eight")
    # the track passes the origin twice, at s = 0 and half-way, at right angles
    x, y, _ = t.pose_at(0.0)
    assert math.hypot(x, y) < 1e-9
    s_mid = t.length / 2.0
    xm, ym, hm = t.pose_at(s_mid)
    assert math.hypot(xm, ym) < 1e-4
    assert abs(wrap_angle(hm - t.pose_at(0.0)[2])) == pytest.approx(math.pi / 2, abs=1e-6)
    for s_hint, expected in ((t.length - 2.0, 0.0), (s_mid - 2.0, s_mid)):
        p = t.project(0.5, 0.3, s_hint=s_hint)
        d = math.remainder(p.s - expected, t.length)
        assert abs(d) < 1.0


def test_projection_cost_is_local(monkeypatch):
    t = make_track("winding")
    calls = {"local": 0}
    orig = t._local

    def counting(*args):
        calls["local"] += 1
        return orig(*args)

    monkeypatch.setattr(t, "_local", counting)
    monkeypatch.setattr(t, "_nearest_node", lambda *a: pytest.fail("full scan with a hint"))
    s_prev, n = 10.0, 0
    for s in np.arange(14.5, t.length + 200.0, 4.5):  # 45 m/s at 10 Hz, past the lap end
        px, py = offset_point(t, s, 0.7)
        p = t.project(px, py, s_hint=s_prev)
        assert p.lateral_offset == pytest.approx(0.7, abs=1e-4)
        s_prev, n = p.s, n + 1
    assert calls["local"] / n < 4.0  # a few osculating-circle steps per projection


def test_wraparound_and_preview():
    t = make_track("oval")
    assert t.wrap_s(t.length + 3.0) == pytest.approx(3.0)
    assert t.wrap_s(-3.0) == pytest.approx(t.length - 3.0)
    # the first turn starts at s = 800 m: preview from 790 m sees it, curvature there is 0
    prev = t.curvature_preview(790.0, (5.0, 20.0, 100.0))
    assert prev[0] == 0.0
    assert prev[1] == pytest.approx(10.0 / 60.0 / 150.0)  # 10 m into a 60 m clothoid to 1/150
    assert prev[2] == pytest.approx(1.0 / 150.0)
    assert t.curvature_at(t.length - 1.0) == t.curvature_at(-1.0)


def test_polyline_and_edges():
    t = make_track("oval")
    p = t.polyline(step=2.0)
    assert p.shape[1] == 3
    assert np.allclose(p[0, :2], p[-1, :2])
    seg = np.hypot(*np.diff(p[:, :2], axis=0).T)
    assert seg.max() <= 2.0 + 1e-6
    left, right = t.edges()
    width = np.hypot(*(left - right).T)
    assert np.allclose(width, t.lane_width)
    # the left edge is to the left: projecting it gives +lane_width/2
    pr = t.project(*left[100], s_hint=None)
    assert pr.lateral_offset == pytest.approx(t.lane_width / 2.0, abs=1e-6)


def test_unknown_track_name_lists_valid_names():
    with pytest.raises(ValueError, match="valid names: figure_eight, oval, winding, straight"):
        make_track("monaco")
    with pytest.raises(ValueError, match="unknown track"):
        resolve_track("nurburgring")


def test_open_track_projection_beyond_the_end():
    t = Track("s", [Segment("straight", 100.0, 0.0, 0.0)], closed=False)
    p = t.project(103.0, 1.0, s_hint=99.0)
    assert p.s == pytest.approx(103.0)
    assert p.lateral_offset == pytest.approx(1.0)
