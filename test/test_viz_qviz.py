"""Q-function views: instance memory point cloud coloured by Q and the greedy policy slice."""

from __future__ import annotations

import numpy as np
import pytest

from ibrl_controller.viz import drive, qviz
from ibrl_controller.viz.rrdread import read_rrd
from synthetic_drive import Q_FEATURES, synthetic_greedy, synthetic_memory

pytestmark = pytest.mark.usefixtures("rerun_home")


def record(path, fn):
    rec = drive.new_recording("ibrl-test")
    rec.save(str(path))
    try:
        result = fn(rec)
    finally:
        rec.flush()
        rec.disconnect()
    return result, read_rrd(path)


def unpack_rgb(packed) -> np.ndarray:
    """Rerun's packed 0xRRGGBBAA colours -> (n, 3) uint8."""
    c = np.asarray(packed, dtype=np.uint64)
    return np.stack([(c >> 24) & 255, (c >> 16) & 255, (c >> 8) & 255], axis=1).astype(np.uint8)


def test_colormap_endpoints_and_clipping():
    rgb = qviz.colormap(np.array([-5.0, 0.0, 0.5, 1.0, 9.0]), 0.0, 1.0)
    assert rgb.shape == (5, 3) and rgb.dtype == np.uint8
    np.testing.assert_array_equal(rgb[[0, 1]], qviz.VIRIDIS[[0, 0]])
    np.testing.assert_array_equal(rgb[[3, 4]], qviz.VIRIDIS[[-1, -1]])
    np.testing.assert_array_equal(rgb[2], qviz.VIRIDIS[4])  # the middle anchor
    assert np.all(qviz.colormap(np.ones(3), 1.0, 1.0) == qviz.colormap(np.array([0.5]), 0, 1))


def test_q_memory_points3d_in_the_chosen_axes_coloured_by_q(tmp_path):
    X, Q = synthetic_memory(300, seed=5)
    axes = (0, 1, 3)
    out, rrd = record(
        tmp_path / "m.rrd", lambda rec: qviz.log_q_memory(rec, X, Q, Q_FEATURES, axes, 2.5, trial=4)
    )
    points = rrd["q/memory"]
    assert points.rows == 1
    np.testing.assert_allclose(points.times("sim_time"), [2.5])
    np.testing.assert_array_equal(points.times("trial"), [4])
    positions = np.array(points.columns["Points3D:positions"][0])
    assert positions.shape == (300, 3)
    np.testing.assert_allclose(positions, X[:, axes], rtol=1e-6, atol=1e-6)
    colors = unpack_rgb(points.columns["Points3D:colors"][0])
    np.testing.assert_array_equal(colors, out["colors"])
    np.testing.assert_array_equal(colors[np.argmax(Q)], qviz.VIRIDIS[-1])
    np.testing.assert_array_equal(colors[np.argmin(Q)], qviz.VIRIDIS[0])
    labels = rrd["q/memory/axes"].columns["Arrows3D:labels"][0]
    assert [lab.split(" ")[0] for lab in labels] == ["lateral_offset", "heading_error", "steering"]


def test_q_memory_two_axes_gives_points2d_and_fixed_q_range(tmp_path):
    X, Q = synthetic_memory(50, seed=6)
    _, rrd = record(
        tmp_path / "m2.rrd",
        lambda rec: qviz.log_q_memory(rec, X, Q, ["e", "psi"], (0, 1), 1.0, q_range=(-1e6, 1e6)),
    )
    positions = np.array(rrd["q/memory"].columns["Points2D:positions"][0])
    assert positions.shape == (50, 2)
    colors = unpack_rgb(rrd["q/memory"].columns["Points2D:colors"][0])
    assert len({tuple(c) for c in colors}) <= 2  # a huge fixed range maps all Q to mid-scale


