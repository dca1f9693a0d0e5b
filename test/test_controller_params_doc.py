"""docs/parameters.md is what scripts/gen_parameters_doc.py generates from the code now, and
it lists every parameter each node declares."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
from rclpy.parameter import Parameter

pytestmark = pytest.mark.ros  # starts real rclpy nodes

REPO = Path(__file__).resolve().parents[1]


def _generator():
    path = REPO / "scripts" / "gen_parameters_doc.py"
    spec = importlib.util.spec_from_file_location("gen_parameters_doc", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_parameters_doc_is_up_to_date():
    text = (REPO / "docs" / "parameters.md").read_text()
    assert text == _generator().render(), "run: .venv/bin/python scripts/gen_parameters_doc.py"


def test_every_declared_parameter_is_documented(make_node):
    from highway_sim.sim_node import HighwaySimNode
    from ibrl_controller.controller_node import IBRLControllerNode

    text = (REPO / "docs" / "parameters.md").read_text()
    for cls in (IBRLControllerNode, HighwaySimNode):
        node = make_node(cls, parameter_overrides=[Parameter("max_trials", value=1)]
                         if cls is HighwaySimNode else [])  # fmt: skip
        rclpy_own = ("use_sim_time", "start_type_description_service")
        names = [n for n in node.get_parameters_by_prefix("") if n not in rclpy_own]
        missing = [n for n in names if f"| `{n}` |" not in text]
        assert not missing, f"{cls.__name__}: undocumented {missing}"
