"""The dependency rule of ARCHITECTURE.md, kept true by walking every module's imports.

ARCHITECTURE.md draws ``cli → pipeline → report → (certify, validate) → (numerics, symbolic,
model) → spec → results, errors``.  Every module of the package has a place in this table
(:data:`LAYERS`), top to bottom; a module in no layer fails the test, so a new module must be
placed here.  A *unit* is a package (its ``__init__`` and everything under it, which may import
one another) or a single module:

=====  ============  =================================================  =========================
layer  name          units                                              what
=====  ============  =================================================  =========================
12     entry         ``__main__.py``                                    ``python -m stlc``
11     front ends    ``cli.py``, ``pytest_plugin.py``, ``__init__.py``  the command, the pytest
                                                                        plugin, the lazy public
                                                                        API of ``import stlc``
10     commands      ``commands/``                                      one module per subcommand
9      api           ``api.py``, ``comparison.py``                      ``stlc.check(...)`` & co.;
                                                                        ``stlc.compare``/``sweep``
8      pipeline      ``pipeline.py``                                    the ordered stages
7      report        ``report/``                                        results → JSON/HTML/PDF/…
6      stages        ``certify/``, ``validate/``, ``monitor.py``        bounds, Monte Carlo and
                                                                        falsifier, trace scoring
5      task          ``task.py``                                        spec + model → kernels,
                                                                        sets (``resolve_spec``)
4      model         ``model/``                                         plants and controllers
3      kernels       ``numerics/``, ``symbolic/``                       numpy kernels; IR →
                                                                        sympy → numpy source
2      inputs        ``spec/``, ``trace.py``                            text → formula; traces
1      support       ``io.py``, ``parallel.py``, ``progress.py``,       outputs, executors,
                     ``cache.py``                                       progress, the cache on
                                                                        disk (on ``errors``)
0      base          ``errors.py``, ``results.py``, ``_resources.py``,  import no stlc module
                     ``_version.py``
=====  ============  =================================================  =========================

Rules (each a test below, all computed by :func:`check_package`, which takes a package root so
that it runs on a modified scratch copy too):

- a unit imports only units of lower layers, or itself; two units of one layer never import
  each other (no exception is listed in :data:`SAME_LAYER`);
- ``report/`` sees only :data:`ONLY` ``["report/"]`` (``results`` and the formula printer, as
  ARCHITECTURE.md says; a report is a pure function of a Certificate);
- the import graph of stlc's modules has no cycles (a cycle is reported as a path);
- each third-party library has one home: lark in spec/parse.py, sympy in symbolic/, jinja2 in
  report/html.py, matplotlib in report/figures.py, weasyprint in report/pdf.py;
- ``stlc --help`` imports no matplotlib, sympy, weasyprint, jinja2 or scipy.

Imports are resolved as Python resolves them: relative imports of every level; ``from P import
X`` is an edge to the module ``P.X`` when that is a module, else to ``P``; imports inside
functions count (a lazy import is still a dependency); ``importlib.import_module`` with a
constant name is an edge to it, with a constant prefix (``f"stlc.commands.{name}"``) an edge to
every module under the prefix, and with a computed name (the ``_LAZY`` table of
``stlc/__init__.py``) an edge to every stlc module named by a string constant of the module.
Python also runs every package ``__init__`` on the way to a submodule; that is not an edge: a
package's ``__init__`` is in the unit of its submodules, and the root ``stlc/__init__.py``,
which every import passes through, imports only ``_version`` when it runs (its API is lazy;
:func:`test_import_stlc_runs_only_the_version`).
"""

from __future__ import annotations

import ast
import functools
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parent.parent / "stlc"

#: top to bottom; each layer a list of units ("name/" a package, "name.py" a module)
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("entry", ("__main__.py",)),
    ("front ends", ("cli.py", "pytest_plugin.py", "__init__.py")),
    ("commands", ("commands/",)),
    ("api", ("api.py", "comparison.py")),
    ("pipeline", ("pipeline.py",)),
    ("report", ("report/",)),
    ("stages", ("certify/", "validate/", "monitor.py", "online.py")),
    ("task", ("task.py",)),
    ("model", ("model/",)),
    ("kernels", ("numerics/", "symbolic/")),
    ("inputs", ("spec/", "trace.py")),
    ("support", ("io.py", "parallel.py", "progress.py", "cache.py")),
    ("base", ("errors.py", "results.py", "_resources.py", "_version.py")),
)

