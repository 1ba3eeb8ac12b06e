"""The safety package's modules import each other without cycles (api and robust used to import each other)."""

from __future__ import annotations

import ast
from pathlib import Path

import keyrobot.safety

PACKAGE = Path(keyrobot.safety.__file__).parent


def _imports(path: Path) -> set[str]:
    """Modules of keyrobot.safety that ``path`` imports, anywhere in the file (lazy imports count too)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("keyrobot.safety"):
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("keyrobot.safety"))
    return out


def _module(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def test_no_import_cycles_in_the_safety_package():
    modules = {_module(p): p for p in PACKAGE.rglob("*.py")}
    graph = {
        name: {m for m in _imports(path) if m in modules and m != name} for name, path in modules.items()
    }
    graph["keyrobot.safety"] = set()  # the package's lazy __getattr__ loads api on first use, not at import
    assert "keyrobot.safety.api" not in graph["keyrobot.safety.robust"]
    state: dict[str, int] = {}

    def visit(name: str, trail: list[str]) -> None:
        state[name] = 1
        for nxt in graph[name]:
            assert state.get(nxt) != 1, " -> ".join([*trail, name, nxt])
            if nxt not in state:
                visit(nxt, [*trail, name])
        state[name] = 2

    for name in graph:
        if name not in state:
            visit(name, [])
