"""Certified disturbance bounds: δ⁰ (Theorem 1), δ¹ (Theorem 2), δᵀ (Theorem 3).

:func:`certify_task` labels the conjuncts (``stlc.spec.fragments``), bounds each one, and
composes them by Theorem 3:

    δᵀ = min_i δ(ψ_i),      C_ψ = X₀ ∩ ⋂_{ψ_i = G[0,b] ω} C_ω   (∩ the invariance regions used).

A conjunct is *certified* only if none of its assumptions is violated; a monitor-only conjunct
makes the whole spec not certifiable.  A conjunct that holds for every δ (``unbounded``) is left
out of the minimum.  ``G[0,b] ω`` conjuncts are bounded both by Theorem 1 and by the sound
Theorem 2 machinery (which covers ``G[a,b]`` for any a ≥ 0); the larger verified value wins.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

from ..errors import UsageError
from ..results import Assumption, ConjunctResult
from ..spec.fragments import DELTA0, MONITOR_ONLY, classify
from . import delta0 as _delta0
from . import delta1 as _delta1
from .delta0 import Delta0Options, certify_delta0
from .delta1 import Delta1Options, certify_delta1, choose_ellipsoid, compute_rates


@dataclass
class CertifyOptions:
    resolution: int = 0
    dt: float | None = None
    cells: int = 0
    delta0: Delta0Options = field(default_factory=Delta0Options)
    delta1: Delta1Options = field(default_factory=Delta1Options)
    # an executor of stlc.parallel.get_executor for the δ⁰ grid passes and the Δ_d nominal
    # simulations (None: serial); the results are the same bit for bit on any executor
    executor: Any = None
    time_budget_s: float | None = None   # per grid pass / set of nominal simulations
    # the contraction variant's metric: "lyapunov" (the best of the controller's Lyapunov and
    # Riccati ellipsoids by a sampled estimate) or "optimised" (stlc.certify.metric: P's Cholesky
    # factor and c searched on a sampled surrogate; a few seconds more).  Either way μ_P is
    # proved soundly on the chosen ellipsoid.
    metric: str = "lyapunov"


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


def _monitor_only(c) -> ConjunctResult:
    return ConjunctResult(c.text, MONITOR_ONLY, None, reason=c.reason,
                          assumptions=(Assumption("fragment", "violated", c.reason or "outside the fragment"),))


def _finalise(r: ConjunctResult) -> ConjunctResult:
    """A conjunct with a violated assumption is not certified, whatever its number says."""
    bad = [a for a in r.assumptions if a.status == "violated"]
    if bad and (r.certified is not None or r.unbounded):
        details = dict(r.details)
        details["value_before_violations"] = r.certified
        return replace(r, certified=None, unbounded=False,
                       reason="not certified: violated assumption(s): " + "; ".join(
                           f"{a.name}: {a.detail}" for a in bad))
    return r


def _merge_g0(d0: ConjunctResult, d1: ConjunctResult) -> ConjunctResult:
    """G[0,b] ω: Theorem 1's result, with Theorem 2's sound bound when that is better."""
    details = dict(d0.details)
    details["theorem2"] = {"certified": d1.certified, "unbounded": d1.unbounded, "method": d1.method,
                           "reason": d1.reason, "bounds": d1.bounds,
                           "assumptions": [a.to_json() for a in d1.assumptions],
                           "details": {k: v for k, v in d1.details.items() if k != "robustness_map"}}
    details["robustness_map"] = d1.details.get("robustness_map")
    d1_ok = (d1.certified is not None or d1.unbounded) and not d1.violated
    d0_ok = d0.certified is not None and not d0.violated
    if d1_ok and (not d0_ok or d1.unbounded or d1.certified > d0.certified):
        return replace(d0, certified=d1.certified, unbounded=d1.unbounded, reason=None,
                       method=f"theorem 2: {d1.method}", bounds=d1.bounds, Delta=d1.Delta,
                       L_f=d1.L_f, L_rho=d1.L_rho,
                       theorem=("Theorem 2 (linearised tube, sound)" if d1.method == "linearised"
                                else "Theorem 2 (time-resolved, sound)"),
                       assumptions=d1.assumptions, details=details)
    if not d0_ok and not d1_ok:
        reason = f"{d0.reason}; Theorem 2: {d1.reason or 'no verified variant'}"
        return replace(d0, reason=reason, bounds=d1.bounds, details=details)
    return replace(d0, bounds=d1.bounds, details=details)


def certify_task(task, opts: CertifyOptions | None = None, *, progress=None) -> CertifyResult:
    opts = opts or CertifyOptions()
    if opts.resolution:
        opts.delta0.resolution = opts.resolution
    if opts.dt:
        opts.delta1.dt = opts.dt
    if opts.cells:
        opts.delta1.cells = opts.cells
    if opts.executor is not None:
        opts.delta0.executor = opts.delta1.executor = opts.executor
    if opts.time_budget_s is not None:
        opts.delta0.time_budget_s = opts.delta1.time_budget_s = opts.time_budget_s
    if opts.metric not in ("lyapunov", "optimised"):
        raise UsageError(f"unknown metric {opts.metric!r}", hint="one of lyapunov, optimised")
    timings: dict[str, float] = {}
    conjs = classify(task.spec.formula)
    # memory / time budgets of every grid, set of nominal simulations and tube, before any work;
    # the time budget holds for their sum
    total = 0.0
    for c in conjs:
        try:
            if c.fragment == DELTA0:
                total += _delta0.preflight(c, task, opts.delta0)
            if c.fragment != MONITOR_ONLY:
                total += _delta1.preflight(c, task, opts.delta1)
        except UsageError as err:
            if c.span is None:
                raise
            # the refusal points at the conjunct whose horizon or size makes the work too large
            raise UsageError(err.message, span=c.span, hint=err.hint) from None
    if opts.time_budget_s is not None and total > opts.time_budget_s:
        raise UsageError(f"the bounds of {len(conjs)} conjunct(s) are estimated to take {total:,.0f} s, more than "
                         f"the time budget of {opts.time_budget_s:g} s",
                         hint="certify fewer or shorter conjuncts, use --workers, or raise --time-budget")
    results: list[ConjunctResult] = []
    rates = None
    ell_note = ""
    t_rates = 0.0

    def need_rates():
        nonlocal rates, ell_note, t_rates
        if rates is None:
            t0 = time.perf_counter()
            ell = None
            if opts.metric == "optimised":
                from .metric import optimise_ellipsoid

                ell, ell_note, _ = optimise_ellipsoid(task, seed=0)
            if ell is None:
                ell, note = choose_ellipsoid(task)
                ell_note = f"{ell_note}; {note}" if ell_note else note
            rates = compute_rates(task, opts.delta1, ell)
            t_rates = time.perf_counter() - t0
        return rates

    for i, c in enumerate(conjs):
        if progress:
            progress(f"conjunct {i + 1}/{len(conjs)}: {c.text}")
        t0 = time.perf_counter()
        if c.fragment == MONITOR_ONLY:
            results.append(_monitor_only(c))
        elif c.fragment == DELTA0:
            r0 = certify_delta0(c, task, opts.delta0)
            r1 = certify_delta1(c, task, opts.delta1, need_rates(), ell_note)
            results.append(_finalise(_merge_g0(_finalise(r0), _finalise(r1))))
        else:
            results.append(_finalise(certify_delta1(c, task, opts.delta1, need_rates(), ell_note)))
        timings[f"conjunct[{i}]"] = time.perf_counter() - t0
    timings["rates"] = t_rates

    # Theorem 3
    reasons = []
    values = []
    for i, r in enumerate(results):
        if r.fragment == MONITOR_ONLY:
            reasons.append(f"conjunct {i} `{r.formula}` is monitor-only: {r.reason}")
        elif r.unbounded:
            continue
        elif r.certified is None:
            reasons.append(f"conjunct {i} `{r.formula}`: {r.reason}")
        else:
            values.append(r.certified)
    certified = not reasons
    unbounded = certified and not values
    delta = min(values) if (certified and values) else None
    papers = [r.paper for r in results]
    paper_delta = min(papers) if papers and all(p is not None for p in papers) else None
    cset = certified_set(task, results)
    return CertifyResult(tuple(results), delta, paper_delta, unbounded, certified,
                         None if certified else "; ".join(reasons), cset, timings)


def certified_set(task, results) -> dict:
    """C_ψ = X₀ ∩ ⋂ C_ω (∩ invariance regions): a description for the certificate."""
    parts = ["X₀ (the initial set)"]
    regions = []
    for r in results:
        if r.fragment == DELTA0:
            s = r.details.get("certified_set")
            if s:
                parts.append(f"{s} for `{r.formula}`")
            if r.details.get("ellipsoid"):
                regions.append(r.details["ellipsoid"])
    return {
        "description": " ∩ ".join(parts),
        "domain": {k: list(v) for k, v in task.domain.as_dict().items()},
        "initial_box": {k: list(v) for k, v in task.initial.box.as_dict().items()},
        "initial_constraints": list(task.initial.texts),
        "region": regions[0] if regions else None,
    }


__all__ = ["CertifyOptions", "CertifyResult", "certify_task", "Delta0Options", "Delta1Options"]
