"""The one composition step: every applicable method per conjunct, the best verified value,
Theorem 3's minimum.

For each top-level conjunct ψ_i (``stlc.spec.fragments``) every method of
:data:`stlc.certify.methods.REGISTRY` that applies is run (:mod:`stlc.certify.protocol`).  The
conjunct's certified value is the largest value of a *sound* method none of whose assumptions is
violated (``unbounded``, every δ, beats any number); its ``paper`` value is the paper's own
theorem for its fragment (δ⁰ for ``G[0,b] ω``, δ¹ otherwise), never a certificate.  A user's
assertion found false (``assume lipschitz L`` with ‖Df_cl‖₂ > L somewhere) blocks the conjunct:
a spec that asserts something false about its model is an input to fix.  Then Theorem 3:

    δᵀ = min_i δ(ψ_i)   over the conjuncts that are not unbounded,

certified only if every conjunct is.  The certificate's ``bounds`` and ``details`` of a conjunct
are views derived from the methods' results, which the certificate keeps in full (``methods``,
each with its typed evidence).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any

from ..errors import UsageError
from ..results import Assumption, ConjunctResult
from ..spec.fragments import DELTA0, DELTA1, MONITOR_ONLY, classify
from .context import CertifyOptions, Context, beat_before_channel
from .protocol import CHOSEN, FAILED, NOT_APPLICABLE, PAPER, SKIPPED, SOUND, VERIFIED, MethodResult

#: the sound methods in the order that breaks a tie between equal values (the paper's own
#: theorem first, then the tubes)
PREFERENCE = ("constant", "delta0_region", "polyline", "linearised", "paved")


@dataclass(frozen=True)
class CertifyResult:
    conjuncts: tuple[ConjunctResult, ...]
    delta: float | None
    paper_delta: float | None
    unbounded: bool
    certified: bool
    reason: str | None
    certified_set: dict
    timings: dict


# --------------------------------------------------------------------------- budgets


def preflight(ctx: Context, conjs) -> None:
    """The memory and time budgets of every grid, set of nominal simulations and tube, before any
    work; the time budget holds for their sum.  A refusal names the conjunct's span."""
    from . import delta0 as _delta0
    from . import delta1 as _delta1

    total = 0.0
    for c in conjs:
        try:
            if c.fragment == DELTA0 and c.omega:
                total += _delta0.preflight(c, ctx.task, ctx.delta0)
            if c.fragment != MONITOR_ONLY and c.omega:
                total += _delta1.preflight(c, ctx.task, ctx.delta1)
        except UsageError as err:
            if c.span is None:
                raise
            raise UsageError(err.message, span=c.span, hint=err.hint) from None
    budget = ctx.options.time_budget_s
    if budget is not None and total > budget:
        raise UsageError(f"the bounds of {len(conjs)} conjunct(s) are estimated to take {total:,.0f} s, more than "
                         f"the time budget of {budget:g} s",
                         hint="certify fewer or shorter conjuncts, use --workers, or raise --time-budget")


# --------------------------------------------------------------------------- user assertions


def user_assumptions(ctx: Context) -> list[Assumption]:
    """The spec's own assertions about the model, checked once: ``assume lipschitz L`` against
    the largest sampled ‖Df_cl‖₂ on X (violated when some point exceeds L)."""
    lip = ctx.task.spec.lipschitz
    if lip is None:
        return []

    def build():
        from .delta1 import _fmt, _sampled_max_jac_norm

        L_s, at = _sampled_max_jac_norm(ctx.task)
        if L_s > float(lip):
            return Assumption("lipschitz", "violated",
                              f"`assume lipschitz {float(lip):g}` is false: ‖Df_cl(x)‖₂ = {L_s:.4g} at {_fmt(at)}, "
                              f"so no Lipschitz constant below {L_s:.4g} exists on X (the paper's value "
                              "takes the assumption at face value)")
        return Assumption("lipschitz", "assumed",
                          f"`assume lipschitz {float(lip):g}` (largest sampled ‖Df_cl‖₂ on X is {L_s:.4g})")

    return [ctx.cached("user_lipschitz", build)]


# --------------------------------------------------------------------------- methods


def run_methods(ctx: Context, conj) -> list[MethodResult]:
    """Every applicable method on one conjunct (see :func:`schedule`)."""
    return schedule(ctx, [conj])[0]


