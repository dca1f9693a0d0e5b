"""LiveViz: a short synthetic control loop in mode 'save' writes a valid recording with the same
content as converting the equivalent bag; bad arguments are refused."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

from ibrl_controller.viz import drive
from ibrl_controller.viz.convert import convert_bag
from ibrl_controller.viz.live import LiveViz, rerun_executable
from ibrl_controller.viz.rrdread import read_rrd
from synthetic_drive import (
    Q_FEATURES,
    synthesize_drive,
    synthetic_greedy,
    synthetic_memory,
    write_bag,
)

SCALARS = "Scalars:scalars"


pytestmark = pytest.mark.usefixtures("rerun_home")


def drive_loop(viz: LiveViz, data) -> None:
    """Feed a synthetic drive to the logger the way the stack would, step by step."""
    r, s, tr = data.road, data.step, data.trial
    viz.log_road(r.centre, r.left, r.right, sim_time=0.0)
    ends = {int(k): i for i, k in enumerate(tr["trial"])}
    for i in range(len(s["sim_time"])):
        t, k, n = float(s["sim_time"][i]), int(s["trial"][i]), int(s["step"][i])
        viz.log_step(
            t,
            k,
            n,
            x=s["x"][i],
            y=s["y"][i],
            heading=s["heading"][i],
            speed=s["speed"][i],
            lateral_offset=s["lateral_offset"][i],
            heading_error=s["heading_error"][i],
            steering=s["steering_angle"][i],
            steering_command=s["steering_command"][i],
            reward=None if n == 0 else s["reward"][i],
            target_speed=s["target_speed"][i],
        )
        if i % 10 == 0:
            viz.log_learner(t, k, instances=i, td_error=0.1 * i, epsilon=0.1, step_time=1e-4)
            viz.log_planner(t, updates=2 * i, queue_length=3, model_error=0.2, budget_used=0.5)
        last_of_trial = i + 1 == len(s["sim_time"]) or s["trial"][i + 1] != k
        if last_of_trial:
            j = ends[k]
            viz.log_trial(
                k,
                t,
                float(tr["total_reward"][j]),
                str(tr["termination_reason"][j]),
                steps=int(tr["steps"][j]),
                duration=float(tr["duration"][j]),
            )
            X, Q = synthetic_memory(200, seed=k)
            viz.log_q_memory(X, Q, Q_FEATURES, (0, 1, 3), sim_time=t, trial=k)
            viz.log_policy_slice(
                synthetic_greedy,
                (0, 1),
                ((-2, 2), (-0.5, 0.5)),
                np.zeros(3),
                sim_time=t,
                trial=k,
                resolution=16,
            )


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("viz_live")
    data = synthesize_drive(n_trials=2, steps_per_trial=150, seed=4)
    with LiveViz(mode="save", path=tmp / "live.rrd", flush_steps=50) as viz:
        drive_loop(viz, data)
    write_bag(tmp / "bag", data)
    convert_bag(tmp / "bag", tmp / "bag.rrd")
    return data, viz, read_rrd(tmp / "live.rrd"), read_rrd(tmp / "bag.rrd"), tmp


def scalars(entity) -> np.ndarray:
    return np.array([v[0] for v in entity.columns[SCALARS]])


def test_live_save_writes_a_verified_recording(live):
    data, viz, _, _, tmp = live
    assert viz.flushes >= len(data.step["sim_time"]) // 50
    result = subprocess.run(
        [rerun_executable(), "rrd", "verify", str(tmp / "live.rrd")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stderr


def test_live_steps_arrive_in_batches_with_every_value(live):
    data, viz, rrd, _, _ = live
    s = data.step
    assert viz.steps_logged == len(s["sim_time"])
    np.testing.assert_array_equal(scalars(rrd["plots/lateral_offset"]), s["lateral_offset"])
    np.testing.assert_allclose(rrd["plots/lateral_offset"].times("sim_time"), s["sim_time"])
    np.testing.assert_array_equal(scalars(rrd["plots/steering/command"]), s["steering_command"])
    np.testing.assert_array_equal(scalars(rrd["plots/reward"]), s["reward"][s["step"] > 0])
    assert rrd[drive.VEHICLE].rows == len(s["sim_time"])
    assert rrd["learner/instances"].rows == len(range(0, len(s["sim_time"]), 10))
    assert rrd["planner/updates"].rows == rrd["learner/instances"].rows
    assert rrd["trials/total_reward"].rows == len(data.trial["trial"])


def test_live_matches_the_bag_conversion(live):
    """Same drive, two paths (per-step calls with batched flushes vs one bag): same entities."""
    _, _, rrd, from_bag, _ = live
    for name in (
        "plots/lateral_offset",
        "plots/heading_error",
        "plots/speed/target",
        "trials/total_reward",
    ):
        np.testing.assert_allclose(scalars(rrd[name]), scalars(from_bag[name]), err_msg=name)
    for name in (drive.TRAIL, drive.TRIAL_PATH):
        assert rrd[name].rows == from_bag[name].rows, name
        live_strips = rrd[name].columns["LineStrips2D:strips"]
        bag_strips = from_bag[name].columns["LineStrips2D:strips"]
        for a, b in zip(live_strips, bag_strips):
            np.testing.assert_allclose(np.array(a[0]), np.array(b[0]), err_msg=name)
    assert rrd[drive.ROAD_CENTRE].rows == 1


def test_live_q_views_are_logged_per_trial(live):
    data, _, rrd, _, _ = live
    memory = rrd["q/memory"]
    assert memory.rows == len(data.trial["trial"])
    assert [len(p) for p in memory.columns["Points3D:positions"]] == [200, 200]
    np.testing.assert_array_equal(memory.times("trial"), data.trial["trial"])
    fmt = rrd["q/policy/q"].columns["Image:format"][0][0]
    assert (fmt["width"], fmt["height"]) == (16, 16)


def test_live_refuses_bad_arguments(tmp_path, monkeypatch):
    with pytest.raises(ValueError, match="mode"):
        LiveViz(mode="window")
    with pytest.raises(ValueError, match="path"):
        LiveViz(mode="save")
    with pytest.raises(ValueError, match=r"\.rrd"):
        LiveViz(mode="save", path=tmp_path / "x.mcap")
    with pytest.raises(ValueError, match="flush"):
        LiveViz(mode="save", path=tmp_path / "x.rrd", flush_steps=0)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(RuntimeError, match="no display"):
        LiveViz(mode="spawn")


def test_live_close_is_idempotent_and_flushes_the_tail(tmp_path):
    viz = LiveViz(mode="save", path=tmp_path / "tail.rrd", flush_steps=1000, flush_interval=60)
    for i in range(7):
        viz.log_step(
            0.05 * i,
            0,
            i,
            x=i,
            y=0.0,
            heading=0.0,
            speed=1.0,
            lateral_offset=0.1 * i,
            heading_error=0.0,
            steering=0.0,
        )
    assert viz.flushes == 0  # still buffered
    viz.close()
    viz.close()
    rrd = read_rrd(tmp_path / "tail.rrd")
    np.testing.assert_allclose(scalars(rrd["plots/lateral_offset"]), 0.1 * np.arange(7))
    assert "plots/reward" not in rrd or rrd["plots/reward"].rows == 0
    assert rrd[drive.TRIAL_PATH].rows == 1  # the unfinished trial's path is written at close
