"""The paper's δ⁰ (Theorem 1, eq. ``candidate_bound_Gbase``) as Akella & Ames compute it: an
estimate of min over C_ω of the CBF quotient, reported as the conjunct's ``paper`` value and never
certified (a grid minimum is not a bound).  See :func:`stlc.certify.delta0.paper_delta0`."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, ClassVar

from ...results import Evidence
from ...spec.fragments import DELTA0
from ..protocol import PAPER, MethodBase, MethodResult


@dataclass(frozen=True)
class Delta0PaperEvidence(Evidence):
    """The estimate's grid and refinement: ``delta0_by_gamma`` [[γ, δ⁰(γ)], ...] over the sweep
    of linear α(h) = γh (or one row for the spec's α), the chosen ``gamma``, the ``argmin`` state,
    the grid (``resolution`` per dimension, ``points_in_safe_set``), the raw ``grid_minimum`` and
    the ``refined_minimum``, and the ``landscape`` slices for the report."""

    kind: ClassVar[str] = "delta0_paper"
    value: float | None = None
    alpha: str | None = None
    gamma: float | None = None
    delta0_by_gamma: Any = None
    argmin: Any = None
    resolution: int = 0
    grid_points: int = 0
    points_in_safe_set: int = 0
    grid_minimum: float | None = None
    refined_minimum: float | None = None
    zero_gradient_points: Any = None
    landscape: Any = None
    estimate_time_s: float = 0.0


class Delta0Paper(MethodBase):
    def applies(self, conj, ctx) -> str | None:
        if conj.fragment != DELTA0:
            return "Theorem 1 covers G[0,b] ω only"
        if not conj.omega:
            return "ω has no predicate"
        return None

    def run(self, conj, ctx) -> MethodResult:
        from ..delta0 import paper_delta0

        t0 = time.perf_counter()
        d = paper_delta0(ctx, conj)
        det = d["details"]
        ev = Delta0PaperEvidence(
            value=d["paper"], alpha=d["alpha"], gamma=d["gamma"],
            delta0_by_gamma=None if d["curve"] is None else [list(p) for p in d["curve"]],
            argmin=d["argmin"], resolution=det.get("resolution", 0), grid_points=det.get("grid_points", 0),
            points_in_safe_set=det.get("points_in_safe_set", 0), grid_minimum=det.get("grid_minimum"),
            refined_minimum=det.get("refined_minimum"), zero_gradient_points=det.get("zero_gradient_points"),
            landscape=d["landscape"], estimate_time_s=det.get("estimate_time_s", 0.0))
        return self.result(value=d["paper"], evidence=ev, reason=d["reason"], assumptions=tuple(d["assumptions"]),
                           time_s=time.perf_counter() - t0)


METHOD = Delta0Paper("delta0_paper", PAPER, "Theorem 1 (delta0)", cost=1)
