"""The shape of the house: imports go one way down through the layers, no module imports itself
back through others, and no class or function outgrows what one reader holds in mind.

Imports are read with ``ast`` from every module of ``bracing/``, those inside functions
included (a function-level import is an arrow of the house all the same); those under
``if TYPE_CHECKING:`` are not (they exist for the type checker only). Importing ``a.b.c`` from
outside the package ``a.b`` also imports ``a.b`` (Python executes a package's ``__init__``
before its submodules), so it counts as an import of ``a.b`` too. Names resolved at run time by
``importlib`` are not imports here: the package's lazy exports (``bracing.__getattr__``) and the
CLI's table of subcommands (``bracing.cli.COMMANDS``).

The layers, lowest first (docs/architecture.md explains each). A module may import modules of
its own layer and of the layers below it, never of a layer above:

1. ``base``: errors, resources, progress, io (atomic files), outputs (what a command may
   write), paper (the paper's constants),
   canvas (figures on an Agg canvas); the package itself (its exports are lazy).
2. ``description``: robots, arms, model (the robot from a URDF), scenario, brace_map (the brace
   map's file format and lookup), catalog (the arms one can use and their candidate frames).
3. ``physics``: constraint (Eq. 2-19), motor (Eq. 20-21, 25), dynamics (Eq. 22), control
   (Eq. 23-31), task, ik, estimator, placement, sensors (the current sensors' noise), limits,
   metrics (Eq. 29-35), problem (the contract of both engines), rigid_body (Pinocchio's terms
   of Eq. 20).
4. ``engines``: engines (native, python), closed_loop (the whole right-hand side) and
   closed_loop_fused (its fast copy), integrate, events.
5. ``run``: stages (the stages of one run), simulation, result.
6. ``study``: evaluate (the one point evaluator), sweep (grids, executors, the store), optimize
   (search, Pareto front, the brace map computed).
7. ``experiments``: the paper's Sec. 4 and beyond it.
8. ``output``: plots, plots_beyond, report, replay.
9. ``entry``: reproduce (the pipeline of ``bracing reproduce``), commands, cli.
"""

from __future__ import annotations

import ast
import fnmatch
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "bracing"

#: the layers, lowest first: (name, module patterns)
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("base", ("bracing", "bracing.errors", "bracing.resources", "bracing.progress",
              "bracing.io", "bracing.outputs", "bracing.paper", "bracing.canvas")),
    ("description", ("bracing.robots", "bracing.arms", "bracing.model", "bracing.scenario",
                     "bracing.brace_map", "bracing.catalog")),
    ("physics", ("bracing.constraint", "bracing.motor", "bracing.dynamics", "bracing.control",
                 "bracing.task", "bracing.ik", "bracing.estimator", "bracing.placement",
                 "bracing.sensors", "bracing.limits", "bracing.metrics", "bracing.problem",
                 "bracing.rigid_body")),
    ("engines", ("bracing.engines", "bracing.engines.*", "bracing.closed_loop",
                 "bracing.closed_loop_fused", "bracing.integrate", "bracing.events")),
    ("run", ("bracing.stages", "bracing.stages.*", "bracing.simulation", "bracing.result")),
    ("study", ("bracing.evaluate", "bracing.sweep", "bracing.sweep.*", "bracing.optimize",
               "bracing.optimize.*")),
    ("experiments", ("bracing.experiments", "bracing.experiments.*")),
    ("output", ("bracing.plots", "bracing.plots_beyond", "bracing.report", "bracing.replay",
                "bracing.replay.*")),
    ("entry", ("bracing.reproduce", "bracing.commands", "bracing.commands.*", "bracing.cli")),
)

#: the largest class and function, in source lines without their docstring
MAX_CLASS_LINES, MAX_FUNCTION_LINES = 300, 100


