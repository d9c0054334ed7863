"""The verdict in words a user can act on (stdlib only): which theorem or tube produced each value,
why a conjunct is not certified (the binding cause first), what limits δ and what to try next,
the certified set and its relation to X₀, and what the falsifier's result means.

Everything here reads the certificate only.  Methods are named from the conjunct's ``evidence``
(``{"kind": ...}``) when a certificate records it, else from its ``method`` and ``theorem``
strings, so that old and new certificates read alike.  Each function returns plain text; the
terminal, the HTML view, JUnit and the pytest plugin share them.
"""

from __future__ import annotations

import re
from typing import Any, Mapping

from . import evidence as _evidence
from .notation import display_name, is_number, num, state_label

# ---------------------------------------------------------------------------------------------
# which theorem or tube produced a value

_TUBES = {
    "paper": "the paper's formula",
    "gronwall": "Grönwall tube",
    "lognorm": "log-norm tube",
    "contraction": "contraction tube",
    "linearised": "linearised tube",
    "paved": "tubes over a paving of X₀ (linearised at x* or along each cell's reference, or moved by their faces)",
    "constant": "constant formula",
}
_REGIONS = {
    "inside": "CBF invariance of C_ω",
    "faces": "CBF with the domain's faces as barriers",
    "lyapunov": "CBF on C_ω ∩ a Lyapunov ellipsoid",
}


def _map(x: Any) -> Mapping:
    return x if isinstance(x, Mapping) else {}


def _str(x: Any) -> str:
    return x.strip() if isinstance(x, str) else ""


def method_key(c: Mapping) -> str:
    """The method that produced a conjunct's value, as a bare key (``linearised``,
    ``contraction_tr``, ``lyapunov``, ...), or ``""`` when none did."""
    ev = _map(c.get("evidence"))
    key = _str(ev.get("kind")) or _str(ev.get("method")) or _str(c.get("method"))
    return key.split(":", 1)[1].strip() if key.lower().startswith("theorem") and ":" in key else key


def method_label(c: Mapping) -> str:
    """``linearised tube (Thm 2)``, ``contraction tube, time-resolved (Thm 2)``,
    ``CBF on C_ω ∩ a Lyapunov ellipsoid (Thm 1)``; ``none verified`` when nothing certified."""
    certified = is_number(c.get("certified")) or bool(c.get("unbounded"))
    if c.get("fragment") == "monitor-only" and not certified:
        return "none verified (the paper has no theorem for it)"
    key = method_key(c)
    if not certified or not key:
        return "none verified" if not certified else (_str(c.get("theorem")) or "—")
    theorem = _str(c.get("theorem"))
    thm = "Thm 1" if theorem.startswith("Theorem 1") else "Thm 2" if theorem.startswith("Theorem 2") else ""
    base, tr = (key[:-3], True) if key.endswith("_tr") else (key, False)
    if base in _TUBES:
        return f"{_TUBES[base]}{', time-resolved' if tr else ''} ({thm or 'Thm 2'})"
    if base in _REGIONS:
        return f"{_REGIONS[base]} ({thm or 'Thm 1'})"
    return f"{key} ({thm})" if thm else key


# ---------------------------------------------------------------------------------------------
# the paper's value


def paper_text(c: Mapping, *, plain: bool = False) -> str:
    """The paper's value; a tiny positive one is explained by its exponential:
    ``2.764e-35 ≈ 0 (e^{L_f b} = e^{77})``."""
    p = c.get("paper")
    if not is_number(p):
        return "-" if plain else "not available"
    text = num(p, plain=plain)
    lf, b = c.get("L_f"), c.get("b")
    if 0 < p < 1e-6 and is_number(lf) and is_number(b) and lf * b > 10:
        text += f" ≈ 0 (e^{{L_f b}} = e^{{{lf * b:.0f}}})"
    return text


# ---------------------------------------------------------------------------------------------
# the certified set


