"""Certificate JSON → a plain view model (dicts, lists, strings): every string and number of a
report is formatted here, and the templates only lay them out (the coverage.py habit).

A report is a pure function of a certificate: :func:`build_view` reads only the
``stlc.certificate/1`` document (see :mod:`stlc.results`), never the clock, the environment or
the pipeline.  Every optional part may be missing or ``null``; the view then carries a short
``"not available: <why>"`` note instead of failing.

Stdlib only (no jinja2, no matplotlib): figures appear here as *requests* (a title, a caption,
the raw data and the plot function's name), which :mod:`stlc.report.html` hands to
:mod:`stlc.report.figures`.
"""

from __future__ import annotations

import json
import math
import os
import re
from typing import Any, Mapping, Sequence

from ..errors import Span, UsageError
from ..results import READABLE_SCHEMAS, SCHEMA, STATUSES, VERDICTS
from . import evidence as _evidence
from . import explain, figdata
from .notation import _SUB, _SUP, DASH, display_name, is_number, math_name, num

# ---------------------------------------------------------------------------------------------
# loading and checking a certificate document


#: the largest certificate file read, and the most JSON values it may hold: a report of a
#: certificate with millions of array entries would take minutes to draw
MAX_CERTIFICATE_BYTES = 64 << 20
MAX_CERTIFICATE_VALUES = 2_000_000
_MAX_INT_DIGITS = 300


def _json_int(text: str) -> int:
    if len(text.lstrip("-")) > _MAX_INT_DIGITS:
        raise ValueError(f"an integer of {len(text)} digits")
    return int(text)


def _json_constant(name: str):
    raise ValueError(f"{name} is not a JSON number")


def load_certificate(path: str | os.PathLike) -> dict:
    """Read a certificate JSON file; a missing file, bad JSON or a non-certificate is a
    :class:`~stlc.errors.UsageError` (exit 2) that names the file (and the key path).  Size,
    nesting, integer length, NaN/Infinity and the number of values are bounded before the
    document is used."""
    name = os.fspath(path)
    try:
        if os.path.exists(name) and not os.path.isfile(name):
            raise UsageError("this is not a regular file", where=name,
                             hint="pass the JSON written by `stlc check --json`")
        size = os.path.getsize(name)
        if size > MAX_CERTIFICATE_BYTES:
            raise UsageError(f"the certificate file has {size:,} bytes, more than {MAX_CERTIFICATE_BYTES:,}", where=name,
                             hint="is this really a certificate written by `stlc check --json`?")
        with open(name, encoding="utf-8") as fh:
            text = fh.read()
    except FileNotFoundError:
        raise UsageError("the certificate file does not exist", where=name,
                         hint="pass the JSON written by `stlc check SPEC --json FILE`") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"cannot read the certificate file: {exc}", where=name) from None
    try:
        doc = json.loads(text.removeprefix("\ufeff"), parse_int=_json_int, parse_constant=_json_constant)
    except json.JSONDecodeError as exc:
        # located: file:line:col, the line and a caret (what `stlc diff` in CI shows)
        raise UsageError(f"the file is not valid JSON: {exc.msg}",
                         span=Span(exc.lineno, exc.colno, source=name, text=text.removeprefix("\ufeff")),
                         hint="pass the JSON written by `stlc check SPEC --json FILE`") from None
    except RecursionError:
        raise UsageError("the file is nested too deeply to be a certificate", where=name,
                         hint="pass the JSON written by `stlc check SPEC --json FILE`") from None
    except ValueError as exc:
        raise UsageError(f"the file holds a value a certificate cannot: {exc}", where=name,
                         hint="pass the JSON written by `stlc check SPEC --json FILE`") from None
    _count_values(doc, name)
    check_certificate(doc, source=name)
    return doc


def _count_values(doc: Any, name: str) -> None:
    n = 0
    stack = [doc]
    while stack:
        x = stack.pop()
        n += 1
        if n > MAX_CERTIFICATE_VALUES:
            raise UsageError(f"'{name}' holds more than {MAX_CERTIFICATE_VALUES:,} values",
                             hint="a certificate written by stlc keeps its arrays downsampled")
        if isinstance(x, dict):
            stack.extend(x.values())
        elif isinstance(x, list):
            stack.extend(x)


def _num_or_null(x: Any) -> bool:
    return x is None or (isinstance(x, (int, float)) and not isinstance(x, bool))


def check_certificate(doc: Any, *, source: str = "<certificate>") -> None:
    """Check the parts of a ``stlc.certificate/1`` document that every report needs.

    Raises :class:`~stlc.errors.UsageError` naming ``source`` and the key path.  Optional parts
    (validation, falsification, figure data, settings, ...) are not checked here: a malformed
    optional part is rendered as "not available".
    """
    hint = "pass the JSON written by `stlc check SPEC --json FILE`"

    def bad(key: str, msg: str) -> UsageError:
        return UsageError(f"not a stlc certificate: {msg}", where=f"{source}: {key}" if key else source,
                          hint=hint)

    if not isinstance(doc, Mapping):
        raise bad("", f"expected a JSON object, got {type(doc).__name__}")
    if doc.get("schema") not in READABLE_SCHEMAS:
        raise bad("schema", f"expected \"{SCHEMA}\" (or an earlier {', '.join(READABLE_SCHEMAS[:-1])}), "
                            f"got {json.dumps(doc.get('schema'))}")
    if doc.get("verdict") not in VERDICTS:
        raise bad("verdict", f"expected one of {', '.join(VERDICTS)}, got {json.dumps(doc.get('verdict'))}")
    for key in ("delta", "paper_delta"):
        if not _num_or_null(doc.get(key)):
            raise bad(key, f"expected a number or null, got {json.dumps(doc.get(key))}")
    if not isinstance(doc.get("spec"), str):
        raise bad("spec", "expected the canonical spec text (a string)")
    for key in ("model", "certified_set"):
        if not isinstance(doc.get(key), Mapping):
            raise bad(key, "expected an object")
    conj = doc.get("conjuncts")
    if not isinstance(conj, list):
        raise bad("conjuncts", "expected a list")
    for i, c in enumerate(conj):
        where = f"conjuncts[{i}]"
        if not isinstance(c, Mapping):
            raise bad(where, "expected an object")
        for key in ("formula", "fragment"):
            if not isinstance(c.get(key), str):
                raise bad(f"{where}.{key}", "expected a string")
        for key in ("paper", "certified"):
            if not _num_or_null(c.get(key)):
                raise bad(f"{where}.{key}", "expected a number or null")
        assumptions = c.get("assumptions", [])
        if not isinstance(assumptions, list):
            raise bad(f"{where}.assumptions", "expected a list")
        for j, a in enumerate(assumptions):
            if not isinstance(a, Mapping) or not isinstance(a.get("name"), str):
                raise bad(f"{where}.assumptions[{j}]", "expected an object with a name")
            if a.get("status") not in STATUSES:
                raise bad(f"{where}.assumptions[{j}].status",
                          f"expected one of {', '.join(STATUSES)}, got {json.dumps(a.get('status'))}")


