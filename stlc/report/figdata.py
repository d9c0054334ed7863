"""Figure data objects: each report figure as a small, testable dict built from the certificate.

A report is a pure function of the certificate; so is each figure.  The functions here read
the ``stlc.certificate/1`` document and return plain JSON-like dicts (lists, floats, strings):
axis ranges, series, labels, colour limits.  :mod:`stlc.report.figures` only draws them, so a
test can check a figure's truth (the time axis ends at the horizon, the colour map is centred
at 0, the plotted values equal the certificate's) without matplotlib.

Stdlib only.  Every builder raises :class:`ValueError` (or ``KeyError``/``TypeError``/
``IndexError``) on malformed data; :func:`stlc.report.view.figure_requests` turns that into a
"not available" note.

Conventions shared by all figures:

* time is in seconds (``t (s)``);
* a state's label is its math name and, when the model gives one, its unit: ``θ (rad)``,
  plain ``θ`` without a unit (:func:`state_label`);
* ranges are set by the values shown, never by a search cap or a singularity; where that
  hides something (a value off-scale, clipped colours) the data object says so and the
  caption repeats it.
"""

from __future__ import annotations

import math
import re
from typing import Any, Mapping, Sequence

from . import evidence as _evidence
from .notation import display_name, num, state_label

# ---------------------------------------------------------------------------------------------
# small helpers


def _map(x: Any) -> Mapping:
    return x if isinstance(x, Mapping) else {}


def _list(x: Any) -> list:
    return list(x) if isinstance(x, (list, tuple)) else []


