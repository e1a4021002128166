"""Mutation score of the default suite over core modules: how many small plausible bugs the tests catch.

    nice -n 19 env OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 .venv/bin/python benchmarks/mutation.py [--modules ...]
        [--max-per-module N] [--tree DIR] [--out benchmarks/results/mutation/NAME.json]

Each mutant is one AST edit of one module (operators below). The suite runs in a private copy of the tree
(never the working tree, which other processes import), with only the test files listed for that module, in
fast-fail mode (``-x``): a mutant is *killed* when a test fails or errors, or the run exceeds the timeout;
otherwise it *survives* and is listed in the results with its line and edit. A fork server keeps torch, numpy
and pytest imported, so a mutant costs its tests' time only.

Operators: comparison (< ↔ <=, > ↔ >=, == ↔ !=, is ↔ is not, in ↔ not in), arithmetic (+ ↔ -, * ↔ /, // → /,
** → *), boolean (and ↔ or, not dropped, unary minus dropped), numbers (n → n + 1, True ↔ False), names of the
scene-flow components (the strings "d1" ↔ "d2", "disp_0" ↔ "disp_1", "l1" ↔ "r1", "l2" ↔ "r2", "occ" ↔ "noc"),
the first two positional arguments of a call swapped, and a statement with a side effect (a call, an augmented
or subscript assignment) deleted. Docstrings, raise statements, f-strings and annotations are not mutated (their
mutants change messages only). ``--max-per-module`` keeps an evenly spaced subset of a module's mutants.
"""

from __future__ import annotations

import argparse
import ast
import copy
import json
import os
import shutil
import signal
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from distill.machine import machine  # noqa: E402

# module → the default-suite test files that cover it
MODULES = {
    "distill/metrics/outliers.py": ["tests/metrics/test_metrics.py"],
    "distill/metrics/interpolate.py": ["tests/metrics/test_metrics.py"],
    "distill/metrics/counts.py": ["tests/metrics/test_metrics.py"],
    "distill/student/predict.py": ["tests/student/test_predict_oracle.py", "tests/student/test_predict.py"],
    "distill/labels/kitti_png.py": ["tests/labels/test_codecs.py"],
    "distill/training/losses.py": ["tests/training/test_losses.py"],
}
SWAPS = {"d1": "d2", "d2": "d1", "disp_0": "disp_1", "disp_1": "disp_0", "l1": "r1", "r1": "l1", "l2": "r2",
         "r2": "l2", "occ": "noc", "noc": "occ"}
CMP = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt, ast.Eq: ast.NotEq, ast.NotEq: ast.Eq,
       ast.Is: ast.IsNot, ast.IsNot: ast.Is, ast.In: ast.NotIn, ast.NotIn: ast.In}
BIN = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult, ast.FloorDiv: ast.Div,
       ast.Pow: ast.Mult, ast.BitAnd: ast.BitOr, ast.BitOr: ast.BitAnd}


@dataclass(frozen=True)
class Mutant:
    module: str
    index: int  # position in the module's full mutant list
    line: int
    op: str
    before: str
    after: str


def _skipped(tree: ast.AST) -> set[int]:
    """ids of nodes not to mutate: docstrings, raise statements, f-strings, annotations, __all__."""
    skip: set[int] = set()

    def mark(node: ast.AST | None) -> None:
        if node is not None:
            skip.update(id(n) for n in ast.walk(node))

    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr) \
                and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
            mark(body[0])
        if isinstance(node, ast.Raise | ast.JoinedStr | ast.ImportFrom | ast.Import):
            mark(node)
        if isinstance(node, ast.arg):
            mark(node.annotation)
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            mark(node.returns)
        if isinstance(node, ast.AnnAssign):
            mark(node.annotation)
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets):
            mark(node)
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            mark(node)
    return skip