def as_document(cert: Any) -> dict:
    """A :class:`~stlc.results.Certificate` or its JSON dict → the JSON dict (checked)."""
    if hasattr(cert, "to_json") and callable(cert.to_json):
        cert = cert.to_json()
    check_certificate(cert)
    return cert  # type: ignore[return-value]


# ---------------------------------------------------------------------------------------------
# numbers

def seconds(x: Any) -> str:
    """A duration: ``850 ms``, ``3.84 s``, ``2 min 05 s``."""
    if not is_number(x):
        return DASH
    x = float(x)
    if x < 0.001:
        return "< 1 ms"
    if x < 1:
        return f"{x * 1000:.0f} ms"
    if x < 120:
        return f"{x:.3g} s" if x < 10 else f"{x:.1f} s"
    m, s = divmod(int(round(x)), 60)
    return f"{m} min {s:02d} s"


def percent(x: Any, digits: int = 2) -> str:
    if not is_number(x):
        return DASH
    return f"{100 * float(x):.{digits}f} %"


def interval(pair: Any, *, plain: bool = False) -> str:
    if isinstance(pair, Sequence) and not isinstance(pair, str) and len(pair) == 2:
        return f"[{num(pair[0], plain=plain)}, {num(pair[1], plain=plain)}]"
    return fmt_any(pair, plain=plain)


def fmt_any(x: Any, *, plain: bool = False) -> str:
    """Any JSON value as one line of text (numbers through :func:`num`)."""
    if x is None:
        return DASH
    if isinstance(x, str):
        return x
    if isinstance(x, (bool, int, float)):
        return num(x, 6, plain=plain)
    if isinstance(x, Mapping):
        return ", ".join(f"{k} = {fmt_any(v, plain=plain)}" for k, v in x.items())
    if isinstance(x, Sequence):
        return "[" + ", ".join(fmt_any(v, plain=plain) for v in x) + "]"
    return str(x)


# ---------------------------------------------------------------------------------------------
# math notation: canonical spec text → Unicode tokens

_OPS = {">=": "≥", "<=": "≤", "!=": "≠", "==": "=", "&": "∧", "|": "∨", "!": "¬", "->": "→",
        "<->": "↔", "*": "·", "-": "−", "**": "^"}
_FUNCS = {"sqrt": "√", "pi": "π"}
_TOKEN = re.compile(r"(?P<num>\d+(?:\.\d*)?(?:[eE][+-]?\d+)?|\.\d+(?:[eE][+-]?\d+)?)"
                    r"|(?P<name>[A-Za-z_][A-Za-z_0-9]*)"
                    r"|(?P<op><->|->|>=|<=|==|!=|\*\*|[-+*/^&|!<>=(),\[\]:;{}])"
                    r"|(?P<ws>\s+)|(?P<other>.)")
_TEMPORAL = {"G", "F", "U", "R", "W"}
def _tok(text: str, kind: str = "") -> dict:
    return {"t": text, "sub": kind == "sub", "sup": kind == "sup"}


def _power_digits(toks: list[tuple[str | None, str]], i: int) -> int | None:
    """Index of the integer exponent after the power operator at ``i`` (spaces skipped)."""
    j = i + 1
    while j < len(toks) and toks[j][0] == "ws":
        j += 1
    if j < len(toks) and toks[j][0] == "num" and toks[j][1].isdigit() and len(toks[j][1]) <= 3:
        return j
    return None


def math_tokens(text: str) -> list[dict]:
    """Canonical formula/expression text → tokens ``{"t", "sub", "sup"}`` in Unicode math:
    ``G[0, 2] mu2 & !p`` → G₍[0,2]₎ μ₂ ∧ ¬p (interval and indices as subscripts, integer
    powers as superscripts).  A display aid only: the canonical text stays the reference."""
    out: list[dict] = []
    toks = [(m.lastgroup, m.group()) for m in _TOKEN.finditer(text)]
    i = 0
    while i < len(toks):
        kind, s = toks[i]
        if kind == "name" and s in _TEMPORAL and i + 1 < len(toks) and toks[i + 1][1] == "[":
            j = i + 1
            depth = 0
            inner: list[str] = []
            while j < len(toks):
                if toks[j][1] == "[":
                    depth += 1
                elif toks[j][1] == "]":
                    depth -= 1
                inner.append(toks[j][1])
                j += 1
                if depth == 0:
                    break
            sub = "".join(x for x in inner if not x.isspace()).replace(",", ", ").replace("-", "−")
            out.append(_tok(s))
            out.append(_tok(sub, "sub"))
            i = j
            continue
        if kind == "name":
            if s in _FUNCS:
                out.append(_tok(_FUNCS[s]))
            else:
                base, sub = math_name(s)
                out.append(_tok(base))
                if sub:
                    out.append(_tok(sub, "sub"))
        elif kind == "op" and s in ("^", "**") and _power_digits(toks, i) is not None:
            j = _power_digits(toks, i)
            while out and out[-1]["t"].isspace():
                out.pop()
            out.append(_tok(toks[j][1], "sup"))
            i = j + 1
            continue
        elif kind == "op":
            out.append(_tok(_OPS.get(s, s)))
        else:
            out.append(_tok(s))
        i += 1
    # merge neighbours of the same kind: fewer spans, same text
    merged: list[dict] = []
    for t in out:
        if merged and merged[-1]["sub"] == t["sub"] and merged[-1]["sup"] == t["sup"]:
            merged[-1] = _tok(merged[-1]["t"] + t["t"], "sub" if t["sub"] else "sup" if t["sup"] else "")
        else:
            merged.append(t)
    return merged


def math_plain(text: str) -> str:
    """:func:`math_tokens` flattened to one Unicode line (subscripts as ``_[...]``,
    digit subscripts as ₀₁₂, powers as ²)."""
    parts = []
    for t in math_tokens(text):
        if t["sub"]:
            parts.append(t["t"].translate(_SUB) if t["t"].isdigit() else "_" + t["t"])
        elif t["sup"]:
            parts.append(t["t"].translate(_SUP))
        else:
            parts.append(t["t"])
    return "".join(parts)


def _derivative(name: str) -> list[dict]:
    """The left side of a state equation: ẋ for a one-letter Latin name, else d(·)/dt."""
    base, sub = math_name(name)
    if len(base) == 1 and base.isascii():
        return [_tok(base + "\u0307")] + ([_tok(sub, "sub")] if sub else [])
    inner = [_tok(base)] + ([_tok(sub, "sub")] if sub else [])
    if len(base) == 1 and not sub:
        return [_tok("d")] + inner + [_tok("/dt")]
    return [_tok("d(")] + inner + [_tok(")/dt")]


