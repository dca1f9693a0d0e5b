"""The learner's modules (one concept each) import each other without a cycle, type-only
imports included, so each can be read and tested on its own."""

from __future__ import annotations

import ast
from pathlib import Path

LEARNER = Path(__file__).resolve().parents[1] / "src/ibrl_controller/ibrl_controller/learner"


def _imports(path: Path) -> set[str]:
    """The sibling modules `path` imports (relative imports of the learner package)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            out |= {node.module.split(".")[0]} if node.module else {a.name for a in node.names}
    return out


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of `graph` (module -> imported modules), or None."""
    state: dict[str, int] = {}  # 1 on the current path, 2 done

    def visit(node: str, path: list[str]) -> list[str] | None:
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*path[path.index(nxt) :], nxt]  # on the path: the cycle closes here
            if nxt in graph and state.get(nxt) is None and (found := visit(nxt, [*path, nxt])):
                return found
        state[node] = 2
        return None

    for start in sorted(graph):
        if state.get(start) is None and (found := visit(start, [start])):
            return found
    return None


def test_the_learner_has_no_import_cycle():
    graph = {p.stem: _imports(p) for p in LEARNER.glob("*.py") if p.stem != "__init__"}
    assert len(graph) > 15 and graph["q_function"] >= {"argsup", "size_bound"}
    assert _cycle(graph) is None, _cycle(graph)


def test_the_cycle_finder_finds_one():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None