def _box_text(box: Mapping, units: Mapping[str, str], *, plain: bool) -> str:
    parts = []
    for k, v in box.items():
        if isinstance(v, (list, tuple)) and len(v) == 2:
            lo, hi = v
            name = units.get(k) or display_name(k)
            parts.append(f"{name} = {num(lo, plain=plain)}" if lo == hi
                         else f"{name} ∈ [{num(lo, plain=plain)}, {num(hi, plain=plain)}]")
    return ", ".join(parts)


def _unit_names(doc: Mapping) -> dict[str, str]:
    return {s["name"]: state_label(s["name"], s.get("unit")) for s in _map(doc.get("model")).get("states") or []
            if isinstance(s, Mapping) and isinstance(s.get("name"), str)}


def initial_set_text(doc: Mapping, *, plain: bool = False) -> str:
    """X₀ written out: ``x ∈ [−0.025, 0.025], v ∈ […]`` (and its constraints)."""
    cs = _map(doc.get("certified_set"))
    box = _map(cs.get("initial_box"))
    text = _box_text(box, _unit_names(doc), plain=plain) if box else "the whole domain X"
    cons = [str(c) for c in cs.get("initial_constraints") or []]
    return text + ("; " + "; ".join(cons) if cons else "")


def certified_set_relation(doc: Mapping) -> str:
    """How the certified set relates to X₀: ``all of X₀`` when every certified conjunct's
    initial-set condition is verified, ``none: …`` when nothing is certified, ``part of X₀
    only (…)`` naming what fails, ``unchecked`` when the certificate records no such check."""
    if doc.get("verdict") != "certified":
        return "none: not certified"
    bad, ok = [], 0
    for i, c in enumerate(doc.get("conjuncts") or []):
        for a in _map(c).get("assumptions") or []:
            if isinstance(a, Mapping) and str(a.get("name", "")).startswith("initial set"):
                if a.get("status") == "violated":
                    bad.append(f"conjunct {i}: {a.get('detail') or a.get('name')}")
                else:
                    ok += 1
    if bad:
        return "part of X₀ only (" + "; ".join(bad) + ")"
    return "all of X₀" if ok else "unchecked"


def certified_set_line(doc: Mapping, *, plain: bool = False) -> str:
    """``certified set: all of X₀ = {x ∈ [...], ...}`` with the certificate's description
    when it names more than X₀."""
    rel = certified_set_relation(doc)
    desc = _str(_map(doc.get("certified_set")).get("description"))
    x0 = initial_set_text(doc, plain=plain)
    if rel.startswith("none"):
        return f"certified set: none (X₀ = {{{x0}}})"
    if rel == "unchecked":
        cpsi = desc if desc.startswith("C_ψ") else f"C_ψ = {desc or 'X₀'}"
        return (f"certified set: {cpsi}, X₀ = {{{x0}}} (the certificate records no check that "
                "C_ψ contains all of X₀)")
    text = f"certified set: {rel} = {{{x0}}}" if rel == "all of X₀" else f"certified set: {rel}; X₀ = {{{x0}}}"
    if desc and desc not in ("X₀ (the initial set)", "X₀"):
        text += f"; as recorded: {desc}" if desc.startswith("C_ψ") else f"; as recorded: C_ψ = {desc}"
    return text


