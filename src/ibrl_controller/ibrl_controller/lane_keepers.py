"""Lane keepers: the reference controllers the controller composes, loaded by name as plugins.

The supervisor's fallback and the hand-coded steering beside a learned throttle are lane
keepers. The controller package names them and never imports a simulator module for them:
a package offers one under the entry-point group `ibrl_controller.lane_keepers` (highway_sim
offers handcoded, stanley, pure_pursuit and lqr in its setup.py), the way pluginlib loads a
nav2 controller by name. A lane keeper is built without arguments and turns an observation
into a command.
"""

from __future__ import annotations

from importlib.metadata import entry_points
from typing import Protocol

from highway_sim.observation import Observation

GROUP = "ibrl_controller.lane_keepers"


class LaneKeeper(Protocol):
    """What the controller needs of a reference controller."""

    def command(self, obs: Observation) -> tuple[float, float]:
        """(steering angle [rad], acceleration [m/s^2]) for this observation."""
        ...


def available() -> tuple[str, ...]:
    """Names of the installed lane keepers, sorted."""
    return tuple(sorted({ep.name for ep in entry_points(group=GROUP)}))


def check_name(name: str, what: str) -> None:
    """Raise a one-line ValueError unless `name` is an installed lane keeper."""
    names = available()
    if name not in names:
        offered = ", ".join(names) or f"none offer {GROUP}; scripts/setup.sh installs them"
        raise ValueError(f"{what}={name!r}: not an installed lane keeper (installed: {offered})")


def load(name: str, what: str = "lane keeper") -> LaneKeeper:
    """A new lane keeper by plugin name; `what` names the parameter in the error."""
    check_name(name, what)
    (ep,) = [ep for ep in entry_points(group=GROUP) if ep.name == name][:1]
    keeper = ep.load()()
    if not callable(getattr(keeper, "command", None)):
        raise TypeError(f"{what}={name!r}: {ep.value} has no command(obs) method")
    return keeper