def spec_math(spec: str) -> list[dict]:
    """The statements of a canonical spec that carry math (predicates, lets, the spec, the
    requirement) as lines of tokens: ``{"label": ..., "tokens": [...]}``."""
    lines = []
    for raw in spec.splitlines():
        line = raw.strip()
        m = re.match(r"^(predicate|let)\s+([A-Za-z_][A-Za-z_0-9]*)\s*=\s*(.*)$", line)
        if m:
            lines.append({"label": m.group(1), "tokens": math_tokens(m.group(2)) + [_tok(" ≔ ")]
                          + math_tokens(m.group(3))})
            continue
        m = re.match(r"^spec\s*=\s*(.*)$", line)
        if m:
            lines.append({"label": "spec", "tokens": [_tok("ψ = ")] + math_tokens(m.group(1))})
            continue
        m = re.match(r"^require\s+(.*)$", line)
        if m:
            lines.append({"label": "require", "tokens": math_tokens(m.group(1))})
    return lines


# ---------------------------------------------------------------------------------------------
# small accessors that tolerate missing or malformed optional parts


def _map(x: Any) -> Mapping:
    return x if isinstance(x, Mapping) else {}


def _list(x: Any) -> list:
    return list(x) if isinstance(x, (list, tuple)) else []


def _str(x: Any) -> str | None:
    return x if isinstance(x, str) and x.strip() else None


def _matrix(m: Any) -> list[list[str]] | None:
    rows = _list(m)
    if not rows:
        return None
    if all(is_number(v) for v in rows):  # a single row given flat
        rows = [rows]
    out = []
    for r in rows:
        if not isinstance(r, (list, tuple)):
            return None
        out.append([num(v, 5) for v in r])
    return out


def eigenvalues_text(eigs: Any, *, plain: bool = False) -> list[str]:
    """``[[re, im], ...]`` → ``["−4.893", "−2.203 ± 0.4225i", ...]`` (conjugate pairs merged)."""
    vals = []
    for e in _list(eigs):
        if isinstance(e, (list, tuple)) and len(e) == 2 and all(is_number(v) for v in e):
            vals.append((float(e[0]), float(e[1])))
        elif is_number(e):
            vals.append((float(e), 0.0))
    out, used = [], [False] * len(vals)
    for i, (re_, im) in enumerate(vals):
        if used[i]:
            continue
        used[i] = True
        if abs(im) <= 1e-12 * max(1.0, abs(re_)):
            out.append(num(re_, 4, plain=plain))
            continue
        for j in range(i + 1, len(vals)):
            if not used[j] and math.isclose(vals[j][0], re_, rel_tol=1e-9, abs_tol=1e-12) \
                    and math.isclose(vals[j][1], -im, rel_tol=1e-9, abs_tol=1e-12):
                used[j] = True
                out.append(f"{num(re_, 4, plain=plain)} ± {num(abs(im), 4, plain=plain)}i")
                break
        else:
            sign = "+" if im >= 0 else ("-" if plain else "−")
            out.append(f"{num(re_, 4, plain=plain)} {sign} {num(abs(im), 4, plain=plain)}i")
    return out


# ---------------------------------------------------------------------------------------------
# the parts of the view

_VERDICT = {
    "certified": ("CERTIFIED", "ok"),
    "not_certified": ("NOT CERTIFIED", "warn"),
    "unsound": ("UNSOUND", "bad"),
}
_FRAGMENT = {
    "delta0": ("δ⁰", "G[0,b] ω: invariance of the safe set (Theorem 1)"),
    "delta1": ("δ¹", "a general conjunct through Δ, L_ρ and L_f (Theorem 2)"),
    "monitor-only": ("monitor only", "the paper has no theorem for it; a proven state tube may still certify it"),
}
_STATUS = {"verified": ("verified", "ok"), "assumed": ("assumed", "warn"), "violated": ("violated", "bad")}
_PARAMS = (("Delta", "Δ (min robustness on the initial set)"), ("L_f", "L_f (Lipschitz constant of f_cl)"),
           ("L_rho", "L_ρ (Lipschitz constant of ρ)"), ("b", "b (horizon, s)"), ("alpha", "α (class-K∞ function)"))


def binding_assumption(c: Mapping) -> str:
    """The assumption that decides a conjunct's value, for the summaries: the first violated
    one, else the first merely assumed one, else ``details.binding`` if recorded."""
    assumptions = [a for a in _list(c.get("assumptions")) if isinstance(a, Mapping)]
    for status in ("violated", "assumed"):
        # the same order as the reasons (explain): the user's false statement, then Δ < 0, ...
        for a in sorted(assumptions, key=explain.cause_rank):
            if a.get("status") == status:
                return f"{a.get('name')} ({status})"
    binding = _str(_map(c.get("details")).get("binding"))
    if binding:
        return binding
    if assumptions:
        return f"none: all {len(assumptions)} verified"
    return DASH


def conjunct_value(c: Mapping, *, plain: bool = False) -> str:
    if c.get("unbounded"):
        return "unbounded (every δ)"
    if is_number(c.get("certified")):
        return num(c["certified"], plain=plain)
    return "not certified"


def method_rows(c: Mapping) -> list[dict]:
    """The conjunct's methods as rows: name, role, status and the value, or why there is none
    (a method the schedule did not run says ``not computed (dominated by …)``)."""
    rows = []
    for m in _evidence.methods(c):
        status = _str(m.get("status")) or DASH
        skipped = _str(m.get("skipped"))
        if m.get("unbounded"):
            value = "unbounded (every δ)"
        elif is_number(m.get("value")):
            value = num(m["value"])
        elif skipped:
            value = skipped
        else:
            value = _str(m.get("reason")) or DASH
        rows.append({"name": _str(m.get("method")) or DASH, "role": _str(m.get("role")) or DASH,
                     "status": status, "value": value,
                     "not_computed": bool(skipped and skipped.startswith("not computed")),
                     "chosen": status == "chosen"})
    return rows


