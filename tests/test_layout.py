"""The package's layers: no import circles, and no import from a lower layer to a higher one.

Read from the package's own source with ``ast`` (every import, module-level or inside a function),
so the test needs nothing to be importable.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

from conftest import REPO


#: bottom to top; a module may import its own layer (without circles) and the layers below it
LAYERS = {"errors": 0, "files": 0, "world": 1, "policy": 2, "report": 3, "envs": 4, "learn": 5, "baselines": 6, "sweep": 6,
          "evaluation": 6, "cli": 7, "__main__": 7, "__init__": 7}


def _module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules(root: Path) -> dict[str, Path]:
    return {_module_name(p, root): p for p in (root / "torchnav").rglob("*.py")}


def _imports(path: Path, mods: dict[str, Path]) -> set[str]:
    """The torchnav modules ``path`` imports (``from torchnav.world import kernels`` -> the module
    ``torchnav.world.kernels``; ``from torchnav.world.env import step`` -> ``torchnav.world.env``)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("torchnav")}
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("torchnav") and node.level == 0:
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                out.add(sub if sub in mods else node.module)
    return {m for m in out if m in mods}


def _layer(mod: str) -> int:
    parts = mod.split(".")
    key = parts[1] if len(parts) > 1 else "__init__"
    return LAYERS[key]


def _graph(root: Path = REPO):
    mods = _modules(root)
    return mods, {m: _imports(p, mods) - {m} for m, p in mods.items()}


def test_every_module_belongs_to_a_layer():
    mods, _ = _graph()
    unknown = [m for m in mods if (m.split(".") + ["__init__"])[1] not in LAYERS]
    assert not unknown, f"modules outside the known layers {sorted(LAYERS)}: {unknown}"


def _upward(g) -> list:
    return sorted((a, b) for a, deps in g.items() for b in deps if _layer(b) > _layer(a) and a != "torchnav")


def _circles(g) -> list:
    g = {a: {b for b in deps if b != "torchnav"} for a, deps in g.items()}  # the package face imports everything
    seen, stack, cycles = {}, [], []

    def visit(m):
        seen[m] = "open"
        stack.append(m)
        for d in sorted(g.get(m, ())):
            if seen.get(d) == "open":
                cycles.append(stack[stack.index(d):] + [d])
            elif d not in seen:
                visit(d)
        stack.pop()
        seen[m] = "done"

    for m in sorted(g):
        if m not in seen:
            visit(m)
    return cycles


def test_no_import_goes_up_a_layer():
    _, g = _graph()
    up = _upward(g)
    assert not up, "imports from a lower layer to a higher one: " + ", ".join(f"{a} -> {b}" for a, b in up)


def test_no_import_circles():
    _, g = _graph()
    cycles = _circles(g)
    assert not cycles, "import circles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_the_checks_find_a_planted_circle_and_upward_import(tmp_path):
    fake = tmp_path / "torchnav"
    for sub in ("world", "learn"):
        (fake / sub).mkdir(parents=True)
        (fake / sub / "__init__.py").write_text("")
    (fake / "__init__.py").write_text("")
    (fake / "world" / "a.py").write_text("from torchnav.world import b\n")
    (fake / "world" / "b.py").write_text("def f():\n    from torchnav.world.a import x\n    from torchnav.learn.c import y\n")
    (fake / "learn" / "c.py").write_text("y = 1\n")
    _, g = _graph(tmp_path)
    assert _upward(g) == [("torchnav.world.b", "torchnav.learn.c")]
    assert _circles(g) == [["torchnav.world.a", "torchnav.world.b", "torchnav.world.a"]]


def test_the_package_docstring_lists_the_layers_in_order():
    doc = (REPO / "torchnav" / "__init__.py").read_text().split('"""')[1]
    block = doc.split("Layers", 1)[1].split("\n\n", 2)[1]  # the bullet list after the heading sentence
    listed = re.findall(r":mod:`torchnav\.(\w+)`", block)
    layers = [m for m in sorted(LAYERS, key=LAYERS.get) if m not in ("__main__", "__init__")]
    assert listed == layers, f"torchnav/__init__.py lists {listed}, tests/test_layout.py enforces {layers}"
