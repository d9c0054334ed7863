"""Reading a conjunct's methods (stdlib only): the typed evidence of ``stlc.certificate/2``, with
the places ``stlc.certificate/1`` kept the same data as the fall-back.

Every figure and sentence about a method reads its evidence here, by kind, so nothing in the
report matches method names in free text.
"""

from __future__ import annotations

from typing import Any, Mapping


def _map(x: Any) -> Mapping:
    return x if isinstance(x, Mapping) else {}


def methods(c: Mapping) -> list[Mapping]:
    """The conjunct's method results (empty for a ``/1`` certificate)."""
    return [m for m in (c.get("methods") or ()) if isinstance(m, Mapping)]


def evidence(c: Mapping, kind: str) -> Mapping:
    """The evidence of kind ``kind`` (``{}`` when that method did not run or left none)."""
    for m in methods(c):
        ev = _map(m.get("evidence"))
        if ev.get("kind") == kind:
            return ev
    return {}


def chosen(c: Mapping) -> Mapping:
    """The method result whose value the conjunct kept (``{}`` when none was)."""
    for m in methods(c):
        if m.get("status") == "chosen":
            return m
    return {}


def _tube_details(c: Mapping) -> Mapping:
    det = _map(c.get("details"))
    return _map(_map(det.get("theorem2")).get("details")) if det.get("theorem2") else det


def linearised(c: Mapping) -> Mapping:
    """The linearised tube's facts: its evidence, else (``/1``) ``details.linearised``."""
    return evidence(c, "linearised") or _map(_tube_details(c).get("linearised"))


def landscape(c: Mapping) -> list:
    """The δ⁰ landscape slices."""
    ls = evidence(c, "delta0_paper").get("landscape")
    if ls is None:
        ls = _map(c.get("details")).get("landscape")
    return list(ls) if isinstance(ls, list) else []


def robustness_map(c: Mapping) -> Mapping:
    """The nominal robustness map over a slice of X₀."""
    return _map(evidence(c, "delta1_paper").get("robustness_map")) or _map(_map(c.get("details")).get("robustness_map"))


def _old_tube(t: Mapping) -> Mapping:
    """A tube of the earlier form ``{t: starts, step, lower: {name: [...]}, upper: {...}}`` in the
    current one (box k on [t_k, t_k + step])."""
    lower, upper = _map(t.get("lower")), _map(t.get("upper"))
    names = list(upper)
    starts = t.get("t")
    step = t.get("step")
    if not names:
        return {}
    try:
        if not isinstance(starts, list) or not starts or not isinstance(step, (int, float)):
            raise TypeError("no start times or step")
        lo = [list(r) for r in zip(*(lower[nm] for nm in names))]
        hi = [list(r) for r in zip(*(upper[nm] for nm in names))]
        edges = list(starts) + [starts[-1] + step]
    except (KeyError, TypeError):
        return {"t": starts, "lo": None, "hi": None, "states": names}    # malformed: the figure says so
    return {"t": edges, "lo": lo, "hi": hi, "states": names}


def tube(c: Mapping) -> Mapping:
    """The proven tube ``{t, lo, hi, states, delta, initial}`` of the method that decided the
    conjunct's δ (any tube method: its evidence's ``tube``; for ``/1``, the linearised details
    when that method decided); a tube
    of the earlier ``{t, step, lower, upper}`` form (``/1`` certificates) is converted.
    ``{}`` when no tube is recorded."""
    t = _map(tube_method(c).get("tube"))
    if not t:
        return {}
    return t if "lo" in t or "hi" in t else _old_tube(t)


def tube_method(c: Mapping) -> Mapping:
    """The evidence that holds :func:`tube`'s tube (``{}`` when none)."""
    if methods(c):
        ev = _map(chosen(c).get("evidence"))
    else:  # /1: the linearised details, when that method decided
        ev = linearised(c) if str(c.get("method") or "").endswith("linearised") else {}
    return ev if _map(ev.get("tube")) else {}


def delta0_paper(c: Mapping) -> Mapping:
    """The paper's δ⁰ estimate: its evidence, else (``/1``) the conjunct's details."""
    return evidence(c, "delta0_paper") or _map(c.get("details"))


__all__ = ["methods", "evidence", "chosen", "linearised", "landscape", "robustness_map", "tube", "tube_method", "delta0_paper"]