def _edits(node: ast.AST):
    """(op, apply) for each mutation of ``node`` itself; apply(copy) edits the copy in place."""
    if isinstance(node, ast.Compare):
        for i, o in enumerate(node.ops):
            if type(o) in CMP:
                yield "compare", lambda n, i=i: n.ops.__setitem__(i, CMP[type(n.ops[i])]())
    elif isinstance(node, ast.BinOp) and type(node.op) in BIN:
        yield "arith", lambda n: setattr(n, "op", BIN[type(n.op)]())
    elif isinstance(node, ast.AugAssign) and type(node.op) in BIN:
        yield "arith", lambda n: setattr(n, "op", BIN[type(n.op)]())
    elif isinstance(node, ast.BoolOp):
        yield "bool", lambda n: setattr(n, "op", ast.Or() if isinstance(n.op, ast.And) else ast.And())
    elif isinstance(node, ast.Constant):
        v = node.value
        if isinstance(v, bool):
            yield "number", lambda n: setattr(n, "value", not n.value)
        elif isinstance(v, int | float):
            yield "number", lambda n: setattr(n, "value", n.value + 1)
        elif isinstance(v, str) and v in SWAPS:
            yield "name", lambda n: setattr(n, "value", SWAPS[n.value])
    elif isinstance(node, ast.Call) and len(node.args) >= 2 and not any(isinstance(a, ast.Starred)
                                                                         for a in node.args[:2]):
        if ast.dump(node.args[0]) != ast.dump(node.args[1]):
            yield "swap-args", lambda n: n.args.__setitem__(slice(0, 2), [n.args[1], n.args[0]])


def _unary_edits(parent: ast.AST):
    """Drop a `not` / unary minus: replaces the child expression in its parent field."""
    for field, value in ast.iter_fields(parent):
        items = value if isinstance(value, list) else [value]
        for j, child in enumerate(items):
            if isinstance(child, ast.UnaryOp) and isinstance(child.op, ast.Not | ast.USub):
                def apply(p, field=field, j=j, is_list=isinstance(value, list)):
                    if is_list:
                        getattr(p, field)[j] = getattr(p, field)[j].operand
                    else:
                        setattr(p, field, getattr(p, field).operand)
                yield "unary", apply


def _statement_edits(parent: ast.AST):
    """Delete one side-effect statement of a block (replaced by `pass`)."""
    for field in ("body", "orelse", "finalbody"):
        block = getattr(parent, field, None)
        if not isinstance(block, list):
            continue
        for j, st in enumerate(block):
            attr_assign = isinstance(st, ast.Assign) and any(isinstance(t, ast.Subscript | ast.Attribute)
                                                             for t in st.targets)
            side = (isinstance(st, ast.Expr) and isinstance(st.value, ast.Call)) or isinstance(st, ast.AugAssign) \
                or attr_assign
            if side:
                yield "delete", lambda p, field=field, j=j: getattr(p, field).__setitem__(j, ast.Pass())


def mutants(module: str, source: str) -> list[tuple[Mutant, str]]:
    """Every mutant of ``module``: (description, mutated source)."""
    tree = ast.parse(source)
    skip = _skipped(tree)
    nodes = [n for n in ast.walk(tree)]
    out: list[tuple[Mutant, str]] = []
    for k, node in enumerate(nodes):
        if id(node) in skip:
            continue
        edits = list(_edits(node)) + list(_unary_edits(node)) + list(_statement_edits(node))
        for op, apply in edits:
            new = copy.deepcopy(tree)
            target = [n for n in ast.walk(new)][k]
            before = ast.unparse(target)
            try:
                apply(target)
                after = ast.unparse(target)
                code = ast.unparse(ast.fix_missing_locations(new))
            except (AttributeError, IndexError, TypeError, ValueError):
                continue
            if after == before:
                continue
            line = getattr(node, "lineno", 0)
            out.append((Mutant(module, len(out), line, op, before[:120], after[:120]), code))
    return out


def _copy_tree(src: Path, dst: Path) -> None:
    def ignore(d, names):
        return {n for n in names if n in (".git", ".venv", "runs", "__pycache__", ".pytest_cache", "shared")}

    shutil.copytree(src, dst, ignore=ignore, symlinks=True)