def certified_region_line(doc: Mapping, *, plain: bool = False) -> str:
    """``certified region at δ = 0.23: 99.5 % of X₀ (44 of 46 cells; the first not certified:
    p ∈ […], v ∈ […]: conjunct 1 …)``, or ``""`` when the certificate has no region."""
    r = _map(doc.get("certified_region"))
    if not r:
        return ""
    cells = [c for c in r.get("cells") or [] if isinstance(c, Mapping)]
    ok = [c for c in cells if c.get("certified")]
    frac = r.get("volume_fraction")
    head = f"certified region at δ = {num(r.get('delta'), plain=plain)}: "
    if not cells:
        return head + f"none computed ({_str(r.get('stopped'))})"
    text = head + (f"{100 * frac:.4g} % of X₀" if is_number(frac) else "part of X₀") + \
        f" ({len(ok)} of {len(cells)} cells"
    bad = [c for c in cells if not c.get("certified")]
    if bad:
        units = _unit_names(doc)
        box = _map(bad[0].get("box"))
        where = ", ".join(f"{units.get(k) or display_name(k)} ∈ [{num(v[0], 3, plain=plain)}, {num(v[1], 3, plain=plain)}]"
                          for k, v in box.items() if isinstance(v, (list, tuple)) and len(v) == 2)
        text += f"; the first not certified: {where}: {_str(bad[0].get('reason'))}"
    return text + ")"


# ---------------------------------------------------------------------------------------------
# the falsifier's result


def _x0_text(x0: Mapping, *, plain: bool) -> str:
    return "(" + ", ".join(f"{display_name(k)} = {num(v, 4, plain=plain)}" for k, v in x0.items()) + ")"


def falsification_statement(fals: Mapping, *, plain: bool = False) -> str:
    """What the falsifier found, as a fact about the system: ``a violating disturbance exists
    at ‖d‖ = 0.3632``; ``the task fails with no disturbance, from x₀ = (…)``; or that none was
    found up to the search cap."""
    ce = fals.get("counterexample")
    d = fals.get("delta_upper")
    if isinstance(ce, Mapping):
        d = ce.get("delta", d)
    if isinstance(ce, Mapping) and is_number(d):
        x0 = _map(ce.get("x0"))
        if d == 0:
            return "the task fails with no disturbance" + (f", from x₀ = {_x0_text(x0, plain=plain)}" if x0 else "")
        return f"a violating disturbance exists at ‖d‖ = {num(d, plain=plain)}"
    cap = fals.get("cap")
    return "no violating disturbance found" + (f" with ‖d‖ ≤ {num(cap, plain=plain)}" if is_number(cap) else "")


# ---------------------------------------------------------------------------------------------
# why not certified: one line per conjunct, the binding cause first


def _short(text: str, limit: int = 150) -> str:
    """The first clause of a long detail (the rest stays in the full list)."""
    text = " ".join(str(text).split())
    if len(text) <= limit:
        return text
    for sep in (", so ", "; ", " (the ", " | "):
        k = text.find(sep, 20)
        if 0 < k <= limit:
            return text[:k]
    return text[:limit - 1].rstrip() + "…"


def cause_rank(a: Mapping) -> int:
    name, detail = str(a.get("name", "")), str(a.get("detail", ""))
    if detail.startswith("`assume") or "you assumed" in detail or "(assumed" in detail:
        return 0      # the user's own statement is false: fix the input first
    if name.startswith("Delta"):
        return 1      # the task fails without any disturbance
    if name.startswith("delta0"):
        return 2
    if name.startswith("initial set"):
        return 3
    if name.startswith("invariance"):
        return 4
    return 5


def _cause_text(a: Mapping, short=_short) -> str:
    detail = " ".join(str(a.get("detail") or "").split())
    if detail.startswith("`assume"):
        return "your " + short(detail)
    name = str(a.get("name", ""))
    if name.startswith("Delta"):
        return "the task fails without disturbance: " + short(detail)
    if name.startswith("delta0") and detail:
        return short(detail)
    return f"{name}: {short(detail)}" if detail else name