def modules(root: Path = ROOT) -> dict[str, Path]:
    """Dotted name -> file of every module of the package (a package by its ``__init__``)."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _type_checking_only(tree: ast.AST) -> set[int]:
    """ids of the nodes inside ``if TYPE_CHECKING:`` bodies."""
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for stmt in node.body:
                skip.update(id(n) for n in ast.walk(stmt))
    return skip


def _targets(name: str, node: ast.Import | ast.ImportFrom, mods: dict[str, Path]
             ) -> Iterator[str]:
    """The modules one import statement of module ``name`` names."""
    if isinstance(node, ast.Import):
        yield from (a.name for a in node.names)
        return
    base = node.module or ""
    if node.level:   # a relative import
        package = name.split(".") if mods[name].name == "__init__.py" else name.split(".")[:-1]
        package = package[: len(package) - node.level + 1]
        base = ".".join([*package, *([base] if base else [])])
    for alias in node.names:
        sub = f"{base}.{alias.name}"
        yield sub if sub in mods else base


def import_graph(mods: dict[str, Path] | None = None) -> dict[str, set[str]]:
    """Module -> the modules of ``bracing`` it imports (see the module docstring)."""
    mods = modules() if mods is None else mods
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for name, path in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        skip = _type_checking_only(tree)
        own = {".".join(name.split(".")[:k]) for k in range(1, name.count(".") + 2)}
        if path.name == "__init__.py":
            own.add(name)
        for node in ast.walk(tree):
            if id(node) in skip or not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            for target in _targets(name, node, mods):
                while target not in mods and "." in target:
                    target = target.rsplit(".", 1)[0]
                if target not in mods:
                    continue   # not a module of bracing
                parts = target.split(".")
                # the module, and each package above it that the importer is not inside
                for k in range(len(parts), 0, -1):
                    dep = ".".join(parts[:k])
                    if dep in own:
                        break
                    if dep in mods and dep != name:
                        graph[name].add(dep)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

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
    return found


def layer_of(module: str) -> int | None:
    """The index of the layer that holds ``module`` (None: in no layer)."""
    for k, (_, patterns) in enumerate(LAYERS):
        if any(fnmatch.fnmatchcase(module, p) for p in patterns):
            return k
    return None


# ------------------------------------------------------------------------------ the checker
def _write(root: Path, files: dict[str, str]) -> dict[str, Path]:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return modules(root / "bracing")


def test_the_checker_sees_function_imports_packages_and_skips_type_checking(
        tmp_path: Path) -> None:
    mods = _write(tmp_path, {
        "bracing/__init__.py": "",
        "bracing/low.py": "def f():\n    from bracing.pkg import high\n",
        "bracing/pkg/__init__.py": "from bracing.pkg import high\n",
        "bracing/pkg/high.py": "from bracing.pkg import other\n",
        "bracing/pkg/other.py": ("from typing import TYPE_CHECKING\n"
                                 "if TYPE_CHECKING:\n    from bracing import low\n"),
    })
    graph = import_graph(mods)
    # a function-level import counts, and so does the package it passes through
    assert graph["bracing.low"] == {"bracing.pkg", "bracing.pkg.high"}
    # a submodule's sibling import does not count its own package; TYPE_CHECKING is skipped
    assert graph["bracing.pkg.high"] == {"bracing.pkg.other"}
    assert graph["bracing.pkg.other"] == set()
    assert cycles(graph) == []
    # an upward import, even inside a function, closes a cycle through the package
    (tmp_path / "bracing/pkg/other.py").write_text("def g():\n    import bracing.low\n")
    assert cycles(import_graph(mods)) == [
        ["bracing.low", "bracing.pkg", "bracing.pkg.high", "bracing.pkg.other"]]


# ------------------------------------------------------------------------------- the house
def test_no_import_cycle_among_the_modules_of_bracing() -> None:
    found = cycles(import_graph())
    assert not found, "import cycles: " + "; ".join(" <-> ".join(c) for c in found)


def test_every_module_is_in_one_layer() -> None:
    missing = [m for m in modules() if layer_of(m) is None]
    assert not missing, f"modules in no layer of tests/test_architecture.py: {missing}"


def test_imports_go_down_the_layers() -> None:
    upward = []
    for module, deps in import_graph().items():
        here = layer_of(module)
        for dep in sorted(deps):
            there = layer_of(dep)
            if here is not None and there is not None and there > here:
                upward.append(f"{module} ({LAYERS[here][0]}) imports {dep} "
                              f"({LAYERS[there][0]})")
    assert not upward, "imports up the layers:\n" + "\n".join(upward)


def _lines(node: ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """Source lines of a definition, its docstring left out."""
    assert node.end_lineno is not None
    n = node.end_lineno - node.lineno + 1
    first = node.body[0]
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and \
            isinstance(first.value.value, str):
        assert first.end_lineno is not None
        n -= first.end_lineno - first.lineno + 1
    return n


def definitions() -> Iterator[tuple[str, str, str, int]]:
    """(kind, module, qualified name, size in lines) of every class and function of bracing."""
    for module, path in modules().items():
        stack: list[tuple[ast.AST, str]] = [(ast.parse(path.read_text(encoding="utf-8")), "")]
        while stack:
            node, prefix = stack.pop()
            for child in ast.iter_child_nodes(node):
                if isinstance(child, (ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
                    kind = "class" if isinstance(child, ast.ClassDef) else "function"
                    yield kind, module, f"{prefix}{child.name}", _lines(child)
                    stack.append((child, f"{prefix}{child.name}."))
                else:
                    stack.append((child, prefix))


@pytest.mark.parametrize(("kind", "limit"), [("class", MAX_CLASS_LINES),
                                             ("function", MAX_FUNCTION_LINES)])
def test_no_class_or_function_outgrows_its_limit(kind: str, limit: int) -> None:
    sizes = sorted(((n, f"{m}.{q}") for k, m, q, n in definitions() if k == kind),
                   reverse=True)
    plural = {"class": "classes", "function": "functions"}[kind]
    print(f"largest {plural}: " + ", ".join(f"{name} {n}" for n, name in sizes[:3]))
    too_long = [f"{name}: {n} lines" for n, name in sizes if n > limit]
    assert not too_long, f"{plural} over {limit} lines (docstrings aside): {too_long}"


def test_the_size_measure_leaves_out_the_docstring_only() -> None:
    tree = ast.parse('def f():\n    """one\n    two"""\n    a = 1\n    return a\n')
    node = tree.body[0]
    assert isinstance(node, ast.FunctionDef)
    assert _lines(node) == 3   # def, a = 1, return