def plan(ctx: Context, conj) -> tuple[list[MethodResult | None], list[Any]]:
    """The conjunct's slots, in :data:`~stlc.certify.methods.REGISTRY` order (the certificate
    keeps that order): a ready result for a method that does not apply, None for one to run;
    and the methods to run, in the order the schedule tries them — the paper's estimates first
    (every conjunct reports them), then the sound methods by ``cost``, the expected seconds per
    unit of value (the linearised tube, most often decisive and cheapest, before the polyline
    variants and the δ⁰ regions)."""
    from .methods import REGISTRY

    only = ctx.options.methods
    slots: list[MethodResult | None] = []
    todo = []
    for m in REGISTRY:
        if only is not None and m.name not in only:
            continue
        why = m.applies(conj, ctx)
        if why:
            slots.append(MethodResult(m.name, m.role, m.theorem, skipped=why, status=NOT_APPLICABLE))
        else:
            slots.append(None)
            todo.append(m)
    todo.sort(key=lambda m: (m.role != PAPER, m.cost))
    return slots, todo


def in_hand(results) -> float:
    """The value a conjunct has so far: +∞ when unbounded, the best verified δ, else -∞."""
    best = _best([r for r in results if r is not None])
    if best is None:
        return -math.inf
    return math.inf if best.unbounded else float(best.value)


def schedule(ctx: Context, conjs) -> list[list[MethodResult]]:
    """The methods' results of every conjunct, computing only what can change the answer.

    The answer is Theorem 3's δᵀ = min_i δ(ψ_i), with δ(ψ_i) the best verified value over the
    methods of ψ_i.  Unless ``thorough``, the sound methods run lazily, by bottleneck: with
    v_i the value ψ_i has in hand (+∞ unbounded, -∞ none yet) and m = min_i v_i, the next
    method to run is that of a conjunct at m; once a conjunct at m has run all its methods,
    δᵀ = m whatever the others' remaining methods give (they can only raise values ≥ m), so
    they are recorded ``not computed (dominated by …)``.  While m = -∞ every uncertified
    conjunct runs all its methods, so the certificate still says why each one fails.  A
    method that can show cheaply that it cannot certify more than the conjunct's value in hand
    (``dominated(conj, ctx, beat)`` returns why, else None) is skipped with that reason.  δᵀ, the verdict and
    the reasons are those of the thorough run (every method, every conjunct), which
    ``thorough`` keeps for the report's comparison table."""
    plans = [plan(ctx, c) for c in conjs]
    slots = [p[0] for p in plans]
    queues = [list(p[1]) for p in plans]
    from .methods import REGISTRY

    order = [m for m in REGISTRY if ctx.options.methods is None or m.name in ctx.options.methods]

    def put(i: int, m, result: MethodResult) -> None:
        slots[i][order.index(m)] = result

    def skip(i: int, m, why: str, time_s: float = 0.0) -> None:
        put(i, m, MethodResult(m.name, m.role, m.theorem, status=SKIPPED, skipped=why, time_s=time_s))

    said: list[int] = []

    def run(i: int, m) -> None:
        if said[-1:] != [i]:
            said.append(i)
            ctx.say(f"conjunct {i + 1}/{len(conjs)}: {conjs[i].text}")
        put(i, m, ctx.run_method(m, conjs[i]))

    # the paper's estimates of every conjunct
    for i, q in enumerate(queues):
        while q and q[0].role == PAPER:
            run(i, q.pop(0))
    if ctx.options.thorough:
        for i, q in enumerate(queues):
            for m in q:
                run(i, m)
        return slots

    while True:
        values = [in_hand(s) for s in slots]
        for i, q in enumerate(queues):                # an unbounded conjunct needs nothing more
            if values[i] == math.inf:
                for m in q:
                    skip(i, m, "not computed (dominated: another method proves every δ for this conjunct)")
                q.clear()
        low = min(values, default=math.inf)
        at_low = [i for i, v in enumerate(values) if v == low]
        if low == math.inf or (low > -math.inf and any(not queues[i] for i in at_low)):
            break
        busy = [i for i in at_low if queues[i]]
        if not busy:                                  # every uncertified conjunct ran everything
            break
        i = busy[0]
        m = queues[i].pop(0)
        ceiling = getattr(m, "dominated", None)
        t0 = time.perf_counter()
        why = None
        # the value the method's own proof must beat (a method blind to the disturbance channel
        # has its result divided by the channel's gain afterwards)
        beat = beat_before_channel(m, values[i], ctx.task.channel) if values[i] > -math.inf else None
        if ceiling is not None and beat is not None:
            # a function of the task, the options, the conjunct and the value to beat: kept on disk
            why = ctx.cached(("dominated", m.name, conjs[i].formula, float(beat)),
                             lambda: ceiling(conjs[i], ctx, beat), persist=True)
        if why:
            # its time is that of the check that showed it
            skip(i, m, f"not computed (dominated by the value in hand δ = {values[i]:.6g}: {why})",
                 time.perf_counter() - t0)
            continue
        run(i, m)

    values = [in_hand(s) for s in slots]
    low = min(values, default=math.inf)
    k = next((i for i, v in enumerate(values) if v == low and not queues[i]), None)
    for i, q in enumerate(queues):
        for m in q:
            if low == -math.inf:
                why = (f"not computed (dominated: conjunct {k} `{conjs[k].text}` is not certified, so no "
                       "value of this conjunct can certify the task)") if k is not None else "not computed"
            else:
                why = (f"not computed (dominated by δᵀ = {low:.6g} from conjunct {k} `{conjs[k].text}`: "
                       f"this conjunct already has δ = {values[i]:.6g} >= δᵀ)")
            skip(i, m, why)
        q.clear()
    return slots


