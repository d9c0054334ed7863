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


def tube(c: Mapping) -> Mapping:
    """The proved linearised tube (downsampled) for the tube figure."""
    return _map(linearised(c).get("tube"))


def delta0_paper(c: Mapping) -> Mapping:
    """The paper's δ⁰ estimate: its evidence, else (``/1``) the conjunct's details."""
    return evidence(c, "delta0_paper") or _map(c.get("details"))


__all__ = ["methods", "evidence", "chosen", "linearised", "landscape", "robustness_map", "tube", "delta0_paper"]