def _conjunct_view(i: int, c: Mapping) -> dict:
    frag = str(c.get("fragment"))
    frag_label, frag_text = _FRAGMENT.get(frag, (frag, ""))
    bounds = []
    method = _str(c.get("method"))
    methods = method_rows(c)
    not_computed = {m["name"] for m in methods if m["not_computed"]}
    for k, v in _map(c.get("bounds")).items():
        chosen = bool(method and (k == method or (is_number(v) and is_number(c.get("certified"))
                                                  and v == c.get("certified") and k != "paper")))
        bounds.append({"name": str(k), "value": num(v) if v is not None else (
            # every variant but the linearised tube's is the polyline method's
            "not computed" if (k if k == "linearised" else "polyline") in not_computed else "not available"),
            "chosen": chosen})
    params = []
    for key, label in _PARAMS:
        v = c.get(key)
        if v is not None:
            params.append({"name": label, "value": num(v, 5) if not isinstance(v, str) else v})
    argmin = _map(c.get("argmin"))
    assumptions = []
    counts = {s: 0 for s in STATUSES}
    for a in _list(c.get("assumptions")):
        if not isinstance(a, Mapping):
            continue
        st = str(a.get("status"))
        label, css = _STATUS.get(st, (st, "warn"))
        counts[st] = counts.get(st, 0) + 1
        assumptions.append({"name": str(a.get("name")), "status": label, "css": css,
                            "detail": str(a.get("detail") or "")})
    certified = c.get("certified")
    if c.get("unbounded"):
        value_css = "ok"
    elif is_number(certified):
        value_css = "ok" if not counts.get("violated") else "bad"
    else:
        value_css = "bad"
    formula = str(c.get("formula"))
    return {
        "index": i,
        "anchor": f"conjunct-{i}",
        "formula": formula,
        "math": math_tokens(formula),
        "fragment": frag,
        "fragment_label": frag_label,
        "fragment_text": frag_text,
        "theorem": _str(c.get("theorem")) or DASH,
        "paper": explain.paper_text(c),
        "certified": conjunct_value(c),
        "value_css": value_css,
        "reason": _str(c.get("reason")) or "",
        "method": explain.method_label(c) + (f" ({method})" if method else ""),
        "bounds": bounds,
        "methods": methods,
        "params": params,
        "argmin": ", ".join(f"{display_name(k)} = {num(v, 5)}" for k, v in argmin.items()) if argmin else "",
        "assumptions": assumptions,
        "counts": ", ".join(f"{n} {s}" for s, n in counts.items() if n) or "none recorded",
        "binding": binding_assumption(c),
    }


def validation_css(val: Mapping) -> str:
    """``bad`` for a violation inside the domain (the only thing that contradicts a certificate),
    ``warn`` when trials left the domain (not counted satisfied), else ``ok``."""
    left = left_domain_count(val) or 0
    if not is_number(val.get("trials")) or not val.get("trials"):
        return ""  # skipped: neither good nor bad
    if is_number(val.get("in_domain_violations")):
        return "bad" if val["in_domain_violations"] > 0 else "warn" if left else "ok"
    return "ok" if val.get("trials") == val.get("satisfied") else "warn" if left else "bad"


def _verdict_view(doc: Mapping) -> dict:
    verdict = str(doc["verdict"])
    _, css = _VERDICT[verdict]
    label = explain.verdict_label(doc)
    below = verdict == "certified" and doc.get("meets_requirement") is False
    if below:
        css = "warn"
    delta = doc.get("delta")
    if doc.get("unbounded"):
        delta_text = "unbounded: the task holds for every δ"
    elif is_number(delta):
        delta_text = num(delta)
    else:
        delta_text = "none"
    if verdict == "certified":
        headline = ("certified for every disturbance bound δ" if doc.get("unbounded")
                    else f"certified: ‖d(t)‖₂ ≤ δᵀ = {num(delta)} keeps the task satisfied")
    elif verdict == "unsound":
        headline = "UNSOUND: a disturbance inside the certified bound violates the task"
    else:
        headline = "no disturbance bound is certified"
    fals = _map(doc.get("falsification"))
    val = _map(doc.get("validation"))
    rows = [
        {"name": "certified δᵀ (Theorem 3)", "value": delta_text, "css": css},
        {"name": "paper's formulas, assumptions at face value", "value": num(doc.get("paper_delta"),
                                                                             missing="not available"), "css": ""},
        {"name": "falsification", "value": explain.falsification_statement(fals) if fals
            else "not available: falsification was not run", "css": ""},
    ]
    if val:
        rows.append({"name": "Monte Carlo" + (f" at δ = {num(val['delta'])}" if is_number(val.get("delta")) else ""),
                     "value": validation_line(val),
                     "css": validation_css(val)})
        left = left_domain_count(val)
        if left is not None:
            rows.append({"name": "Monte Carlo trials that left the domain X",
                         "value": f"{num(int(left))} (not counted satisfied: the model is not trusted outside X)"
                         if left else "0", "css": "warn" if left else ""})
    req = doc.get("require")
    if is_number(req):
        met = doc.get("meets_requirement")
        rows.append({"name": f"requirement δ ≥ {num(req)}",
                     "value": "met" if met is True else "not met" if met is False else "undecided",
                     "css": "ok" if met is True else "bad" if met is False else "warn"})
    cset = _map(doc.get("certified_set"))
    shown = [doc.get("delta"), doc.get("paper_delta"), fals.get("delta_upper"), val.get("delta")]
    if any(is_number(x) and x > 0 for x in shown):
        interval, interval_why = _build(figdata.interval_data, doc)
    else:
        interval, interval_why = None, "not available: no positive δ was certified, computed or falsified"
    reasons = [{**r, "who": f"conjunct {r['index']}" if r["index"] is not None else "the certificate"}
               for r in (explain.reasons(doc) if verdict == "not_certified" else [])]
    limits = []
    for lim in explain.limits(doc):
        who = f"δᵀ from conjunct {lim['index']}" if lim["binds"] else f"conjunct {lim['index']}"
        verb = {"limit": "limited by ", "blocked": "blocked by ", "none": ""}[lim["kind"]]
        limits.append({"who": who, "formula": lim["formula"], "text": verb + lim["limit"], "try": lim["try"],
                       "binds": lim["binds"]})
    return {
        "code": verdict, "label": label, "css": css, "headline": headline,
        "reason": (_str(doc.get("reason")) or "") if not reasons else "",
        "reasons": reasons, "limits": limits,
        "delta": delta_text, "rows": rows,
        "certified_on": _str(cset.get("description")) or "",
        "certified_set": explain.certified_set_line(doc),
        "certified_region": explain.certified_region_line(doc),
        "interval": interval,
        "interval_why": interval_why,
    }


def left_domain_count(val: Mapping) -> Any:
    """Trials that left the domain X: ``left_domain_count``; older certificates record only
    ``left_domain``, the fraction of trials (a float in [0, 1]), scaled here by ``trials``."""
    n = val.get("left_domain_count")
    if is_number(n):
        return int(n)
    frac, trials = val.get("left_domain"), val.get("trials")
    if is_number(frac) and is_number(trials) and 0 <= frac <= 1:
        return int(round(frac * trials))
    return None