def conjunct_reasons(c: Mapping, *, full: bool = False) -> list[str]:
    """Why a conjunct is not certified, the binding cause first; ``[]`` when it is.  Each reason
    is its first clause unless ``full``."""
    short = (lambda t, limit=150: t) if full else _short
    if is_number(c.get("certified")) or c.get("unbounded"):
        return []
    if c.get("fragment") == "monitor-only" and not c.get("methods"):
        # a /1 certificate: nothing but the fragment spoke for such a conjunct
        return [f"monitor-only: {_str(c.get('reason')) or 'no theorem applies'}"]
    violated = sorted((a for a in c.get("assumptions") or [] if isinstance(a, Mapping)
                       and a.get("status") == "violated"), key=cause_rank)
    out = [_cause_text(a, short) for a in violated]
    reason = _str(c.get("reason"))
    if reason:
        # the per-method notes ("paper: ...; linearised: ...") after the assumptions
        notes = []
        for part in re.split(r";\s+(?=Theorem \d:)", reason):
            part = re.sub(r"^(Theorem \d:\s*)?not certified:\s*", "", part.strip())
            notes += [n.strip() for n in re.split(r";\s+(?=[a-z_]+:)", part) if n.strip()]
        out += [f"method {n}" if re.match(r"^[a-z_]+:", n) else short(n, 200) for n in notes]
    return out or ["no certified bound (the certificate gives no reason)"]


def reasons(doc: Mapping) -> list[dict]:
    """Per not-certified conjunct ``{index, formula, binding, all}``: ``binding`` is the first
    clause of the binding cause, ``all`` every reason in full (the binding one first).  A
    certificate-level reason with no conjunct to carry it comes alone, with ``index`` None."""
    out = []
    for i, c in enumerate(doc.get("conjuncts") or []):
        rs = conjunct_reasons(_map(c))
        if rs:
            out.append({"index": i, "formula": str(_map(c).get("formula")), "binding": rs[0],
                        "all": conjunct_reasons(_map(c), full=True)})
    reason = _str(doc.get("reason"))
    if reason and not out:
        out.append({"index": None, "formula": "", "binding": _short(reason, 200), "all": [reason]})
    return out


def verdict_label(doc: Mapping, *, plain: bool = False) -> str:
    """``CERTIFIED``, ``NOT CERTIFIED``, ``UNSOUND``, or ``BELOW REQUIREMENT (certified 0.2045 < 0.5)``
    when a certified δ misses the bar."""
    verdict = doc.get("verdict")
    if verdict == "certified" and doc.get("meets_requirement") is False:
        d, req = doc.get("delta"), doc.get("require")
        return (f"BELOW REQUIREMENT (certified {num(d, plain=plain)} < {num(req, plain=plain)})"
                if is_number(d) and is_number(req) else "BELOW REQUIREMENT")
    return {"certified": "CERTIFIED", "not_certified": "NOT CERTIFIED", "unsound": "UNSOUND"}.get(str(verdict),
                                                                                                str(verdict).upper())


# ---------------------------------------------------------------------------------------------
# what limits δ and what to try next


def _linearised(c: Mapping) -> Mapping:
    return _evidence.linearised(c)


def _tube_details(c: Mapping) -> Mapping:
    """The δ¹ details of a conjunct (its own, or Theorem 2's inside a G[0,b] conjunct)."""
    det = _map(c.get("details"))
    return _map(_map(det.get("theorem2")).get("details")) if det.get("theorem2") else det


def _widest_state(lin: Mapping, doc: Mapping) -> tuple[str, float, float] | None:
    """The tube's state closest to the domain: (name, half-width, the domain's half-width)."""
    widths = _map(lin.get("tube_max_half_width"))
    dom = _map(_map(doc.get("certified_set")).get("domain"))
    eq = _map(lin.get("equilibrium"))
    best = None
    for k, w in widths.items():
        box = dom.get(k)
        if not is_number(w) or not (isinstance(box, (list, tuple)) and len(box) == 2):
            continue
        c = eq.get(k, 0.0) if is_number(eq.get(k, 0.0)) else 0.0
        room = min(c - box[0], box[1] - c)
        if room > 0 and (best is None or w / room > best[1] / best[2]):
            best = (str(k), float(w), float(room))
    return best


