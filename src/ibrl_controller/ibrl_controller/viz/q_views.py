"""The learned Q function in Rerun, updated during training (run inside the controller, which
holds the learner): the instance memory as a point cloud coloured by Q in (lateral offset,
heading error, action) and the greedy policy and max Q over the (lateral offset, heading
error) slice with the other features at zero (a straight road, on the centreline). With a
one-feature state the slice is (feature, action) instead: Q(s, a) itself, and the greedy
action of each s."""

from __future__ import annotations

import numpy as np

from ibrl_controller.viz.live import LiveViz

SLICE_FEATURES = ("lateral_offset", "heading_error")


class QViews:
    def __init__(self, core, path, period: int = 10, resolution: int = 24):
        if period < 1:
            raise ValueError(f"rerun_q_period must be >= 1, got {period}")
        self.core, self.period, self.resolution = core, period, resolution
        self.viz = LiveViz("save", path, recording_name="q_function")
        names = core.features.names
        self.axes = [names.index(f) for f in SLICE_FEATURES if f in names][:2] or [0, 1][
            : len(names)
        ]
        lo, hi = core.features.nominal_ranges()
        self.ranges = [(float(lo[i]), float(hi[i])) for i in self.axes]
        self.axis_names = [*names, "steering"]

    def log(self, header_source) -> None:
        t = header_source.header.stamp.sec + header_source.header.stamp.nanosec * 1e-9
        q = self.core.learner.q
        inst = q.instances()
        if len(inst.q):
            d = q.state_dim
            axes = (*self.axes, d) if len(self.axes) == 2 else (0, d)
            self.viz.log_q_memory(inst.x, inst.q, self.axis_names, axes=axes, sim_time=t,
                                  trial=header_source.trial)  # fmt: skip
        fixed = np.zeros(q.state_dim)
        if len(self.axes) == 2:

            def greedy(states):
                values, actions = q.greedy(states)
                return actions, values

            self.viz.log_policy_slice(greedy, self.axes, self.ranges, fixed, sim_time=t,
                                      trial=header_source.trial,
                                      resolution=self.resolution)  # fmt: skip
        elif q.state_dim == 1 and q.action_dim == 1:

            def q_surface(points):  # rows (s, a): Q(s, a), and the greedy action at s
                _, actions = q.greedy(points[:, :1])
                return actions, q.predict(points)

            lo, hi = float(q.action_low[0]), float(q.action_high[0])
            self.viz.log_policy_slice(q_surface, (0, 1), [self.ranges[0], (lo, hi)],
                                      np.zeros(2), sim_time=t, trial=header_source.trial,
                                      resolution=self.resolution)  # fmt: skip
        self.viz.flush()

    def close(self) -> None:
        self.viz.close()