def _isnum(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _float_or_none(x: Any) -> float | None:
    if x is None:
        return None
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise TypeError(f"expected a number, got {type(x).__name__}")
    return float(x) if math.isfinite(x) else None


def _series(xs: Any) -> list[float | None]:
    """A JSON list of numbers (nulls allowed) as floats (None for null or non-finite)."""
    if not isinstance(xs, (list, tuple)):
        raise TypeError(f"expected a list, got {type(xs).__name__}")
    return [_float_or_none(v) for v in xs]


def _matrix(rows: Any) -> list[list[float | None]]:
    if not isinstance(rows, (list, tuple)) or not rows:
        raise ValueError("expected a non-empty list of rows")
    out = [_series(r) for r in rows]
    if len({len(r) for r in out}) != 1:
        raise ValueError("rows of unequal length")
    return out


def _finite(xs: Sequence[float | None]) -> list[float]:
    return [v for v in xs if v is not None and math.isfinite(v)]


def quantile(values: Sequence[float], q: float) -> float:
    """The ``q``-quantile of ``values`` by linear interpolation between order statistics
    (numpy's default, ``method="linear"``): position ``q (n − 1)`` of the sorted values."""
    xs = sorted(values)
    if not xs:
        raise ValueError("quantile of no values")
    pos = q * (len(xs) - 1)
    lo = int(math.floor(pos))
    hi = min(lo + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (pos - lo)


def fmt(x: Any, sig: int = 4) -> str:
    """A number for a figure label (:func:`~stlc.report.notation.num`): ``0.2057``, ``1.5 × 10⁻⁴``."""
    return num(float(x) if isinstance(x, int) and not isinstance(x, bool) else x, sig)


def state_labels(doc: Mapping) -> dict[str, str]:
    """{state name: label with unit} for the model's states (and inputs)."""
    model = _map(doc.get("model"))
    out: dict[str, str] = {}
    for key in ("states", "inputs"):
        for s in _list(model.get(key)):
            if isinstance(s, Mapping) and isinstance(s.get("name"), str):
                out[s["name"]] = state_label(s["name"], s.get("unit"))
    return out


def _label_of(labels: Mapping[str, str], name: str) -> str:
    return labels.get(name) or display_name(name)


def nice_ticks(lo: float, hi: float, target: int = 5) -> list[float]:
    """Round tick positions (1, 2, 2.5, 5 × 10ᵏ steps) covering [lo, hi]."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo]
    raw = (hi - lo) / max(1, target)
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1.0, 2.0, 2.5, 5.0, 10.0) if m * mag >= raw)
    first = math.ceil(lo / step - 1e-9) * step
    ticks = []
    k = 0
    while first + k * step <= hi + 1e-9 * step:
        ticks.append(round(first + k * step, 12))
        k += 1
    return ticks


def log_ticks(lo: float, hi: float) -> list[float]:
    """Decades inside [lo, hi]; with fewer than two, the 1-2-5 sequence instead."""
    e0, e1 = math.floor(math.log10(lo)), math.ceil(math.log10(hi))
    decades = [10.0 ** e for e in range(e0, e1 + 1) if lo <= 10.0 ** e <= hi]
    if len(decades) >= 2:
        step = max(1, math.ceil(len(decades) / 7))
        return decades[::step]
    return [m * 10.0 ** e for e in range(e0, e1 + 1) for m in (1.0, 2.0, 5.0) if lo <= m * 10.0 ** e <= hi]


# ---------------------------------------------------------------------------------------------
# certified ≤ true ≤ falsified


def interval_data(doc: Mapping) -> dict:
    """The verdict chart: certified δᵀ, the falsifier's δ_upper, the Monte Carlo δ and the
    paper's value on one axis, with the band [δᵀ, δ_upper] where the true largest safe bound
    lies.

    The axis is scaled to those values only: the falsifier's search cap never sets the range
    (when nothing was falsified, the band runs to the right edge and the legend names the cap),
    and a paper value more than 100× below the others is shown as an off-scale mark at the left
    edge.  Log scale when the shown values span more than a factor 4.  Returns
    ``{markers, band, xlim, log, ticks, tick_labels, off_scale, cap}``."""
    fals = _map(doc.get("falsification"))
    val = _map(doc.get("validation"))
    delta = doc.get("delta")
    values = {
        "certified": delta if _isnum(delta) else None,
        "upper": fals.get("delta_upper") if _isnum(fals.get("delta_upper")) else None,
        "validated": val.get("delta") if _isnum(val.get("delta")) else None,
        "paper": doc.get("paper_delta") if _isnum(doc.get("paper_delta")) else None,
    }
    cap = fals.get("cap") if _isnum(fals.get("cap")) else None
    labels = {"certified": "certified δᵀ", "upper": "violation found at ‖d‖", "validated": "Monte Carlo δ",
              "paper": "paper"}
    main = [values[k] for k in ("certified", "upper", "validated") if values[k] is not None and values[k] > 0]
    off_scale = []
    p = values["paper"]
    if p is not None and p > 0 and (not main or p >= min(main) / 100.0):
        main.append(p)
    elif p is not None:
        off_scale.append({"key": "paper", "label": f"{labels['paper']} = {fmt(p)}"
                                                   + (" (no bound)" if p <= 0 else " (off-scale)"),
                          "value": p})
    if not main:
        raise ValueError("no positive δ to show")
    lo, hi = min(main), max(main)
    log = hi / lo > 4.0
    if log:
        xlim = [lo / 1.6, hi * 1.6]
        ticks = log_ticks(xlim[0], xlim[1])
    else:  # padding of 30 % of the span, within a factor 2 of the values
        span = hi - lo if hi > lo else 0.5 * hi
        xlim = [lo - min(0.3 * span, 0.5 * lo), hi + min(0.3 * span, hi)]
        ticks = [t for t in nice_ticks(xlim[0], xlim[1]) if xlim[0] <= t <= xlim[1]]
    markers = [{"key": k, "label": f"{labels[k]} = {fmt(v)}", "value": v}
               for k, v in values.items() if v is not None and v > 0 and not any(o["key"] == k for o in off_scale)]
    verdict = doc.get("verdict")
    cert, upper = values["certified"], values["upper"]
    band = None
    if cert is not None and cert > 0 and upper is not None and upper > 0:
        if upper >= cert and verdict != "unsound":
            band = {"kind": "true", "lo": cert, "hi": upper, "label": "the true largest safe δ lies here"}
        else:
            band = {"kind": "contradiction", "lo": min(upper, cert), "hi": max(upper, cert),
                    "label": "contradiction: violated below δᵀ"}
    elif cert is not None and cert > 0 and upper is None and fals:
        band = {"kind": "open", "lo": cert, "hi": xlim[1],
                "label": "no violation found" + (f" up to the search cap {fmt(cap)}" if cap is not None else "")}
    return {"markers": markers, "band": band, "xlim": xlim, "log": log, "ticks": ticks,
            "tick_labels": [fmt(t, 3) for t in ticks], "off_scale": off_scale, "cap": cap,
            "xlabel": "disturbance bound δ = sup ‖d(t)‖₂", "verdict": verdict}


# ---------------------------------------------------------------------------------------------
# Monte Carlo histograms


def _hist_panel(title: str, hist: Mapping, min_rho: Any) -> dict:
    edges, counts = _series(hist.get("edges")), _series(hist.get("counts"))
    if len(edges) != len(counts) + 1 or not counts or any(e is None for e in edges):
        raise ValueError("histogram needs finite edges and len(edges) == len(counts) + 1")
    lo, hi = edges[0], edges[-1]
    span = hi - lo if hi > lo else max(abs(hi), 1e-9)
    # the zero line belongs on the chart when it is near the data; far away it would squash the
    # distribution into a sliver (the margin is then stated in the panel's note)
    zero_shown = lo - 2.0 * span <= 0.0 <= hi + 2.0 * span
    a, b = (min(lo, 0.0), max(hi, 0.0)) if zero_shown else (lo, hi)
    pad = 0.04 * (b - a if b > a else 1.0)
    note = "" if zero_shown else f"ρ = 0 lies {'left' if lo > 0 else 'right'} of the chart"
    return {"title": title, "edges": edges, "counts": [c or 0.0 for c in counts],
            "min_robustness": min_rho if _isnum(min_rho) else None, "xlim": [a - pad, b + pad],
            "zero_shown": zero_shown, "note": note}


def histogram_data(doc: Mapping) -> dict:
    """Monte Carlo robustness: one panel per conjunct when the validation records
    ``conjuncts[i].histogram`` (so that a G conjunct's margin is not hidden behind an F
    conjunct's), else the aggregate ρ(ψ) histogram.  Counts trajectories that left the domain
    (not counted satisfied) for the title."""
    val = _map(doc.get("validation"))
    per = [c for c in _list(val.get("conjuncts")) if isinstance(c, Mapping) and _map(c.get("histogram")).get("counts")]
    panels = []
    if per:
        for i, c in enumerate(per):
            panels.append(_hist_panel(f"ρ of {c.get('formula', f'conjunct {i}')}", _map(c.get("histogram")),
                                      c.get("min_robustness")))
    else:
        hist = _map(val.get("histogram"))
        if not hist.get("counts"):
            raise ValueError("the validation records no histogram")
        panels.append(_hist_panel("ρ(ψ, x, 0)", hist, val.get("min_robustness")))
    trials, sat = val.get("trials"), val.get("satisfied")
    left = val.get("left_domain_count")
    if not _isnum(left) and _isnum(val.get("left_domain")) and _isnum(val.get("trials")):
        left = round(val["left_domain"] * val["trials"])   # older certificates: the fraction of trials
    title = (f"{int(sat)} of {int(trials)} trials satisfied" if _isnum(trials) and _isnum(sat) else "")
    if _isnum(left) and left:
        title += f"; {int(left)} left the domain X (not counted satisfied)"
    return {"panels": panels, "title": title, "per_conjunct": bool(per), "delta": val.get("delta"),
            "trials": trials, "left_domain": left if _isnum(left) else None,
            "in_domain_violations": val.get("in_domain_violations") if _isnum(val.get("in_domain_violations")) else None}


# ---------------------------------------------------------------------------------------------
# trajectories


def _x0_close(a: Any, b: Any) -> bool:
    a, b = _map(a), _map(b)
    if not a or set(a) != set(b):
        return False
    return all(_isnum(a[k]) and _isnum(b[k]) and math.isclose(a[k], b[k], rel_tol=1e-9, abs_tol=1e-12) for k in a)


def _x0_text(x0: Mapping) -> str:
    return "(" + ", ".join(f"{display_name(k)} = {fmt(v, 3)}" for k, v in x0.items()) + ")"


def trajectories_data(doc: Mapping) -> dict:
    """Monte Carlo representatives: one panel per state (with its unit) and one per predicate
    h_μ(x(t)) with the threshold h = 0 (the paper's Fig. 4).

    The undisturbed run labelled "nominal" is named after where it starts: "nominal from the
    worst trial's x₀" when it starts at the worst trial's x₀ (then the gap between the two is
    the disturbance's effect), else "nominal from x₀ = (…)"."""
    val = _map(doc.get("validation"))
    runs_in = [t for t in _list(val.get("trajectories")) if isinstance(t, Mapping)]
    if not runs_in:
        raise ValueError("no trajectories")
    labels = state_labels(doc)
    names = [str(n) for n in _list(val.get("state_names"))] or [
        str(s.get("name")) for s in _list(_map(doc.get("model")).get("states")) if isinstance(s, Mapping)]
    worst = next((t for t in runs_in if t.get("label") == "worst"), None)
    runs = []
    preds: list[str] = []
    n_states = 0
    t_end = None
    nominal_from = None
    for k, t in enumerate(runs_in):
        times = _series(t.get("times"))
        states = _matrix(t.get("states"))
        if len(states) != len(times):
            raise ValueError("states and times differ in length")
        n_states = max(n_states, len(states[0]))
        label = str(t.get("label", f"trial {k}"))
        role = label if label in ("nominal", "worst", "typical") else "other"
        legend = label
        if label == "nominal":
            x0 = _map(t.get("x0"))
            if worst is not None and _x0_close(x0, worst.get("x0")):
                legend, nominal_from = "nominal (no disturbance) from the worst trial's x₀", "worst"
            elif x0:
                legend, nominal_from = f"nominal (no disturbance) from x₀ = {_x0_text(x0)}", "other"
            else:
                legend, nominal_from = "nominal (no disturbance)", "unknown"
        elif label == "worst":
            legend = "worst disturbed trial"
        elif label == "typical":
            legend = "typical disturbed trial"
        rho = t.get("robustness")
        if _isnum(rho):
            legend += f" (ρ = {fmt(rho, 3)})"
        values = {f"state:{j}": [r[j] for r in states] for j in range(len(states[0]))}
        for p, vals in _map(t.get("predicates")).items():
            s = _series(vals)
            if len(s) != len(times):
                raise ValueError(f"predicate {p} and times differ in length")
            values[f"pred:{p}"] = s
            if str(p) not in preds:
                preds.append(str(p))
        ft = _finite(times)
        if ft:
            t_end = max(t_end or ft[-1], ft[-1])
        runs.append({"label": label, "role": role, "legend": legend, "times": times, "values": values})
    names += [f"x{j}" for j in range(len(names), n_states)]
    panels = [{"key": f"state:{j}", "title": _label_of(labels, names[j]), "threshold": None}
              for j in range(n_states)]
    panels += [{"key": f"pred:{p}", "title": f"h of {display_name(p)} (threshold h = 0)", "threshold": 0.0}
               for p in preds]
    horizon = val.get("horizon") if _isnum(val.get("horizon")) else t_end
    return {"panels": panels, "runs": runs, "xlim": [0.0, float(horizon if horizon is not None else 1.0)],
            "xlabel": "t (s)", "nominal_from": nominal_from}


# ---------------------------------------------------------------------------------------------
# δ⁰ landscape and robustness map


_CLIP_Q = (0.02, 0.98)


def _grid(s: Mapping, key: str = "values") -> tuple[list[float | None], list[float | None], list[list[float | None]]]:
    x, y = _series(s.get("x")), _series(s.get("y"))
    v = _matrix(s.get(key))
    if len(v) != len(y) or len(v[0]) != len(x):
        raise ValueError(f"'{key}' must be len(y) × len(x) = {len(y)} × {len(x)}, got {len(v)} × {len(v[0])}")
    return x, y, v


def diverging_norm(values: Sequence[float], q: tuple[float, float] = _CLIP_Q) -> dict:
    """Colour limits for a diverging map centred at 0: the ``q`` quantiles of ``values``
    (vmin < 0 < vmax; a side without data mirrors the other), and how many values are clipped."""
    if values:
        q_lo, q_hi = quantile(values, q[0]), quantile(values, q[1])
        data_min, data_max = min(values), max(values)
    else:
        q_lo = q_hi = data_min = data_max = 0.0
    vmax = q_hi if q_hi > 0 else (-q_lo if q_lo < 0 else 1.0)
    vmin = q_lo if q_lo < 0 else -vmax
    return {"vmin": vmin, "vcenter": 0.0, "vmax": vmax, "q_lo": q[0], "q_hi": q[1],
            "data_min": data_min, "data_max": data_max,
            "clipped_low": sum(1 for v in values if v < vmin), "clipped_high": sum(1 for v in values if v > vmax)}


def landscape_data(doc: Mapping, conjunct: Mapping) -> dict:
    """δ⁰ landscape: the inner objective on 2-D slices through the argmin, with h = 0.

    Colours, per slice: a diverging map centred at 0 (negative values, which decide δ⁰, red;
    positive blue), limits at the 2 % and 98 % quantiles of the slice's finite values
    (:func:`diverging_norm`), so that the singularity where ∇h = 0 (values up to 10⁵) does not
    wash out the rest; values beyond the limits take the end colours.  Each slice has its own
    scale because the slices' ranges differ by orders of magnitude."""
    slices_in = [s for s in _evidence.landscape(conjunct) if isinstance(s, Mapping)]
    if not slices_in:
        raise ValueError("no landscape slices")
    labels = state_labels(doc)
    slices = []
    for s in slices_in:
        x, y, v = _grid(s)
        h = _grid(s, "h")[2] if s.get("h") is not None else None
        axes = [str(a) for a in _list(s.get("axes"))] or ["", ""]
        am = _list(s.get("argmin"))
        argmin = [float(am[0]), float(am[1])] if len(am) == 2 and all(_isnum(q) for q in am) else None
        finite = _finite([q for row in v for q in row])
        slices.append({"x": x, "y": y, "values": v, "h": h, "argmin": argmin,
                       "xlabel": _label_of(labels, axes[0]), "ylabel": _label_of(labels, axes[1]),
                       "norm": diverging_norm(finite), "negative": any(q < 0 for q in finite),
                       "empty": not finite})
    return {"slices": slices, "cmap": "RdBu", "cbar_label": "δ⁰ inner objective"}


def landscape_caption(data: Mapping) -> str:
    parts = []
    for s in data["slices"]:
        n = s["norm"]
        if s["empty"]:
            continue
        text = f"{s['xlabel']}–{s['ylabel']}: colours [{fmt(n['vmin'], 3)}, {fmt(n['vmax'], 3)}]"
        if n["clipped_low"] or n["clipped_high"]:
            text += f", values [{fmt(n['data_min'], 3)}, {fmt(n['data_max'], 3)}]"
        parts.append(text)
    return ("Colours: a diverging map centred at 0 (red < 0, where the δ⁰ condition fails; blue > 0), one scale "
            "per slice, clipped at the slice's 2 % and 98 % quantiles; values beyond take the end colours "
            "(the objective grows without bound near points where ∇h = 0)"
            + (" (" + "; ".join(parts) + ")" if parts else "") + ".")


MIN_SPAN_FRACTION = 0.02


def robustness_map_data(doc: Mapping, conjunct: Mapping) -> dict:
    """Nominal robustness over a 2-D slice of the initial set (its minimum is Δ of Theorem 2).

    The colour scale spans at least ``MIN_SPAN_FRACTION`` (2 %) of the largest |ρ| on the map:
    a span of 10⁻⁴ would turn sampling noise into apparent structure.  The data object records
    the true span and whether it was widened; values on both sides of 0 get a diverging map
    centred at 0."""
    rmap = _evidence.robustness_map(conjunct)
    x, y, v = _grid(rmap)
    if len(set(_finite(x))) < 2 or len(set(_finite(y))) < 2:
        raise ValueError("the slice is a single point or line of the initial set: there is no map to draw")
    finite = _finite([q for row in v for q in row])
    if not finite:
        raise ValueError("the robustness map has no finite value")
    lo, hi = min(finite), max(finite)
    span = hi - lo
    min_span = max(MIN_SPAN_FRACTION * max(abs(lo), abs(hi)), 1e-12)
    widened = span < min_span
    vmin, vmax = lo, hi
    if widened:
        mid = 0.5 * (lo + hi)
        vmin, vmax = mid - 0.5 * min_span, mid + 0.5 * min_span
    diverging = vmin < 0 < vmax
    labels = state_labels(doc)
    axes = [str(a) for a in _list(rmap.get("axes"))] or ["", ""]
    k = min(range(len(x) * len(y)), key=lambda i: v[i // len(x)][i % len(x)]
            if v[i // len(x)][i % len(x)] is not None else math.inf)
    iy, ix = divmod(k, len(x))
    return {"x": x, "y": y, "values": v, "xlabel": _label_of(labels, axes[0]), "ylabel": _label_of(labels, axes[1]),
            "vmin": vmin, "vmax": vmax, "span": span, "min_span": min_span, "widened": widened,
            "diverging": diverging, "min": {"x": x[ix], "y": y[iy], "value": v[iy][ix]},
            "zero_contour": lo < 0 < hi}


def robustness_map_caption(data: Mapping) -> str:
    text = f"The values span {fmt(data['span'], 2)} (from {fmt(data['min']['value'])} to " \
           f"{fmt(data['min']['value'] + data['span'])})"
    if data["widened"]:
        text += (f"; the colour scale spans {fmt(data['vmax'] - data['vmin'], 2)} "
                 f"({100 * MIN_SPAN_FRACTION:.0f} % of the largest |ρ|) so that sampling noise does not look like structure")
    return text + "."


# ---------------------------------------------------------------------------------------------
# δ⁰(γ)


def delta0_gamma_data(conjunct: Mapping) -> dict:
    """δ⁰ for α(h) = γh against γ, exactly the certificate's ``delta0_by_gamma`` values (nulls,
    where the problem had no value, leave gaps), the γ used, and the boundary value
    min_{h = 0} ∇h·f/‖∇h‖ (the γ → ∞ limit) as an asymptote when ``details.boundary_value``
    is recorded.  ``consistent`` says whether the curve's largest value is the conjunct's
    paper δ⁰ (older certificates stored grid minima, which can lie above it)."""
    pts = []
    for p in _list(conjunct.get("delta0_by_gamma")):
        p = _list(p)
        if len(p) < 2:
            raise ValueError("delta0_by_gamma must be [[gamma, value], ...]")
        g, v = _float_or_none(p[0]), _float_or_none(p[1])
        if g is None or g <= 0:
            raise ValueError("γ must be positive for a log axis")
        pts.append((g, v))
    if not pts:
        raise ValueError("no δ⁰(γ) values")
    pts.sort(key=lambda q: q[0])
    gamma, value = [p[0] for p in pts], [p[1] for p in pts]
    det = _evidence.delta0_paper(conjunct)
    bv = det.get("boundary_value")
    boundary = float(bv) if _isnum(bv) else None
    gam = det.get("gamma", det.get("alpha_gamma"))
    used = gam if _isnum(gam) else None
    fin = [(g, v) for g, v in pts if v is not None]
    top = max(fin, key=lambda q: q[1]) if fin else None
    paper = conjunct.get("paper")
    consistent = top is None or not _isnum(paper) or math.isclose(top[1], paper, rel_tol=1e-6, abs_tol=1e-9)
    shown = [v for v in value if v is not None] + ([boundary] if boundary is not None else []) + [0.0]
    lo, hi = min(shown), max(shown)
    pad = 0.06 * (hi - lo if hi > lo else 1.0)
    largest = None
    if top:
        # the marker's label prints the value as the table does (num), and names it the table's
        # δ⁰ only when it is (a refined curve's maximum is the paper δ⁰; a grid curve's is not)
        label = f"largest: δ⁰ = {fmt(top[1])} at γ = {fmt(top[0], 3)}"
        if _isnum(paper) and consistent:
            label += ", the table's δ⁰"
        largest = {"gamma": top[0], "value": top[1], "label": label}
    return {"gamma": gamma, "value": value, "boundary_value": boundary, "gamma_used": used,
            "largest": largest, "paper": paper if _isnum(paper) else None,
            "consistent": consistent, "ylim": [lo - pad, hi + pad], "xlabel": "γ in α(h) = γh", "ylabel": "δ⁰(γ)"}


def delta0_gamma_caption(data: Mapping) -> str:
    text = "The δ⁰ bound for α(h) = γh as a function of γ (the certificate's values); gaps mark γ where the problem had no value."
    if data["boundary_value"] is not None:
        text += (f" The dotted line is the γ → ∞ limit, min over {{h = 0}} of ∇h·f/‖∇h‖ = "
                 f"{fmt(data['boundary_value'])}.")
    if not data["consistent"] and data["largest"] is not None:
        text += (f" Note: the curve's largest value {fmt(data['largest']['value'])} is not the table's δ⁰ = "
                 f"{fmt(data['paper'])}: this certificate stores grid values, not refined ones.")
    return text


# ---------------------------------------------------------------------------------------------
# the linearised tube


def tube_boxes(tube: Mapping) -> tuple[list[float], list[list[float]], list[list[float]], list[str]]:
    """A recorded tube ``{t, lo, hi, states}`` checked: ``(t, lo, hi, states)`` with
    ``len(t) = len(lo) + 1`` (box j on [t[j], t[j+1]]), finite, ``lo ≤ hi``, one column per state."""
    states = [str(s) for s in _list(tube.get("states"))]
    t = _series(tube.get("t"))
    lo, hi = _matrix(tube.get("lo")), _matrix(tube.get("hi"))
    if any(v is None for v in t) or any(b < a for a, b in zip(t, t[1:])):
        raise ValueError("the tube's times must be finite and increasing")
    if len(lo) != len(hi) or len(t) != len(lo) + 1:
        raise ValueError(f"a tube of {len(lo)} boxes needs {len(lo) + 1} times, got {len(t)}")
    if not states or len(lo[0]) != len(states) or len(hi[0]) != len(states):
        raise ValueError("the tube's boxes need one column per state")
    for ra, rb in zip(lo, hi):
        if any(a is None or b is None or b < a for a, b in zip(ra, rb)):
            raise ValueError("the tube's boxes must be finite with lo ≤ hi")
    return [float(v) for v in t], lo, hi, states  # type: ignore[return-value]


def _domain_of(doc: Mapping) -> dict[str, list[float]]:
    dom = _map(_map(doc.get("certified_set")).get("domain"))
    out = {str(k): [float(v[0]), float(v[1])] for k, v in dom.items()
           if len(_list(v)) == 2 and all(_isnum(q) for q in v)}
    for s in _list(_map(doc.get("model")).get("states")):
        if isinstance(s, Mapping) and str(s.get("name")) not in out and _isnum(s.get("min")) and _isnum(s.get("max")):
            out[str(s["name"])] = [float(s["min"]), float(s["max"])]
    return out


def tube_data(doc: Mapping, tube: Mapping, centre: Mapping | None = None) -> dict:
    """The proved box tube per state, [lower, upper] held on each box's interval [t_j, t_{j+1}],
    with the domain's bounds and, when the tube is a linearisation at an equilibrium
    (``centre``), the equilibrium; labels with units."""
    t, lo, hi, names = tube_boxes(tube)
    labels = state_labels(doc)
    dom = _domain_of(doc)
    centre = _map(centre)
    out = []
    for j, nm in enumerate(names):
        c = centre.get(nm)
        out.append({"name": nm, "label": _label_of(labels, nm), "lower": [r[j] for r in lo],
                    "upper": [r[j] for r in hi], "domain": dom.get(nm), "centre": float(c) if _isnum(c) else None})
    return {"t": t, "states": out, "xlim": [0.0, t[-1]], "xlabel": "t (s)",
            "delta": float(tube["delta"]) if _isnum(tube.get("delta")) else None}


# ---------------------------------------------------------------------------------------------
# the certified region: cells of X₀ on 2-D slices


#: the margin around X₀'s box on the region figure's axes, as a fraction of the box's width (of
#: the domain's width, in a dimension where X₀ has none)
REGION_MARGIN = 0.05


def binding_conjunct(doc: Mapping) -> tuple[int, Mapping] | None:
    """(index, conjunct) of the conjunct that decided δᵀ: certified with the smallest value
    (equal to the certificate's δ when certified); None when no conjunct has a value."""
    vals = [(float(c["certified"]), i, c) for i, c in enumerate(_list(doc.get("conjuncts")))
            if isinstance(c, Mapping) and _isnum(c.get("certified")) and not c.get("unbounded")]
    if not vals:
        return None
    _, i, c = min(vals, key=lambda q: (q[0], q[1]))
    return i, c


def _box(b: Any, names: Sequence[str]) -> tuple[list[float], list[float]]:
    b = _map(b)
    lo, hi = [], []
    for nm in names:
        v = _list(b.get(nm))
        if len(v) != 2 or not all(_isnum(q) for q in v) or v[1] < v[0]:
            raise ValueError(f"a cell's box needs [lo, hi] for {nm}")
        lo.append(float(v[0]))
        hi.append(float(v[1]))
    return lo, hi


def _state_names(doc: Mapping) -> list[str]:
    return [str(s.get("name")) for s in _list(_map(doc.get("model")).get("states")) if isinstance(s, Mapping)]


def _initial_box(doc: Mapping, names: Sequence[str], cells: Sequence[tuple[list[float], list[float]]]):
    ib = _map(_map(doc.get("certified_set")).get("initial_box"))
    if ib and all(nm in ib for nm in names):
        return _box(ib, names)
    if not cells:
        raise ValueError("no initial box and no cells")
    return ([min(c[0][j] for c in cells) for j in range(len(names))],
            [max(c[1][j] for c in cells) for j in range(len(names))])


def region_layers(doc: Mapping) -> list[dict]:
    """The cell sets the region figure can show: the paving of the conjunct that decided δᵀ
    (``paving``: cells coloured by their δ) and the certified region at ``--at-delta``
    (``region``: certified or not, with the reason)."""
    names = _state_names(doc)
    layers = []
    b = binding_conjunct(doc)
    if b is not None:
        i, c = b
        ev = _evidence.evidence(c, "paved")
        cells = [x for x in _list(ev.get("cells")) if isinstance(x, Mapping)]
        if cells:
            out = []
            for x in cells:
                lo, hi = _box(x.get("box"), names)
                out.append({"lo": lo, "hi": hi, "value": float(x["delta"]) if _isnum(x.get("delta")) else None,
                            "note": x.get("note")})
            bc = _map(ev.get("binding_cell"))
            binding = _box(bc.get("box"), names) if bc else None
            layers.append({"kind": "paving", "conjunct": i, "formula": c.get("formula"), "cells": out,
                           "stopped": ev.get("stopped") if isinstance(ev.get("stopped"), str) else None,
                           "binding": binding, "chosen": _evidence.chosen(c).get("method") == "paved",
                           "title": f"paving of X₀ for conjunct {i}: {c.get('formula')}"})
    r = _map(doc.get("certified_region"))
    cells = [x for x in _list(r.get("cells")) if isinstance(x, Mapping)]
    if cells:
        out = []
        for x in cells:
            lo, hi = _box(x.get("box"), names)
            out.append({"lo": lo, "hi": hi, "certified": bool(x.get("certified")), "reason": x.get("reason")})
        d = r.get("delta")
        layers.append({"kind": "region", "delta": float(d) if _isnum(d) else None, "cells": out, "binding": None,
                       "volume_fraction": r.get("volume_fraction") if _isnum(r.get("volume_fraction")) else None,
                       "title": f"certified region at δ = {fmt(d)}" if _isnum(d) else "certified region"})
    return layers


def region_data(doc: Mapping) -> dict:
    """The cells of X₀ on 2-D slices through the binding cell.

    One row of panels per layer (:func:`region_layers`), one panel per pair of the (up to 3)
    widest dimensions of X₀ (width relative to the domain's); a panel shows the cells whose
    boxes contain the slice point ``through`` in the other dimensions.  The slice point is the
    centre of the paving's binding cell, else of the region's first cell not certified, else of
    X₀.  Paving cells carry their δ (``value``; None where not proved) on one colour scale
    ``[vmin, vmax]``; region cells certified or not, with the reason.  Axis ranges are X₀'s box
    with a margin of ``REGION_MARGIN`` of its width (of the domain's, in a dimension where X₀ is
    a point).  The falsifier's counterexample x₀ is marked in every panel.  Raises ValueError
    when there are no cells, or X₀ is a single point."""
    names = _state_names(doc)
    layers = region_layers(doc)
    if not layers:
        raise ValueError("the certificate records no paving of X₀ and no certified region")
    all_cells = [(c["lo"], c["hi"]) for L in layers for c in L["cells"]]
    lo0, hi0 = _initial_box(doc, names, all_cells)
    dom = _domain_of(doc)
    scale = [(dom[nm][1] - dom[nm][0]) if nm in dom and dom[nm][1] > dom[nm][0] else 1.0 for nm in names]
    width = [(h - l) / s for l, h, s in zip(lo0, hi0, scale)]
    wide = sorted((j for j in range(len(names)) if width[j] > 0), key=lambda j: (-width[j], j))[:3]
    if not wide:
        raise ValueError("X₀ is a single point: there is no region to draw")
    dims = sorted(wide)
    if len(dims) == 1:  # a line of X₀: pair it with the next state (a strip of zero height)
        other = next(j for j in range(len(names)) if j != dims[0]) if len(names) > 1 else None
        if other is None:
            raise ValueError("a one-state model: the region is an interval, not a plane")
        dims = sorted(dims + [other])
    pairs = [(a, b) for k, a in enumerate(dims) for b in dims[k + 1:]]
    paving = next((L for L in layers if L["kind"] == "paving"), None)
    region = next((L for L in layers if L["kind"] == "region"), None)
    if paving and paving["binding"]:
        through, through_what = [0.5 * (a + b) for a, b in zip(*paving["binding"])], "the paving's binding cell"
    elif region and any(not c["certified"] for c in region["cells"]):
        c = next(c for c in region["cells"] if not c["certified"])
        through, through_what = [0.5 * (a + b) for a, b in zip(c["lo"], c["hi"])], "the first cell not certified"
    else:
        through, through_what = [0.5 * (a + b) for a, b in zip(lo0, hi0)], "the centre of X₀"

    def lim(j: int) -> list[float]:
        w = hi0[j] - lo0[j]
        pad = REGION_MARGIN * (w if w > 0 else scale[j])
        return [lo0[j] - pad, hi0[j] + pad]

    ce = _map(_map(doc.get("falsification")).get("counterexample"))
    x0m = _map(ce.get("x0"))
    x0 = [float(x0m[nm]) for nm in names] if x0m and all(_isnum(x0m.get(nm)) for nm in names) else None
    labels = state_labels(doc)
    panels = []
    for li, L in enumerate(layers):
        for a, b in pairs:
            rest = [j for j in range(len(names)) if j not in (a, b)]
            cells = []
            for c in L["cells"]:
                if all(c["lo"][j] - 1e-12 <= through[j] <= c["hi"][j] + 1e-12 for j in rest):
                    cell = {"x": [c["lo"][a], c["hi"][a]], "y": [c["lo"][b], c["hi"][b]], "lo": c["lo"], "hi": c["hi"]}
                    if L["kind"] == "paving":
                        cell.update(value=c["value"], note=c.get("note"),
                                    binding=L["binding"] is not None and c["lo"] == L["binding"][0]
                                    and c["hi"] == L["binding"][1])
                    else:
                        cell.update(certified=c["certified"], reason=c["reason"], binding=False)
                    cells.append(cell)
            panels.append({"layer": li, "axes": [names[a], names[b]], "xlabel": _label_of(labels, names[a]),
                           "ylabel": _label_of(labels, names[b]), "xlim": lim(a), "ylim": lim(b), "cells": cells,
                           "x0": [x0[a], x0[b]] if x0 else None,
                           "x0_box": [[lo0[a], hi0[a]], [lo0[b], hi0[b]]],
                           "held": {names[j]: through[j] for j in rest}})
    out_layers = []
    for L in layers:
        d = {k: v for k, v in L.items() if k not in ("cells", "binding")}
        if L["kind"] == "paving":
            vals = [c["value"] for c in L["cells"] if c["value"] is not None]
            vmin, vmax = (min(vals), max(vals)) if vals else (0.0, 1.0)
            if vmax <= vmin:
                vmax = vmin + max(abs(vmin) * 1e-3, 1e-12)
            d.update(vmin=vmin, vmax=vmax, cmap="viridis", cbar_label="cell's certified δ = sup ‖d(t)‖₂",
                     n_cells=len(L["cells"]), unproved=sum(1 for c in L["cells"] if c["value"] is None))
        else:
            bad = [c for c in L["cells"] if not c["certified"]]
            # the proofs' own reasons first, "not refined" (a budget) after them
            why = sorted(dict.fromkeys(str(c["reason"]) for c in bad if c["reason"]),
                         key=lambda r: r.startswith("not refined"))
            d.update(n_cells=len(L["cells"]), n_certified=len(L["cells"]) - len(bad), reasons=why[:3])
        out_layers.append(d)
    fals = _map(doc.get("falsification"))
    du = fals.get("delta_upper") if _isnum(fals.get("delta_upper")) else ce.get("delta")
    return {"layers": out_layers, "panels": panels, "ncols": len(pairs), "through": dict(zip(names, through)),
            "through_what": through_what, "x0": dict(zip(names, x0)) if x0 else None,
            "x0_label": "counterexample x₀" + (f" (violated at ‖d‖ = {fmt(du)})" if _isnum(du) else ""),
            "x0_box": {nm: [lo0[j], hi0[j]] for j, nm in enumerate(names)}}


def region_caption(data: Mapping) -> str:
    parts = []
    for L in data["layers"]:
        if L["kind"] == "paving":
            where = f"Top{' row' if data['ncols'] > 1 and len(data['layers']) > 1 else ''}: " \
                if len(data["layers"]) > 1 else ""
            if L["n_cells"] == 1:
                head = (f"{where}the paving of X₀ for conjunct {L['conjunct']} ({L['formula']}) is one cell, X₀'s box, "
                        f"whose tube proves δ = {fmt(L['vmin'])}" + (f" (it stopped: {L['stopped']})"
                                                                   if L.get("stopped") else ""))
            else:
                head = (f"{where}the {L['n_cells']} cells of the paving of X₀ for conjunct {L['conjunct']} "
                        f"({L['formula']}), coloured by the δ each cell's tube proves (from {fmt(L['vmin'])} to "
                        f"{fmt(L['vmax'])}); the certified δ is their minimum, the binding cell's (outlined)")
            parts.append(head
                         + (f"; {L['unproved']} cells not proved even at δ = 0 (grey, hatched)" if L["unproved"] else "")
                         + ("" if L["chosen"] else "; this paving did not improve on the single-cell tube") + ".")
        else:
            text = (f"{'Bottom' + (' row' if data['ncols'] > 1 else '') + ': the' if len(data['layers']) > 1 else 'The'}"
                    f" certified region at δ = {fmt(L['delta'])}: {L['n_certified']} of {L['n_cells']} cells of X₀ "
                    "certified (green), the others not (red)")
            if _isnum(L.get("volume_fraction")):
                text += f", {100 * L['volume_fraction']:.4g} % of X₀'s volume"
            if L["reasons"]:
                text += "; why not, e.g.: " + "; ".join(L["reasons"][:2])
            parts.append(text + ".")
    sliced = any(p["held"] for p in data["panels"])
    if sliced:
        parts.append("Each panel is a slice through " + data["through_what"] + ": it shows the cells whose boxes "
                     "contain its centre in the other states.")
    if data["x0"]:
        parts.append(f"✕: the falsifier's {data['x0_label']}" + (", projected" if sliced else "") + ".")
    parts.append("The axes span X₀'s box with a margin of "
                 f"{100 * REGION_MARGIN:.0f} % of its width.")
    return " ".join(parts)


# ---------------------------------------------------------------------------------------------
# the phase plane: the proven tube against the safe set, with Monte Carlo runs


def phase_plane_data(doc: Mapping) -> dict:
    """The proven tube of the conjunct that decided δᵀ, its boxes projected on the plane of two
    states ``phase_plane.axes``, against the binding predicate's zero level set (the
    certificate's grid of h in that plane, the other states held at ``phase_plane.held``), with
    the Monte Carlo runs at δᵀ from the tube's initial box drawn over it.  Box j holds every
    trajectory on [t_j, t_{j+1}]; ``runs[k].x/y`` are a run's samples.  The axis ranges are the
    grid's (the tube's hull and the runs', with a margin, within the domain)."""
    pp = _map(doc.get("phase_plane"))
    if not pp:
        raise ValueError("the certificate records no phase-plane data")
    conj = _list(doc.get("conjuncts"))
    i = pp.get("conjunct")
    if not isinstance(i, int) or not 0 <= i < len(conj):
        raise ValueError("phase_plane.conjunct is not a conjunct's index")
    tube = _evidence.tube(_map(conj[i]))
    t, lo, hi, states = tube_boxes(tube)
    axes = [str(a) for a in _list(pp.get("axes"))]
    if len(axes) != 2 or not all(a in states for a in axes):
        raise ValueError("phase_plane.axes must name two of the tube's states")
    a, b = states.index(axes[0]), states.index(axes[1])
    boxes = [{"x": [lo[k][a], hi[k][a]], "y": [lo[k][b], hi[k][b]], "t": [t[k], t[k + 1]]} for k in range(len(lo))]
    g = _map(pp.get("grid"))
    gx, gy = _series(g.get("x")), _series(g.get("y"))
    h = _matrix(g.get("h"))
    if len(h) != len(gy) or len(h[0]) != len(gx) or any(v is None for v in gx + gy):
        raise ValueError("phase_plane.grid.h must be len(y) × len(x)")
    runs = []
    for r in _list(pp.get("trajectories")):
        r = _map(r)
        S = _matrix(r.get("states"))
        times = _series(r.get("times"))
        if len(S) != len(times) or len(S[0]) != len(states):
            raise ValueError("a run's states and times differ in length")
        runs.append({"label": str(r.get("label") or ""), "times": times, "x": [row[a] for row in S],
                     "y": [row[b] for row in S], "states": S})
    labels = state_labels(doc)
    fin = _finite([v for row in h for v in row])
    held = {str(k): float(v) for k, v in _map(pp.get("held")).items() if _isnum(v)}
    ib = _map(tube.get("initial"))
    init = None
    if axes[0] in ib and axes[1] in ib:
        init = {"x": [float(q) for q in ib[axes[0]]], "y": [float(q) for q in ib[axes[1]]]}
    return {"boxes": boxes, "runs": runs, "grid": {"x": gx, "y": gy, "h": h}, "axes": axes,
            "xlabel": _label_of(labels, axes[0]), "ylabel": _label_of(labels, axes[1]),
            "xlim": [gx[0], gx[-1]], "ylim": [gy[0], gy[-1]], "predicate": str(pp.get("predicate")),
            "predicate_label": display_name(str(pp.get("predicate"))),
            "boundary": bool(fin) and min(fin) < 0 < max(fin), "held": held,
            "held_labels": {k: _label_of(labels, k) for k in held},
            "held_time": pp.get("held_time") if _isnum(pp.get("held_time")) else None,
            "delta": float(pp["delta"]) if _isnum(pp.get("delta")) else None,
            "tube_delta": float(tube["delta"]) if _isnum(tube.get("delta")) else None,
            "conjunct": i, "formula": _map(conj[i]).get("formula"), "initial": init, "states": states,
            "tube_t": t, "tube_lo": lo, "tube_hi": hi, "time_range": [t[0], t[-1]]}


def phase_plane_caption(data: Mapping) -> str:
    text = (f"The box tube proved for conjunct {data['conjunct']} ({data['formula']}) at δ = "
            f"{fmt(data['tube_delta'])}, each step's box projected on the {data['xlabel']}–{data['ylabel']} plane "
            f"(blue): every trajectory from the tube's initial box (dashed) under every disturbance with ‖d‖ ≤ δ "
            f"lies in it. Over it, {len(data['runs'])} Monte Carlo runs at δ = {fmt(data['delta'])} from that box. "
            f"The black curve is the zero level set of the binding predicate {data['predicate_label']} in this plane "
            "(red outside, where h < 0)")
    if data["held"]:
        text += (", drawn by evaluating h on a grid with the other states held at the worst run's values at "
                 + (f"t = {fmt(data['held_time'], 3)} s" if data["held_time"] is not None else "its binding time")
                 + " (" + ", ".join(f"{data['held_labels'][k]} = {fmt(v, 3)}" for k, v in data["held"].items()) + ")")
    if not data["boundary"]:
        text += "; h does not change sign in this window, so no boundary is drawn"
    return text + "."


# ---------------------------------------------------------------------------------------------
# the counterexample


_SIMPLE = re.compile(r"^\s*([GF])\s*\[\s*([-+0-9.eE]+)\s*,\s*([-+0-9.eE]+)\s*\]\s*([A-Za-z_][A-Za-z_0-9]*)\s*$")


def _binding_from_predicates(doc: Mapping, times: list[float | None], preds: Mapping[str, list]) -> dict | None:
    """Which predicate failed and when, from h(t) alone (when the counterexample does not say).

    For each conjunct of the simple forms ``G[a,b] μ`` / ``F[a,b] μ`` the robustness over its
    window decides (lowest first): G fails first where h < 0 in [a, b]; F fails because h < 0
    all over [a, b] (the time is where h is highest).  Otherwise: the predicate with the lowest
    h, at its first crossing below 0 (or its minimum)."""
    cands = []
    for c in _list(doc.get("conjuncts")):
        m = _SIMPLE.match(str(_map(c).get("formula", "")))
        if not m or m.group(4) not in preds:
            continue
        op, a, b, p = m.group(1), float(m.group(2)), float(m.group(3)), m.group(4)
        idx = [k for k, t in enumerate(times) if t is not None and a - 1e-9 <= t <= b + 1e-9
               and preds[p][k] is not None]
        if not idx:
            continue
        h = preds[p]
        if op == "G":
            k_min = min(idx, key=lambda k: h[k])
            rho = h[k_min]
            first = next((k for k in idx if h[k] < 0), k_min)
            cands.append((rho, {"predicate": p, "time": times[first], "value": h[first], "conjunct": c.get("formula"),
                                "how": "first below 0", "lowest": {"time": times[k_min], "value": h[k_min]}}))
        else:
            k_max = max(idx, key=lambda k: h[k])
            rho = h[k_max]
            cands.append((rho, {"predicate": p, "time": times[k_max], "value": rho, "conjunct": c.get("formula"),
                                "how": f"highest on [{fmt(a)}, {fmt(b)}] s", "lowest": None}))
    if cands:
        return min(cands, key=lambda q: q[0])[1]
    best = None
    for p, h in preds.items():
        idx = [k for k, v in enumerate(h) if v is not None and times[k] is not None]
        if not idx:
            continue
        k_min = min(idx, key=lambda k: h[k])
        if best is None or h[k_min] < best[0]:
            first = next((k for k in idx if h[k] < 0), k_min)
            best = (h[k_min], {"predicate": p, "time": times[first], "value": h[first], "conjunct": None,
                               "how": "first below 0" if h[first] < 0 else "lowest",
                               "lowest": {"time": times[k_min], "value": h[k_min]}})
    return best[1] if best else None


def counterexample_data(doc: Mapping) -> dict:
    """The falsifier's counterexample against time: the states from x₀, ‖d(t)‖₂ (``disturbance[k]``
    held on [t_k, t_{k+1})) against the certified δᵀ, and h(t) of each predicate with the
    threshold 0, marking which predicate failed and when (the counterexample's ``binding``
    when recorded, else :func:`_binding_from_predicates`).  All three panels share the time
    axis [0, horizon]."""
    fals = _map(doc.get("falsification"))
    ce = fals.get("counterexample")
    if not isinstance(ce, Mapping):
        raise ValueError("no counterexample")
    times = _series(ce.get("times"))
    states = _matrix(ce.get("states"))
    if len(states) != len(times):
        raise ValueError("states and times differ in length")
    if any(t is None for t in times):
        raise ValueError("times must be finite")
    labels = state_labels(doc)
    names = [str(s.get("name")) for s in _list(_map(doc.get("model")).get("states")) if isinstance(s, Mapping)]
    names += [f"x{j}" for j in range(len(names), len(states[0]))]
    state_series = [{"label": _label_of(labels, names[j]), "values": [r[j] for r in states]}
                    for j in range(len(states[0]))]
    horizon = fals.get("horizon") if _isnum(fals.get("horizon")) else times[-1]
    d_times: list[float] = []
    d_norm: list[float | None] = []
    d = ce.get("disturbance")
    if d is not None:
        rows = _matrix(d)
        if len(rows) > len(times):
            raise ValueError("more disturbance samples than time samples")
        # the norm δ bounds: the model's channel says which (a certificate without one: the 2-norm)
        inf = str(_map(_map(doc.get("model")).get("disturbance")).get("norm")) == "inf"
        for k, r in enumerate(rows):
            d_times.append(times[k])
            ok = all(q is not None for q in r)
            d_norm.append(None if not ok else max(abs(q) for q in r) if inf else math.sqrt(sum(q * q for q in r)))
        # the last value is held until the next sample (or the horizon): a step plot needs its end
        d_end = times[len(rows)] if len(rows) < len(times) else horizon
        d_times.append(d_end)
        d_norm.append(d_norm[-1] if d_norm else None)
    preds = {str(p): _series(v) for p, v in _map(ce.get("predicates")).items()}
    for p, v in preds.items():
        if len(v) != len(times):
            raise ValueError(f"predicate {p} and times differ in length")
    binding = None
    b = ce.get("binding")
    if isinstance(b, Mapping) and str(b.get("predicate")) in preds and _isnum(b.get("time")):
        p, t = str(b["predicate"]), float(b["time"])
        k = min(range(len(times)), key=lambda i: abs(times[i] - t))
        value = float(b["value"]) if _isnum(b.get("value")) else preds[p][k]
        binding = {"predicate": p, "time": t, "value": value, "conjunct": b.get("conjunct"),
                   "how": "recorded by the falsifier", "lowest": None}
    elif preds:
        binding = _binding_from_predicates(doc, times, preds)
    if binding is not None:
        binding["label"] = (f"{display_name(binding['predicate'])} fails: h = {fmt(binding['value'], 3)} "
                            f"at t = {fmt(binding['time'], 3)} s")
    cert = doc.get("delta") if _isnum(doc.get("delta")) else None
    dce = ce.get("delta", fals.get("delta_upper"))
    rho = ce.get("robustness")
    d_title = "‖d‖ = 0: fails undisturbed" if _isnum(dce) and dce == 0 else "disturbance norm"
    return {"times": times, "states": state_series, "d_times": d_times, "d_norm": d_norm, "d_title": d_title,
            "delta": float(dce) if _isnum(dce) else None, "certified": cert,
            "predicates": [{"name": p, "label": f"h of {display_name(p)}", "values": v} for p, v in preds.items()],
            "binding": binding, "xlim": [min(0.0, times[0]), float(horizon)], "xlabel": "t (s)",
            "robustness": float(rho) if _isnum(rho) else None}


# ---------------------------------------------------------------------------------------------
# comparisons and sweeps (documents of stlc.report.comparison)


def _row_certified(r: Mapping) -> float | None:
    """A row's certified δ: a number only when the row is certified with a finite value."""
    return float(r["delta"]) if r.get("verdict") == "certified" and _isnum(r.get("delta")) else None


def _row_claimed(r: Mapping) -> float | None:
    """The δ a row claims: the certified δ, or the δ an unsound certificate claimed (the
    bracket chart shows it, contradicted)."""
    if r.get("verdict") == "unsound" and _isnum(r.get("delta")):
        return float(r["delta"])
    return _row_certified(r)


def _row_every(r: Mapping) -> bool:
    return r.get("verdict") == "certified" and bool(r.get("unbounded"))


def _row_upper(r: Mapping) -> float | None:
    return float(r["delta_upper"]) if _isnum(r.get("delta_upper")) else None


def _delta_axis(values: Sequence[float], *, from_zero: bool) -> tuple[list[float], bool, list[float]]:
    """``(xlim, log, ticks)`` for δ values > 0: linear from 0 (``from_zero``) or with padding,
    log when the values span more than a factor 50."""
    pos = [v for v in values if v > 0]
    if not pos:
        raise ValueError("no positive δ to show")
    lo, hi = min(pos), max(pos)
    if hi / lo > 50.0:
        xlim = [lo / 1.6, hi * 1.6]
        return xlim, True, log_ticks(*xlim)
    xlim = [0.0, hi * 1.15] if from_zero else [max(0.0, lo - 0.15 * (hi - lo or hi)), hi + 0.15 * (hi - lo or hi)]
    return xlim, False, [t for t in nice_ticks(*xlim) if xlim[0] <= t <= xlim[1]]


def bracket_data(doc: Mapping) -> dict:
    """The comparison's bracket chart: one row per model (or spec), top to bottom in the table's
    order, each the interval from the certified δ to the smallest violating ‖d‖ the falsifier
    found, on one shared δ axis (linear from 0, log when the values span more than 50×).

    Each row's ``kind``: ``bracket`` (certified ≤ violated: the true bound lies inside),
    ``contradiction`` (violated below the certified δ, or an unsound verdict), ``open``
    (certified, and no violation found: the bar runs to the right edge), ``every`` (certified
    for every δ), ``upper`` (a violation but nothing certified), ``certified`` (falsifier not
    run), ``unsound`` (an unsound verdict without a violation found: the claim alone, no bar) or
    ``none``.  Returns ``{rows, xlim, log, ticks, tick_labels, xlabel, ylim}``; each row
    ``{label, y, certified, upper, kind, text}``."""
    rows = [_map(r) for r in _list(doc.get("rows"))]
    if not rows:
        raise ValueError("no rows")
    values = [v for r in rows for v in (_row_claimed(r), _row_upper(r)) if v is not None]
    if not values:
        raise ValueError("no row has a certified δ or a violation to show")
    xlim, log, ticks = _delta_axis(values, from_zero=True)
    out = []
    n = len(rows)
    for i, r in enumerate(rows):
        c, u = _row_claimed(r), _row_upper(r)
        ran = bool(r.get("falsifier"))
        if _row_every(r):
            kind, text = "every", "certified for every δ"
        elif c is not None and u is not None:
            kind = "contradiction" if u < c or r.get("verdict") == "unsound" else "bracket"
            text = f"{fmt(c)} … {fmt(u)}" + (" (contradiction)" if kind == "contradiction" else "")
        elif c is not None and r.get("verdict") == "unsound":
            kind, text = "unsound", f"{fmt(c)} claimed, contradicted by Monte Carlo"
        elif c is not None:
            kind = "open" if ran else "certified"
            text = f"{fmt(c)} … no violation found" if ran else f"{fmt(c)} (falsifier not run)"
        elif u is not None:
            kind, text = "upper", f"not certified … {fmt(u)}"
        else:
            kind, text = "none", "error" if r.get("error") else "not certified, no violation found"
        out.append({"label": str(r.get("label")), "y": float(n - 1 - i), "certified": c, "upper": u, "kind": kind,
                    "text": text})
    return {"rows": out, "xlim": xlim, "log": log, "ticks": ticks, "tick_labels": [fmt(t, 3) for t in ticks],
            "xlabel": "disturbance bound δ = sup ‖d(t)‖₂", "ylim": [-0.6, n - 0.4]}


def _edges(values: Sequence[float], log: bool) -> list[float]:
    """Cell edges around sorted centres: midpoints (geometric on a log axis), the ends mirrored."""
    v = [math.log(x) for x in values] if log else list(values)
    if len(v) == 1:
        w = abs(v[0]) * 0.1 or 0.5
        e = [v[0] - w, v[0] + w]
    else:
        mids = [(a + b) / 2 for a, b in zip(v, v[1:])]
        e = [v[0] - (mids[0] - v[0])] + mids + [v[-1] + (v[-1] - mids[-1])]
    return [math.exp(x) for x in e] if log else e


def _sweep_axes(doc: Mapping, n: int) -> list[dict]:
    axes = [_map(a) for a in _list(doc.get("axes"))]
    if len(axes) != n:
        raise ValueError(f"this figure shows {n} parameter{'s' if n > 1 else ''}, the sweep has {len(axes)}")
    out = []
    for a in axes:
        vals = [float(v) for v in _series(a.get("values"))]
        log = a.get("scale") == "log"
        if not vals or (log and min(vals) <= 0):
            raise ValueError(f"bad values for parameter {a.get('name')!r}")
        out.append({"name": str(a.get("name")), "values": vals, "log": log})
    size = 1
    for a in out:
        size *= len(a["values"])
    if len(_list(doc.get("points"))) != size:
        raise ValueError(f"{len(_list(doc.get('points')))} points for a grid of {size}")
    return out


def _param_xlim(vals: Sequence[float], log: bool) -> list[float]:
    lo, hi = min(vals), max(vals)
    if log:
        return [lo / 1.15, hi * 1.15] if hi > lo else [lo / 2, hi * 2]
    pad = 0.04 * (hi - lo) if hi > lo else (abs(lo) * 0.1 or 0.5)
    return [lo - pad, hi + pad]


def sweep_data(doc: Mapping) -> dict:
    """A one-parameter sweep: certified δ (a proof) and the falsifier's δ_upper (a
    counterexample) against the parameter, one curve each (gaps where a point has no value),
    the bracket between them shaded where both exist, and the best point.  Points certified for
    every δ sit at the top edge (``every``), points not certified on the axis (``failed``),
    points whose model does not build are listed in ``errors``.  Returns ``{x, certified,
    upper, band_lo, band_hi, every, failed, errors, best, xlim, ylim, log, xlabel, ylabel}``."""
    (ax,) = _sweep_axes(doc, 1)
    points = [_map(p) for p in _list(doc.get("points"))]
    x = ax["values"]
    cert = [_row_certified(p) for p in points]
    upper = [_row_upper(p) for p in points]
    both = [c is not None and u is not None for c, u in zip(cert, upper)]
    finite = [v for v in cert + upper if v is not None]
    top = max(finite) * 1.12 if finite and max(finite) > 0 else 1.0
    best = _map(doc.get("best"))
    best_xy = None
    if best and isinstance(best.get("index"), int) and 0 <= best["index"] < len(points):
        k = best["index"]
        best_xy = {"x": x[k], "y": top if _row_every(points[k]) else cert[k],
                   "label": f"best: δ = {'every δ' if _row_every(points[k]) else fmt(cert[k])} at "
                            f"{ax['name']} = {fmt(x[k])}"}
    return {"x": x, "certified": cert, "upper": upper,
            "band_lo": [c if b else None for c, b in zip(cert, both)],
            "band_hi": [u if b else None for u, b in zip(upper, both)],
            "every": [x[k] for k, p in enumerate(points) if _row_every(p)],
            "failed": [x[k] for k, p in enumerate(points) if not p.get("error") and p.get("verdict") != "certified"],
            "errors": [x[k] for k, p in enumerate(points) if p.get("error")],
            "best": best_xy, "xlim": _param_xlim(x, ax["log"]), "ylim": [0.0, top], "log": ax["log"],
            "xlabel": display_name(ax["name"]), "ylabel": "δ = sup ‖d(t)‖₂"}


def sweep_map_data(doc: Mapping) -> dict:
    """A two-parameter sweep: the certified δ as a heat map over the grid (the first parameter
    along x, the second along y; ``values[j][i]`` at ``(x[i], y[j])``; null where nothing is
    certified), cell edges (geometric midpoints on a log axis), contour levels at round values
    strictly inside the certified range, and the best point.  Returns ``{x, y, x_edges,
    y_edges, values, vmin, vmax, levels, best, every, log_x, log_y, xlabel, ylabel,
    cbar_label}``."""
    ax, ay = _sweep_axes(doc, 2)
    points = [_map(p) for p in _list(doc.get("points"))]
    nx, ny = len(ax["values"]), len(ay["values"])
    values = [[_row_certified(points[i * ny + j]) for i in range(nx)] for j in range(ny)]
    finite = [v for row in values for v in row if v is not None]
    if not finite:
        raise ValueError("no point of the sweep has a certified δ")
    vmin, vmax = min(finite), max(finite)
    levels = [t for t in nice_ticks(vmin, vmax, 6) if vmin < t < vmax] if vmax > vmin and nx > 1 and ny > 1 else []
    best = _map(doc.get("best"))
    best_xy = None
    if best and isinstance(best.get("index"), int) and 0 <= best["index"] < len(points):
        i, j = divmod(best["index"], ny)
        best_xy = {"x": ax["values"][i], "y": ay["values"][j],
                   "label": f"best: δ = {'every δ' if _row_every(points[best['index']]) else fmt(values[j][i])} at "
                            f"{ax['name']} = {fmt(ax['values'][i])}, {ay['name']} = {fmt(ay['values'][j])}"}
    every = [[ax["values"][i], ay["values"][j]] for i in range(nx) for j in range(ny) if _row_every(points[i * ny + j])]
    return {"x": ax["values"], "y": ay["values"], "x_edges": _edges(ax["values"], ax["log"]),
            "y_edges": _edges(ay["values"], ay["log"]), "values": values, "vmin": vmin, "vmax": vmax,
            "levels": levels, "best": best_xy, "every": every, "log_x": ax["log"], "log_y": ay["log"],
            "xlabel": display_name(ax["name"]), "ylabel": display_name(ay["name"]), "cbar_label": "certified δ"}


__all__ = ["interval_data", "histogram_data", "trajectories_data", "landscape_data", "landscape_caption",
           "robustness_map_data", "robustness_map_caption", "delta0_gamma_data", "delta0_gamma_caption",
           "tube_data", "counterexample_data", "state_label", "state_labels", "display_name", "quantile",
           "nice_ticks", "log_ticks", "fmt", "MIN_SPAN_FRACTION", "bracket_data", "sweep_data",
           "sweep_map_data", "region_data", "region_caption", "region_layers", "binding_conjunct",
           "phase_plane_data", "phase_plane_caption", "tube_boxes", "REGION_MARGIN"]
