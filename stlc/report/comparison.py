"""Comparisons and sweeps as documents: the numbers of each certificate that a comparison shows,
the rankings, the best point of a sweep and why its bound binds there, the terminal tables and
the view models of their HTML pages (stdlib only).

Like every report, these are pure functions of JSON.  A *row* is the summary of one
certificate (:func:`row_summary`); a comparison (``stlc.comparison/1``) is a list of rows run
with one set of options, a sweep (``stlc.sweep/1``) a grid of rows over model parameters::

    {"schema": "stlc.comparison/1", "kind": "models" | "specs", "settings": {...},
     "rows": [{"label", "spec_file", "model", "parameters", "controller", "time_s", <row summary>}],
     "ranking": {...}, "run": {...}}

    {"schema": "stlc.sweep/1", "spec_file", "model", "settings": {...},
     "axes": [{"name", "values", "scale"}],            # the grid: the last axis varies fastest
     "points": [<row>, ...], "best": {...} | null, "run": {...}}

A row's summary::

    {"verdict", "passed", "delta", "unbounded", "delta_upper", "cap", "ratio",
     "method", "method_key", "binding": {"index", "formula", "kind", "limit", "try"} | null,
     "reason", "monte_carlo": {"trials", "delta", "satisfied", "in_domain_violations",
     "min_robustness", "violation_upper95"} | null, "falsifier": {"evaluations", "stopped"} | null,
     "meets_requirement", "error"}

``ratio`` is certified δ / falsified δ_upper: the share of the true largest safe bound that the
certificate proves (1 is a tight certificate; above 1 the certificate is contradicted).
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

from ..errors import UsageError
from . import explain, figdata
from .notation import DASH, display_name, is_number, num

COMPARISON_SCHEMA = "stlc.comparison/1"
SWEEP_SCHEMA = "stlc.sweep/1"


def _map(x: Any) -> Mapping:
    return x if isinstance(x, Mapping) else {}


def _list(x: Any) -> list:
    return list(x) if isinstance(x, (list, tuple)) else []


# ---------------------------------------------------------------------------------------------
# one certificate → one row


def binding_conjunct(doc: Mapping) -> int | None:
    """The conjunct whose certified value is δᵀ (Theorem 3's minimum; the first on a tie), or
    None when every conjunct holds for every δ or nothing is certified."""
    vals = [(float(c["certified"]), i) for i, c in enumerate(_list(doc.get("conjuncts")))
            if is_number(_map(c).get("certified"))]
    return min(vals)[1] if vals and doc.get("verdict") != "not_certified" else None


def row_summary(doc: Mapping) -> dict:
    """The numbers of one certificate that a comparison shows (see the module docstring)."""
    conj = [_map(c) for c in _list(doc.get("conjuncts"))]
    fals = doc.get("falsification")
    val = doc.get("validation")
    delta = doc.get("delta") if is_number(doc.get("delta")) else None
    upper = _map(fals).get("delta_upper") if is_number(_map(fals).get("delta_upper")) else None
    binding = None
    index = binding_conjunct(doc)
    if index is not None:
        c = conj[index]
        hint = explain.conjunct_limits(c, doc) or {}
        binding = {"index": index, "formula": str(c.get("formula")), "kind": "limit",
                   "limit": hint.get("limit") or explain.method_label(c), "try": hint.get("try") or ""}
    elif doc.get("verdict") == "not_certified":
        rs = explain.reasons(doc)
        if rs:
            r = rs[0]
            hint = explain.conjunct_limits(conj[r["index"]], doc) if r["index"] is not None else None
            binding = {"index": r["index"], "formula": r["formula"], "kind": "blocked", "limit": r["binding"],
                       "try": (hint or {}).get("try") or ""}
    method_c = conj[index] if index is not None else None
    if method_c is None and doc.get("unbounded") and conj:
        method_c = conj[0]
    mc = None
    if isinstance(val, Mapping) and val.get("trials"):
        mc = {k: val.get(k) for k in ("trials", "delta", "satisfied", "in_domain_violations", "min_robustness",
                                       "violation_upper95")}
        mc["radius_source"] = val.get("radius_source")
    falsifier = None
    if isinstance(fals, Mapping):
        falsifier = {"evaluations": fals.get("evaluations"), "stopped": fals.get("stopped")}
    ratio = delta / upper if delta is not None and upper is not None and upper > 0 else None
    verdict = doc.get("verdict")
    return {
        "verdict": verdict,
        "passed": verdict == "certified" and doc.get("meets_requirement") is not False,
        "delta": delta,
        "unbounded": bool(doc.get("unbounded")),
        "delta_upper": upper,
        "cap": _map(fals).get("cap") if is_number(_map(fals).get("cap")) else None,
        "ratio": ratio,
        "method": explain.method_label(method_c) if method_c is not None else "none verified",
        "method_key": explain.method_key(method_c) if method_c is not None else "",
        "binding": binding,
        "reason": doc.get("reason"),
        "monte_carlo": mc,
        "falsifier": falsifier,
        "meets_requirement": doc.get("meets_requirement"),
        "error": None,
    }


def error_summary(message: str) -> dict:
    """The row of a point that could not be checked (its model does not build there)."""
    return {"verdict": None, "passed": False, "delta": None, "unbounded": False, "delta_upper": None, "cap": None,
            "ratio": None, "method": "—", "method_key": "", "binding": None, "reason": message, "monte_carlo": None,
            "falsifier": None, "meets_requirement": None, "error": message}


def certified_value(row: Mapping) -> float:
    """A row's certified δ as a number to rank by: +∞ for every δ, −∞ for none."""
    if row.get("unbounded") and row.get("verdict") == "certified":
        return math.inf
    d = row.get("delta")
    return float(d) if is_number(d) and row.get("verdict") == "certified" else -math.inf


def falsified_value(row: Mapping) -> float:
    """A row's falsified δ_upper to rank by: the larger, the harder the controller is to break;
    +∞ when the falsifier ran and found no violation, −∞ when it did not run."""
    d = row.get("delta_upper")
    if is_number(d):
        return float(d)
    return math.inf if row.get("falsifier") else -math.inf


# ---------------------------------------------------------------------------------------------
# rankings (compare) and the best point (sweep)


def _order(rows: Sequence[Mapping], key) -> list[int]:
    """Row indices best first (a stable sort: ties keep the table's order)."""
    return sorted(range(len(rows)), key=lambda i: -key(rows[i]))


def _value_text(v: float) -> str:
    return "every δ" if v == math.inf else "none" if v == -math.inf else num(v)


def _cmp(a: float, b: float) -> int:
    return (a > b) - (a < b)


def rankings(rows: Sequence[Mapping], labels: Sequence[str]) -> dict:
    """The rows ranked by certified δ and by the smallest violation the falsifier found, and
    whether the two rankings agree: they disagree when some pair of rows is ordered one way by
    the certificates and the other way by the counterexamples (ties agree with anything; a row
    without a value on one side takes no part in that comparison)."""
    has_c = [i for i in _order(rows, certified_value) if certified_value(rows[i]) > -math.inf]
    has_f = [i for i in _order(rows, falsified_value) if falsified_value(rows[i]) > -math.inf]
    both = [i for i in has_c if i in has_f]
    opposed = [(i, j) for a, i in enumerate(both) for j in both[a + 1:]
               if _cmp(certified_value(rows[i]), certified_value(rows[j]))
               * _cmp(falsified_value(rows[i]), falsified_value(rows[j])) < 0]

    def line(order, value, what):
        if not order:
            return f"by {what}: no row has one"
        text = f"{labels[order[0]]} ({_value_text(value(rows[order[0]]))})"
        for prev, i in zip(order, order[1:]):
            rel = " = " if value(rows[i]) == value(rows[prev]) else " > "
            text += f"{rel}{labels[i]} ({_value_text(value(rows[i]))})"
        return f"by {what}: {text}"

    text = [line(has_c, certified_value, "certified δ"),
            line(has_f, falsified_value, "the smallest violation found")]
    agree = None
    if len(both) >= 2:
        agree = not opposed
        if agree:
            text.append(f"the two rankings agree: {labels[both[0]]} is the most robust by proof and by attack")
        else:
            i, j = opposed[0]
            text.append(f"the rankings disagree: the certificate favours {labels[i]} over {labels[j]}, the "
                        f"counterexamples favour {labels[j]}; the true bound of each lies between its two values")
    return {"certified": [labels[i] for i in has_c], "falsified": [labels[i] for i in has_f],
            "agree": agree, "text": text}


def _axis_values(axes: Sequence[Mapping]) -> list[list[float]]:
    return [[float(v) for v in _list(a.get("values"))] for a in axes]


def grid_index(flat: int, sizes: Sequence[int]) -> list[int]:
    """The grid position of point ``flat`` (the last axis varies fastest)."""
    out = []
    for n in reversed(sizes):
        out.append(flat % n)
        flat //= n
    return out[::-1]


def point_label(axes: Sequence[Mapping], values: Mapping[str, Any]) -> str:
    """``q = 31.62, r = 1``."""
    return ", ".join(f"{a['name']} = {num(values.get(a['name']))}" for a in axes)


def best_point(points: Sequence[Mapping], axes: Sequence[Mapping]) -> dict | None:
    """The point of largest certified δ (every δ beats any number; the first on a tie), and why
    its bound binds there: the binding conjunct, the method and what limits it, whether the best
    lies on the edge of the range (then the optimum may lie beyond it), and where in the grid
    each conjunct binds.  None when no point is certified."""
    if not points:
        return None
    k = max(range(len(points)), key=lambda i: (certified_value(points[i]), -i))
    p = points[k]
    if certified_value(p) == -math.inf:
        return None
    sizes = [len(_list(a.get("values"))) for a in axes]
    pos = grid_index(k, sizes)
    values = _map(p.get("parameters"))
    b = _map(p.get("binding"))
    where = point_label(axes, values)
    d_text = "every δ" if p.get("unbounded") else num(p.get("delta"))
    why = [f"best at {where}: certified δ = {d_text} ({p.get('method')})"]
    if is_number(p.get("delta_upper")):
        why[0] += f"; a violation exists at ‖d‖ = {num(p['delta_upper'])}"
    if b:
        why.append(f"there conjunct {b.get('index')} `{b.get('formula')}` binds: {b.get('limit')}"
                   + (f"; try: {b['try']}" if b.get("try") else ""))
    edges = [a["name"] for a, i, n in zip(axes, pos, sizes) if n > 1 and i in (0, n - 1)]
    if edges:
        why.append("the best point lies on the edge of the range of " + ", ".join(edges)
                   + ": the optimum may lie beyond it; widen the range to see")
    counts: dict[Any, int] = {}
    for q in points:
        idx = _map(q.get("binding")).get("index") if certified_value(q) > -math.inf else None
        if idx is not None:
            counts[idx] = counts.get(idx, 0) + 1
    if len(counts) > 1:
        why.append("the binding conjunct changes over the sweep: " + ", ".join(
            f"conjunct {i} at {n} point{'s' if n != 1 else ''}" for i, n in sorted(counts.items())))
    return {"index": k, "position": pos, "parameters": dict(values), "delta": p.get("delta"),
            "unbounded": bool(p.get("unbounded")), "delta_upper": p.get("delta_upper"),
            "binding": dict(b) if b else None, "edge": edges, "why": why}


# ---------------------------------------------------------------------------------------------
# text


def gains_text(ctrl: Mapping, *, plain: bool = True) -> str:
    """``K = [20.12, 6.322]`` (rows joined by ``;``), with ``Q``/``R`` diagonals for LQR."""
    def mat(m) -> str:
        rows = _list(m)
        if not rows:
            return DASH
        if all(isinstance(r, (list, tuple)) for r in rows):
            n = len(rows)
            if n > 1 and all(len(r) == n for r in rows) and all(
                    rows[i][j] == 0 for i in range(n) for j in range(n) if i != j):
                return "diag(" + ", ".join(num(rows[i][i], plain=plain) for i in range(n)) + ")"
            return "[" + "; ".join(", ".join(num(v, plain=plain) for v in r) for r in rows) + "]"
        return "[" + ", ".join(num(v, plain=plain) for v in rows) + "]"

    parts = []
    if ctrl.get("K") is not None:
        parts.append(f"K = {mat(ctrl['K'])}")
    if ctrl.get("type") == "lqr" and ctrl.get("Q") is not None:
        parts.append(f"Q = {mat(ctrl['Q'])}")
        if ctrl.get("R") is not None:
            r = _list(ctrl["R"])
            parts.append(f"R = {num(r[0][0], plain=plain)}" if len(r) == 1 and len(_list(r[0])) == 1
                         else f"R = {mat(r)}")
    return ", ".join(parts) or str(ctrl.get("type") or DASH)


def delta_text(row: Mapping, *, plain: bool = True) -> str:
    if row.get("error"):
        return "error"
    if row.get("verdict") == "certified" and row.get("unbounded"):
        return "every δ"
    if is_number(row.get("delta")):
        text = num(row["delta"], plain=plain)
        return text if row.get("verdict") == "certified" else f"{text} ({row.get('verdict')})"
    return "not certified"


def upper_text(row: Mapping, *, plain: bool = True) -> str:
    if is_number(row.get("delta_upper")):
        return num(row["delta_upper"], plain=plain)
    if row.get("falsifier"):
        cap = row.get("cap")
        return "none found" + (f" ≤ {num(cap, 3, plain=plain)}" if is_number(cap) else "")
    return "not run"


def ratio_text(row: Mapping) -> str:
    return f"{row['ratio']:.2f}" if is_number(row.get("ratio")) else DASH


def mc_text(row: Mapping, *, plain: bool = True) -> str:
    """The Monte Carlo margin: the smallest robustness over the trials, at the radius used."""
    mc = row.get("monte_carlo")
    if not isinstance(mc, Mapping):
        return "not run"
    bad = mc.get("in_domain_violations")
    text = f"min ρ {num(mc.get('min_robustness'), 3, plain=plain)} at δ = {num(mc.get('delta'), 3, plain=plain)}"
    if is_number(bad) and bad:
        text += f", {int(bad)} violation{'s' if bad != 1 else ''}"
    return text


def time_text(x: Any) -> str:
    if not is_number(x):
        return DASH
    return f"{x:.2f} s" if x < 10 else f"{x:.1f} s" if x < 120 else f"{int(x // 60)} min {int(round(x % 60)):02d} s"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    widths = [max(len(h), *(len(r[j]) for r in rows)) if rows else len(h) for j, h in enumerate(header)]
    fmt = lambda r: "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip()  # noqa: E731
    return [fmt(header)] + [fmt(r) for r in rows]


def bracket_text(doc: Mapping, width: int = 44) -> list[str]:
    """The bracket chart in text: per row ``|----[======]-------|`` on one shared axis from 0,
    ``[`` at the certified δ, ``]`` at the smallest violation found (``>`` when none was)."""
    data = figdata.bracket_data(doc)
    lo, hi = data["xlim"]
    if data["log"]:
        return []           # a log axis does not read well in characters; the figure has it

    def col(v: float) -> int:
        return max(0, min(width - 1, int(round((v - lo) / (hi - lo) * (width - 1)))))

    lines = []
    label_w = max(len(r["label"]) for r in data["rows"])
    for r in data["rows"]:
        cells = [" "] * width
        c, u = r["certified"], r["upper"]
        if c is not None and u is not None:
            a, b = sorted((col(c), col(u)))
            for j in range(a, b + 1):
                cells[j] = "="
            cc, cu = col(c), col(u)
            if cc == cu:
                # a tight bracket: both ends in one character cell; keep both visible
                cc, cu = (cc, cc + 1) if cc + 1 < width else (cc - 1, cc)
                cc, cu = (cc, cu) if u >= c else (cu, cc)
            cells[cc] = "["
            cells[cu] = "]" if u >= c else "X"
        elif c is not None and r["kind"] == "unsound":
            cells[col(c)] = "X"
        elif c is not None:
            for j in range(col(c), width):
                cells[j] = "="
            cells[col(c)] = "["
            cells[-1] = ">"
        elif u is not None:
            cells[col(u)] = "]"
        lines.append(f"  {r['label'].ljust(label_w)}  |{''.join(cells)}|  {r['text']}")
    lines.append(f"  {''.ljust(label_w)}  {num(lo, 3, plain=True)}{' ' * (width - 4)}{num(hi, 3, plain=True)}"
                 "   (δ = sup ‖d(t)‖₂; [ certified, ] smallest violation found)")
    return lines


def format_comparison(doc: Mapping) -> str:
    """The terminal table of a comparison, its bracket chart and the rankings."""
    rows = _list(doc.get("rows"))
    header = ["model" if doc.get("kind") == "models" else "spec", "controller", "certified δ", "falsified δ_upper",
              "ratio", "method", "Monte Carlo margin", "time"]
    body = [[str(r.get("label")), gains_text(_map(r.get("controller"))), delta_text(r), upper_text(r), ratio_text(r),
             str(r.get("method")), mc_text(r), time_text(r.get("time_s"))] for r in rows]
    out = [f"stlc compare: {len(rows)} {'models' if doc.get('kind') == 'models' else 'specs'}, seed "
           f"{_map(doc.get('settings')).get('seed')}, the same settings for every row"]
    out += ["  " + line for line in _table(header, body)]
    try:
        chart = bracket_text(doc)
    except ValueError:
        chart = []
    if chart:
        out.append("")
        out += chart
    out.append("")
    out += [f"  {t}" for t in _map(doc.get("ranking")).get("text") or []]
    for r in rows:
        b = _map(r.get("binding"))
        if b:
            verb = "limited by" if b.get("kind") == "limit" else "not certified:"
            out.append(f"  {r.get('label')}: {verb} {b.get('limit')}")
    return "\n".join(out)


def format_sweep(doc: Mapping) -> str:
    """The terminal table of a sweep and its best point."""
    axes = _list(doc.get("axes"))
    points = _list(doc.get("points"))
    header = [a["name"] for a in axes] + ["certified δ", "falsified δ_upper", "ratio", "method", "binding conjunct",
                                          "time"]
    body = []
    best = _map(doc.get("best"))
    for k, p in enumerate(points):
        vals = _map(p.get("parameters"))
        b = _map(p.get("binding"))
        mark = " *" if best and best.get("index") == k else ""
        body.append([num(vals.get(a["name"]), plain=True) for a in axes]
                    + [delta_text(p) + mark, upper_text(p), ratio_text(p), str(p.get("method")),
                       (str(b.get("index")) if b and b.get("index") is not None else DASH) if not p.get("error")
                       else _short(p["error"]), time_text(p.get("time_s"))])
    names = " × ".join(f"{a['name']} ({len(_list(a.get('values')))} {a.get('scale', 'linear')})" for a in axes)
    out = [f"stlc sweep: {len(points)} points over {names}; model {doc.get('model')}, seed "
           f"{_map(doc.get('settings')).get('seed')}"]
    out += ["  " + line for line in _table(header, body)]
    out.append("")
    if best:
        out += [f"  {line}" for line in best.get("why") or []]
    else:
        out.append("  no point is certified" + (f": {_short(points[0].get('reason') or '')}" if points else ""))
    return "\n".join(out)


def _short(text: str, limit: int = 90) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[: limit - 1] + "…"


# ---------------------------------------------------------------------------------------------
# HTML view models (the templates only lay these out)


def _check(doc: Any, schema: str) -> Mapping:
    if not isinstance(doc, Mapping) or doc.get("schema") != schema:
        got = doc.get("schema") if isinstance(doc, Mapping) else type(doc).__name__
        raise UsageError(f"not a {schema} document (schema: {got!r})")
    return doc


def _fig(key: str, title: str, caption: str, plot: str, builder, doc: Mapping, css: str = "fig wide") -> dict:
    try:
        data, why = builder(doc), ""
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        data, why = None, f"not available: {exc}"
    return {"key": key, "anchor": f"fig-{key}", "title": title, "caption": caption, "plot": plot, "data": data,
            "why": why, "svg": "", "css": css, "alt": title}


def _verdict_css(row: Mapping) -> str:
    if row.get("error") or row.get("verdict") == "unsound":
        return "bad"
    return "ok" if row.get("passed") else "warn"


_AUTOMATIC = ("resolution", "cells", "dt", "falsify_evaluations", "falsify_budget")


def _settings_rows(settings: Mapping) -> list[dict]:
    """The rows' options as a table; ``None`` (and 0 for the grid sizes) is the default."""
    def text(k, v):
        if v is None or (k in ("resolution", "cells") and v == 0):
            return "default" if k in _AUTOMATIC else DASH
        return num(v, 6) if isinstance(v, float) else str(v)

    return [{"name": k, "value": text(k, v)} for k, v in settings.items() if not isinstance(v, (Mapping, list))]


def _run_rows(run: Mapping) -> list[dict]:
    out = []
    ex = _map(run.get("executor"))
    if ex:
        out.append({"name": "executor", "value": f"{ex.get('kind')}, {ex.get('workers')} worker(s)"})
    if is_number(run.get("time_s")):
        out.append({"name": "wall time", "value": time_text(run["time_s"])})
    for k, v in _map(run.get("versions")).items():
        out.append({"name": k, "value": str(v)})
    return out


def _version_of(doc: Mapping) -> str:
    return str(_map(_map(doc.get("run")).get("versions")).get("stlc") or "(version not recorded)")


def comparison_view(doc: Mapping) -> dict:
    """The view of a comparison page: the table, the bracket chart, the rankings, per-row notes."""
    doc = _check(doc, COMPARISON_SCHEMA)
    rows = []
    for r in _list(doc.get("rows")):
        b = _map(r.get("binding"))
        rows.append({"label": str(r.get("label")), "spec_file": str(r.get("spec_file") or DASH),
                     "model": str(r.get("model") or DASH), "gains": gains_text(_map(r.get("controller")), plain=False),
                     "delta": delta_text(r, plain=False), "upper": upper_text(r, plain=False), "ratio": ratio_text(r),
                     "method": str(r.get("method")), "mc": mc_text(r, plain=False), "time": time_text(r.get("time_s")),
                     "css": _verdict_css(r), "verdict": str(r.get("verdict") or "error").replace("_", " "),
                     "binding": (("limited by " if b.get("kind") == "limit" else "not certified: ")
                                 + f"{b.get('limit')}" + (f"; try: {b['try']}" if b.get("try") else "")) if b else "",
                     "binding_formula": str(b.get("formula") or "") if b else ""})
    kind = doc.get("kind")
    title = f"stlc comparison: {len(rows)} {'models' if kind == 'models' else 'specs'}"
    chart = _fig("bracket", "certified … falsified, per row", "Each bar runs from the certified δ (◆, a proof) to "
                 "the smallest violating ‖d‖ the falsifier found (✕, a counterexample): the true largest safe δ of "
                 "that row lies inside it.  One shared axis.", "bracket_plot", figdata.bracket_data, doc)
    return {"title": title, "kind": "model" if kind == "models" else "spec", "rows": rows,
            "spec_file": str(doc.get("spec_file") or ""), "model": str(doc.get("model") or ""),
            "ranking": list(_map(doc.get("ranking")).get("text") or []), "chart": chart,
            "settings": _settings_rows(_map(doc.get("settings"))), "run": _run_rows(_map(doc.get("run"))),
            "command": str(_map(doc.get("run")).get("command") or ""), "schema": COMPARISON_SCHEMA,
            "stlc_version": _version_of(doc)}


def sweep_view(doc: Mapping) -> dict:
    """The view of a sweep page: the plot (curves, or a heat map for two parameters), the best
    point and why, the table of points."""
    doc = _check(doc, SWEEP_SCHEMA)
    axes = _list(doc.get("axes"))
    best = _map(doc.get("best"))
    points = []
    for k, p in enumerate(_list(doc.get("points"))):
        b = _map(p.get("binding"))
        vals = _map(p.get("parameters"))
        points.append({"values": [num(vals.get(a["name"])) for a in axes], "delta": delta_text(p, plain=False),
                       "upper": upper_text(p, plain=False), "ratio": ratio_text(p), "method": str(p.get("method")),
                       "binding": (f"{b.get('index')}: {b.get('limit')}" if b else (p.get("error") or DASH)),
                       "time": time_text(p.get("time_s")), "css": _verdict_css(p),
                       "best": bool(best) and best.get("index") == k})
    n = len(axes)
    if n == 1:
        fig = _fig("sweep", f"certified δ and falsified δ_upper against {display_name(axes[0]['name'])}",
                   "The shaded band is the bracket where the true largest safe δ lies; ★ marks the best point.",
                   "sweep_plot", figdata.sweep_data, doc)
    elif n == 2:
        fig = _fig("sweep", f"certified δ over {display_name(axes[0]['name'])} × {display_name(axes[1]['name'])}",
                   "Colour and contour lines: the certified δ; grey cells are not certified; ★ marks the best point.",
                   "sweep_map_plot", figdata.sweep_map_data, doc)
    else:
        fig = {"key": "sweep", "anchor": "fig-sweep", "title": "sweep", "caption": "", "plot": "", "data": None,
               "why": f"not available: a plot shows one or two parameters, this sweep has {n}", "svg": "",
               "css": "fig wide", "alt": "sweep"}
    names = " × ".join(display_name(a["name"]) for a in axes)
    return {"title": f"stlc sweep over {names}", "axes": [display_name(a["name"]) for a in axes],
            "axes_text": [f"{a['name']}: {len(_list(a.get('values')))} values from {num(_list(a['values'])[0])} to "
                          f"{num(_list(a['values'])[-1])} ({a.get('scale', 'linear')})" for a in axes],
            "points": points, "best": list(best.get("why") or []) if best else [],
            "no_best": "" if best else "no point of the sweep is certified", "chart": fig,
            "spec_file": str(doc.get("spec_file") or ""), "model": str(doc.get("model") or ""),
            "settings": _settings_rows(_map(doc.get("settings"))), "run": _run_rows(_map(doc.get("run"))),
            "command": str(_map(doc.get("run")).get("command") or ""), "schema": SWEEP_SCHEMA,
            "stlc_version": _version_of(doc)}


__all__ = ["COMPARISON_SCHEMA", "SWEEP_SCHEMA", "row_summary", "error_summary", "binding_conjunct",
           "certified_value", "falsified_value", "rankings", "best_point", "grid_index", "point_label",
           "gains_text", "format_comparison", "format_sweep", "bracket_text", "comparison_view", "sweep_view"]
