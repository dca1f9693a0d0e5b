"""The Gymnasium environment over the simulator core."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import highway_sim.gym_env  # noqa: F401  (registers the ids)


@pytest.mark.parametrize("env_id", ["HighwayLaneFollow-v0", "HighwayLaneFollowAccel-v0"])
def test_env_passes_gymnasium_checker(env_id):
    env = gym.make(env_id, track="winding", speed=25.0, dynamics="simple")
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_seeded_reset_and_episode():
    env = gym.make("HighwayLaneFollow-v0", track="oval", speed=25.0)
    a, _ = env.reset(seed=11)
    b, _ = env.reset(seed=11)
    c, _ = env.reset(seed=12)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert env.observation_space.contains(a) and a.shape == (9,)
    assert a[-2] == pytest.approx(25.0)  # speed
    total, steps = 0.0, 0
    while True:
        _, r, terminated, truncated, info = env.step(np.array([1.0], dtype=np.float32))
        total, steps = total + r, steps + 1
        if terminated or truncated:
            break
    assert terminated and not truncated and r == -10.0  # full lock leaves the road
    assert info["summary"].termination_reason == "off_road"
    assert info["summary"].total_reward == pytest.approx(total)


def test_complex_dynamics_and_bad_action_shape():
    env = gym.make("HighwayLaneFollowAccel-v0", track="figure_eight", speed=20.0,
                   dynamics="complex")  # fmt: skip
    env.reset(seed=0)
    obs, *_ = env.step(np.array([0.0, 1.0], dtype=np.float32))
    assert obs[-2] > 20.0  # accelerating
    with pytest.raises(ValueError, match="action must have shape"):
        env.step(np.zeros(3, dtype=np.float32))
    with pytest.raises(ValueError, match="unknown track"):
        gym.make("HighwayLaneFollow-v0", track="nowhere")