def _best(results: list[MethodResult]) -> MethodResult | None:
    good = [r for r in results if r.holds]
    if not good:
        return None

    def key(r: MethodResult):
        pref = PREFERENCE.index(r.method) if r.method in PREFERENCE else len(PREFERENCE)
        return (r.unbounded, r.value if r.value is not None else -math.inf, -pref)

    return max(good, key=key)


def _status(r: MethodResult, chosen: MethodResult | None) -> str:
    if r.status:
        return r.status
    if chosen is not None and r is chosen:
        return CHOSEN
    if r.role == SOUND and r.holds:
        return VERIFIED
    return FAILED if r.role == SOUND else ("estimate" if r.value is not None else FAILED)


def _dedupe(items: list[Assumption]) -> list[Assumption]:
    seen, out = set(), []
    for a in items:
        k = (a.name, a.status, a.detail)
        if k not in seen:
            seen.add(k)
            out.append(a)
    return out


def _primary(conj) -> str:
    """The method whose reasons speak for a conjunct that nothing certifies."""
    return "delta0_region" if conj.fragment == DELTA0 else "polyline" if conj.fragment == DELTA1 else "linearised"


def _evidence(results: list[MethodResult], name: str) -> Any:
    for r in results:
        if r.method == name and r.evidence is not None:
            return r.evidence
    return None