#: (importer unit, imported unit) pairs of one layer that may import each other: none
SAME_LAYER: frozenset[tuple[str, str]] = frozenset()

#: units restricted further than "any lower layer": the only units (besides themselves) they see
ONLY: dict[str, frozenset[str]] = {
    "report/": frozenset({"results.py", "errors.py", "io.py", "_resources.py", "spec/printer.py"}),
}

#: import cycles known and not yet removed: the modules of the strongly connected component ->
#: the issue that removes it.  Empty: a new cycle fails the test.
KNOWN_CYCLES: dict[frozenset[str], str] = {}

HOMES = {
    "lark": ("spec/parse.py",),
    "sympy": ("symbolic/",),
    "jinja2": ("report/html.py",),
    "matplotlib": ("report/figures.py",),
    "weasyprint": ("report/pdf.py",),
    "threadpoolctl": ("parallel.py",),
    "platformdirs": ("cache.py",),
}


# --------------------------------------------------------------------------- reading imports


@dataclass(frozen=True)
class Edge:
    """``src`` imports ``dst`` (dotted module names) at ``rel:line``."""

    src: str
    dst: str
    rel: str
    line: int

    def where(self) -> str:
        return f"stlc/{self.rel}:{self.line}"


@dataclass
class Package:
    """The modules of a package root and their resolved imports."""

    root: Path
    modules: dict[str, Path] = field(default_factory=dict)     # dotted name -> file
    edges: list[Edge] = field(default_factory=list)             # stlc -> stlc
    external: list[tuple[str, str, int]] = field(default_factory=list)  # (rel, top-level name, line)
    problems: list[str] = field(default_factory=list)           # imports that cannot be resolved

    def rel(self, mod: str) -> str:
        return self.modules[mod].relative_to(self.root).as_posix()


