"""The vehicles around the controlled one: a lead on a speed profile and IDM traffic.

Every vehicle drives in a lane, a curve parallel to the track centreline at lateral offset
d_k = (k - ego_lane) lane_width (the controlled vehicle's lane is the centreline, so lane
following is unchanged). Traffic keeps its lane exactly; its position is the centreline arc
length s of its centre, advanced per step by ds = v dt / (1 - kappa d_k) (the lane's own arc
length differs from the centreline's in curves). Integration is ballistic (Treiber & Kesting's
update): v' = max(0, v + a dt), s' = s + (v + v')/2 dt.

Each IDM vehicle follows the nearest body ahead in its lane (lead, controlled vehicle or other
traffic); the lead follows its speed profile and ignores everyone. Only the controlled
vehicle's collisions are detected: its body overlapping any other body (or a gap <= 0 to the
lead) ends the trial.

Arrays are indexed by traffic vehicle: 0 is the lead, 1.. the IDM vehicles (in scenario order).
"""

from __future__ import annotations

import math

import numpy as np

from highway_sim.observation import TrackingObservation
from highway_sim.track import Track
from highway_sim.traffic.idm import idm_acceleration
from highway_sim.traffic.scenario import Scenario


class TrafficWorld:
    def __init__(self, scenario: Scenario, track: Track) -> None:
        self.scenario, self.track = scenario, track
        sc = scenario
        n = 1 + len(sc.vehicles)
        self.n = n
        self.lane = np.array([sc.ego_lane] + [v.lane for v in sc.vehicles], dtype=np.int64)
        self.lane_offset = (self.lane - sc.ego_lane) * track.lane_width  # d_k [m], left +
        self.offset0 = np.array([sc.lead_offset] + [v.offset for v in sc.vehicles])
        self.speed0 = np.array([sc.lead_profile.speed_at(0.0)] + [v.speed for v in sc.vehicles])
        self.desired_speed = np.array([np.inf] + [v.desired_speed for v in sc.vehicles])
        self.is_idm = np.arange(n) > 0
        self.s = np.zeros(n)
        self.v = np.zeros(n)
        self.acc = np.zeros(n)
        self.time = 0.0

    # ---- geometry -------------------------------------------------------------------------
    def _ahead(self, s_to, s_from):
        """Arc length from s_from forward to s_to (wrapped into [0, L) on a closed track)."""
        d = np.asarray(s_to) - np.asarray(s_from)
        return np.mod(d, self.track.length) if self.track.closed else d

    def _signed(self, d):
        """Arc-length difference wrapped into [-L/2, L/2) on a closed track."""
        if not self.track.closed:
            return d
        L = self.track.length
        return np.mod(d + 0.5 * L, L) - 0.5 * L

    # ---- trials ---------------------------------------------------------------------------
    def reset(self, ego_s: float) -> None:
        """Place every vehicle relative to the controlled vehicle at arc length ego_s."""
        s = ego_s + self.offset0
        self.s = np.mod(s, self.track.length) if self.track.closed else s
        self.v = self.speed0.copy()
        self.acc = np.zeros(self.n)
        self.time = 0.0

    def _leaders(self, ego_s: float, ego_v: float):
        """Gap and approach rate of each traffic vehicle to the nearest body ahead in its lane
        (inf gap: none), all pairs at once."""
        L = self.scenario.length
        s_all = np.append(self.s, ego_s)
        v_all = np.append(self.v, ego_v)
        lane_all = np.append(self.lane, self.scenario.ego_lane)
        ahead = self._ahead(s_all[None, :], self.s[:, None])  # (n, n+1): j ahead of i by
        same = (lane_all[None, :] == self.lane[:, None]) & (ahead > 0.0)
        same[np.arange(self.n), np.arange(self.n)] = False
        dist = np.where(same, ahead, np.inf)
        j = np.argmin(dist, axis=1)
        centre = dist[np.arange(self.n), j]
        gap = centre - L  # bumper to bumper (equal bodies)
        dv = self.v - v_all[j]
        return gap, dv

    def step(self, dt: float, ego_s: float, ego_v: float) -> None:
        """Advance the traffic one control step from the state at the step's start."""
        gap, dv = self._leaders(ego_s, ego_v)
        idm = self.scenario.idm
        acc = idm_acceleration(idm, self.v, gap, dv, desired_speed=self.desired_speed)
        v_new = np.maximum(0.0, self.v + acc * dt)
        v_new[0] = self.scenario.lead_profile.speed_at(self.time + dt)  # the lead: scripted
        kappa = np.array([self.track.curvature_at(s) for s in self.s])
        stretch = 1.0 / (1.0 - kappa * self.lane_offset)
        s = self.s + 0.5 * (self.v + v_new) * dt * stretch
        self.s = np.mod(s, self.track.length) if self.track.closed else s
        self.acc = (v_new - self.v) / dt
        self.v = v_new
        self.time += dt

    # ---- what the controlled vehicle sees -------------------------------------------------
    def gap(self, ego_s: float) -> float:
        """Bumper-to-bumper gap [m] from the controlled vehicle to the lead."""
        return float(self._signed(self._ahead(self.s[0], ego_s))) - self.scenario.length

    def observe(self, ego_s: float, ego_v: float) -> TrackingObservation:
        tc = self.scenario.tracking
        g = self.gap(ego_s)
        desired = tc.desired_gap(ego_v)
        return TrackingObservation(
            0, g, float(self.v[0] - ego_v), float(self.v[0]), float(self.acc[0]), desired,
            g - desired, tc.time_gap, tc.standstill_distance,
        )  # fmt: skip

    def collides(self, ego_s: float, ego_y: float) -> bool:
        """The controlled vehicle's body (at lateral offset ego_y) overlaps another, or has
        reached its lead (gap <= 0)."""
        sc = self.scenario
        ds = np.abs(self._signed(self.s - ego_s))
        dy = np.abs(self.lane_offset - ego_y)
        overlap = (ds < sc.length) & (dy < sc.width)
        return bool(np.any(overlap)) or self.gap(ego_s) <= 0.0

    def poses(self) -> np.ndarray:
        """(n, 3) world x, y, heading of each traffic vehicle's centre."""
        out = np.empty((self.n, 3))
        for i in range(self.n):  # a handful of vehicles; Track.pose_at is scalar
            cx, cy, psi = self.track.pose_at(float(self.s[i]))
            d = self.lane_offset[i]
            out[i] = (cx - d * math.sin(psi), cy + d * math.cos(psi), psi)
        return out