def conjunct_result(ctx: Context, conj, results: list[MethodResult], user: list[Assumption]) -> ConjunctResult:
    """The conjunct's certificate from its methods' results (see the module docstring)."""
    by = {r.method: r for r in results}
    chosen = _best(results)
    blocked = [a for a in user if a.status == "violated"]
    d0p, d1p = _evidence(results, "delta0_paper"), _evidence(results, "delta1_paper")
    poly, lin, reg = _evidence(results, "polyline"), _evidence(results, "linearised"), _evidence(results, "delta0_region")

    paper_name = "delta0_paper" if conj.fragment == DELTA0 else "delta1_paper"
    paper = by[paper_name].value if paper_name in by and by[paper_name].skipped is None else None

    if chosen is not None:
        assumptions = _dedupe(list(user) + list(chosen.assumptions))
    else:
        prim = by.get(_primary(conj))
        base = list(prim.assumptions) if prim is not None else []
        others = [a for r in results if r is not prim for a in r.violated]
        assumptions = _dedupe(list(user) + base + others)

    certified = None if chosen is None or chosen.unbounded else chosen.value
    unbounded = chosen is not None and chosen.unbounded
    reason = None
    details_extra: dict[str, Any] = {}
    if chosen is None:
        notes = [f"{r.method}: {r.reason}" for r in results
                 if r.role == SOUND and r.skipped is None and r.reason]
        if not any(r.role == SOUND and r.skipped is None for r in results):
            # no sound method could run at all: say why each could not
            notes = [f"{r.method}: {r.skipped}" for r in results if r.role == SOUND and r.skipped]
        reason = "not certified: " + ("; ".join(notes) if notes else "no method could be verified")
        if conj.fragment == MONITOR_ONLY:
            reason = f"{reason} (the paper has no theorem for it: {conj.reason})"
    if blocked and chosen is not None:
        details_extra["value_before_violations"] = certified
        reason = "not certified: violated assumption(s): " + "; ".join(f"{a.name}: {a.detail}" for a in blocked)
        certified, unbounded, chosen_name = None, False, None
    else:
        chosen_name = None if chosen is None else chosen.method

    if chosen is not None and not blocked:
        theorem = chosen.theorem
    else:
        theorem = "Theorem 1 (delta0)" if conj.fragment == DELTA0 else (
            "Theorem 2 (delta1)" if conj.fragment == DELTA1 else None)

    method = None
    if chosen_name == "polyline":
        method = poly.variant
    elif chosen_name == "delta0_region":
        method = reg.region
    elif chosen_name is not None:
        method = chosen_name

    bounds: dict[str, float | None] | None = None
    if poly is not None or lin is not None:
        bounds = dict(poly.bounds) if poly is not None and poly.bounds else {
            k: None for k in ("paper", "gronwall", "lognorm", "contraction", "gronwall_tr", "lognorm_tr",
                              "contraction_tr")}
        bounds["linearised"] = None if lin is None else lin.value

    methods = tuple(replace(r, status=_status(r, chosen)).to_json() for r in results)
    return ConjunctResult(
        formula=conj.text, fragment=conj.fragment, theorem=theorem, paper=paper, certified=certified,
        unbounded=bool(unbounded), reason=reason, method=method, bounds=bounds,
        Delta=None if d1p is None else d1p.Delta, L_f=None if d1p is None else d1p.L_f,
        L_rho=None if d1p is None else d1p.L_rho,
        b=float(conj.b) if conj.fragment != MONITOR_ONLY else None,
        alpha=None if d0p is None else d0p.alpha,
        delta0_by_gamma=None if d0p is None or d0p.delta0_by_gamma is None else tuple(
            tuple(p) for p in d0p.delta0_by_gamma),
        argmin=None if d0p is None else d0p.argmin,
        assumptions=tuple(assumptions), details={**legacy_details(conj, results, chosen), **details_extra},
        methods=methods)


def legacy_details(conj, results: list[MethodResult], chosen: MethodResult | None) -> dict:
    """``details``: the scalar facts of the methods, in the places stlc.certificate/1 kept them
    (the large arrays are in the methods' evidence only)."""
    by = {r.method: r for r in results}

    def ev(name):
        r = by.get(name)
        return None if r is None or r.evidence is None else r.evidence

    d0p, reg, d1p, poly, lin = (ev("delta0_paper"), ev("delta0_region"), ev("delta1_paper"), ev("polyline"),
                                ev("linearised"))
    tube: dict[str, Any] = {}
    if poly is not None and poly.nominal:
        tube.update(poly.nominal)
    elif d1p is not None and d1p.nominal:
        tube.update(d1p.nominal)
    if d1p is not None:
        tube.update({"Delta_estimate": d1p.Delta, "Delta_argmin": d1p.Delta_argmin, "L_f_sampled": d1p.L_f_sampled})
    if lin is not None:
        tube["linearised"] = {k: v for k, v in lin.to_json().items() if k not in ("kind", "value", "tube")}
    if poly is not None:
        notes = dict(poly.variant_notes or {})
        lr = by.get("linearised")
        if lr is not None and lr.skipped is None and lr.value is None and lr.reason:
            notes["linearised"] = lr.reason
        tube.update({"rates": poly.rates, "variants": poly.variants, "variant_notes": notes,
                     "Delta_certified": poly.Delta_certified})
    if conj.fragment != DELTA0:
        return tube
    out: dict[str, Any] = {}
    if d0p is not None:
        out.update({"resolution": d0p.resolution, "grid_points": d0p.grid_points,
                    "points_in_safe_set": d0p.points_in_safe_set, "grid_minimum": d0p.grid_minimum,
                    "refined_minimum": d0p.refined_minimum, "alpha_gamma": d0p.gamma,
                    "zero_gradient_points": d0p.zero_gradient_points, "estimate_time_s": d0p.estimate_time_s})
    if reg is not None:
        out["regions_tried"] = reg.regions_tried
        if reg.value is not None:
            out.update({"region": reg.region, "certified_set": reg.certified_set, "barriers": reg.barriers,
                        "ellipsoid": reg.ellipsoid})
    t2 = [r for r in (by.get("polyline"), by.get("linearised")) if r is not None and r.skipped is None]
    if t2:
        best2 = _best(t2)
        out["theorem2"] = {
            "certified": None if best2 is None or best2.unbounded else best2.value,
            "unbounded": bool(best2 is not None and best2.unbounded),
            "method": None if best2 is None else (poly.variant if best2.method == "polyline" else best2.method),
            "reason": None if best2 is not None else "; ".join(f"{r.method}: {r.reason}" for r in t2 if r.reason),
            "assumptions": [a.to_json() for a in (best2.assumptions if best2 is not None else
                                                  tuple(a for r in t2 for a in r.assumptions))],
            "details": tube}
    return out


