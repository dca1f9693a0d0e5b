"""The receivers' message checks (highway_sim.msg_checks): in-bounds messages pass, each
non-finite, absurd or malformed field is named, the bounds written in the .msg files are the
ones enforced, and a learner with non-finite values is refused by save and load."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from highway_sim import msg_checks
from ibrl_msgs.msg import LaneGeometry, Reward, Transition, VehicleState

MSG_DIR = Path(__file__).resolve().parents[1] / "src" / "ibrl_msgs" / "msg"


def good_state() -> VehicleState:
    return VehicleState(dynamics="simple", x=1.0, y=2.0, heading=0.1, speed=25.0)


def good_lane() -> LaneGeometry:
    return LaneGeometry(track="oval", track_length=1000.0, lane_width=3.6, road_half_width=3.0,
                        target_speed=25.0, preview_distance=[0.0, 5.0],
                        preview_curvature=[0.0, 0.001])  # fmt: skip


def test_plausible_messages_pass():
    assert msg_checks.problem(good_state()) == ""
    assert msg_checks.problem(good_lane()) == ""
    assert msg_checks.problem(Reward(step=1, reward=-0.5)) == ""


def test_a_reward_for_a_trials_first_state_is_refused():
    assert "first state" in msg_checks.problem(Reward(step=0, reward=-0.5))


@pytest.mark.parametrize("field,value", [("speed", math.nan), ("x", math.inf),
                                         ("speed", -1.0), ("yaw_rate", 1e308)])  # fmt: skip
def test_bad_state_fields_are_named(field, value):
    msg = good_state()
    setattr(msg, field, value)
    assert field in msg_checks.problem(msg)


def test_structure_problems():
    msg = good_state()
    msg.dynamics = ""
    assert "unknown dynamics" in msg_checks.problem(msg)
    lane = good_lane()
    lane.preview_curvature = [0.0]
    assert "preview arrays" in msg_checks.problem(lane)
    lane = good_lane()
    lane.track = "x" * 100_000
    problem = msg_checks.problem(lane)
    assert "track name" in problem and len(problem) < 200  # a hostile string is not echoed
    assert "truncated" in msg_checks.problem(Reward(reward=0.0, truncated=True, terminal=False))
    t = Transition(state=[0.0, 1.0], action=[0.0], next_state=[0.0])
    assert "next_state" in msg_checks.problem(t)


def test_clamped_commands_are_finite_and_in_bounds():
    assert msg_checks.clamp_command(math.nan, 1.0) == (0.0, 0.0, True)
    s, a, unsafe = msg_checks.clamp_command(5.0, -1e9)
    lo_hi = msg_checks.BOUNDS["VehicleCommand"]
    assert not unsafe and (s, a) == (lo_hi["steering_angle"][1], lo_hi["acceleration"][0])


def test_the_msg_files_document_the_enforced_bounds():
    for kind, fields in msg_checks.BOUNDS.items():
        text = (MSG_DIR / f"{kind}.msg").read_text()
        for name, (lo, hi) in fields.items():
            m = re.search(rf"^\S+\s+{name}\s.*\(accepted: (\S+) \.\. (\S+)\)", text, re.M)
            assert m, f"{kind}.{name}: no '(accepted: lo .. hi)' in {kind}.msg"
            assert (float(m[1]), float(m[2])) == (lo, hi), f"{kind}.{name}"


def test_a_learner_with_non_finite_values_is_refused_by_save_and_load(tmp_path):
    from ibrl_controller.learner import CheckpointError, IBRLLearner, LearnerConfig

    ag = IBRLLearner(1, [-1.0], [1.0], LearnerConfig(), -np.ones(1), np.ones(1), seed=0)
    ag.q.add_instances(np.array([[0.0, 0.0], [0.5, 0.1]]), np.array([-1.0, -2.0]))
    ag.save(tmp_path / "ok.npz")
    ag.q.memory.q[:, ag.q.memory.alive_ids()[0]] = math.nan  # as an overflow would leave it
    with pytest.raises(CheckpointError, match="non-finite or absurd Q value"):
        ag.save(tmp_path / "ok.npz")
    assert IBRLLearner.load(tmp_path / "ok.npz").q.count == 2  # the previous file is intact
    data = dict(np.load(tmp_path / "ok.npz", allow_pickle=False))
    data["memory/q"] = np.where(np.isfinite(data["memory/q"]), data["memory/q"], 0.0)
    data["memory/q"][0, 0] = math.inf
    np.savez(tmp_path / "bad.npz", **data)
    with pytest.raises(CheckpointError, match="non-finite or absurd"):
        IBRLLearner.load(tmp_path / "bad.npz")


def test_absurd_inputs_never_reach_the_learner():
    from ibrl_controller.learner import IBRLLearner, LearnerConfig

    ag = IBRLLearner(1, [-1.0], [1.0], LearnerConfig(), -np.ones(1), np.ones(1), seed=0)
    ag.begin_episode()
    ag.step([0.1], 0.0)
    with pytest.raises(ValueError, match="within"):
        ag.step([0.2], 1e308)
    with pytest.raises(ValueError, match="beyond"):
        ag.step([1e300], -1.0)
    assert ag.q.value_problem() == ""