def validation_line(val: Mapping, *, plain: bool = False) -> str:
    """``1000/1000 trials satisfied at δ = …; min ρ = …; P(violation) ≤ … (95 %)``, and the
    trials that left the domain (never counted satisfied: the model is not trusted there)."""
    if val.get("skipped") and not val.get("trials"):
        return f"skipped: {_str(val['skipped'])}"
    trials, sat = val.get("trials"), val.get("satisfied")
    parts = [f"{num(sat)}/{num(trials)} trials satisfied"]
    if is_number(val.get("delta")):
        parts[0] += f" at δ = {num(val['delta'], plain=plain)}"
    if is_number(val.get("min_robustness")):
        parts.append(f"min ρ = {num(val['min_robustness'], plain=plain)}")
    if is_number(val.get("violation_upper95")):
        parts.append(f"P(violation) ≤ {percent(val['violation_upper95'])} (95 %)")
    left = left_domain_count(val)
    if left:
        parts.append(f"{num(int(left))} left the domain X (not counted satisfied)")
    if is_number(val.get("in_domain_violations")):
        parts.append(f"{num(int(val['in_domain_violations']))} in-domain violations")
    return "; ".join(parts)


def validation_conjuncts(val: Mapping, *, plain: bool = False) -> list[str]:
    """One line per conjunct when the validation records them: ``F[0, 2] mu1: 1000/1000
    satisfied, min ρ = 0.204``."""
    out = []
    trials = val.get("trials")
    for c in _list(val.get("conjuncts")):
        if not isinstance(c, Mapping):
            continue
        sat = c.get("satisfied")
        text = f"{c.get('formula')}: "
        text += f"{num(sat)}/{num(trials)} satisfied" if is_number(sat) else "satisfied: " + fmt_any(sat)
        if is_number(c.get("min_robustness")):
            text += f", min ρ = {num(c['min_robustness'], plain=plain)}"
        out.append(text)
    return out


def falsification_line(fals: Mapping, *, plain: bool = False) -> str:
    """The falsifier's result as a fact (:func:`~stlc.report.explain.falsification_statement`)
    and how it was found."""
    ce = fals.get("counterexample")
    method = _str(fals.get("method")) or (_str(ce.get("method")) if isinstance(ce, Mapping) else None)
    how = [f"found by {method}" if method else None,
           f"{num(fals.get('evaluations'))} evaluations" if is_number(fals.get("evaluations")) else None,
           f"budget {seconds(fals.get('budget_s'))}" if is_number(fals.get("budget_s")) else None]
    if isinstance(ce, Mapping) and is_number(ce.get("robustness")):
        how.insert(0, f"robustness {num(ce['robustness'], plain=plain)}")
    how_text = "; ".join(x for x in how if x)
    return explain.falsification_statement(fals, plain=plain) + (f" ({how_text})" if how_text else "")


def _validation_view(doc: Mapping) -> dict:
    val = doc.get("validation")
    if not isinstance(val, Mapping):
        return {"available": False, "why": "not available: Monte Carlo validation was not run "
                                           "(--trials 0) or this certificate predates it", "rows": [], "line": "",
                "conjuncts": [], "left_domain": None}
    trials, sat = val.get("trials"), val.get("satisfied")
    if val.get("skipped") and not trials:
        return {"available": False, "why": f"not run: {_str(val['skipped']) or 'skipped'}", "rows": [], "line": "",
                "conjuncts": [], "left_domain": None}
    left = left_domain_count(val)
    rows = [
        {"name": "trials", "value": num(trials)},
        {"name": "satisfied", "value": f"{num(sat)} / {num(trials)}"
                                       + (f" ({percent(sat / trials, 1)})" if is_number(trials) and trials and is_number(sat) else "")},
        {"name": "disturbance bound δ", "value": num(val.get("delta"))},
        {"name": "minimum robustness", "value": num(val.get("min_robustness"))},
        {"name": "violation probability, 95 % upper bound (Clopper–Pearson)", "value": percent(val.get("violation_upper95"))},
        {"name": "trajectories that left the domain X (not counted satisfied)",
         "value": num(int(left)) if left is not None else DASH},
    ]
    if is_number(val.get("in_domain_violations")):
        rows.append({"name": "violations inside the domain (these contradict a certificate)",
                     "value": num(int(val["in_domain_violations"]))})
    dist = _map(val.get("disturbances"))
    if dist:
        rows.append({"name": "disturbance families", "value": ", ".join(f"{k}: {num(v)}" for k, v in dist.items())})
    per = [{"formula": str(c.get("formula")), "math": math_tokens(str(c.get("formula"))),
            "satisfied": f"{num(c.get('satisfied'))} / {num(trials)}" if is_number(c.get("satisfied")) else DASH,
            "min_robustness": num(c.get("min_robustness"))}
           for c in _list(val.get("conjuncts")) if isinstance(c, Mapping)]
    return {"available": True, "why": "", "rows": rows, "css": validation_css(val), "line": validation_line(val),
            "conjuncts": per, "left_domain": num(int(left)) if left else None,
            "conjuncts_why": "" if per else "this certificate records no per-conjunct results (only the whole task ψ)"}


def _falsification_view(doc: Mapping) -> dict:
    fals = doc.get("falsification")
    if not isinstance(fals, Mapping):
        return {"available": False, "why": "not available: falsification was not run (--no-falsify)",
                "rows": [], "line": "", "counterexample": None}
    ce = fals.get("counterexample")
    rows = [
        {"name": "result", "value": explain.falsification_statement(fals)},
        {"name": "smallest violating ‖d‖ found (δ_upper)", "value": num(fals.get("delta_upper"), missing="none found")},
        {"name": "search cap on ‖d‖ (not a bound: where the search stops)", "value": num(fals.get("cap"))},
        {"name": "method", "value": _str(fals.get("method")) or (_str(ce.get("method")) if isinstance(ce, Mapping)
                                                                 else None) or DASH},
        {"name": "evaluations", "value": num(fals.get("evaluations"))},
        {"name": "time budget", "value": seconds(fals.get("budget_s"))},
    ]
    if _str(fals.get("stopped")):
        rows.append({"name": "stopped", "value": _str(fals.get("stopped"))})
    cview = None
    if isinstance(ce, Mapping):
        cview = {"delta": num(ce.get("delta")), "robustness": num(ce.get("robustness")),
                 "method": _str(ce.get("method")) or DASH,
                 "x0": ", ".join(f"{display_name(k)} = {num(v, 5)}" for k, v in _map(ce.get("x0")).items()) or DASH}
    return {"available": True, "why": "", "rows": rows, "line": falsification_line(fals), "counterexample": cview}


def disturbance_view(doc: Mapping) -> dict:
    """The disturbance channel of the certificate (``model.disturbance``): ``text`` one line,
    ``matrix`` B_d as rows of numbers, ``norm`` (``"2"`` or ``"inf"``), ``default``.  A certificate
    written before channels existed has none: the paper's channel (identity, 2-norm) is meant."""
    d = _map(_map(doc.get("model")).get("disturbance"))
    rows = [[float(v) for v in r] for r in _list(d.get("matrix")) if isinstance(r, list)]
    norm = "inf" if str(d.get("norm")) == "inf" else "2"
    default = bool(d.get("default", True)) if d else True
    nm = "‖d‖₂" if norm == "2" else "‖d‖∞"
    n, m = len(rows), (len(rows[0]) if rows else 0)
    ident = (not rows) or (n == m and all(v == (1.0 if i == j else 0.0) for i, r in enumerate(rows)
                                          for j, v in enumerate(r)))
    if ident:
        text = f"d enters every state (B_d = I), {nm} ≤ δ" + (" (the default)" if default else "")
    else:
        mat = "; ".join(" ".join(num(v, 4, plain=True) for v in r) for r in rows)
        text = f"ẋ = f_cl(x) + B_d d, B_d = [{mat}] ({n}×{m}), {nm} ≤ δ"
    return {"text": text, "matrix": rows, "norm": norm, "default": default, "identity": ident}


