"""The default Rerun blueprint: the road view beside tabs of plots and Q-function views.

Left: the 2-D road (centreline, edges, vehicle arrow, trail) above the total reward per trial.
Right, as tabs: per-step plots (lateral offset, heading error, steering commanded and actual,
speed, reward); trials (results and the termination log); learner and planner statistics;
the Q function (instance memory in 3-D, greedy policy and max Q over a state slice).
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun as rr
import rerun.blueprint as rrb

from ibrl_controller.viz import drive
from ibrl_controller.viz.qviz import Q_MEMORY, Q_POLICY

WORLD = "world"


def log_world_frame(rec: rr.RecordingStream) -> None:
    """Rerun's 2-D views draw y downwards; the map has y north, so the view shows `world`
    through a mirror in y (a display transform only: logged coordinates stay in metres)."""
    rec.log(WORLD, rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)


def _series(origin: str, name: str, contents: Sequence[str] | None = None) -> rrb.TimeSeriesView:
    """A time series view showing the whole recording (not a window around the cursor)."""
    whole = rrb.TimeRange(
        start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite()
    )
    return rrb.TimeSeriesView(
        origin=origin,
        contents=list(contents) if contents else "$origin/**",
        name=name,
        plot_legend=rrb.PlotLegend(rrb.Corner2D.LeftTop),
        axis_x=rrb.TimeAxis(view_range=whole),
    )


TABS = ("Per step", "Trials", "Learner / planner", "Q function")


def default_blueprint(
    action_names: Sequence[str] = ("steering",), active_tab: str = TABS[0]
) -> rrb.Blueprint:
    """The layout sent with every recording (the viewer's "reset blueprint" returns to it);
    `active_tab` is the right-hand tab shown first (one of TABS)."""
    if active_tab not in TABS:
        raise ValueError(f"active_tab: expected one of {TABS}, got {active_tab!r}")
    P, T, L, N = drive.PLOTS, drive.TRIALS, drive.LEARNER, drive.PLANNER
    road = rrb.Spatial2DView(origin="/", contents=f"/{WORLD}/**", name="Road")
    per_step = rrb.Vertical(
        _series(f"{P}/lateral_offset", "Lateral offset [m]"),
        _series(f"{P}/heading_error", "Heading error [rad]"),
        _series(f"{P}/steering", "Steering: commanded and actual [rad]"),
        _series(f"{P}/speed", "Speed [m/s]"),
        _series(f"{P}/reward", "Reward"),
        _series(f"{P}/tracking", "Traffic: gap, desired gap [m], relative speed [m/s]"),
        name="Per step",
    )
    trials = rrb.Vertical(
        _series(f"{T}/rms_lateral_error", "RMS lateral error per trial [m]"),
        _series(T, "Duration [s] and success per trial", [f"{T}/duration", f"{T}/success"]),
        rrb.TextLogView(origin=drive.TRIAL_LOG, name="Trial results"),
        name="Trials",
    )
    stats = rrb.Grid(
        _series(f"{L}/instances", "Instances"),
        _series(f"{L}/td_error", "TD error"),
        _series(L, "ε and α", [f"{L}/epsilon", f"{L}/alpha"]),
        _series(f"{L}/step_time_ms", "Learner step time [ms]"),
        _series(f"{N}/updates", "Planner updates"),
        _series(f"{N}/queue_length", "Planner queue length"),
        _series(f"{N}/model_error", "Model error"),
        _series(f"{N}/budget_used", "Budget used"),
        _series(drive.SUPERVISOR, "Supervisor: fallback drives, time to edge [s], take-overs"),
        rrb.TextLogView(origin=drive.SUPERVISOR_LOG, name="Supervisor take-overs"),
        grid_columns=2,
        name="Learner / planner",
    )
    q_views = rrb.Horizontal(
        rrb.Vertical(
            rrb.Spatial3DView(origin=Q_MEMORY, name="Instance memory (colour = Q)"),
            rrb.TextDocumentView(origin=f"{Q_MEMORY}/legend", name="Memory legend"),
            row_shares=[4, 1],
        ),
        rrb.Vertical(
            rrb.Spatial2DView(origin=f"{Q_POLICY}/q", name="max_a Q on the slice"),
            *[
                rrb.Spatial2DView(origin=f"{Q_POLICY}/greedy/{a}", name=f"Greedy {a}")
                for a in action_names
            ],
            rrb.TextDocumentView(origin=f"{Q_POLICY}/legend", name="Slice legend"),
        ),
        name="Q function",
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                road,
                _series(f"{T}/total_reward", "Total reward per trial"),
                row_shares=[3, 1],
            ),
            rrb.Tabs(per_step, trials, stats, q_views, active_tab=TABS.index(active_tab)),
            column_shares=[1.1, 1.0],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=drive.SIM_TIME, state="collapsed"),
    )