@pytest.mark.parametrize(
    ("X", "Q", "names", "axes", "match"),
    [
        (np.zeros((4, 3)), np.zeros(3), ["a", "b", "c"], (0, 1, 2), "Q: expected shape"),
        (np.zeros(4), np.zeros(4), ["a"], (0, 1), "X: expected"),
        (np.zeros((4, 3)), np.zeros(4), ["a", "b", "c"], (0, 0, 1), "distinct"),
        (np.zeros((4, 3)), np.zeros(4), ["a", "b", "c"], (0, 1, 5), "indices"),
        (np.zeros((4, 3)), np.zeros(4), ["a", "b"], (0, 1, 2), "axis_names"),
        (np.zeros((4, 3)), np.array([0, np.nan, 0, 0]), ["a", "b", "c"], (0, 1, 2), "finite"),
    ],
)
def test_q_memory_rejects_bad_input(tmp_path, X, Q, names, axes, match):
    rec = drive.new_recording("ibrl-test")
    rec.save(str(tmp_path / "bad.rrd"))
    with pytest.raises(ValueError, match=match):
        qviz.log_q_memory(rec, X, Q, names, axes, 0.0)
    rec.disconnect()


def test_policy_slice_images_and_tensors_match_the_greedy_function(tmp_path):
    calls = []

    def greedy(states):
        calls.append(states.copy())
        return synthetic_greedy(states)

    fixed = np.array([0.0, 0.0, 0.025])
    ranges = ((-2.0, 2.0), (-0.4, 0.4))
    sl, rrd = record(
        tmp_path / "p.rrd",
        lambda rec: qviz.log_policy_slice(
            rec,
            greedy,
            (0, 1),
            ranges,
            fixed,
            3.0,
            trial=2,
            resolution=(20, 12),
            axis_names=Q_FEATURES[:3],
            action_names=["steering"],
        ),
    )
    assert len(calls) == 1 and calls[0].shape == (240, 3)  # one batched call
    np.testing.assert_array_equal(calls[0][:, 2], 0.025)  # other features held fixed
    assert sl.q.shape == (12, 20) and sl.actions.shape == (12, 20, 1)
    assert sl.y[0] == 0.4 and sl.y[-1] == -0.4 and sl.x[0] == -2.0  # top row = high psi
    gx, gy = np.meshgrid(sl.x, sl.y)
    expect_a, expect_q = synthetic_greedy(np.c_[gx.ravel(), gy.ravel(), np.full(240, 0.025)])
    np.testing.assert_allclose(sl.q, expect_q.reshape(12, 20))
    np.testing.assert_allclose(sl.actions[:, :, 0], expect_a.reshape(12, 20))
    fmt = rrd["q/policy/q"].columns["Image:format"][0][0]
    assert (fmt["width"], fmt["height"]) == (20, 12)
    assert len(rrd["q/policy/q"].columns["Image:buffer"][0][0]) == 20 * 12 * 3
    tensor = rrd["q/policy/q_values"].columns["Tensor:data"][0][0]
    assert tensor["shape"] == [12, 20] and tensor["names"] == ["heading_error", "lateral_offset"]
    np.testing.assert_allclose(np.array(tensor["buffer"]).reshape(12, 20), sl.q, rtol=1e-6)
    greedy_tensor = rrd["q/policy/greedy_values"].columns["Tensor:data"][0][0]
    assert greedy_tensor["shape"] == [12, 20, 1]
    assert "q/policy/greedy/steering" in rrd
    np.testing.assert_array_equal(rrd["q/policy/q"].times("trial"), [2])
    legend = rrd["q/policy/legend"].columns["TextDocument:text"][0][0]
    assert "curvature=0.025" in legend


def test_policy_slice_rejects_bad_input(tmp_path):
    rec = drive.new_recording("ibrl-test")
    rec.save(str(tmp_path / "bad.rrd"))
    good = ((-1, 1), (-1, 1))
    with pytest.raises(ValueError, match="grid_axes"):
        qviz.log_policy_slice(rec, synthetic_greedy, (0, 0), good, np.zeros(3))
    with pytest.raises(ValueError, match="ranges"):
        qviz.log_policy_slice(rec, synthetic_greedy, (0, 1), ((1, -1), (0, 1)), np.zeros(3))
    with pytest.raises(ValueError, match="q must have shape"):
        qviz.log_policy_slice(
            rec, lambda s: (np.zeros(len(s)), np.zeros(3)), (0, 1), good, np.zeros(3)
        )
    with pytest.raises(ValueError, match="non-finite"):
        qviz.log_policy_slice(
            rec, lambda s: (np.zeros(len(s)), np.full(len(s), np.inf)), (0, 1), good, np.zeros(3)
        )
    with pytest.raises(ValueError, match="axis_names"):
        qviz.log_policy_slice(rec, synthetic_greedy, (0, 1), good, np.zeros(3), axis_names=["e"])
    rec.disconnect()
