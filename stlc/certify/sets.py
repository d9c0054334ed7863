"""The initial set X₀ = box ∩ {g_j(x) ≥ 0} in the certification: one place for every use.

Every check that speaks about X₀ honours its constraints, not only its box:

* :func:`initial_region` — X₀ as a region of interval branch and bound (the box with the
  constraints as membership barriers, in their closed-loop form);
* :func:`min_over_initial` — a rigorous lower bound of a function over X₀ (X₀ ⊆ C checks);
* :func:`initial_hull` — the smallest box around X₀ that branch and bound proves (the tubes
  start from it: for a ball X₀ it is the ball's box, for X₀ = box it is the box);
* :func:`cells_outside` — which cells of a paving of X₀'s box lie provably outside X₀ (the
  polyline tubes drop them).

A strict constraint g > 0 is checked as g ≥ 0 (a superset of X₀: sound for every use here).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..numerics import interval as iv
from ..spec import ir
from . import sound

#: a rigorous lower bound in [−ZERO_MARGIN, 0) is the outward rounding of an exact zero: the
#: function touches 0 on X₀, and no over-approximation can prove it ≥ 0
ZERO_MARGIN = 1e-300
#: a sampled minimum in [0, NEAR_ZERO] with a negative lower bound: X₀ touches (or nearly
#: touches) the set's boundary, which no interval bound can resolve
NEAR_ZERO = 1e-3


def constraints_ir(task) -> tuple[ir.Expr, ...]:
    """The initial constraints g_j as functions of the states (inputs by their law)."""
    from ..symbolic.emit import closed_expression

    return tuple(closed_expression(c.expr, task.model) for c in task.spec.initial_constraints)


def initial_region(task, label: str = "the initial set X₀") -> sound.Region:
    box = task.initial.box
    return sound.Region(task.state_names, box.lo, box.hi, constraints_ir(task), label)


def min_over_initial(expr: ir.Expr, task, *, tol: float = 1e-6, max_boxes: int = 20_000) -> sound.Bound:
    """A rigorous lower bound of ``expr`` over X₀ (its box and constraints)."""
    return sound.bound_expr(expr, initial_region(task), maximize=False, tol=tol, max_boxes=max_boxes)


def nonnegative_on_initial(expr: ir.Expr, task, what: str) -> tuple[bool, str, float]:
    """Is ``expr ≥ 0`` on X₀, proved?  (ok, why, lower bound).

    When ``expr`` is one of X₀'s constraints (``initial safe``, or the same inequality written
    as an ``initial`` line) it holds on X₀ by definition: g ≥ 0 and g > 0 both give g ≥ 0."""
    if expr in constraints_ir(task):
        return True, f"{what} >= 0 on X₀ by its definition (an initial constraint)", 0.0
    bd = min_over_initial(expr, task)
    if bd.value >= 0:
        return True, f"min {what} >= {bd.value:.4g}", bd.value
    if bd.value >= -ZERO_MARGIN and bd.sampled <= ZERO_MARGIN:
        return False, (f"zero margin on X₀: {what} reaches 0 on the initial set, and no over-approximation "
                       "can prove it non-negative there (shrink X₀ slightly, or write `initial safe`)"), bd.value
    if 0 <= bd.sampled <= NEAR_ZERO:
        return False, (f"zero margin on X₀, or nearly: {what} comes within {bd.sampled:.3g} of 0 on the "
                       f"initial set (sampled), and interval bounds reach only {bd.value:.3g}: no "
                       "over-approximation proves a margin that is not there (shrink X₀ slightly, or write "
                       "`initial safe` when X₀ is the safe set)"), bd.value
    return False, (f"{what} can be negative on X₀ (lower bound {bd.value:.4g}; sampled minimum "
                   f"{bd.sampled:.4g})"), bd.value


def initial_hull(task) -> tuple[NDArray, NDArray]:
    """The box hull of X₀ as branch and bound proves it: per state, a lower bound of its min
    and an upper bound of its max over the box ∩ the constraints (the box itself without
    constraints)."""
    box = task.initial.box
    lo, hi = box.lo.copy(), box.hi.copy()
    if not task.spec.initial_constraints:
        return lo, hi
    region = initial_region(task)
    for i, nm in enumerate(task.state_names):
        if box.lo[i] == box.hi[i]:
            continue
        v = ir.Var(nm)
        lo[i] = max(lo[i], sound.bound_expr(v, region, maximize=False, tol=1e-9, max_boxes=5_000).value)
        hi[i] = min(hi[i], sound.bound_expr(v, region, maximize=True, tol=1e-9, max_boxes=5_000).value)
        if not lo[i] <= hi[i]:
            lo[i], hi[i] = box.lo[i], box.hi[i]    # an empty X₀ (or a failed bound): keep the box
    return lo, hi


def cells_outside(task, lo: NDArray, hi: NDArray) -> NDArray[np.bool_]:
    """Per cell box [lo[k], hi[k]] (shape (K, n)): True when some constraint is surely < 0 on the
    whole cell, so the cell holds no point of X₀."""
    gs = constraints_ir(task)
    out = np.zeros(lo.shape[0], dtype=bool)
    if not gs:
        return out
    env: dict[str, Any] = {nm: (lo[:, i], hi[:, i]) for i, nm in enumerate(task.state_names)}
    for r in iv.compile_interval(*gs).evaluate(env):
        out |= r.ok & (r.hi < 0)
    return out


__all__ = ["ZERO_MARGIN", "NEAR_ZERO", "constraints_ir", "initial_region", "min_over_initial", "nonnegative_on_initial",
           "initial_hull", "cells_outside"]


def c_min_initial(P: NDArray, centre: NDArray, task) -> float:
    """The smallest c with X₀ ⊆ {(x − x*)ᵀP(x − x*) ≤ c}: the quadratic's max over X₀ (at a
    vertex of the box when X₀ is a box; by branch and bound over the constraints otherwise)."""
    from .regions import Ellipsoid, c_min_containing

    box = task.initial.box
    c_box = c_min_containing(P, centre, box)
    if not task.spec.initial_constraints:
        return c_box
    q = Ellipsoid(task.state_names, np.asarray(P, float), np.asarray(centre, float), 1.0).quad_expr()
    bd = sound.bound_expr(q, initial_region(task), maximize=True, tol=1e-6, max_boxes=20_000)
    return float(min(c_box, bd.value)) if np.isfinite(bd.value) else c_box


__all__ += ["c_min_initial"]
