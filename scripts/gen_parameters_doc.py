"""Generate docs/parameters.md: every parameter of every node, with unit, default and meaning.

    .venv/bin/python scripts/gen_parameters_doc.py          # rewrite docs/parameters.md
    .venv/bin/python scripts/gen_parameters_doc.py --check  # exit 1 if it is out of date

Read from the code, so the document stays true (test/test_controller_params_doc.py checks):
  highway_sim_node      SimConfig fields (their metadata) + sim_node.NODE_PARAMETERS
  ibrl_controller_node  ControllerConfig fields + controller.NODE_PARAMETERS +
                        learner.* = LearnerConfig fields (the comment on each field's line),
                        supervisor.* = SupervisorConfig fields
  recorder_node         config/recorder.yaml (its comments)
  planner_node          config/planner.yaml (its comments), when present
A unit is the leading "[...]" of a description; '-' when it has none.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import re
import sys
from pathlib import Path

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


def field_comments(cls) -> dict[str, str]:
    """name -> the comment on the line declaring the field (`name: type = default  # ...`)."""
    out = {}
    for line in inspect.getsource(cls).splitlines():
        m = re.match(r"\s+(\w+): [^=]+=.*?#\s*(.*)$", line)
        if m:
            out[m.group(1)] = m.group(2).strip()
    return out


def dataclass_rows(cls, prefix: str = "", exclude=(), doc_of=None) -> list[tuple]:
    comments = field_comments(cls)
    rows = []
    for f in dataclasses.fields(cls):
        if f.name in exclude:
            continue
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        doc = doc_of(f) if doc_of else comments.get(f.name, "")
        rows.append((prefix + f.name, default, *split_unit(doc)))
    return rows


def node_rows(params: dict) -> list[tuple]:
    return [(name, default, *split_unit(doc)) for name, (default, doc) in params.items()]


_SUFFIX_UNITS = {"_s": "s", "_mb": "MB", "_kb": "KiB"}


def yaml_rows(path: Path) -> list[tuple]:
    """Scalar and list parameters of a ROS parameter file, described by their comments
    (the one on the line, else the comment block above; later keys of a block say so)."""
    import yaml

    data = yaml.safe_load(path.read_text())
    params = next(iter(data.values()))["ros__parameters"]
    notes, pending, in_block = {}, [], False
    for line in path.read_text().splitlines():
        stripped = line.strip()
        if stripped.startswith("#"):
            pending.append(stripped.lstrip("# ").strip())
            in_block = False
            continue
        m = re.match(r"\s+(\w[\w.]*):(.*?)(?:\s#\s*(.*))?$", line)
        if m and m.group(1) in params:
            notes[m.group(1)] = m.group(3) or " ".join(pending) or ("as above" if in_block else "")
            in_block = bool(pending) or in_block
        if stripped:
            pending = []
    rows = []
    for name, value in params.items():
        unit, doc = split_unit(notes.get(name, ""))
        suffix = next((u for s, u in _SUFFIX_UNITS.items() if name.endswith(s)), "-")
        rows.append((name, value, unit if unit != "-" else suffix, doc))
    return rows


def table(rows: list[tuple]) -> str:
    out = ["| parameter | unit | default | description |", "|---|---|---|---|"]
    for name, default, unit, doc in rows:
        default_text = fmt_default(default).replace("|", "\\|")
        out.append(f"| `{name}` | {unit} | `{default_text}` | {doc.replace('|', '/')} |")
    return "\n".join(out)


def render() -> str:
    from highway_sim.config import SimConfig
    from highway_sim.sim_node import NODE_PARAMETERS as SIM_NODE
    from ibrl_controller.controller import NODE_PARAMETERS as CONTROLLER_NODE
    from ibrl_controller.controller import ControllerConfig
    from ibrl_controller.learner import LearnerConfig
    from ibrl_controller.supervisor import SupervisorConfig

    parts = [
        "# Parameters",
        "",
        "Every parameter of every node: name, unit, default and meaning. Generated from the code "
        "by `scripts/gen_parameters_doc.py` (do not edit by hand; "
        "`test/test_controller_params_doc.py` fails when this file is out of date). Set them "
        "in a ROS 2 parameter file (`--ros-args --params-file config/<node>.yaml`) or one by "
        "one (`-p name:=value`); `ibrl train|run` take `-p name=value` for the controller. A "
        "bad or unknown value stops a node at start with a message naming the parameter.",
        "",
        "## highway_sim_node",
        "",
        "The simulator core (`highway_sim.config.SimConfig`, file `config/highway_sim.yaml`; "
        "`ibrl train` reads the same names):",
        "",
        table(dataclass_rows(SimConfig, doc_of=lambda f: f.metadata.get("doc", ""))),
        "",
        "The node's own (`highway_sim.sim_node.NODE_PARAMETERS`):",
        "",
        table(node_rows(SIM_NODE)),
        "",
        "## ibrl_controller_node",
        "",
        "The controller (`ibrl_controller.controller.ControllerConfig`, file "
        "`config/ibrl_controller.yaml`; `ibrl train` reads the same file):",
        "",
        table(dataclass_rows(ControllerConfig, exclude=("learner", "supervisor"))),
        "",
        "The node's own (`ibrl_controller.controller.NODE_PARAMETERS`):",
        "",
        table(node_rows(CONTROLLER_NODE)),
        "",
        "The learner, as `learner.<name>` (`ibrl_controller.learner.LearnerConfig`; defaults "
        "also in `config/ibrl_learner.yaml`, the mapping to the paper in `docs/learner.md`). "
        "Distances are in kernel units (D² = (x−y)ᵀ Σ (x−y) on scaled inputs):",
        "",
        table(dataclass_rows(LearnerConfig, prefix="learner.")),
        "",
        "The safety supervisor, as `supervisor.<name>` "
        "(`ibrl_controller.supervisor.SupervisorConfig`; off by default):",
        "",
        table(dataclass_rows(SupervisorConfig, prefix="supervisor.")),
    ]
    for node, file in (("recorder_node", "recorder.yaml"), ("planner_node", "planner.yaml")):
        path = REPO / "config" / file
        if path.exists():
            parts += ["", f"## {node}", "", f"From `config/{file}`:", "", table(yaml_rows(path))]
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
