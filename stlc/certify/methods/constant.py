"""A conjunct whose truth does not depend on the state: no predicate at all (``G[0,1] true``),
or only constant ones (``1 >= 0``).  Its robustness is a number; it holds for every δ when that
number proves it, and for none otherwise (no disturbance can change a constant)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ...results import Assumption, Evidence
from ...spec import ir
from ..protocol import SOUND, MethodBase, MethodResult


@dataclass(frozen=True)
class ConstantEvidence(Evidence):
    """``robustness``: the formula's robustness, the same for every state and disturbance."""

    kind: ClassVar[str] = "constant"
    robustness: float | None = None


def _constant_value(task, p: ir.Pred) -> float | None:
    e = task.predicate_expr(p)
    if ir.free_names(e):
        return None
    from ...numerics.evaluate import evaluate_expr

    with np.errstate(all="ignore"):
        return float(np.asarray(evaluate_expr(e, {})).reshape(-1)[0])


class Constant(MethodBase):
    def applies(self, conj, ctx) -> str | None:
        f = conj.formula
        if ir.sample_based(f) is not None or ir.unbounded(f) is not None:
            return "the formula is defined on samples or has no time bound"
        for p in ir.predicates(f):
            if _constant_value(ctx.task, p) is None:
                return "the formula depends on the state"
        return None

    def run(self, conj, ctx) -> MethodResult:
        from ...numerics.robustness import robustness_bounds
        from ..linearised import strict_literals

        t0 = time.perf_counter()
        f = conj.formula
        H = float(ir.horizon(f))
        times = np.array([0.0]) if H <= 0 else np.linspace(0.0, H, 3)
        vals = {p: np.full((1, times.size), _constant_value(ctx.task, p)) for p in ir.predicates(f)}
        lo, _ = robustness_bounds(f, times, vals, vals)
        rho = float(lo[0, 0])
        holds = rho > 0 or (rho == 0 and not strict_literals(f)) if not math.isnan(rho) else False
        ev = ConstantEvidence(robustness=rho)
        if holds:
            return self.result(unbounded=True, evidence=ev, time_s=time.perf_counter() - t0,
                               assumptions=(Assumption("constant task", "verified",
                                                       f"the robustness is {rho:g} whatever the state: no "
                                                       "disturbance can change it"),))
        return self.result(evidence=ev, time_s=time.perf_counter() - t0,
                           reason=f"the task fails for every δ: its robustness is {rho:g} whatever the state")


METHOD = Constant("constant", SOUND, "a constant formula (no state dependence)", cost=0, channel_aware=True)