def _model_view(doc: Mapping) -> dict:
    model = _map(doc.get("model"))
    states = [{"name": str(s.get("name")), "math": math_tokens(str(s.get("name"))),
               "unit": s["unit"].strip() if isinstance(s.get("unit"), str) else "",
               "min": num(s.get("min")), "max": num(s.get("max"))}
              for s in _list(model.get("states")) if isinstance(s, Mapping)]
    inputs = []
    for u in _list(model.get("inputs")):
        if isinstance(u, Mapping):
            lo, hi = u.get("min"), u.get("max")
            rng = ("saturated to " + interval([lo, hi])) if (lo is not None or hi is not None) else "not saturated"
            unit = u["unit"].strip() if isinstance(u.get("unit"), str) and u["unit"].strip() else ""
            inputs.append({"name": str(u.get("name")) + (f" ({unit})" if unit else ""), "range": rng})
    equations = [{"lhs": _derivative(str(k)), "rhs": math_tokens(str(v)), "text": f"d{k}/dt = {v}"}
                 for k, v in _map(model.get("equations")).items()]
    ctl = _map(model.get("controller"))
    controller = None
    if ctl:
        controller = {"type": _str(ctl.get("type")) or DASH, "K": _matrix(ctl.get("K")),
                      "eigenvalues": eigenvalues_text(ctl.get("eigenvalues")), "P": _matrix(ctl.get("P"))}
    return {"name": _str(model.get("name")) or "unnamed model", "description": _str(model.get("description")) or "",
            "source": _str(model.get("source")) or "", "states": states, "inputs": inputs,
            "equations": equations, "controller": controller, "disturbance": disturbance_view(doc),
            "why_equations": "" if equations else "not available: the certificate records no equations"}


def _units(doc: Mapping) -> dict[str, str]:
    return {str(s.get("name")): s["unit"].strip() for s in _list(_map(doc.get("model")).get("states"))
            if isinstance(s, Mapping) and isinstance(s.get("unit"), str) and s["unit"].strip()}


def _box_rows(box: Any, units: Mapping[str, str]) -> list[dict]:
    return [{"name": str(k), "math": math_tokens(str(k)), "unit": units.get(str(k), ""), "value": interval(v)}
            for k, v in _map(box).items()]


def _sets_view(doc: Mapping) -> dict:
    cs = _map(doc.get("certified_set"))
    domain = _box_rows(cs.get("domain"), _units(doc))
    if not domain:  # fall back on the model's state box, which is the default domain
        domain = [{"name": r["name"], "math": r["math"], "unit": r["unit"], "value": f"[{r['min']}, {r['max']}]"}
                  for r in _model_view(doc)["states"]]
    initial = _box_rows(cs.get("initial_box"), _units(doc))
    region = [{"name": str(k), "value": fmt_any(v)} for k, v in _map(cs.get("region")).items()]
    return {"description": _str(cs.get("description")) or "not available: the certificate does not describe the set",
            "domain": domain, "initial": initial,
            "initial_note": "" if initial else "the whole domain X (no initial box recorded)",
            "constraints": [str(c) for c in _list(cs.get("initial_constraints"))],
            "region": region}


# settings left to "automatic" (null) and the detail keys that record what was used
_EFFECTIVE = {"resolution": ("resolution",), "cells": ("cells", "cells_per_dim"), "dt_certification": ("dt",)}


def _effective(doc: Mapping, key: str) -> str:
    """What an automatic setting resolved to, read from the conjuncts' details (δ⁰: resolution;
    δ¹ and Theorem 2 inside G: dt, cells): ``23 (automatic)``, or per conjunct when they differ."""
    found: list[tuple[int, str]] = []
    for i, c in enumerate(_list(doc.get("conjuncts"))):
        det = _map(_map(c).get("details"))
        for d in (det, _map(_map(det.get("theorem2")).get("details"))):
            main = d.get(_EFFECTIVE[key][0])
            if is_number(main):
                text = num(main)
                if key == "cells" and is_number(d.get("cells_per_dim")):
                    text += f", {num(d['cells_per_dim'])} per dimension"
                found.append((i, text))
                break
    if not found:
        return "automatic (not recorded)"
    values = list(dict.fromkeys(t for _, t in found))
    if len(values) == 1:
        return f"{values[0]} (automatic)"
    return "automatic: " + ", ".join(f"{t} (conjunct {i})" for i, t in found)


def _repro_view(doc: Mapping) -> dict:
    settings = _map(doc.get("settings"))
    timings = _map(doc.get("timings"))
    total = sum(float(v) for v in timings.values() if is_number(v))
    trows = [{"stage": str(k), "time": seconds(v),
              "share": percent(float(v) / total, 0) if is_number(v) and total > 0 else DASH}
             for k, v in timings.items()]
    kernel = _map(doc.get("kernel"))
    seed = doc.get("seed", settings.get("seed"))
    return {
        "command": _str(doc.get("command")) or "",
        "seed": num(seed) if seed is not None else "not recorded",
        "settings": [{"name": str(k), "value": _effective(doc, str(k)) if v is None and str(k) in _EFFECTIVE
                      else fmt_any(v)} for k, v in settings.items()],
        "versions": [{"name": str(k), "value": fmt_any(v)} for k, v in _map(doc.get("versions")).items()],
        "timings": trows, "total": seconds(total) if trows else DASH,
        "kernel_sha": _str(kernel.get("sha256")) or "",
        "kernel_source": _str(kernel.get("source")) or "",
        "kernel_lines": len((_str(kernel.get("source")) or "").splitlines()),
    }


# ---------------------------------------------------------------------------------------------
# figure requests


_NARROW = ("delta0_gamma_plot", "robustness_map_plot")
_MALFORMED = (KeyError, IndexError, TypeError, ValueError)


def _fig(key: str, title: str, caption: str, plot: str, data: Any, why: str = "", alt: str = "") -> dict:
    """A figure request; ``alt`` is its text alternative (the title when not given)."""
    return {"key": key, "anchor": f"fig-{key}", "title": title, "caption": caption, "plot": plot,
            "data": data if not why else None, "why": why, "svg": "", "alt": alt or title,
            "css": "fig narrow" if plot in _NARROW else "fig wide"}


