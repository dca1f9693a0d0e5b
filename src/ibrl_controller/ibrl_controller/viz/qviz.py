"""Views of the learned Q function: the instance memory as a point cloud coloured by Q, and the
greedy policy and its value over a 2-D slice of the state space.

Plain arrays and callables only (no learner import), so any Q approximator can be shown:

- `log_q_memory(rec, X, Q, axis_names, axes, time)`: stored instances x_i = (s_i, a_i) in three
  (or two) chosen state-action axes, coloured by their values Q_i (the paper's instance memory,
  Section 3).
- `log_policy_slice(rec, greedy_fn, grid_axes, ranges, fixed_state, time)`: a grid over two
  state features, the others held at `fixed_state`; `greedy_fn(states) -> (actions, q)` gives
  pi(s) = argmax_a Q(s, a) and max_a Q(s, a); both are logged as colour-mapped images plus the
  raw values as tensors.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import rerun as rr

from ibrl_controller.viz.drive import log_at

Q_MEMORY = "q/memory"
Q_POLICY = "q/policy"

# Colour maps as anchor colours, linearly interpolated (viridis; a blue-white-red diverging map).
VIRIDIS = np.array(
    [
        (68, 1, 84),
        (71, 44, 122),
        (59, 81, 139),
        (44, 113, 142),
        (33, 144, 141),
        (39, 173, 129),
        (92, 200, 99),
        (170, 220, 50),
        (253, 231, 37),
    ],
    dtype=np.float64,
)
DIVERGING = np.array(
    [(59, 76, 192), (141, 176, 254), (221, 221, 221), (244, 154, 123), (180, 4, 38)],
    dtype=np.float64,
)


def colormap(values: np.ndarray, vmin: float, vmax: float, anchors=VIRIDIS) -> np.ndarray:
    """values (...,) -> uint8 RGB (..., 3); values outside [vmin, vmax] are clipped."""
    v = np.asarray(values, dtype=np.float64)
    span = vmax - vmin
    u = np.clip((v - vmin) / span, 0.0, 1.0) if span > 0 else np.full(v.shape, 0.5)
    pos = u * (len(anchors) - 1)
    lo = np.minimum(pos.astype(np.int64), len(anchors) - 2)
    w = (pos - lo)[..., None]
    return np.round(anchors[lo] * (1 - w) + anchors[lo + 1] * w).astype(np.uint8)


def _value_range(values: np.ndarray, given: tuple[float, float] | None, name: str):
    if given is not None:
        lo, hi = float(given[0]), float(given[1])
        if not lo < hi:
            raise ValueError(f"{name}: expected (low, high) with low < high, got {given}")
        return lo, hi
    return float(np.min(values)), float(np.max(values))


def log_q_memory(
    rec: rr.RecordingStream,
    X: np.ndarray,
    Q: np.ndarray,
    axis_names: Sequence[str],
    axes: Sequence[int] = (0, 1, 2),
    time: float | None = None,
    *,
    trial: int | None = None,
    q_range: tuple[float, float] | None = None,
    radius: float = -2.0,
    entity: str = Q_MEMORY,
) -> dict[str, np.ndarray]:
    """Log the instances X (n, d) with values Q (n,) as Points3D (three `axes`) or Points2D
    (two), coloured by Q with viridis (low Q purple, high Q yellow), at sim_time `time` [s]
    and trial `trial` (static when both are None).

    axis_names names X's d columns (or just the chosen axes). `q_range` fixes the colour scale
    (default: the data's range); `radius` < 0 is in UI points. Labelled axis arrows span the
    data's extent in each chosen axis. Returns the positions and colours logged."""
    X = np.asarray(X, dtype=np.float64)
    Q = np.asarray(Q, dtype=np.float64)
    if X.ndim != 2 or X.shape[0] == 0:
        raise ValueError(f"X: expected a non-empty (n, d) array, got shape {X.shape}")
    if Q.shape != (X.shape[0],):
        raise ValueError(f"Q: expected shape ({X.shape[0]},) to match X, got {Q.shape}")
    axes = tuple(int(a) for a in axes)
    if len(axes) not in (2, 3) or len(set(axes)) != len(axes):
        raise ValueError(f"axes: expected 2 or 3 distinct column indices, got {axes}")
    if any(not 0 <= a < X.shape[1] for a in axes):
        raise ValueError(f"axes: indices must be in [0, {X.shape[1]}), got {axes}")
    names = list(axis_names)
    if len(names) == X.shape[1]:
        names = [names[a] for a in axes]
    elif len(names) != len(axes):
        raise ValueError(
            f"axis_names: expected {X.shape[1]} names (X's columns) or {len(axes)} (the axes), "
            f"got {len(names)}"
        )
    positions = X[:, axes]
    if not (np.all(np.isfinite(positions)) and np.all(np.isfinite(Q))):
        raise ValueError("X, Q: the chosen columns and the values must be finite")
    qmin, qmax = _value_range(Q, q_range, "q_range")
    colors = colormap(Q, qmin, qmax)
    points = rr.Points3D if len(axes) == 3 else rr.Points2D
    log_at(rec, entity, points(positions, colors=colors, radii=radius), time, trial)
    lo, hi = positions.min(axis=0), positions.max(axis=0)
    vectors = np.diag(np.where(hi > lo, hi - lo, 1.0))
    labels = [f"{n} [{a:.3g}, {b:.3g}]" for n, a, b in zip(names, lo, hi)]
    arrows = rr.Arrows3D if len(axes) == 3 else rr.Arrows2D
    log_at(
        rec,
        f"{entity}/axes",
        arrows(
            origins=np.tile(lo, (len(axes), 1)),
            vectors=vectors,
            labels=labels,
            colors=[(220, 220, 220)],
        ),
        time,
        trial,
    )
    legend = (
        f"**Instance memory**: {len(Q)} instances in ({', '.join(names)}).\n\n"
        f"Colour: Q from {qmin:.4g} (purple) to {qmax:.4g} (yellow)."
    )
    log_at(
        rec, f"{entity}/legend", rr.TextDocument(legend, media_type="text/markdown"), time, trial
    )
    return {"positions": positions, "colors": colors}


@dataclass
class PolicySlice:
    """The greedy policy and its value on a grid: rows are the second grid axis (top = high),
    columns the first."""

    x: np.ndarray  # (W,) values of state feature grid_axes[0]
    y: np.ndarray  # (H,) values of state feature grid_axes[1], top row first (descending)
    q: np.ndarray  # (H, W) max_a Q(s, a)
    actions: np.ndarray  # (H, W, da) argmax_a Q(s, a)


def policy_grid(
    grid_axes: Sequence[int],
    ranges: Sequence[Sequence[float]],
    fixed_state: np.ndarray,
    resolution: int | Sequence[int] = 64,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """States (H*W, ds) on the slice: fixed_state with grid_axes[0] swept over ranges[0] along
    columns and grid_axes[1] over ranges[1] along rows (top row = ranges[1] high)."""
    base = np.asarray(fixed_state, dtype=np.float64)
    if base.ndim != 1 or base.size < 2:
        raise ValueError(f"fixed_state: expected a (ds >= 2,) vector, got shape {base.shape}")
    i, j = (int(a) for a in grid_axes)
    if i == j or not (0 <= i < base.size and 0 <= j < base.size):
        raise ValueError(
            f"grid_axes: expected two distinct indices in [0, {base.size}), got {tuple(grid_axes)}"
        )
    if len(ranges) != 2 or any(len(r) != 2 or not r[0] < r[1] for r in ranges):
        raise ValueError(f"ranges: expected ((lo, hi), (lo, hi)) with lo < hi, got {ranges}")
    w, h = (resolution, resolution) if np.isscalar(resolution) else resolution
    if int(w) < 2 or int(h) < 2:
        raise ValueError(f"resolution: expected at least 2 cells per axis, got {resolution}")
    x = np.linspace(ranges[0][0], ranges[0][1], int(w))
    y = np.linspace(ranges[1][1], ranges[1][0], int(h))
    gx, gy = np.meshgrid(x, y)
    states = np.tile(base, (gx.size, 1))
    states[:, i], states[:, j] = gx.ravel(), gy.ravel()
    return x, y, states


def log_policy_slice(
    rec: rr.RecordingStream,
    greedy_fn: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    grid_axes: Sequence[int],
    ranges: Sequence[Sequence[float]],
    fixed_state: np.ndarray,
    time: float | None = None,
    *,
    trial: int | None = None,
    resolution: int | Sequence[int] = 64,
    axis_names: Sequence[str] | None = None,
    action_names: Sequence[str] | None = None,
    q_range: tuple[float, float] | None = None,
    action_limits: Sequence[float] | None = None,
    entity: str = Q_POLICY,
) -> PolicySlice:
    """Evaluate greedy_fn on a grid over state features grid_axes (others at fixed_state) and
    log, at sim_time `time` [s] / trial `trial`:

    - `<entity>/q`: max_a Q as an RGB image (viridis), `<entity>/q_values`: the raw (H, W)
      tensor;
    - `<entity>/greedy/<action>`: each greedy action component as an RGB image (blue negative,
      red positive, symmetric about 0 up to `action_limits[k]`), `<entity>/greedy_values`: the
      raw (H, W, da) tensor;
    - `<entity>/legend`: which feature runs along which image axis, and the colour scales.

    greedy_fn(states (m, ds)) must return (actions (m, da) or (m,), q (m,))."""
    x, y, states = policy_grid(grid_axes, ranges, fixed_state, resolution)
    h, w = len(y), len(x)
    actions, q = greedy_fn(states)
    actions = np.asarray(actions, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    m = len(states)
    if actions.ndim == 1:
        actions = actions[:, None]
    if actions.ndim != 2 or actions.shape[0] != m:
        raise ValueError(f"greedy_fn: actions must have shape ({m}, da), got {actions.shape}")
    if q.shape != (m,):
        raise ValueError(f"greedy_fn: q must have shape ({m},), got {q.shape}")
    if not (np.all(np.isfinite(actions)) and np.all(np.isfinite(q))):
        raise ValueError("greedy_fn: returned non-finite actions or q values")
    da = actions.shape[1]
    feature = [f"s[{k}]" for k in range(len(np.asarray(fixed_state)))]
    if axis_names is not None:
        if len(axis_names) != len(feature):
            raise ValueError(
                f"axis_names: expected {len(feature)} names (the state features), "
                f"got {len(axis_names)}"
            )
        feature = list(axis_names)
    actions_named = list(action_names) if action_names is not None else [f"a{k}" for k in range(da)]
    if len(actions_named) != da:
        raise ValueError(f"action_names: expected {da} names, got {len(actions_named)}")
    limits = (
        np.max(np.abs(actions), axis=0)
        if action_limits is None
        else np.asarray(action_limits, dtype=np.float64)
    )
    if limits.shape != (da,):
        raise ValueError(f"action_limits: expected {da} values, got shape {limits.shape}")
    limits = np.where(limits > 0, limits, 1.0)
    q_grid = q.reshape(h, w)
    a_grid = actions.reshape(h, w, da)
    qmin, qmax = _value_range(q, q_range, "q_range")
    xi, yj = (feature[int(a)] for a in grid_axes)
    log_at(rec, f"{entity}/q", rr.Image(colormap(q_grid, qmin, qmax)), time, trial)
    log_at(
        rec,
        f"{entity}/q_values",
        rr.Tensor(q_grid.astype(np.float32), dim_names=[yj, xi]),
        time,
        trial,
    )
    for k, name in enumerate(actions_named):
        image = colormap(a_grid[:, :, k], -limits[k], limits[k], DIVERGING)
        log_at(rec, f"{entity}/greedy/{name}", rr.Image(image), time, trial)
    log_at(
        rec,
        f"{entity}/greedy_values",
        rr.Tensor(a_grid.astype(np.float32), dim_names=[yj, xi, "action"]),
        time,
        trial,
    )
    fixed = ", ".join(
        f"{feature[k]}={v:.3g}"
        for k, v in enumerate(np.asarray(fixed_state, dtype=np.float64))
        if k not in {int(a) for a in grid_axes}
    )
    legend = (
        f"**Greedy policy slice** ({h}×{w}): columns {xi} from {x[0]:.3g} (left) to "
        f"{x[-1]:.3g} (right); rows {yj} from {y[0]:.3g} (top) to {y[-1]:.3g} (bottom).\n\n"
        f"Fixed: {fixed or '(none)'}.\n\n"
        f"max_a Q: {qmin:.4g} (purple) to {qmax:.4g} (yellow). Greedy "
        + ", ".join(
            f"{n}: -{lim:.3g} (blue) to +{lim:.3g} (red)" for n, lim in zip(actions_named, limits)
        )
        + "."
    )
    log_at(
        rec, f"{entity}/legend", rr.TextDocument(legend, media_type="text/markdown"), time, trial
    )
    return PolicySlice(x=x, y=y, q=q_grid, actions=a_grid)
