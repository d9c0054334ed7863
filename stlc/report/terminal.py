"""Certificate → the compact terminal summary of ``stlc check`` / ``stlc report`` (stdlib only).

::

    stlc: CERTIFIED  δᵀ = 0.2057  (paper -1.305)
      certified set: all of X₀ = {x ∈ [-0.025, 0.025], v ∈ [-0.025, 0.025], θ ∈ [...], dθ ∈ [...]}
      #  conjunct     fragment  paper                               certified            method                 ...
      0  F[0, 2] mu1  delta1    2.764e-35 ≈ 0 (e^{L_f b} = e^{77})  unbounded (every δ)  contraction tube, ...
      1  G[0, 2] mu2  delta0    -1.305                              0.2057               linearised tube (Thm 2)
      δᵀ from conjunct 1: limited by the task's margin: ...; try: a smaller X₀ ...
    validation:    1000/1000 trials satisfied at δ = 0.2057; ...
    falsification: a violating disturbance exists at ‖d‖ = 0.3632 (robustness -6.341e-04; ...)
    time:          parse+compile 693 ms · bounds 9.42 s · ... · total 15.4 s

When not certified, one line per conjunct gives the binding cause first, and one what to try
next; ``verbose=True`` lists every reason and every conjunct's limit.  Plain text; colour (ANSI)
only when asked or when the stream is a terminal and ``NO_COLOR`` is unset.  Numbers use plain
``e`` notation so they can be copied into a command line.
"""

from __future__ import annotations

import os
import sys
from typing import Any, Mapping, TextIO

from . import explain
from . import view as _v

_COLOURS = {"ok": "\033[32m", "warn": "\033[33m", "bad": "\033[1;31m", "dim": "\033[2m", "bold": "\033[1m"}
_RESET = "\033[0m"


def _paint(text: str, what: str, color: bool) -> str:
    return f"{_COLOURS[what]}{text}{_RESET}" if color else text


def _table(rows: list[list[str]], indent: str = "  ") -> list[str]:
    widths = [max(len(r[k]) for r in rows) for k in range(len(rows[0]))]
    return [indent + "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]


def _head(doc: Mapping, color: bool) -> str:
    verdict = doc["verdict"]
    label = explain.verdict_label(doc, plain=True)
    below = doc.get("meets_requirement") is False and verdict == "certified"
    tone = "bad" if verdict == "unsound" else "warn" if (verdict == "not_certified" or below) else "ok"
    head = f"stlc: {_paint(label, tone, color)}"
    if doc.get("unbounded"):
        head += "  δᵀ unbounded (every δ)"
    elif _v.is_number(doc.get("delta")) and not below:
        head += f"  δᵀ = {_v.num(doc['delta'], plain=True)}"
    if _v.is_number(doc.get("paper_delta")):
        head += f"  (paper {_v.num(doc['paper_delta'], plain=True)})"
    if _v.is_number(doc.get("require")):
        met = doc.get("meets_requirement")
        state = "met" if met is True else "NOT met" if met is False else "undecided"
        head += f"  require δ ≥ {_v.num(doc['require'], plain=True)}: " + _paint(state, "ok" if met else "bad", color)
    return head


def format_summary(cert: Any, *, color: bool = False, source_name: str | None = None, verbose: bool = False) -> str:
    """The summary as text (ends with a newline); ``verbose`` adds every reason and limit.  User
    text in the certificate (file and model names) is made :func:`printable` first, so that
    no escape sequence of it reaches the terminal."""
    from ..errors import printable, printable_doc

    doc = printable_doc(_v.as_document(cert))
    source_name = printable(source_name) if source_name else source_name
    verdict = doc["verdict"]
    lines = [_head(doc, color)]
    if source_name:
        lines.append(f"  certificate: {source_name}")
    why = explain.reasons(doc)
    if verdict == "unsound" and doc.get("reason"):
        lines.append("  " + _paint(f"reason: {doc['reason']}", "bad", color))
    elif verdict == "certified" and doc.get("reason"):  # certified, but below the requirement
        lines.append("  " + _paint(f"reason: {doc['reason']}", "warn", color))
    elif why:
        total = sum(len(r["all"]) for r in why)
        more = "" if verbose or total == len(why) else f"; --verbose for all {total}"
        lines.append(f"  why not certified (the binding cause first{more}):")
        for r in why:
            who = f"conjunct {r['index']} `{r['formula']}`" if r["index"] is not None else "the certificate"
            lines.append("    " + _paint(f"{who}: {r['all'][0] if verbose else r['binding']}", "warn", color))
            if verbose:
                lines.extend(f"      - {x}" for x in r["all"][1:])
    lines.append("  " + explain.certified_set_line(doc, plain=True))
    channel = _v.disturbance_view(doc)
    if not channel["default"]:   # a declared channel; the paper's default goes unsaid
        lines.append("  disturbance: " + channel["text"])
    region = explain.certified_region_line(doc, plain=True)
    if region:
        lines.append("  " + region)
    if doc["conjuncts"]:
        rows = [["#", "conjunct", "fragment", "paper", "certified", "method", "binding assumption"]]
        for i, c in enumerate(doc["conjuncts"]):
            rows.append([str(i), str(c.get("formula")), str(c.get("fragment")), explain.paper_text(c, plain=True),
                         _v.conjunct_value(c, plain=True), explain.method_label(c),
                         _v.binding_assumption(c).replace(_v.DASH, "-")])
        table = _table(rows)
        lines.append(_paint(table[0], "dim", color))
        lines.extend(table[1:])
    else:
        lines.append("  (no conjuncts)")
    for lim in explain.limits(doc, plain=True):
        if not (verbose or lim["binds"] or verdict == "not_certified"):
            continue
        who = (f"δᵀ from conjunct {lim['index']}" if lim["binds"] else f"conjunct {lim['index']}")
        verb = {"limit": "limited by ", "blocked": "blocked by ", "none": ""}[lim["kind"]]
        lines.append(f"  {who}: {verb}{lim['limit']}" + (f"; try: {lim['try']}" if lim["try"] else ""))
    val = doc.get("validation") if isinstance(doc.get("validation"), Mapping) else None
    if val:
        ok = val.get("trials") == val.get("satisfied")
        lines.append("validation:    " + _paint(_v.validation_line(val, plain=True), "ok" if ok else "bad", color))
        for pc in _v.validation_conjuncts(val, plain=True):
            lines.append(f"               {pc}")
    else:
        lines.append("validation:    not run")
    fals = doc.get("falsification") if isinstance(doc.get("falsification"), Mapping) else None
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
                  source_name: str | None = None, verbose: bool = False) -> None:
    """Write the summary to ``stream`` (stdout); colour only on a terminal (unless told)."""
    stream = stream if stream is not None else sys.stdout
    use = _wants_color(stream) if color is None else color
    text = format_summary(cert, color=use, source_name=source_name, verbose=verbose)
    try:
        stream.write(text)
    except UnicodeEncodeError:  # a terminal that cannot show δ, ‖ or ≤
        enc = getattr(stream, "encoding", None) or "ascii"
        stream.write(text.encode(enc, errors="replace").decode(enc))
    stream.flush()


__all__ = ["format_summary", "print_summary"]
