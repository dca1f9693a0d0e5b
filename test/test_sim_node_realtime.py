"""highway_sim_node in realtime mode, in-process over real DDS: wall-clock rate, coasting
after a command timeout (and on non-finite commands), recovery when commands return."""

from __future__ import annotations

import itertools
import math
import time

import pytest
from test_sim_node import ScriptedController, params

from highway_sim.sim_node import HighwaySimNode
from ros_harness import spin_for

pytestmark = pytest.mark.ros

DT = 0.05
TIMEOUT = 0.3


@pytest.fixture
def rig(make_node, spin_until):
    """A listener (answers nothing) and a realtime simulator on the simple model."""
    listener = ScriptedController(make_node("realtime_listener"), command=None)
    sim = make_node(
        HighwaySimNode,
        parameter_overrides=params(
            mode="realtime", dt=DT, command_timeout=TIMEOUT, max_trial_time=60.0, track="straight"
        ),
    )
    assert spin_until(lambda: len(listener.states) > 0, 10.0)
    return listener, sim


def stream(executor, listener, seconds: float, command) -> None:
    """Publish `command` about every dt/2 while spinning for `seconds`."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        listener.send(0, 0, *command)
        spin_for(executor, DT / 2)


def test_states_come_at_about_one_per_dt_of_wall_time(rig, executor):
    listener, _ = rig
    n0, t0 = len(listener.states), time.monotonic()
    spin_for(executor, 1.0)
    rate = (len(listener.states) - n0) / (time.monotonic() - t0)
    assert 0.5 / DT <= rate <= 1.3 / DT, rate  # a loaded 2-core machine may skip some ticks
    times = [s.trial_time for s in listener.states]
    steps = [s.step for s in listener.states]
    assert steps == list(range(steps[0], steps[0] + len(steps)))  # one state per tick, in order
    assert all(abs(b - a - DT) < 1e-9 for a, b in itertools.pairwise(times))


def test_timeout_coasts_straight_until_commands_return(rig, executor, spin_until):
    listener, sim = rig
    stream(executor, listener, 0.5, (0.01, 0.5))
    following = listener.states[-1]
    assert (following.steering_angle, following.acceleration) == (0.01, 0.5)
    # commands stop: after command_timeout the car steers straight and coasts
    n_before = len(listener.states)
    assert spin_until(lambda: listener.states[-1].steering_angle == 0.0, 5 * TIMEOUT)
    assert sim.coasting
    spin_for(executor, 0.3)
    coasting = [s for s in listener.states[n_before:] if s.steering_angle == 0.0]
    assert len(coasting) >= 3
    assert all(s.acceleration == 0.0 for s in coasting)
    assert len({s.speed for s in coasting}) == 1  # simple model, zero acceleration: constant
    assert coasting[0].speed > 25.0  # it had accelerated before the timeout
    # commands return: followed again at once
    stream(executor, listener, 0.3, (-0.02, -1.0))
    back = listener.states[-1]
    assert (back.steering_angle, back.acceleration) == (-0.02, -1.0)
    assert not sim.coasting


def test_non_finite_commands_count_as_no_command(rig, executor, spin_until):
    listener, sim = rig
    stream(executor, listener, 0.3, (0.01, 0.0))
    assert listener.states[-1].steering_angle == 0.01
    end = time.monotonic() + 1.0
    while time.monotonic() < end and listener.states[-1].steering_angle != 0.0:
        listener.send(0, 0, math.nan, 0.0)  # a steady stream of garbage
        spin_for(executor, DT / 2)
    assert listener.states[-1].steering_angle == 0.0 and sim.coasting
    assert all(math.isfinite(s.x) and math.isfinite(s.heading) for s in listener.states)