def _build(builder, *args) -> tuple[Any, str]:
    """(data object, "") or (None, the "not available" note) for malformed figure data."""
    try:
        return builder(*args), ""
    except _MALFORMED as exc:
        return None, f"not available: the figure data is malformed ({type(exc).__name__}: {exc})"


def _tube_of(c: Mapping) -> Mapping:
    return _evidence.tube(c)


def _initial_is_point(doc: Mapping) -> bool:
    ib = _map(_map(doc.get("certified_set")).get("initial_box"))
    return bool(ib) and all(isinstance(v, Sequence) and len(v) == 2 and v[0] == v[1] for v in ib.values())


def _region_figures(doc: Mapping) -> list[dict]:
    """The certified-region figure (cells of X₀ on slices) and the phase-plane tube figure."""
    figs = []
    title = "Certified region: cells of X₀"
    if _initial_is_point(doc):
        figs.append(_fig("region", title, "", "region_plot", None,
                         "not available: X₀ is a single point, so there is no region of it to draw (the certificate "
                         "holds from that point)"))
    elif _safe_layers(doc) and not figdata.region_layers(doc):
        figs.append(_fig("region", title, "", "region_plot", None,
                         "not available: the certificate records no paving of X₀ for the conjunct that decided δᵀ "
                         "and no certified region (run `stlc check` with --at-delta D)"))
    else:
        data, why = _build(figdata.region_data, doc)
        alt = ""
        if data:
            alt = (f"{len(data['panels'])} panel{'s' if len(data['panels']) > 1 else ''} of rectangles, the cells of X₀ "
                   + ", ".join(f"{p['xlabel']} against {p['ylabel']}" for p in data["panels"][:data["ncols"]]) + "; "
                   + "; ".join(("cells coloured by their certified δ from " + figdata.fmt(L["vmin"]) + " to "
                                + figdata.fmt(L["vmax"])) if L["kind"] == "paving" else
                               (f"{L['n_certified']} of {L['n_cells']} cells certified at δ = {figdata.fmt(L['delta'])}")
                               for L in data["layers"])
                   + ("; a cross marks the counterexample's x₀" if data["x0"] else ""))
        figs.append(_fig("region", title, figdata.region_caption(data) if data else "", "region_plot", data, why,
                         alt=alt))
    title = "Proven tube in the phase plane"
    pp = doc.get("phase_plane")
    if not isinstance(pp, Mapping):
        conj = [c for c in _list(doc.get("conjuncts")) if isinstance(c, Mapping)]
        n = len(_list(_map(doc.get("model")).get("states")))
        why = ("not available: the model has one state, so there is no plane" if n == 1 else
               "not available: nothing is certified, so no tube is proved" if not is_number(doc.get("delta")) else
               "not available: Monte Carlo validation was not run" if not isinstance(doc.get("validation"), Mapping)
               else "not available: the conjunct that decided δᵀ records no tube (it was not certified by a tube method)"
               if conj else "not available: no conjuncts")
        figs.append(_fig("phase-plane", title, "", "phase_plane_plot", None, why))
    else:
        data, why = _build(figdata.phase_plane_data, doc)
        alt = ""
        if data:
            alt = (f"the tube's boxes of conjunct {data['conjunct']} in the {data['xlabel']} against {data['ylabel']} "
                   f"plane with {len(data['runs'])} Monte Carlo trajectories inside and the boundary of "
                   f"{data['predicate_label']}")
        figs.append(_fig("phase-plane", title + (f" (conjunct {data['conjunct']}: {data['formula']})" if data else ""),
                         figdata.phase_plane_caption(data) if data else "", "phase_plane_plot", data, why, alt=alt))
    return figs


def _safe_layers(doc: Mapping) -> bool:
    """Can the region's layers be read (malformed cells are the figure's own "malformed" note)?"""
    try:
        figdata.region_layers(doc)
    except _MALFORMED:
        return False
    return True


