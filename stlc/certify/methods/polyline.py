"""Theorem 2 made sound around nominal polylines: tubes of radius δ·D(t) from proved rates (the
paper's t e^{Lt}, Grönwall, the log-norm μ₂, the contraction metric μ_P) around RK4 nominal
trajectories whose integration defect is bounded by interval arithmetic, in the paper's form and
time-resolved (``*_tr``).  See :func:`stlc.certify.delta1.polyline_bounds`."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, ClassVar

from ...results import Evidence
from ...spec.fragments import DELTA0, DELTA1
from ..protocol import SOUND, MethodBase, MethodResult

THEOREM = "Theorem 2 (time-resolved, sound)"


@dataclass(frozen=True)
class PolylineEvidence(Evidence):
    """The best ``variant`` and the value of each (``bounds``: paper, gronwall, lognorm,
    contraction and their ``_tr`` forms; null where not verified, with the reason in
    ``variant_notes``), the certified Δ per variant (``Delta_certified``: the pessimistic
    robustness at δ = 0), the proved ``rates`` (‖Df_cl‖₂ and μ₂ over X, μ_P over the ellipsoid)
    and each variant's description, and the nominal cells."""

    kind: ClassVar[str] = "polyline"
    value: float | None = None
    unbounded: bool = False
    variant: str | None = None
    bounds: Any = None
    variant_notes: Any = None
    Delta_certified: Any = None
    rates: Any = None
    variants: Any = None
    nominal: Any = None


class Polyline(MethodBase):
    def applies(self, conj, ctx) -> str | None:
        if conj.fragment not in (DELTA0, DELTA1):
            return "the polyline tubes bound F, G and U over state formulas"
        if not conj.omega:
            return "ω has no predicate"
        return None

    def dominated(self, conj, ctx, beat: float) -> str | None:
        from ..delta1 import polyline_ceiling

        return polyline_ceiling(ctx, conj, beat)

    def run(self, conj, ctx) -> MethodResult:
        from ..delta1 import polyline_bounds

        t0 = time.perf_counter()
        d = polyline_bounds(ctx, conj)
        if "error" in d:
            return self.result(reason=d["error"], evidence=PolylineEvidence(), time_s=time.perf_counter() - t0)
        ev = PolylineEvidence(value=d["value"], unbounded=d["unbounded"], variant=d["variant"], bounds=d["bounds"],
                              variant_notes=d["variant_notes"], Delta_certified=d["Delta_certified"],
                              rates=d["rates"], variants=d["variants"], nominal=d["nominal"])
        reason = None
        if d["value"] is None and not d["unbounded"]:
            notes = d["variant_notes"]
            reason = "; ".join(f"{k}: {v}" for k, v in notes.items()) or "no variant could be verified"
        theorem = THEOREM if (d["variant"] or "").endswith("_tr") else "Theorem 2 (sound)"
        return MethodResult(method=self.name, role=self.role, theorem=theorem, value=d["value"],
                            unbounded=d["unbounded"], assumptions=tuple(d["assumptions"]), evidence=ev,
                            reason=reason, time_s=time.perf_counter() - t0)


METHOD = Polyline("polyline", SOUND, THEOREM, cost=3)