def certify_conjunct(task, conj, opts: CertifyOptions | None = None, *, progress=None) -> ConjunctResult:
    """One conjunct's certificate (every applicable method, the best verified value), with the
    budgets checked first."""
    ctx = Context.make(task, opts, progress=progress)
    preflight(ctx, [conj])
    return conjunct_result(ctx, conj, run_methods(ctx, conj), user_assumptions(ctx))


# --------------------------------------------------------------------------- Theorem 3


def certify_task(task, opts: CertifyOptions | None = None, *, progress=None) -> CertifyResult:
    """Certify every conjunct of the task's spec and compose them by Theorem 3."""
    o = opts or CertifyOptions()
    if o.metric not in ("lyapunov", "optimised"):
        raise UsageError(f"unknown metric {o.metric!r}", hint="one of lyapunov, optimised")
    ctx = Context.make(task, o, progress=progress)
    conjs = classify(task.spec.formula)
    preflight(ctx, conjs)
    user = user_assumptions(ctx)
    timings: dict[str, float] = {}
    results: list[ConjunctResult] = []
    slots = schedule(ctx, conjs)
    for i, c in enumerate(conjs):
        results.append(conjunct_result(ctx, c, slots[i], user))
        timings[f"conjunct[{i}]"] = sum(r.time_s for r in slots[i])
    rates = ctx._cache.get("rates")
    timings["rates"] = rates[2] if rates else 0.0

    reasons = []
    values = []
    for i, r in enumerate(results):
        if r.unbounded:
            continue
        if r.certified is None:
            what = "is monitor-only" if r.fragment == MONITOR_ONLY else ""
            reasons.append(f"conjunct {i} `{r.formula}` {what}: {r.reason}" if what else
                           f"conjunct {i} `{r.formula}`: {r.reason}")
        else:
            values.append(r.certified)
    certified = not reasons
    unbounded = certified and not values
    delta = min(values) if (certified and values) else None
    papers = [r.paper for r in results]
    paper_delta = min(papers) if papers and all(p is not None for p in papers) else None
    return CertifyResult(tuple(results), delta, paper_delta, unbounded, certified,
                         None if certified else "; ".join(reasons), certified_set(task, results), timings)


def certified_set(task, results) -> dict:
    """C_ψ = X₀ ∩ ⋂ C_ω (∩ the invariance regions) of the conjuncts Theorem 1 certified."""
    parts = ["X₀ (the initial set)"]
    regions = []
    for r in results:
        reg = None
        for m in r.methods:
            if m.get("method") == "delta0_region" and m.get("status") == CHOSEN:
                reg = m.get("evidence") or {}
        if reg:
            if reg.get("certified_set"):
                parts.append(f"{reg['certified_set']} for `{r.formula}`")
            if reg.get("ellipsoid"):
                regions.append(reg["ellipsoid"])
    return {
        "description": " ∩ ".join(parts),
        "domain": {k: list(v) for k, v in task.domain.as_dict().items()},
        "initial_box": {k: list(v) for k, v in task.initial.box.as_dict().items()},
        "initial_constraints": list(task.initial.texts),
        "region": regions[0] if regions else None,
    }


__all__ = ["certify_task", "certify_conjunct", "CertifyResult", "CertifyOptions", "certified_set", "run_methods", "schedule", "conjunct_result",
           "preflight", "PREFERENCE"]
