"""The controller composes reference controllers by plugin name (lane_keepers), never by
importing the simulator's controller modules; an unknown name is refused in one line."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from highway_sim.classic import StanleyController
from highway_sim.handcoded import HandcodedController
from highway_sim.simulator import SimConfig, Simulator
from ibrl_controller import lane_keepers
from ibrl_controller.controller import ControllerConfig, ControllerCore
from ibrl_controller.features import TRACKING_FEATURES
from ibrl_controller.supervisor import SupervisorConfig

CONTROLLER = Path(__file__).resolve().parents[1] / "src/ibrl_controller/ibrl_controller"
# the runtime controller: what a vehicle would run (the offline evaluation and CLI tools drive
# the simulator and may use its controllers)
RUNTIME = ("controller.py", "controller_node.py", "supervisor.py", "lane_keepers.py", "features.py")
SIM_CONTROLLERS = {"highway_sim.handcoded", "highway_sim.classic", "highway_sim.tune"}


def _imported_modules(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
    return out


def test_the_runtime_controller_imports_no_simulator_controller():
    for name in RUNTIME:
        found = _imported_modules(CONTROLLER / name) & SIM_CONTROLLERS
        assert not found, f"{name} imports {found}"


def test_the_import_check_sees_a_local_import(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("def f():\n    from highway_sim.handcoded import HandcodedController\n")
    assert _imported_modules(f) & SIM_CONTROLLERS == {"highway_sim.handcoded"}


def test_the_simulator_offers_its_reference_controllers():
    assert set(lane_keepers.available()) >= {"handcoded", "stanley", "pure_pursuit", "lqr"}
    assert isinstance(lane_keepers.load("handcoded"), HandcodedController)
    assert isinstance(lane_keepers.load("stanley"), StanleyController)


def test_a_loaded_lane_keeper_drives_like_the_class_itself():
    obs = Simulator(SimConfig(track="winding", dynamics="complex", speed=20.0), seed=0).reset()
    for name, cls in (("handcoded", HandcodedController), ("stanley", StanleyController)):
        assert lane_keepers.load(name).command(obs) == cls().command(obs)


def test_an_unknown_lane_keeper_is_refused_with_the_installed_names():
    with pytest.raises(ValueError, match=r"supervisor.fallback='pilot'.*installed: .*handcoded"):
        SupervisorConfig(fallback="pilot")
    with pytest.raises(ValueError, match="not an installed lane keeper"):
        lane_keepers.load("pilot")


def test_handcoded_steering_and_a_stanley_fallback_are_built_by_name():
    sup = SupervisorConfig(enabled=True, fallback="stanley")
    cfg = ControllerConfig(steering="handcoded", throttle="learned", features=TRACKING_FEATURES,
                           supervisor=sup)  # fmt: skip
    core = ControllerCore(cfg)
    assert isinstance(core.lane_keeper, HandcodedController)
    assert isinstance(core.supervisor.fallback, StanleyController)
