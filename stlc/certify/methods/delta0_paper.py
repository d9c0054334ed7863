"""The paper's δ⁰ (Theorem 1, eq. ``candidate_bound_Gbase``) with the paper's assumptions at face
value: the global minimum over C_ω of the CBF quotient, found to a stated tolerance, reported as
the conjunct's ``paper`` value and never certified (Theorem 1's invariance and regular-value
assumptions are not checked here; the sound δ⁰ is :mod:`.delta0_region`).  See
:func:`stlc.certify.delta0.paper_delta0` and :mod:`stlc.certify.quotient`."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, ClassVar

from ...results import Evidence
from ...spec.fragments import DELTA0
from ..protocol import PAPER, MethodBase, MethodResult


@dataclass(frozen=True)
class Delta0PaperEvidence(Evidence):
    """The estimate and how good it is.

    ``delta0_by_gamma`` [[γ, δ⁰(γ)], ...]: the refined δ⁰ at every γ of the sweep of linear
    α(h) = γh (constant in γ for barriers with the spec's α), non-decreasing in γ and never above
    ``boundary_value``; the chosen ``gamma`` (the first γ attaining the largest value), ``value``
    and its ``argmin`` state.  ``boundary_value`` = min over {h = 0} ∩ C_ω of ∇h·f/‖∇h‖ (the
    γ → ∞ limit, which no α beats) at ``boundary_point``, attained by ``boundary_barrier``;
    ``boundary_values`` per barrier (value, point, rigorous ``lower_bound``).  ``lower_bound``
    ≤ the true value ≤ ``value`` (interval branch and bound), ``tolerance`` = value − lower_bound
    (``tolerance_target`` the goal), ``tolerance_method`` says how (none for a Python model);
    ``search`` counts the work.  The grid (``resolution`` per dimension, ``points_in_safe_set``),
    its raw ``grid_minimum`` at the chosen γ, the ``refined_minimum`` (= value), and the
    ``landscape`` slices for the report."""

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
    boundary_value: float | None = None
    boundary_point: Any = None
    boundary_barrier: str | None = None
    boundary_values: Any = None
    lower_bound: float | None = None
    tolerance: float | None = None
    tolerance_target: float | None = None
    tolerance_method: str | None = None
    search: Any = None
    estimate_time_s: float = 0.0


def theorem1_applies(conj) -> str | None:
    """Why Theorem 1 cannot speak about a conjunct (None if it can): it covers ``G[0,b] ω``
    with at least one predicate in ω."""
    if conj.fragment != DELTA0:
        return "Theorem 1 covers G[0,b] ω only"
    if not conj.omega:
        return "ω has no predicate"
    return None


class Delta0Paper(MethodBase):
    def applies(self, conj, ctx) -> str | None:
        return theorem1_applies(conj)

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
            landscape=d["landscape"], boundary_value=det.get("boundary_value"),
            boundary_point=det.get("boundary_point"), boundary_barrier=det.get("boundary_barrier"),
            boundary_values=det.get("boundary_values"), lower_bound=det.get("lower_bound"),
            tolerance=det.get("tolerance"), tolerance_target=det.get("tolerance_target"),
            tolerance_method=det.get("tolerance_method"), search=det.get("search"),
            estimate_time_s=det.get("estimate_time_s", 0.0))
        return self.result(value=d["paper"], evidence=ev, reason=d["reason"], assumptions=tuple(d["assumptions"]),
                           time_s=time.perf_counter() - t0)


METHOD = Delta0Paper("delta0_paper", PAPER, "Theorem 1 (delta0)", cost=1)
