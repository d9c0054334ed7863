"""The paper's δ¹ = Δ_d / (L_ρ b e^{L_f b}) (Theorem 2 with Lemma 3), with the paper's
assumptions at face value (L_f as asserted by ``assume lipschitz`` or sampled, Δ_d and L_ρ
sampled): the conjunct's ``paper`` value for ``F``, ``G[a,b]`` and ``U``, never certified.  See
:func:`stlc.certify.delta1.paper_delta1`."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, ClassVar

from ...results import Evidence
from ...spec.fragments import DELTA0, DELTA1
from ..protocol import PAPER, MethodBase, MethodResult


@dataclass(frozen=True)
class Delta1PaperEvidence(Evidence):
    """Δ_d (``Delta``, the nominal robustness over X₀, with its ``Delta_argmin``), ``L_f`` as
    used (asserted or sampled, and ``L_f_sampled``), ``L_rho``, the horizon ``b``, the nominal
    cells (``nominal``: dt, cells, radius, RK4 defect, largest step) and the nominal
    ``robustness_map`` over a slice of X₀ for the report."""

    kind: ClassVar[str] = "delta1_paper"
    value: float | None = None
    Delta: float | None = None
    Delta_argmin: Any = None
    L_f: float | None = None
    L_f_sampled: float | None = None
    L_rho: float | None = None
    b: float | None = None
    nominal: Any = None
    robustness_map: Any = None


class Delta1Paper(MethodBase):
    def applies(self, conj, ctx) -> str | None:
        if conj.fragment not in (DELTA0, DELTA1):
            return "the paper's Theorem 2 covers F, G and U over state formulas only"
        if not conj.omega:
            return "ω has no predicate"
        return None

    def run(self, conj, ctx) -> MethodResult:
        from ..delta1 import paper_delta1

        t0 = time.perf_counter()
        d = paper_delta1(ctx, conj)
        if "error" in d:
            return self.result(reason=d["error"], evidence=Delta1PaperEvidence(b=float(conj.b)),
                               time_s=time.perf_counter() - t0)
        ev = Delta1PaperEvidence(value=d["paper"], Delta=d["Delta"], Delta_argmin=d["Delta_argmin"], L_f=d["L_f"],
                                 L_f_sampled=d["L_f_sampled"], L_rho=d["L_rho"], b=d["b"], nominal=d["nominal"],
                                 robustness_map=d["robustness_map"])
        return self.result(value=d["paper"], evidence=ev, assumptions=tuple(d["assumptions"]),
                           reason=None if d["paper"] is not None else f"Δ_d = {d['Delta']:.4g} < 0",
                           time_s=time.perf_counter() - t0)


METHOD = Delta1Paper("delta1_paper", PAPER, "Theorem 2 (delta1)", cost=2)
