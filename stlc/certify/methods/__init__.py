"""The bounds methods, one module each (see :mod:`stlc.certify.protocol`).

``REGISTRY`` lists them in the order the composition runs them: the paper's estimates first
(they cost little and every conjunct reports them), then the sound methods from the cheapest and
most often decisive.  Adding a method is one module exporting ``METHOD`` and one line here.
"""

from __future__ import annotations

from . import constant, delta0_paper, delta0_region, delta1_paper, linearised, paved, polyline

REGISTRY = (
    constant.METHOD,
    delta0_paper.METHOD,
    delta1_paper.METHOD,
    linearised.METHOD,
    polyline.METHOD,
    delta0_region.METHOD,
    paved.METHOD,
)


def by_name(name: str):
    for m in REGISTRY:
        if m.name == name:
            return m
    raise KeyError(name)


__all__ = ["REGISTRY", "by_name"]
