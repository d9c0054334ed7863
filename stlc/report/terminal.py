"""Certificate → the compact terminal summary of ``stlc check`` / ``stlc report`` (stdlib only).

::

    stlc: CERTIFIED  δᵀ = 0.00214  (paper 0.01, falsified ≤ 0.3712)  require δ ≥ 0.001: met
      on C_ψ = X₀ ∩ C_ω(μ2): ...
      #  conjunct     fragment  paper  certified  binding assumption
      0  F[0, 2] mu1  delta1    0.01   0.00214    none: all 3 verified
      1  G[0, 2] mu2  delta0    0.89   0.8423     none: all 3 verified
    validation:    1000/1000 trials satisfied at δ = 0.00214; ...
    falsification: smallest violating ‖d‖ found = 0.3712, ...
    time:          parse 12 ms · compile 410 ms · ... · total 19.4 s

Plain text; colour (ANSI) only when asked or when the stream is a terminal and ``NO_COLOR`` is
unset.  Numbers use plain ``e`` notation so they can be copied into a command line.
"""

from __future__ import annotations

import os
import sys
from typing import Any, Mapping, TextIO

from . import view as _v

_COLOURS = {"ok": "\033[32m", "warn": "\033[33m", "bad": "\033[1;31m", "dim": "\033[2m", "bold": "\033[1m"}
_RESET = "\033[0m"


def _paint(text: str, what: str, color: bool) -> str:
    return f"{_COLOURS[what]}{text}{_RESET}" if color else text


def _table(rows: list[list[str]], indent: str = "  ") -> list[str]:
    widths = [max(len(r[k]) for r in rows) for k in range(len(rows[0]))]
    return [indent + "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]


def format_summary(cert: Any, *, color: bool = False, source_name: str | None = None) -> str:
    """The summary as text (ends with a newline)."""
    doc = _v.as_document(cert)
    verdict = doc["verdict"]
    label = {"certified": "CERTIFIED", "not_certified": "NOT CERTIFIED", "unsound": "UNSOUND"}[verdict]
    tone = {"certified": "ok", "not_certified": "warn", "unsound": "bad"}[verdict]
    head = f"stlc: {_paint(label, tone, color)}"
    if doc.get("unbounded"):
        head += "  δᵀ unbounded (every δ)"
    elif _v.is_number(doc.get("delta")):
        head += f"  δᵀ = {_v.num(doc['delta'], plain=True)}"
    extras = []
    if _v.is_number(doc.get("paper_delta")):
        extras.append(f"paper {_v.num(doc['paper_delta'], plain=True)}")
    fals = doc.get("falsification") if isinstance(doc.get("falsification"), Mapping) else None
    if fals and _v.is_number(fals.get("delta_upper")):
        extras.append(f"falsified ≤ {_v.num(fals['delta_upper'], plain=True)}")
    if extras:
        head += "  (" + ", ".join(extras) + ")"
    if _v.is_number(doc.get("require")):
        met = doc.get("meets_requirement")
        state = "met" if met is True else "NOT met" if met is False else "undecided"
        head += f"  require δ ≥ {_v.num(doc['require'], plain=True)}: " + _paint(state, "ok" if met else "bad", color)
    lines = [head]
    if source_name:
        lines.append(f"  certificate: {source_name}")
    if doc.get("reason"):
        lines.append("  " + _paint(f"reason: {doc['reason']}", tone, color))
    cset = doc.get("certified_set") if isinstance(doc.get("certified_set"), Mapping) else {}
    if isinstance(cset.get("description"), str) and cset["description"]:
        lines.append(f"  on {cset['description']}")
    if doc["conjuncts"]:
        rows = [["#", "conjunct", "fragment", "paper", "certified", "binding assumption"]]
        for i, c in enumerate(doc["conjuncts"]):
            rows.append([str(i), str(c.get("formula")), str(c.get("fragment")),
                         _v.num(c.get("paper"), plain=True, missing="-"), _v.conjunct_value(c, plain=True),
                         _v.binding_assumption(c).replace(_v.DASH, "-")])
        table = _table(rows)
        lines.append(_paint(table[0], "dim", color))
        lines.extend(table[1:])
    else:
        lines.append("  (no conjuncts)")
    val = doc.get("validation") if isinstance(doc.get("validation"), Mapping) else None
    if val:
        ok = val.get("trials") == val.get("satisfied")
        lines.append("validation:    " + _paint(_v.validation_line(val, plain=True), "ok" if ok else "bad", color))
    else:
        lines.append("validation:    not run")
    if fals:
        lines.append("falsification: " + _v.falsification_line(fals, plain=True))
    else:
        lines.append("falsification: not run")
    timings = doc.get("timings") if isinstance(doc.get("timings"), Mapping) else {}
    if timings:
        total = sum(float(t) for t in timings.values() if _v.is_number(t))
        parts = [f"{k} {_v.seconds(t)}" for k, t in timings.items()]
        lines.append("time:          " + " · ".join(parts) + f" · total {_v.seconds(total)}")
    return "\n".join(lines) + "\n"


def _wants_color(stream: TextIO) -> bool:
    if os.environ.get("NO_COLOR") or os.environ.get("TERM") == "dumb":
        return False
    isatty = getattr(stream, "isatty", None)
    return bool(isatty and isatty())


def print_summary(cert: Any, stream: TextIO | None = None, *, color: bool | None = None,
                  source_name: str | None = None) -> None:
    """Write the summary to ``stream`` (stdout); colour only on a terminal (unless told)."""
    stream = stream if stream is not None else sys.stdout
    use = _wants_color(stream) if color is None else color
    text = format_summary(cert, color=use, source_name=source_name)
    try:
        stream.write(text)
    except UnicodeEncodeError:  # a terminal that cannot show δ, ‖ or ≤
        enc = getattr(stream, "encoding", None) or "ascii"
        stream.write(text.encode(enc, errors="replace").decode(enc))
    stream.flush()


__all__ = ["format_summary", "print_summary"]
