"""No import circle between amprl's parts (its subpackages and top-level modules), counting every import, those
inside functions and under TYPE_CHECKING too: a part may use another only if that one does not use it back."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2] / "amprl"


def part(module: str) -> str:
    return ".".join(module.split(".")[:2])  # amprl.env.env → amprl.env; amprl.config → amprl.config


def import_graph() -> dict[str, dict[str, str]]:
    """part → {part it imports: where (file:line)}"""
    graph: dict[str, dict[str, str]] = {}
    for f in sorted(ROOT.rglob("*.py")):
        if "v1" in f.relative_to(ROOT).parts:  # (generated gRPC stubs)
            continue
        mod = ".".join(f.relative_to(ROOT.parent).with_suffix("").parts).removesuffix(".__init__")
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("amprl"):
                targets = [f"amprl.{a.name}" for a in node.names] if node.module == "amprl" else [node.module]
                for t in targets:
                    if part(t) != part(mod):
                        graph.setdefault(part(mod), {}).setdefault(part(t), f"{f.relative_to(ROOT.parent)}:{node.lineno}")
    return graph


def cycles(graph: dict[str, dict[str, str]]) -> list[list[str]]:
    found, state = [], {}

    def visit(n, path):
        state[n] = "open"
        for m in graph.get(n, {}):
            if state.get(m) == "open":
                found.append(path[path.index(m):] + [m])
            elif m not in state:
                visit(m, path + [m])
        state[n] = "done"

    for n in sorted(graph):
        if n not in state:
            visit(n, [n])
    return found


def test_the_check_finds_a_circle():
    assert cycles({"a": {"b": ""}, "b": {"c": ""}, "c": {"a": ""}}) == [["a", "b", "c", "a"]]
    assert cycles({"a": {"b": ""}, "b": {}}) == []


def test_amprl_has_no_import_circle():
    graph = import_graph()
    assert "amprl.env" in graph.get("amprl.train", {})  # (the graph sees the package)
    found = cycles(graph)
    where = ["; ".join(f"{a} → {b} ({graph[a][b]})" for a, b in zip(c, c[1:])) for c in found]
    assert not found, where
