"""Golden spec cases: one .stl file each, its expectation inside (black's habit).

``#! expect error L:C message`` — ``stlc parse`` exits 2, prints ``file:L:C: error: message...``
with the source line and a caret, and no traceback.
``#! expect fragments F1 F2 ...`` — the conjuncts' fragment labels, in order; optional ``#| ``
lines give the exact canonical text.  Valid cases also round-trip through the printer.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from stlc.cli import main

GOLDEN = Path(__file__).parent / "golden" / "spec"
CASES = sorted(GOLDEN.glob("*.stl"))


def _expectation(path: Path) -> tuple[str, str, list[str]]:
    lines = path.read_text().splitlines()
    head = lines[0]
    assert head.startswith("#! expect "), f"{path.name}: first line must be '#! expect ...'"
    kind, _, rest = head[len("#! expect "):].partition(" ")
    canon = [l[3:] for l in lines[1:] if l.startswith("#| ")]
    return kind, rest, canon


def test_corpus_is_large_enough():
    errors = [p for p in CASES if _expectation(p)[0] == "error"]
    assert len(errors) > 30
    assert len(CASES) - len(errors) >= 5


@pytest.mark.parametrize("path", CASES, ids=[p.stem for p in CASES])
def test_golden(path: Path, capsys):
    kind, rest, canon = _expectation(path)
    if kind == "error":
        loc, _, message = rest.partition(" ")
        rc = main(["parse", str(path)])
        out, err = capsys.readouterr()
        assert rc == 2, f"expected exit 2, got {rc}; stderr:\n{err}"
        assert "Traceback" not in err
        first = err.splitlines()[0]
        assert first.startswith(f"{path}:{loc}: error: "), first
        assert message in first, first
        lines = err.splitlines()
        assert any(set(l.strip()) == {"^"} for l in lines[1:]), f"no caret line in:\n{err}"
        assert any(l.startswith("hint: ") for l in lines), f"no hint in:\n{err}"
        return
    assert kind == "fragments"
    rc = main(["parse", str(path), "--json", "-"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    result = json.loads(out)
    assert [c["fragment"] for c in result["conjuncts"]] == rest.split()
    assert result["certifiable"] == ("monitor-only" not in rest.split())
    for c in result["conjuncts"]:
        assert (c["reason"] is None) == (c["fragment"] != "monitor-only")
    if canon:
        assert result["spec"].splitlines() == canon
    # the canonical text parses back to the same IR
    from stlc.api import resolve_spec
    spec, _ = resolve_spec(path)
    again, _ = resolve_spec(result["spec"])
    assert again == spec