def _run_tests(tree: Path, tests: list[str], timeout: float) -> tuple[str, float]:
    """Fork; the child runs pytest on ``tests`` in ``tree``. Returns ("pass" | "fail" | "timeout", seconds)."""
    t0 = time.perf_counter()
    pid = os.fork()
    if pid == 0:  # child: a fresh import of the project's modules from the copy
        try:
            os.chdir(tree)
            sys.path.insert(0, str(tree))
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)
            os.dup2(devnull, 2)
            import pytest

            code = pytest.main(["-x", "-q", "-p", "no:xdist", "-p", "no:cacheprovider", "-p", "no:randomly", *tests])
            os._exit(int(code))
        except BaseException:
            os._exit(99)
    deadline = t0 + timeout
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            code = os.waitstatus_to_exitcode(status)
            return ("pass" if code == 0 else "fail"), time.perf_counter() - t0
        if time.perf_counter() > deadline:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            return "timeout", time.perf_counter() - t0
        time.sleep(0.05)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--modules", nargs="*", default=list(MODULES), help="modules (paths) to mutate")
    ap.add_argument("--max-per-module", type=int, default=0, help="evenly spaced subset of each module (0: all)")
    ap.add_argument("--tree", type=Path, default=REPO, help="the source tree to copy (default: this repository)")
    ap.add_argument("--out", type=Path, default=REPO / "benchmarks/results/mutation/default_suite.json")
    ap.add_argument("--list", action="store_true", help="only count the mutants")
    args = ap.parse_args(argv)

    import numpy  # noqa: F401  (the fork server: heavy imports once, before any project module)
    import pytest  # noqa: F401
    import torch

    torch.set_num_threads(1)
    work = Path(tempfile.mkdtemp(prefix="distill-mutation-"))
    tree = work / "tree"
    _copy_tree(args.tree, tree)
    results: dict = {"machine": machine(), "tree": str(args.tree), "operators": __doc__.split("Operators: ")[1]
                     .split("``--max")[0].strip().replace("\n", " "), "modules": {}}
    t_start = time.perf_counter()
    try:
        for module in args.modules:
            tests = MODULES[module]
            path = tree / module
            source = path.read_text()
            every = mutants(module, source)
            chosen = every
            if args.max_per_module and len(every) > args.max_per_module:
                step = len(every) / args.max_per_module
                chosen = [every[int(i * step)] for i in range(args.max_per_module)]
            print(f"{module}: {len(every)} mutants, running {len(chosen)} against {' '.join(tests)}", flush=True)
            if args.list:
                continue
            base, base_s = _run_tests(tree, tests, timeout=1800)
            if base != "pass":
                raise SystemExit(f"{module}: the unmutated tests do not pass ({base}); fix the tree first")
            timeout = 3 * base_s + 20
            killed, survivors, timeouts = 0, [], 0
            try:
                for m, code in chosen:
                    path.write_text(code)
                    verdict, s = _run_tests(tree, tests, timeout)
                    if verdict == "pass":
                        survivors.append(asdict(m))
                    else:
                        killed += 1
                        timeouts += verdict == "timeout"
                    print(f"  {'survived' if verdict == 'pass' else 'killed  '} {m.line:4d} {m.op:9s} "
                          f"{m.before!r} -> {m.after!r} ({s:.1f} s)", flush=True)
            finally:
                path.write_text(source)
            results["modules"][module] = {"tests": tests, "mutants": len(every), "run": len(chosen),
                                          "killed": killed, "timeouts": timeouts, "score": killed / max(len(chosen), 1),
                                          "baseline_s": round(base_s, 1), "survivors": survivors}
    finally:
        shutil.rmtree(work, ignore_errors=True)
    if args.list:
        return 0
    run = sum(m["run"] for m in results["modules"].values())
    killed = sum(m["killed"] for m in results["modules"].values())
    results.update(run=run, killed=killed, score=killed / max(run, 1), seconds=round(time.perf_counter() - t_start))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=1, ensure_ascii=False) + "\n")
    print(f"killed {killed}/{run} = {100 * killed / max(run, 1):.1f} % -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
