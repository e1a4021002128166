"""The dependency rule of docs/design.md, checked by import-linter inside the suite too, and no import cycle
between the project's modules."""

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("distill",)


def test_import_layers_hold():
    exe = shutil.which("lint-imports") or str(Path(sys.executable).with_name("lint-imports"))
    if not Path(exe).exists():
        pytest.fail("lint-imports (import-linter) is not installed: `pip install -e .[dev]`")
    res = subprocess.run([exe], cwd=REPO, capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "broken" in res.stdout and "0 broken" in res.stdout


def _modules(root: Path, packages=PACKAGES) -> dict[str, Path]:
    """Dotted module name → file, for every .py file of the packages (a package is its __init__.py)."""
    out = {}
    for pkg in packages:
        for path in sorted((root / pkg).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def import_graph(root: Path, packages=PACKAGES) -> dict[str, set[str]]:
    """Module → the project modules it imports, from the AST: every import statement, also inside functions
    and ``if TYPE_CHECKING`` blocks. ``from X import Y`` reads X's namespace, so it depends on X, and on X.Y
    too where that is a module; ``import X.Y`` depends on X.Y. The import of a parent package that Python
    does before a submodule is not an edge (every submodule would form a cycle with a package that
    re-exports it)."""
    mods = _modules(root, packages)
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for mod, path in mods.items():
        is_pkg = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:  # relative: from the package that holds mod
                    anchor = mod.split(".") if is_pkg else mod.split(".")[:-1]
                    anchor = anchor[:len(anchor) - (node.level - 1)]
                    base = ".".join(anchor + ([base] if base else []))
                targets = [base] + [f"{base}.{a.name}" for a in node.names]
            for t in targets:
                while t and t not in mods:  # `import distill.synth.writer.x` (an attribute) → its module
                    t = t.rpartition(".")[0]
                if t and t != mod:
                    graph[mod].add(t)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted, as a list."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    sys.setrecursionlimit(max(10_000, sys.getrecursionlimit()))

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def _edges_within(graph: dict[str, set[str]], comp: list[str]) -> list[str]:
    return [f"{a} -> {b}" for a in comp for b in sorted(graph[a]) if b in comp]


def test_no_import_cycle_between_modules():
    graph = import_graph(REPO)
    assert len(graph) > 100 and graph["distill.cli"], "the module graph came out empty"
    found = cycles(graph)
    assert not found, "import cycles:\n" + "\n".join("  " + "; ".join(_edges_within(graph, c)) for c in found)


def test_cycle_check_sees_package_and_function_level_imports(tmp_path):
    (tmp_path / "pkg" / "sub").mkdir(parents=True)
    (tmp_path / "pkg" / "__init__.py").write_text("")
    (tmp_path / "pkg" / "sub" / "__init__.py").write_text("from pkg.sub.a import A\n")
    (tmp_path / "pkg" / "sub" / "a.py").write_text("from . import b\nA = 1\n")  # reads pkg.sub: a cycle
    (tmp_path / "pkg" / "sub" / "b.py").write_text("def f():\n    import pkg.c\n")
    (tmp_path / "pkg" / "c.py").write_text("from pkg.sub.b import f\n")  # b → c only inside a function
    graph = import_graph(tmp_path, ("pkg",))
    assert graph["pkg.sub.a"] == {"pkg.sub", "pkg.sub.b"}
    assert cycles(graph) == [["pkg.c", "pkg.sub.b"], ["pkg.sub", "pkg.sub.a"]]
