"""A reach tube by linearisation at the controller's equilibrium with an interval remainder,
proved by a first-exit argument (Theorem 2's conclusion, with no numerical integration).  See
:mod:`stlc.certify.linearised`."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, ClassVar

from ...results import Assumption, Evidence
from ..protocol import SOUND, MethodBase, MethodResult

THEOREM = "Theorem 2 (linearised tube, sound)"


@dataclass(frozen=True)
class LinearisedEvidence(Evidence):
    """The tube: the ``equilibrium`` x* it linearises at, ``A_inf_norm`` = ‖Df_cl(x*)‖∞, the
    ``step`` and number of ``steps``, the pessimistic robustness at δ = 0, the certified ``delta``,
    where the next bisection step failed (``fails_at``, ``fails_because``), the largest half-widths,
    the iterations, and the proved ``tube`` (downsampled by hulls) for the report."""

    kind: ClassVar[str] = "linearised"
    value: float | None = None
    equilibrium: Any = None
    step: float | None = None
    steps: int = 0
    f_at_equilibrium: float | None = None
    A_inf_norm: float | None = None
    pessimistic_robustness_at_0: float | None = None
    delta: float | None = None
    fails_at: float | None = None
    fails_because: str | None = None
    tube_max_half_width: Any = None
    tube_iterations: int = 0
    interval_evaluations: int = 0
    tube: Any = None
    time_s: float = 0.0


def tube_applies(conj, ctx) -> str | None:
    """Why a state tube cannot speak about a conjunct (None if it can): its formula must be
    bounded in time and defined in continuous time (no operator on samples)."""
    from ...spec import ir
    from ...spec.printer import print_formula

    f = conj.formula
    bad = ir.sample_based(f)
    if bad is not None:
        return (f"`{print_formula(bad)}` is defined on samples; a continuous-time tube cannot speak "
                "about it")
    bad = ir.unbounded(f)
    if bad is not None:
        return f"`{print_formula(bad)}` has no time bound: a tube needs a finite horizon"
    if not ir.predicates(f):
        return "the formula has no predicate (its truth does not depend on the state)"
    return None


class Linearised(MethodBase):
    def applies(self, conj, ctx) -> str | None:
        K = ctx.task.kernels
        if K.f_cl_expr is None or K.jac_f_cl_expr is None:
            return "no symbolic closed loop and Jacobian (a Python model)"
        if ctx.delta1.linearised is False:
            return "turned off in the options"
        return tube_applies(conj, ctx)

    def run(self, conj, ctx) -> MethodResult:
        from ..delta1 import _linearised_assumptions
        from ..linearised import LinearisedOptions, certify_linearised

        t0 = time.perf_counter()
        opts = ctx.delta1
        lin_opts = opts.linearised if isinstance(opts.linearised, LinearisedOptions) else None
        lin = ctx.cached(("linearised", conj.formula),
                         lambda: certify_linearised(ctx.task, conj.formula, lin_opts))
        d = dict(lin.detail)
        names = {f for f in LinearisedEvidence.__dataclass_fields__}
        ev = LinearisedEvidence(value=lin.delta, **{k: v for k, v in d.items() if k in names and k != "value"})
        assumptions: list[Assumption] = []
        if lin.delta is not None:
            assumptions.extend(_linearised_assumptions(d))
            pess = d.get("pessimistic_robustness_at_0")
            assumptions.append(Assumption("Delta >= 0", "verified",
                                          f"the linearised tube's pessimistic robustness at δ = 0 is {pess:.4g}"
                                          if pess is not None else "the pessimistic robustness at δ = 0 is >= 0"))
        return self.result(value=lin.delta, evidence=ev, reason=lin.note or None, assumptions=tuple(assumptions),
                           time_s=time.perf_counter() - t0)


    def verify(self, result, conj, ctx) -> bool:
        """A result read from the disk cache is used only if its tube still closes and proves
        the conjunct at its δ (one tube proof, a few per cent of the search)."""
        if result.value is None or result.unbounded:
            return True
        from ..linearised import LinearisedOptions, TubeRobustness, _Context, interval_ends
        from ...spec import ir

        opts = ctx.delta1.linearised if isinstance(ctx.delta1.linearised, LinearisedOptions) else LinearisedOptions()
        f = conj.formula
        try:
            lc = _Context(ctx.task, 0.0, float(ir.horizon(f)), opts, points=interval_ends(f))
        except ValueError:
            return False
        rob = TubeRobustness(ctx.task, f)
        tb = lc.tube(float(result.value))
        return bool(tb.ok and rob.proves(rob.bounds(lc, tb)[0]))


METHOD = Linearised("linearised", SOUND, THEOREM, cost=2, channel_aware=True)
