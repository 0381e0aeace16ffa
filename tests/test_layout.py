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


def _defines_something(path: Path) -> bool:
    """Whether a module defines a function or class (a package face of imports only, or ``__main__``,
    has nothing of its own to test)."""
    return any(isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))
               for n in ast.parse(path.read_text(), str(path)).body)


def _test_files_for(path: Path, root: Path) -> list[Path]:
    """Where a reader looks for the tests of ``torchnav/A/B/m.py``: ``test_m.py`` in tests/A/B/ or in
    tests/A/, or the package's ``test_B.py`` in tests/A/ or tests/A/B/ (a package's ``__init__.py`` is
    its package's: ``torchnav/A/B/__init__.py`` looks for ``test_B.py``)."""
    parts = list(path.relative_to(root / "torchnav").with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1] or ["torchnav"]
        places = {(tuple(parts[:-1]), parts[-1]), (tuple(parts), parts[-1]), (tuple(parts[:1]), parts[-1])}
    else:
        places = {(tuple(parts[:-1]), parts[-1]), (tuple(parts[:1]), parts[-1])}
        if len(parts) > 1:
            places |= {(tuple(parts[:-2]), parts[-2]), (tuple(parts[:-1]), parts[-2])}
    return sorted(root.joinpath("tests", *folder, f"test_{name}.py") for folder, name in places)


def _named_tests(path: Path, root: Path) -> list[str] | None:
    """The ``tests/...py`` files the module's docstring names (None: it names none)."""
    named = re.findall(r"tests/[\w/]+\.py", ast.get_docstring(ast.parse(path.read_text(), str(path))) or "")
    return named or None


def _untested(root: Path = REPO) -> dict[str, str]:
    """The modules a reader cannot find the tests of: ``{module: why}``."""
    out = {}
    for mod, path in sorted(_modules(root).items()):
        if path.name == "__main__.py" or not _defines_something(path):
            continue
        named = _named_tests(path, root)
        if named is not None:
            missing = [n for n in named if not (root / n).is_file()]
            if missing:
                out[mod] = f"its docstring names {', '.join(missing)}, which does not exist"
        elif not any(f.is_file() for f in _test_files_for(path, root)):
            want = " or ".join(str(f.relative_to(root)) for f in _test_files_for(path, root))
            out[mod] = f"no {want}, and its docstring names no tests/... file"
    return out


#: modules whose tests live under other names and whose docstrings do not name them yet (each listed
#: with where its tests are today): the list only shrinks (the test below fails for a listed module
#: that has become findable)
NOT_YET_FINDABLE: dict[str, str] = {}


def test_every_module_has_a_test_file_of_its_name_or_names_where_it_is_tested():
    untested = _untested()
    gone = sorted(set(NOT_YET_FINDABLE) - set(untested))
    assert not gone, f"now findable, remove from NOT_YET_FINDABLE: {gone}"
    new = {m: why for m, why in untested.items() if m not in NOT_YET_FINDABLE}
    assert not new, "modules without a findable test: " + "; ".join(f"{m}: {why}" for m, why in new.items())


def test_the_findability_check_by_a_planted_package(tmp_path):
    fake = tmp_path / "torchnav"
    (fake / "world" / "maps").mkdir(parents=True)
    (tmp_path / "tests" / "world").mkdir(parents=True)
    (fake / "__init__.py").write_text('"""The face."""\nfrom torchnav.world import a\n')  # imports only
    (fake / "__main__.py").write_text("def main():\n    pass\n")
    (fake / "world" / "__init__.py").write_text("")
    (fake / "world" / "a.py").write_text("def f():\n    pass\n")  # tests/world/test_a.py
    (fake / "world" / "b.py").write_text('"""Tested in tests/world/test_other.py."""\ndef f():\n    pass\n')
    (fake / "world" / "c.py").write_text('"""Tested in tests/world/test_gone.py."""\nclass C:\n    pass\n')
    (fake / "world" / "d.py").write_text("X = 1\n")  # nothing of its own
    (fake / "world" / "e.py").write_text("def f():\n    pass\n")
    (fake / "world" / "maps" / "__init__.py").write_text("def load():\n    pass\n")  # tests/world/test_maps.py
    (fake / "world" / "maps" / "ascii.py").write_text("def parse():\n    pass\n")  # tests/world/test_ascii.py
    (fake / "world" / "maps" / "ros.py").write_text("def parse():\n    pass\n")  # the package's tests/world/test_maps.py
    (fake / "learn").mkdir()
    (fake / "learn" / "f.py").write_text("def f():\n    pass\n")  # not tests/world/test_f.py
    for name in ("test_a.py", "test_other.py", "test_maps.py", "test_ascii.py", "test_f.py"):
        (tmp_path / "tests" / "world" / name).write_text("")
    got = _untested(tmp_path)
    assert sorted(got) == ["torchnav.learn.f", "torchnav.world.c", "torchnav.world.e"]
    assert "test_gone.py, which does not exist" in got["torchnav.world.c"]
    assert got["torchnav.world.e"] == ("no tests/test_world.py or tests/world/test_e.py or tests/world/test_world.py, "
                                       "and its docstring names no tests/... file")
