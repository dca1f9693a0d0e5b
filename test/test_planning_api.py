"""The planning seam (ibrl_controller.learner.planning_api): planning imports nothing of the
learner or the controller but that module, and the learner provides every member it names."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np

from ibrl_controller.learner import IBRLLearner, LearnerConfig
from ibrl_controller.learner.planning_api import (
    PlanningLearner,
    PlanningLearnerConfig,
    PlanningLearnerStats,
    PlanningMemory,
    PlanningQ,
    PlanningQConfig,
    PlanningSearch,
)

PLANNING = Path(__file__).resolve().parents[1] / "src/ibrl_controller/ibrl_controller/planning"


def _imported_modules(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = "ibrl_controller" if node.level == 2 else ("." if node.level == 1 else "")
            out.add(f"{base}.{node.module}" if node.level == 2 else (node.module or base))
        elif isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
    return out


def test_planning_reaches_the_learner_only_through_the_planning_api():
    for path in sorted(PLANNING.glob("*.py")):
        project = {m for m in _imported_modules(path) if m.startswith("ibrl_controller")}
        assert project <= {"ibrl_controller.learner.planning_api"}, (path.name, project)


def test_the_learner_provides_what_planning_reads():
    learner = IBRLLearner(2, [-1.0], [1.0], LearnerConfig(), seed=0)
    learner.step(np.zeros(2), 0.0)
    assert isinstance(learner, PlanningLearner)
    assert isinstance(learner.q, PlanningQ)
    assert isinstance(learner.q.memory, PlanningMemory)
    assert isinstance(learner.q.search, PlanningSearch)
    assert isinstance(learner.cfg, PlanningLearnerConfig)
    assert isinstance(learner.q.cfg, PlanningQConfig)
    assert isinstance(learner.stats, PlanningLearnerStats)


def _members(protocol) -> set[str]:
    names = set(getattr(protocol, "__annotations__", {}))
    return names | {n for n in vars(protocol) if not n.startswith("_")}


def test_planning_reads_only_what_the_protocols_name():
    """Every attribute planning reads of a `q`, `mem`/`memory`, `search` or `learner` object is
    a member of the matching protocol (a narrow seam, checked on the source)."""
    seam = {
        "q": _members(PlanningQ),
        "mem": _members(PlanningMemory),
        "memory": _members(PlanningMemory),
        "search": _members(PlanningSearch),
        "learner": _members(PlanningLearner),
    }
    outside, seen = set(), 0
    for path in sorted(PLANNING.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.Attribute):
                continue
            owner = node.value
            name = owner.id if isinstance(owner, ast.Name) else getattr(owner, "attr", None)
            seen += name in seam
            if name in seam and node.attr not in seam[name]:
                outside.add((path.name, name, node.attr))
    assert seen > 50  # the scan sees planning's reads (not vacuous)
    assert not outside, sorted(outside)