def conjunct_limits(c: Mapping, doc: Mapping, *, plain: bool = False) -> dict | None:
    """``{"kind", "limit", "try"}`` from what the certificate records, or None when it records
    nothing useful: ``kind`` is ``limit`` (``limit`` names what bounds the certified δ),
    ``blocked`` (what stops certification) or ``none`` (every δ holds); ``try`` is what to try
    next, or ``""``."""
    units = _unit_names(doc)
    key = method_key(c)
    if c.get("fragment") == "monitor-only" and not (is_number(c.get("certified")) or c.get("unbounded")):
        return {"kind": "blocked", "limit": "a formula no tube could bound",
                "try": "split it into conjuncts of the form G[a,b] μ, F[a,b] μ or φ U[a,b] ψ, which Theorems 1 "
                       "and 2 cover, or shrink X₀ so that one tube covers it"}
    if c.get("unbounded"):
        return {"kind": "none", "limit": "holds for every δ (the task is met at t = 0 from every x₀)", "try": ""}
    if not (is_number(c.get("certified"))):
        return _not_certified_hint(c, doc, units, plain=plain)
    d = c["certified"]
    if key.endswith("linearised"):
        lin = _linearised(c)
        why, at = _str(lin.get("fails_because")), lin.get("fails_at")
        ws = _widest_state(lin, doc)
        widest = (f"; the tube's widest state is {units.get(ws[0]) or display_name(ws[0])} (half-width "
                  f"{num(ws[1], 3, plain=plain)} of the domain's {num(ws[2], 3, plain=plain)})") if ws else ""
        at_text = f"at δ = {num(at, plain=plain)} " if is_number(at) else ""
        if "leaves the domain" in why:
            name = (units.get(ws[0]) or display_name(ws[0])) if ws else "the widest state"
            when = why.split("leaves the domain X", 1)[1].strip()
            return {"kind": "limit", "limit": f"the domain X: {at_text}the linearised tube leaves it {when}{widest}",
                    "try": f"a larger domain for {name} (the tube must stay where the model is trusted), "
                           "or a smaller X₀"}
        if "robustness" in why:
            return {"kind": "limit", "limit": f"the task's margin: {at_text}the tube's pessimistic robustness "
                                              f"falls below 0{widest}",
                    "try": "a smaller X₀ (a narrower tube start) or a looser predicate"}
        return {"kind": "limit", "limit": (why + widest) if why else f"the linearised tube at δ = {num(d, plain=plain)}",
                "try": ""}
    if key == "paved":
        ev = _evidence.evidence(c, "paved")
        cell = _map(ev.get("binding_cell"))
        box = _map(cell.get("box"))
        where = ", ".join(f"{units.get(k) or display_name(k)} ∈ [{num(v[0], 3, plain=plain)}, {num(v[1], 3, plain=plain)}]"
                          for k, v in box.items() if isinstance(v, (list, tuple)) and len(v) == 2)
        return {"kind": "limit",
                "limit": (f"the binding cell of the paving ({len(ev.get('cells') or ())} cells)"
                          f"{': ' + where if where else ''}; {_str(ev.get('stopped'))}"),
                "try": "a larger --cells-budget (more cells, more time)" if "cell budget" in _str(ev.get("stopped"))
                       else ""}
    det = _tube_details(c)
    if key.split("_")[0] in ("paper", "gronwall", "lognorm", "contraction"):
        parts, tries = [], []
        rates = _map(_map(det.get("rates")).get("X"))
        b = c.get("b")
        rate = _map(rates.get("mu2" if key.startswith("lognorm") else "L_f")).get("bound")
        if key.startswith("contraction"):
            rate = _map(_map(_map(det.get("rates")).get("E")).get("mu_P")).get("bound", rate)
        if is_number(rate) and is_number(b) and rate * b > 1:
            parts.append(f"the tube's growth e^{{{rate * b:.3g}}} (rate {num(rate, 3, plain=plain)} "
                         f"over b = {num(b, plain=plain)} s)")
            tries.append("the linearised tube, which does not grow with ‖Df_cl‖ (it applies at an equilibrium)")
        defect, dt = det.get("defect_max"), det.get("dt")
        if is_number(defect) and defect > 0.1 * d:
            parts.append(f"the RK4 integration defect (≤ {num(defect, 3, plain=plain)} per step, "
                         f"{100 * defect / d:.0f} % of δ), which is added to the disturbance")
            tries.append("a smaller --dt" + (f" (now {num(dt, plain=plain)})" if is_number(dt) else ""))
        if not parts:
            parts.append(f"the {_TUBES[key.split('_')[0]]}'s deviation bound against the nominal robustness Δ = "
                         f"{num(c.get('Delta'), 4, plain=plain)}")
        return {"kind": "limit", "limit": "; ".join(parts), "try": "; ".join(tries)}
    if key in _REGIONS:
        am = _map(c.get("argmin"))
        where = (" at x = (" + ", ".join(f"{display_name(k)} = {num(v, 3, plain=plain)}" for k, v in am.items()) + ")"
                 if am else "")
        return {"kind": "limit", "limit": f"the CBF condition of Theorem 1, tightest{where}",
                "try": "an `alpha` gain that weights h more, or a smaller safe set away from that point"}
    return None


