"""The dependency rule of ARCHITECTURE.md, kept true by walking every module's imports.

- each third-party library has one home: lark in spec/parse.py, sympy in symbolic/ (and the
  symbolic derivatives the certification asks for), jinja2 in report/html.py, matplotlib in
  report/figures.py, weasyprint in report/pdf.py;
- numerics/ imports neither sympy nor lark; spec/ imports nothing above it;
- ``stlc --help`` imports no matplotlib, sympy, weasyprint or jinja2.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "stlc"

HOMES = {
    "lark": {"spec/parse.py"},
    "sympy": {"symbolic/"},
    "jinja2": {"report/html.py"},
    "matplotlib": {"report/figures.py"},
    "weasyprint": {"report/pdf.py"},
}
#: layer -> stlc subpackages it must not import (the layers above it)
FORBIDDEN = {
    "spec/": ["model", "symbolic", "numerics", "certify", "validate", "report", "pipeline", "cli"],
    "numerics/": ["symbolic", "certify", "validate", "report", "pipeline", "cli", "model"],
    "model/": ["certify", "validate", "report", "pipeline", "cli"],
    "symbolic/": ["certify", "validate", "report", "pipeline", "cli"],
    "report/": ["certify", "validate", "pipeline", "cli", "numerics", "symbolic", "model"],
    "certify/": ["report", "pipeline", "cli", "validate"],
    "validate/": ["report", "pipeline", "cli", "certify"],
}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    rel = path.relative_to(PKG)
    depth = len(rel.parts) - 1
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = list(rel.parts[:-1])[: max(0, depth - (node.level - 1))]
                mod = ".".join(["stlc", *base] + ([node.module] if node.module else []))
                out.add(mod)
            elif node.module:
                out.add(node.module)
    return out


def _modules():
    return sorted(p for p in PKG.rglob("*.py"))


def test_third_party_libraries_have_one_home():
    bad = []
    for p in _modules():
        rel = str(p.relative_to(PKG))
        for mod in _imports(p):
            top = mod.split(".")[0]
            if top in HOMES and not any(rel.startswith(h) or rel == h for h in HOMES[top]):
                # the certification may ask symbolic/ for derivatives, never import sympy itself
                bad.append(f"{rel} imports {mod}")
    assert not bad, "\n".join(bad)


def test_layers_import_only_below():
    bad = []
    for p in _modules():
        rel = str(p.relative_to(PKG))
        for layer, above in FORBIDDEN.items():
            if not rel.startswith(layer):
                continue
            for mod in _imports(p):
                parts = mod.split(".")
                if parts[0] == "stlc" and len(parts) > 1 and parts[1] in above:
                    bad.append(f"{rel} imports {mod}")
    assert not bad, "\n".join(bad)


def test_help_is_light():
    code = ("import sys, stlc.cli as c; c.build_parser(); "
            "heavy = [m for m in ('matplotlib', 'sympy', 'weasyprint', 'jinja2', 'scipy') if m in sys.modules]; "
            "print(','.join(heavy))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       cwd=PKG.parent)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "", f"stlc --help imports {r.stdout.strip()}"
