"""Every node executable refuses parameter names it does not declare, from `-p` and from a
params file: exit status 2 and one message naming them (rclpy alone would ignore them and run
with the defaults)."""

from __future__ import annotations

from pathlib import Path

import pytest
from ament_index_python.packages import get_package_prefix

from ros_harness import assert_each_exits_2_naming

pytestmark = pytest.mark.ros


def executable(package: str, name: str) -> str:
    path = Path(get_package_prefix(package)) / "lib" / package / name
    assert path.is_file(), f"{path} missing: run scripts/setup.sh"
    return str(path)


def test_every_node_refuses_unknown_parameter_names(tmp_path):
    params = tmp_path / "typo.yaml"
    params.write_text("highway_sim_node:\n  ros__parameters:\n    max_trial_tme: 30.0\n")
    cases = {  # name -> (argv, the unknown names)
        "sim -p": ([executable("highway_sim", "highway_sim_node"), "--ros-args", "-p",
                    "spead:=25.0"], ["spead"]),
        "sim file": ([executable("highway_sim", "highway_sim_node"), "--ros-args",
                      "--params-file", str(params)], ["max_trial_tme"]),
        "handcoded": ([executable("highway_sim", "handcoded_controller_node"), "--ros-args",
                       "-p", "gainz_file:=x.yaml"], ["gainz_file"]),
        "tracking": ([executable("highway_sim", "tracking_controller_node"), "--ros-args",
                      "-p", "controler:=idm"], ["controler"]),
        "recorder": ([executable("ibrl_controller", "recorder_node"), "--ros-args", "-p",
                      "topix:=['/a']", "-p", f"output_dir:={tmp_path}"], ["topix"]),
        "planner": ([executable("ibrl_controller", "planner_node"), "--ros-args", "-p",
                     "budget_updatez:=5"], ["budget_updatez"]),
        "controller": ([executable("ibrl_controller", "ibrl_controller_node"), "--ros-args",
                        "-p", "learner.gama:=0.9"], ["learner.gama"]),
    }  # fmt: skip
    assert_each_exits_2_naming({n: (argv, ["unknown parameter", *words])
                                for n, (argv, words) in cases.items()})  # fmt: skip
    assert not list(tmp_path.glob("ibrl_*"))  # the recorder opened no bag
