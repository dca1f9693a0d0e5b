"""Generate docs/parameters.md: every parameter of every node, with unit, default, valid values
and meaning.

    .venv/bin/python scripts/gen_parameters_doc.py          # rewrite docs/parameters.md
    .venv/bin/python scripts/gen_parameters_doc.py --check  # exit 1 if it is out of date

Read from the configuration dataclasses the nodes declare their parameters from (their
fields' highway_sim.validation.param metadata), so the document says what the nodes do
(test/test_controller_params_doc.py checks):
  highway_sim_node      SimConfig + sim_node.NodeOptions
  ibrl_controller_node  ControllerConfig + ControllerNodeOptions, learner.* = the controller's
                        LearnerConfig, supervisor.* = SupervisorConfig
  recorder_node         recorder_node.RecorderOptions
  planner_node          PlannerConfig + planner_node.PlannerNodeOptions
A unit is the leading "[...]" of a description; '-' when it has none. Where a node's parameter
file sets another value than the code's default, the description says so.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import sys
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "parameters.md"
_UNIT = re.compile(r"^\s*\[([^\]]+)\]\s*")


def split_unit(text: str) -> tuple[str, str]:
    m = _UNIT.match(text)
    return (m.group(1), text[m.end() :].strip()) if m else ("-", text.strip())


def fmt_default(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, tuple | list):
        return "[" + ", ".join(fmt_default(v) for v in value) + "]"
    return repr(value)


def file_parameters(name: str) -> dict:
    """The `ros__parameters` of config/<name> (its only node section)."""
    data = yaml.safe_load((REPO / "config" / name).read_text())
    return dict(next(iter(data.values()))["ros__parameters"])


def rows(config, prefix: str = "", exclude=(), file: str | None = None) -> list[tuple]:
    """(name, default, unit, valid values, description) per field of a configuration class
    (or instance: its values are the defaults); `file`: the node's parameter file."""
    from highway_sim.validation import field_specs

    in_file = file_parameters(file) if file else {}
    out = []
    for spec in field_specs(config):
        if spec.name in exclude or spec.kind is None:
            continue
        unit, doc = split_unit(spec.doc)
        name = prefix + spec.name
        if name in in_file and in_file[name] != _plain(spec.default):
            doc += f" (`config/{file}`: `{fmt_default(in_file[name])}`)"
        out.append((name, spec.default, unit, spec.rule, doc))
    return out


def _plain(value):
    return list(value) if isinstance(value, tuple) else value


def table(rows: list[tuple]) -> str:
    out = [
        "| parameter | unit | default | valid values | description |",
        "|---|---|---|---|---|",
    ]
    for name, default, unit, valid, doc in rows:
        default_text = fmt_default(default).replace("|", "\\|")
        cells = (unit, f"`{default_text}`", valid, doc)
        out.append(f"| `{name}` | " + " | ".join(c.replace("|", "/") for c in cells) + " |")
    return "\n".join(out)


def learner_differences() -> str:
    """The learner settings the controller's defaults choose, against LearnerConfig's."""
    from ibrl_controller.controller import ControllerConfig
    from ibrl_controller.learner import LearnerConfig

    own, chosen = LearnerConfig(), ControllerConfig().learner
    names = [f.name for f in dataclasses.fields(own)]
    changed = [n for n in names if getattr(own, n) != getattr(chosen, n)]
    return ", ".join(f"`{n}` {fmt_default(getattr(own, n))}" for n in changed)


NESTED = ("learner", "supervisor")  # ControllerConfig's nested configurations


def render() -> str:
    from highway_sim.config import SimConfig
    from highway_sim.sim_node import NodeOptions
    from ibrl_controller.bag.recorder_node import RecorderOptions
    from ibrl_controller.controller import ControllerConfig, ControllerNodeOptions
    from ibrl_controller.planner_node import PlannerNodeOptions
    from ibrl_controller.planning import PlannerConfig
    from ibrl_controller.supervisor import SupervisorConfig

    parts = [
        "# Parameters",
        "",
        "Every parameter of every node: name, unit, default, valid values and meaning. Generated "
        "from the configuration dataclasses the nodes declare their parameters from, by "
        "`scripts/gen_parameters_doc.py` (do not edit by hand; "
        "`test/test_controller_params_doc.py` fails when this file is out of date); "
        "`ros2 param describe <node> <name>` shows the same description and valid values. Set "
        "them in a ROS 2 parameter file (`--ros-args --params-file config/<node>.yaml`) or one "
        "by one (`-p name:=value`); `ibrl train|run` take `-p name=value` for the controller. A "
        "bad or unknown value stops a node at start with a message naming the parameter.",
        "",
        "## highway_sim_node",
        "",
        "The simulator core (`highway_sim.config.SimConfig`, file `config/highway_sim.yaml`; "
        "`ibrl train` reads the same names):",
        "",
        table(rows(SimConfig, file="highway_sim.yaml")),
        "",
        "The node's own (`highway_sim.sim_node.NodeOptions`):",
        "",
        table(rows(NodeOptions, file="highway_sim.yaml")),
        "",
        "## ibrl_controller_node",
        "",
        "The controller (`ibrl_controller.controller.ControllerConfig`, file "
        "`config/ibrl_controller.yaml`; `ibrl train` reads the same file):",
        "",
        table(rows(ControllerConfig, exclude=NESTED, file="ibrl_controller.yaml")),
        "",
        "The node's own (`ibrl_controller.controller.ControllerNodeOptions`):",
        "",
        table(rows(ControllerNodeOptions, file="ibrl_controller.yaml")),
        "",
        "The learner, as `learner.<name>` (`ibrl_controller.learner.LearnerConfig`, with the "
        "controller's defaults; LearnerConfig's own, also in `config/ibrl_learner.yaml`, differ "
        f"in {learner_differences()}; the mapping to the paper in `docs/learner.md`). "
        "Distances are in kernel units (D² = (x−y)ᵀ Σ (x−y) on scaled inputs):",
        "",
        table(rows(ControllerConfig().learner, prefix="learner.", file="ibrl_controller.yaml")),
        "",
        "The safety supervisor, as `supervisor.<name>` "
        "(`ibrl_controller.supervisor.SupervisorConfig`; off by default):",
        "",
        table(rows(SupervisorConfig, prefix="supervisor.", file="ibrl_controller.yaml")),
        "",
        "## recorder_node",
        "",
        "`ibrl_controller.bag.recorder_node.RecorderOptions`, file `config/recorder.yaml` "
        "(also `use_sim_time`: true stamps messages with /clock time instead of the system "
        "clock):",
        "",
        table(rows(RecorderOptions, file="recorder.yaml")),
        "",
        "## planner_node",
        "",
        "The planner (`ibrl_controller.planning.PlannerConfig`, file `config/planner.yaml`; "
        "`docs/planning.md`):",
        "",
        table(rows(PlannerConfig, file="planner.yaml")),
        "",
        "The node's own (`ibrl_controller.planner_node.PlannerNodeOptions`):",
        "",
        table(rows(PlannerNodeOptions, file="planner.yaml")),
    ]
    return "\n".join(parts) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only compare; exit 1 if stale")
    args = parser.parse_args()
    text = render()
    if args.check:
        fresh = DOC.exists() and DOC.read_text() == text
        print(f"{DOC}: {'up to date' if fresh else 'OUT OF DATE: run ' + sys.argv[0]}")
        return 0 if fresh else 1
    DOC.write_text(text)
    print(f"wrote {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