def _not_certified_hint(c: Mapping, doc: Mapping, units: Mapping[str, str], *, plain: bool) -> dict | None:
    assumptions = [a for a in c.get("assumptions") or [] if isinstance(a, Mapping) and a.get("status") == "violated"]
    names = {str(a.get("name")) for a in assumptions}
    det = _tube_details(c)
    false = [m.group(1) for a in assumptions for m in [re.match(r"^`([^`]+)`", str(a.get("detail", "")))] if m]
    if false:
        return {"kind": "blocked", "limit": f"a false `{false[0]}` line",
                "try": "remove or correct it (stlc computes sound rates without it)"}
    if "Delta >= 0" in names:
        am = _map(det.get("Delta_argmin"))
        where = (" (worst x₀ = (" + ", ".join(f"{display_name(k)} = {num(v, 3, plain=plain)}" for k, v in am.items())
                 + "))") if am else ""
        return {"kind": "blocked", "limit": f"the task failing without disturbance from part of X₀{where}",
                "try": "a smaller X₀, a longer window or a looser predicate"}
    if "delta0 >= 0" in names or "initial set in certified set" in names:
        return {"kind": "blocked", "limit": "Theorem 1's condition failing on the safe set (δ⁰ < 0)",
                "try": "a smaller X₀ inside the safe set, so that a tube method (Theorem 2) can apply"}
    if any(n.startswith("invariance") for n in names):
        return {"kind": "blocked", "limit": "no verified region that keeps the disturbed trajectories",
                "try": "a larger domain or a smaller X₀"}
    return None


def limits(doc: Mapping, *, plain: bool = False) -> list[dict]:
    """Per conjunct ``{index, formula, limit, try, binds}``; ``binds`` marks the conjunct whose
    value is δᵀ (Theorem 3's minimum)."""
    conj = [_map(c) for c in doc.get("conjuncts") or []]
    vals = [(c["certified"], i) for i, c in enumerate(conj) if is_number(c.get("certified"))]
    binding = min(vals)[1] if vals and doc.get("verdict") != "not_certified" else None
    out = []
    for i, c in enumerate(conj):
        hint = conjunct_limits(c, doc, plain=plain)
        if hint:
            out.append({"index": i, "formula": str(c.get("formula")), "binds": i == binding, **hint})
    return out


__all__ = ["method_key", "method_label", "paper_text", "initial_set_text", "certified_set_relation",
           "certified_set_line", "certified_region_line", "falsification_statement", "conjunct_reasons", "reasons", "verdict_label",
           "conjunct_limits", "limits"]