def _module_name(root: Path, path: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join([root.name, *parts])


def _dynamic_name(arg: ast.expr) -> tuple[str, str | None]:
    """What ``import_module(arg)`` names: ("exact", name), ("prefix", p) or ("computed", None)."""
    if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
        return "exact", arg.value
    if isinstance(arg, ast.JoinedStr) and arg.values and isinstance(arg.values[0], ast.Constant):
        return "prefix", str(arg.values[0].value)
    if (isinstance(arg, ast.BinOp) and isinstance(arg.op, ast.Add)
            and isinstance(arg.left, ast.Constant) and isinstance(arg.left.value, str)):
        return "prefix", arg.left.value
    return "computed", None


@functools.lru_cache(maxsize=None)
def _scan(text: str) -> tuple[tuple[tuple, ...], frozenset[str]]:
    """The import statements and calls of one file, anywhere in it (functions too), and its
    string constants; cached by text, so that a scratch copy re-reads only what changed."""
    tree = ast.parse(text)
    found: list[tuple] = []
    strings = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            strings.add(node.value)
        elif isinstance(node, ast.Import):
            found.extend(("import", a.name, node.lineno) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            found.append(("from", node.level, node.module or "",
                          tuple(a.name for a in node.names), node.lineno))
        elif isinstance(node, ast.Call) and node.args:
            fn = node.func
            name = fn.attr if isinstance(fn, ast.Attribute) else getattr(fn, "id", None)
            if name in ("import_module", "__import__"):
                kind, value = _dynamic_name(node.args[0])
                found.append(("call", kind, value, ast.unparse(node), node.lineno))
    return tuple(found), frozenset(strings)


def read_package(root: Path) -> Package:
    """The modules under ``root`` (a copy of stlc/ or the real one) and their resolved imports."""
    root = Path(root)
    pkg = Package(root)
    for p in sorted(root.rglob("*.py")):
        if "__pycache__" not in p.parts:
            pkg.modules[_module_name(root, p)] = p
    top = root.name

    def ours(name: str) -> bool:
        return name.split(".")[0] == top

    for mod, path in pkg.modules.items():
        rel = path.relative_to(root).as_posix()
        here = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]  # its package
        records, strings = _scan(path.read_text(encoding="utf-8"))
        found: list[tuple[str, int]] = []
        for rec in records:
            line = rec[-1]
            if rec[0] == "import":
                if ours(rec[1]):
                    found.append((rec[1], line))
                else:
                    pkg.external.append((rel, rec[1].split(".")[0], line))
            elif rec[0] == "from":
                _, level, module, names, _ = rec
                if level:
                    if level > len(here):
                        pkg.problems.append(f"stlc/{rel}:{line}: relative import beyond the "
                                            f"package")
                        continue
                    src = ".".join(here[:len(here) - (level - 1)] + ([module] if module else []))
                elif not ours(module):
                    pkg.external.append((rel, module.split(".")[0], line))
                    continue
                else:
                    src = module
                for a in names:   # `from P import X`: the module P.X if there is one, else P
                    sub = f"{src}.{a}"
                    found.append((sub if sub in pkg.modules else src, line))
            else:
                _, kind, value, call, _ = rec
                if kind == "exact":
                    if ours(value):
                        found.append((value, line))
                    else:
                        pkg.external.append((rel, value.split(".")[0], line))
                    continue
                if kind == "prefix" and not ours(value):
                    pkg.external.append((rel, value.split(".")[0], line))
                    continue
                if kind == "prefix":
                    targets = [m for m in pkg.modules if m.startswith(value)]
                else:  # a computed name: the stlc modules the module names in its strings
                    targets = sorted(s for s in strings if s in pkg.modules)
                if not targets:
                    pkg.problems.append(f"stlc/{rel}:{line}: cannot tell which module {call} "
                                        f"imports")
                found.extend((t, line) for t in targets)
        for dst, line in found:
            if dst not in pkg.modules:
                pkg.problems.append(f"stlc/{rel}:{line}: '{dst}' is not a module of the package")
            elif dst != mod:
                pkg.edges.append(Edge(mod, dst, rel, line))
    return pkg


# --------------------------------------------------------------------------- the rules


def _unit(rel: str) -> str | None:
    for _, units in LAYERS:
        for u in units:
            if rel == u or (u.endswith("/") and rel.startswith(u)):
                return u
    return None


def _rank(unit: str) -> int:
    for i, (_, units) in enumerate(LAYERS):
        if unit in units:
            return len(LAYERS) - 1 - i
    raise KeyError(unit)


def _sees(restricted: str, rel: str) -> bool:
    return any(rel == u or (u.endswith("/") and rel.startswith(u)) for u in ONLY[restricted])


@dataclass
class Report:
    unplaced: list[str] = field(default_factory=list)
    upward: list[str] = field(default_factory=list)
    cycles: list[str] = field(default_factory=list)
    homes: list[str] = field(default_factory=list)
    unresolved: list[str] = field(default_factory=list)

    def all(self) -> list[str]:
        return self.unplaced + self.upward + self.cycles + self.homes + self.unresolved


def _cycles(nodes: list[str], succ: dict[str, list[str]]) -> list[tuple[list[str], list[str]]]:
    """(the modules, one cycle through the first of them as a path that ends at its start) per
    strongly connected component of more than one module: Tarjan's algorithm with an explicit
    stack, then a shortest path back to the first module, breadth first."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    comps: list[list[str]] = []
    counter = 0
    for start in nodes:
        if start in index:
            continue
        work = [(start, 0)]
        while work:
            v, i = work.pop()
            if i == 0:
                index[v] = low[v] = counter
                counter += 1
                stack.append(v)
                on_stack.add(v)
            kids = succ.get(v, [])
            if i < len(kids):
                work.append((v, i + 1))
                w = kids[i]
                if w not in index:
                    work.append((w, 0))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            if work:  # returning to the parent
                parent = work[-1][0]
                low[parent] = min(low[parent], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    comps.append(sorted(comp))
    out = []
    for comp in comps:
        inside = set(comp)
        first = comp[0]
        prev: dict[str, str] = {}
        frontier = [first]
        while frontier and first not in prev:   # breadth first, back to `first`
            nxt = []
            for v in frontier:
                for w in succ.get(v, []):
                    if w in inside and w not in prev:
                        prev[w] = v
                        nxt.append(w)
            frontier = nxt
        path = [first]
        v = prev[first]
        while v != first:
            path.append(v)
            v = prev[v]
        path.append(first)
        out.append((comp, path[::-1]))
    return out


def check_package(root: Path = PKG) -> Report:
    """Every rule of the module docstring on the package at ``root`` (a list of problems each)."""
    pkg = read_package(root)
    rep = Report(unresolved=list(pkg.problems))
    units = {}
    for mod in pkg.modules:
        u = _unit(pkg.rel(mod))
        if u is None:
            rep.unplaced.append(f"stlc/{pkg.rel(mod)} has no layer: add it to LAYERS in "
                                f"tests/test_architecture.py")
        units[mod] = u
    first_edge: dict[tuple[str, str], Edge] = {}
    for e in pkg.edges:
        first_edge.setdefault((e.src, e.dst), e)
        us, ud = units[e.src], units[e.dst]
        if us is None or ud is None or us == ud:
            continue
        rs, rd = _rank(us), _rank(ud)
        drel = pkg.rel(e.dst)
        if rd > rs:
            rep.upward.append(f"{e.where()}: {pkg.rel(e.src)} (layer {rs}) imports {drel} "
                              f"(layer {rd}, above it)")
        elif rd == rs and (us, ud) not in SAME_LAYER:
            rep.upward.append(f"{e.where()}: {pkg.rel(e.src)} imports {drel}, of the same "
                              f"layer {rs}")
        elif us in ONLY and not _sees(us, drel):
            rep.upward.append(f"{e.where()}: {us} may see only {sorted(ONLY[us])}, "
                              f"but {pkg.rel(e.src)} imports {drel}")
    succ: dict[str, list[str]] = {}
    for (s, d) in first_edge:
        succ.setdefault(s, []).append(d)
    for comp, path in _cycles(sorted(pkg.modules), {k: sorted(v) for k, v in succ.items()}):
        if frozenset(comp) in KNOWN_CYCLES:
            continue
        steps = " → ".join(path)
        lines = ", ".join(first_edge[(a, b)].where() for a, b in zip(path, path[1:]))
        knot = ""
        if len(comp) > len(path) - 1:
            knot = f"; all {len(comp)} modules tied up in it: {', '.join(comp)}"
        rep.cycles.append(f"import cycle {steps} ({lines}){knot}")
    for rel, name, line in pkg.external:
        if name in HOMES and not any(rel == h or (h.endswith("/") and rel.startswith(h))
                                     for h in HOMES[name]):
            rep.homes.append(f"stlc/{rel}:{line} imports {name} (its home: "
                             f"{', '.join(HOMES[name])})")
    return rep


# --------------------------------------------------------------------------- the tests


@pytest.fixture(scope="module")
def report() -> Report:
    return check_package(PKG)


def test_every_module_has_a_layer(report):
    assert not report.unplaced, "\n".join(report.unplaced)


def test_every_import_is_resolved(report):
    assert not report.unresolved, "\n".join(report.unresolved)


def test_layers_import_only_below(report):
    assert not report.upward, "\n".join(report.upward)


def test_no_import_cycles(report):
    assert not report.cycles, "\n".join(report.cycles)


def test_third_party_libraries_have_one_home(report):
    assert not report.homes, "\n".join(report.homes)


@pytest.mark.parametrize("seed", range(20))
def test_cycle_finder_against_reachability(seed):
    """_cycles on random graphs: its components are exactly the classes of "reach each other"
    (computed by brute force), and each path it prints is a cycle of edges of the graph."""
    import random

    rnd = random.Random(seed)
    nodes = [f"m{i}" for i in range(rnd.randint(1, 12))]
    succ = {v: sorted({w for w in nodes if w != v and rnd.random() < 0.18}) for v in nodes}
    reach = {v: {v} for v in nodes}
    for _ in nodes:   # transitive closure by repetition (slow, obviously right)
        for v in nodes:
            reach[v] = reach[v].union(*(reach[w] for w in succ[v]))
    expected = {frozenset(w for w in nodes if w in reach[v] and v in reach[w]) for v in nodes}
    expected = {c for c in expected if len(c) > 1}
    found = _cycles(nodes, succ)
    assert {frozenset(c) for c, _ in found} == expected
    for comp, path in found:
        assert path[0] == path[-1] == comp[0] and len(set(path[:-1])) == len(path) - 1
        assert all(b in succ[a] for a, b in zip(path, path[1:]))


def test_moved_names_keep_their_old_homes():
    """The moves that removed cycles keep the old import paths working (they are re-exports of
    one object, not copies): stlc.api.resolve_spec, stlc.certify.delta1.aligned_dt / rho_at_zero,
    stlc.__version__."""
    import stlc
    from stlc import _version, api, task
    from stlc.certify import delta1, windows

    assert api.resolve_spec is task.resolve_spec
    assert delta1.aligned_dt is windows.aligned_dt and delta1.rho_at_zero is windows.rho_at_zero
    assert stlc.__version__ == _version.__version__
    spec, model = api.resolve_spec(PKG.parent / "examples" / "single_integrator.stl")
    assert model is not None and spec.model is not None
    assert api.parse_spec(PKG.parent / "examples" / "single_integrator.stl") == spec


def test_layer_table_names_only_existing_units():
    """A unit of the table that no longer exists is a stale entry (a renamed module)."""
    stale = [u for _, units in LAYERS for u in units
             if not (PKG / u).exists()]
    assert not stale, stale
    listed = [u for _, units in LAYERS for u in units]
    assert len(listed) == len(set(listed))
    assert all(_unit(h) is not None for hs in HOMES.values() for h in hs)


def test_resolution_of_relative_lazy_and_dynamic_imports():
    """The edges the docstring promises, on the real package."""
    pkg = read_package(PKG)
    edges = {(e.src, e.dst) for e in pkg.edges}
    # `from .. import _resources` (level 2, a module) and `from ..numerics import interval`
    assert ("stlc.spec.parse", "stlc._resources") in edges
    assert ("stlc.certify.sound", "stlc.numerics.interval") in edges
    # `from .rounding import round_up` inside a subpackage resolves to the submodule
    assert ("stlc.numerics.interval.arith", "stlc.numerics.interval.rounding") in edges
    # a lazy import inside a function: report/html.py imports figures where it draws
    assert ("stlc.report.html", "stlc.report.figures") in edges
    # importlib.import_module(f"stlc.commands.{name}") in cli.py: every command module
    assert {("stlc.cli", m) for m in pkg.modules if m.startswith("stlc.commands.")} <= edges
    # the lazy public API of stlc/__init__.py: import_module(mod) over its _LAZY table
    assert ("stlc", "stlc.api") in edges and ("stlc", "stlc.monitor") in edges


def test_import_stlc_runs_only_the_version():
    """The root package sits at the top, yet every import runs it: it must import nothing else."""
    code = "import sys, stlc; print(' '.join(sorted(m for m in sys.modules if m.startswith('stlc'))))"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       cwd=PKG.parent)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["stlc", "stlc._version"]


def test_help_is_light():
    code = ("import sys, stlc.cli as c; c.build_parser(); "
            "heavy = [m for m in ('matplotlib', 'sympy', 'weasyprint', 'jinja2', 'scipy') if m in sys.modules]; "
            "print(','.join(heavy))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       cwd=PKG.parent)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "", f"stlc --help imports {r.stdout.strip()}"


# --------------------------------------------------------------------------- the checker can fail


def _scratch_copy(tmp_path: Path) -> Path:
    dst = tmp_path / "stlc"
    shutil.copytree(PKG, dst, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return dst


def _append(path: Path, text: str) -> None:
    path.write_text(path.read_text(encoding="utf-8") + "\n\n" + text + "\n", encoding="utf-8")


def test_checker_passes_on_an_unmodified_copy(tmp_path):
    rep = check_package(_scratch_copy(tmp_path))
    assert rep.all() == [], "\n".join(rep.all())


#: (file to modify, code appended to it, the report's list that must catch it, a word it says)
MUTATIONS = [
    pytest.param("numerics/robustness.py",
                 "def _later():\n    from ..pipeline import run_check\n    return run_check",
                 "upward", "numerics/robustness.py (layer 3) imports pipeline.py",
                 id="lazy-upward-import"),
    pytest.param("numerics/interval/rounding.py",
                 "def _later():\n    from ... import pipeline\n    return pipeline",
                 "upward", "imports pipeline.py", id="from-dots-import-module"),
    pytest.param("spec/ir.py", "import stlc.model.schema", "upward", "imports model/schema.py",
                 id="absolute-upward-import"),
    pytest.param("numerics/simulate.py",
                 "def _later():\n    import importlib\n"
                 "    return importlib.import_module('stlc.certify.delta0')",
                 "upward", "imports certify/delta0.py", id="dynamic-upward-import"),
    pytest.param("certify/grid.py", "from ..validate import sampling", "upward",
                 "of the same layer", id="sibling-import"),
    pytest.param("report/notation.py", "from ..numerics import robustness", "upward",
                 "may see only", id="report-sees-only-results"),
    pytest.param("spec/printer.py", "def _later():\n    from . import fragments\n",
                 "cycles", "stlc.spec.printer", id="cycle-inside-a-package"),
    pytest.param("errors.py", "from . import results", "upward", "of the same layer",
                 id="base-imports-base"),
    pytest.param("spec/ir.py", "def _later():\n    import sympy\n    return sympy", "homes",
                 "imports sympy", id="library-out-of-its-home"),
]


@pytest.mark.parametrize("target,code,kind,words", MUTATIONS)
def test_checker_fails_on_a_modified_copy(tmp_path, target, code, kind, words):
    root = _scratch_copy(tmp_path)
    _append(root / target, code)
    rep = check_package(root)
    found = getattr(rep, kind)
    assert any(words in p for p in found), (kind, found, rep.all())


def test_checker_reports_an_upward_import_as_a_cycle_path(tmp_path):
    """numerics → pipeline closes pipeline → validate → … → numerics: the path is printed."""
    root = _scratch_copy(tmp_path)
    _append(root / "numerics/robustness.py",
            "def _later():\n    from ..pipeline import run_check\n    return run_check")
    rep = check_package(root)
    knot = [c for c in rep.cycles if "stlc.pipeline" in c and "stlc.numerics.robustness" in c]
    assert len(knot) == 1, rep.cycles
    steps = knot[0].removeprefix("import cycle ").split(" (")[0].split(" → ")
    assert steps[0] == steps[-1] and len(steps) >= 3
    # each step of the path is an import of the modified copy
    edges = {(e.src, e.dst) for e in read_package(root).edges}
    assert all((a, b) in edges for a, b in zip(steps, steps[1:]))


def test_checker_fails_on_a_module_without_a_layer(tmp_path):
    root = _scratch_copy(tmp_path)
    (root / "newthing.py").write_text('"""A module nobody placed."""\n', encoding="utf-8")
    rep = check_package(root)
    assert any("stlc/newthing.py has no layer" in p for p in rep.unplaced), rep.unplaced


def test_checker_fails_on_an_unresolvable_import(tmp_path):
    root = _scratch_copy(tmp_path)
    _append(root / "numerics/robustness.py",
            "def _later(name):\n    import importlib\n    return importlib.import_module(name)")
    _append(root / "spec/ir.py", "from ..nothing_here import x")
    rep = check_package(root)
    assert any("cannot tell which module" in p for p in rep.unresolved), rep.unresolved
    assert any("stlc.nothing_here" in p for p in rep.unresolved), rep.unresolved