def figure_requests(doc: Mapping) -> list[dict]:
    """The report's figures, in order, each ``{key, anchor, title, caption, plot, data, why}``:
    ``data`` is the figure's data object (:mod:`stlc.report.figdata`), ``why`` the "not
    available" note when the certificate lacks the data or it is malformed (``data`` is then
    None)."""
    figs: list[dict] = []
    val = doc.get("validation")
    val = val if isinstance(val, Mapping) else None
    if val is None:
        figs.append(_fig("histogram", "Monte Carlo robustness", "", "histogram_plot", None,
                         "not available: Monte Carlo validation was not run"))
    elif not (_map(val.get("histogram")).get("counts") or any(
            _map(_map(c).get("histogram")).get("counts") for c in _list(val.get("conjuncts")))):
        figs.append(_fig("histogram", "Monte Carlo robustness", "", "histogram_plot", None,
                         "not available: the validation recorded no histogram"))
    else:
        data, why = _build(figdata.histogram_data, doc)
        per = bool(data and data["per_conjunct"])
        left = data["left_domain"] if data else None
        figs.append(_fig(
            "histogram", "Monte Carlo robustness" + (" per conjunct" if per else ""),
            f"Robustness of {num(val.get('trials'))} disturbed trials with ‖d‖ ≤ {num(val.get('delta'))}"
            + (", one panel per conjunct" if per else " (of the whole task ψ; this certificate records no "
                                                       "per-conjunct histograms)")
            + "; a trial right of the red zero line satisfies it (the paper's Fig. 3)."
            + (f" {num(left)} trials left the domain X: the model is not trusted there, so they are not "
               "counted satisfied." if left else ""),
            "histogram_plot", data, why))
    trajs = _list(val.get("trajectories")) if val else []
    if not trajs:
        figs.append(_fig("trajectories", "Nominal and disturbed trajectories", "", "trajectories_plot", None,
                         "not available: Monte Carlo validation was not run" if not val
                         else "not available: the validation recorded no trajectories"))
    else:
        data, why = _build(figdata.trajectories_data, doc)
        start = {"worst": "from the worst trial's x₀, so the gap between the dashed and the red curves is the "
                          "disturbance's effect",
                 "other": "from the x₀ in its legend", "unknown": "from an x₀ this certificate does not record"}
        nominal = (f"The dashed black curve is the undisturbed run {start[data['nominal_from']]}. "
                   if data and data["nominal_from"] else "")
        figs.append(_fig(
            "trajectories", "Nominal and disturbed trajectories",
            "States of the worst and of typical disturbed trials and the predicate functions h(x(t)) with "
            f"their threshold h = 0 (the paper's Fig. 4). {nominal}".rstrip(),
            "trajectories_plot", data, why))
    conj = [c for c in _list(doc.get("conjuncts")) if isinstance(c, Mapping)]
    d0 = [(i, c) for i, c in enumerate(conj) if c.get("fragment") == "delta0"]
    if not d0:
        figs.append(_fig("landscape", "δ⁰ landscape", "", "landscape_plot", None,
                         "not available: no conjunct is in the δ⁰ fragment"))
        figs.append(_fig("delta0-gamma", "δ⁰(γ)", "", "delta0_gamma_plot", None,
                         "not available: no conjunct is in the δ⁰ fragment"))
    for i, c in d0:
        if not _evidence.landscape(c):
            data, why = None, "not available: the certificate records no landscape slices"
        else:
            data, why = _build(figdata.landscape_data, doc, c)
        figs.append(_fig(
            f"landscape-{i}", f"δ⁰ landscape of conjunct {i}: {c.get('formula')}",
            "The inner objective of the δ⁰ problem (Theorem 1) on 2-D slices of the domain through the argmin (★); "
            "the black curve is the boundary h = 0 of the safe set, the dashed curve the objective's zero level, "
            "grey cells lie outside the safe set. " + (figdata.landscape_caption(data) if data else ""),
            "landscape_plot", data, why))
    for i, c in d0:
        if not _list(c.get("delta0_by_gamma")):
            data, why = None, "not available: the certificate records no δ⁰(γ) curve"
        else:
            data, why = _build(figdata.delta0_gamma_data, c)
        figs.append(_fig(f"delta0-gamma-{i}", f"δ⁰(γ) of conjunct {i}: {c.get('formula')}",
                         figdata.delta0_gamma_caption(data) if data else "", "delta0_gamma_plot", data, why))
    maps = [(i, c) for i, c in enumerate(conj) if _evidence.robustness_map(c).get("values")]
    if not maps:
        why = ("not available: no conjunct is in the δ¹ fragment"
               if not any(c.get("fragment") == "delta1" for c in conj)
               else "not available: the certificate records no robustness map")
        figs.append(_fig("robustness-map", "Nominal robustness map", "", "robustness_map_plot", None, why))
    for i, c in maps:
        rm = _evidence.robustness_map(c)
        if len({v for v in _list(rm.get("x")) if is_number(v)}) < 2 or len({v for v in _list(rm.get("y"))
                                                                           if is_number(v)}) < 2:
            vals = [v for row in _list(rm.get("values")) for v in _list(row) if is_number(v)]
            data, why = None, ("not available: the initial set is a single point (or line) in this slice, so the map "
                               "has nothing to show" + (f"; Δ = {num(min(vals))}" if vals else ""))
        else:
            data, why = _build(figdata.robustness_map_data, doc, c)
        figs.append(_fig(
            f"robustness-map-{i}", f"Nominal robustness of conjunct {i}: {c.get('formula')}",
            "Robustness of the undisturbed closed loop over a 2-D slice of the initial set; its minimum (▼) "
            "is the Δ of Theorem 2. " + (figdata.robustness_map_caption(data) if data else ""),
            "robustness_map_plot", data, why))
    for i, c in enumerate(conj):
        tube = _tube_of(c)
        if not tube:
            continue
        centre = _map(_evidence.tube_method(c).get("equilibrium"))
        data, why = _build(figdata.tube_data, doc, tube, centre)
        start, x0_box = _map(tube.get("initial")), _map(_map(doc.get("certified_set")).get("initial_box"))
        x0 = ("X₀" if not start or not x0_box or all(list(start.get(k) or ()) == list(v) for k, v in x0_box.items())
              else "the cell " + ", ".join(f"{display_name(k)} ∈ {interval(v)}" for k, v in start.items()) + " of X₀")
        figs.append(_fig(
            f"tube-{i}", f"Reach tube of conjunct {i}: {c.get('formula')}",
            "The box tube proved at the conjunct's certified δ" + (f" = {num(data['delta'])}" if data and data["delta"] else "")
            + f": every trajectory from {x0} under every disturbance with ‖d‖ ≤ δ stays in the band"
            + ("; the dotted line is the equilibrium x* the tube linearises at" if centre else "")
            + "; dashed lines are the domain's bounds.",
            "tube_plot", data, why))
    figs.extend(_region_figures(doc))
    fals = doc.get("falsification")
    ce = _map(fals).get("counterexample") if isinstance(fals, Mapping) else None
    if not isinstance(ce, Mapping):
        figs.append(_fig("counterexample", "Falsification counterexample", "", "counterexample_plot", None,
                         "not available: falsification was not run" if not isinstance(fals, Mapping) else
                         "not available: no violating disturbance was found (the certificate was not contradicted)"))
    else:
        data, why = _build(figdata.counterexample_data, doc)
        b = data.get("binding") if data else None
        figs.append(_fig(
            "counterexample", "Falsification counterexample",
            "The smallest violating disturbance found, against time: the states from x₀, the disturbance norm "
            "‖d(t)‖₂ (held between samples) against the certified δᵀ, and the predicates h(x(t)) with the "
            "threshold 0" + (f"; {b['label']} ({b['how']})" if b else "") + ".",
            "counterexample_plot", data, why))
    return figs


# ---------------------------------------------------------------------------------------------


def _title(doc: Mapping) -> str:
    spec_line = ""
    for line in str(doc.get("spec", "")).splitlines():
        if line.strip().startswith("spec"):
            spec_line = line.split("=", 1)[-1].strip()
    model = _str(_map(doc.get("model")).get("name")) or "model"
    return f"stlc certificate: {model}" + (f": {spec_line}" if spec_line else "")


def build_view(cert: Any, *, source_name: str | None = None) -> dict:
    """The whole view model of a report.  ``cert`` is a certificate JSON dict (or a
    :class:`~stlc.results.Certificate`); ``source_name`` is the file it came from, if any."""
    doc = as_document(cert)
    versions = _map(doc.get("versions"))
    settings = _map(doc.get("settings"))
    spec_file = _str(settings.get("spec_file")) or _str(settings.get("spec_path")) or ""
    conj = [_conjunct_view(i, c) for i, c in enumerate(doc["conjuncts"])]
    return {
        "title": _title(doc),
        "schema": str(doc.get("schema") or SCHEMA),
        "stlc_version": fmt_any(versions.get("stlc")) if versions.get("stlc") else "",
        "source_name": source_name or "",
        "spec_file": spec_file,
        "verdict": _verdict_view(doc),
        "spec": {"canonical": str(doc["spec"]).rstrip("\n"), "math": spec_math(str(doc["spec"]))},
        "model": _model_view(doc),
        "sets": _sets_view(doc),
        "conjuncts": conj,
        "conjuncts_why": "" if conj else "not available: the certificate lists no conjuncts",
        "validation": _validation_view(doc),
        "falsification": _falsification_view(doc),
        "figures": figure_requests(doc),
        "repro": _repro_view(doc),
    }


__all__ = ["build_view", "load_certificate", "check_certificate", "as_document", "figure_requests",
           "num", "seconds", "percent", "math_tokens", "math_plain", "math_name", "spec_math",
           "binding_assumption", "conjunct_value", "validation_line", "falsification_line",
           "eigenvalues_text"]
