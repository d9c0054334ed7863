"""Naive STL semantics straight from the definitions: the oracle for stlc.numerics.robustness.

Recursive and per-sample on purpose (small formulas, short traces only).  Written from the
definitions in ARCHITECTURE.md "Domain conventions", without reusing any code of the fast path:

    W_k[a,b]         = { j : t_k + a − ε ≤ t_j ≤ t_k + b + ε },  ε = 1e-6 · min step
    ρ(G[a,b] φ, k)   = min over W_k of ρ(φ, j)                      (+∞ if W_k is empty)
    ρ(F[a,b] φ, k)   = max over W_k of ρ(φ, j)                      (−∞ if W_k is empty)
    ρ(φ U[a,b] ψ, k) = max_{j ∈ W_k} min(ρ(ψ, j), min_{k ≤ i ≤ j} ρ(φ, i))
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

from stlc.spec import ir

INF = math.inf


def tolerance(times: Sequence[float]) -> float:
    if len(times) < 2:
        return 0.0
    return 1e-6 * min(times[i + 1] - times[i] for i in range(len(times) - 1))


def window(times: Sequence[float], k: int, a: float, b: float) -> list[int]:
    eps = tolerance(times)
    return [j for j in range(len(times)) if times[k] + a - eps <= times[j] <= times[k] + b + eps]


def rho(f: ir.Formula, k: int, times: Sequence[float], pred_value: Callable[[ir.Pred, int], float]) -> float:
    """ρ(f, t_k) for one trace; ``pred_value(pred, j)`` is h(t_j)."""
    if isinstance(f, ir.TrueF):
        return INF
    if isinstance(f, ir.FalseF):
        return -INF
    if isinstance(f, ir.Pred):
        return float(pred_value(f, k))
    if isinstance(f, ir.Not):
        return -rho(f.arg, k, times, pred_value)
    if isinstance(f, ir.And):
        return min(rho(g, k, times, pred_value) for g in f.args)
    if isinstance(f, ir.Or):
        return max(rho(g, k, times, pred_value) for g in f.args)
    if isinstance(f, ir.Always):
        vals = [rho(f.arg, j, times, pred_value) for j in window(times, k, f.a, f.b)]
        return min(vals) if vals else INF
    if isinstance(f, ir.Eventually):
        vals = [rho(f.arg, j, times, pred_value) for j in window(times, k, f.a, f.b)]
        return max(vals) if vals else -INF
    if isinstance(f, ir.Until):
        best = -INF
        for j in window(times, k, f.a, f.b):
            left = min(rho(f.left, i, times, pred_value) for i in range(k, j + 1))
            best = max(best, min(rho(f.right, j, times, pred_value), left))
        return best
    raise TypeError(type(f).__name__)


def sat(f: ir.Formula, k: int, times: Sequence[float], pred_value: Callable[[ir.Pred, int], float]) -> bool:
    """Boolean satisfaction of f at t_k (h ≥ 0, or h > 0 for a strict predicate)."""
    if isinstance(f, ir.TrueF):
        return True
    if isinstance(f, ir.FalseF):
        return False
    if isinstance(f, ir.Pred):
        h = float(pred_value(f, k))
        return h > 0 if f.strict else h >= 0
    if isinstance(f, ir.Not):
        return not sat(f.arg, k, times, pred_value)
    if isinstance(f, ir.And):
        return all(sat(g, k, times, pred_value) for g in f.args)
    if isinstance(f, ir.Or):
        return any(sat(g, k, times, pred_value) for g in f.args)
    if isinstance(f, ir.Always):
        return all(sat(f.arg, j, times, pred_value) for j in window(times, k, f.a, f.b))
    if isinstance(f, ir.Eventually):
        return any(sat(f.arg, j, times, pred_value) for j in window(times, k, f.a, f.b))
    if isinstance(f, ir.Until):
        return any(
            sat(f.right, j, times, pred_value)
            and all(sat(f.left, i, times, pred_value) for i in range(k, j + 1))
            for j in window(times, k, f.a, f.b)
        )
    raise TypeError(type(f).__name__)


def signal(f: ir.Formula, times: Sequence[float], pred_value: Callable[[ir.Pred, int], float]) -> list[float]:
    """[ρ(f, t_k) for every k] (memoised per node and sample, otherwise the definition)."""
    memo: dict[tuple[int, int], float] = {}

    def pv(p: ir.Pred, j: int) -> float:
        return pred_value(p, j)

    def cached(g: ir.Formula, j: int) -> float:
        key = (id(g), j)
        if key not in memo:
            memo[key] = _rho_memo(g, j)
        return memo[key]

    def _rho_memo(g: ir.Formula, j: int) -> float:
        # one level of the definition, children through the memo
        if isinstance(g, (ir.TrueF, ir.FalseF, ir.Pred)):
            return rho(g, j, times, pv)
        if isinstance(g, ir.Not):
            return -cached(g.arg, j)
        if isinstance(g, ir.And):
            return min(cached(c, j) for c in g.args)
        if isinstance(g, ir.Or):
            return max(cached(c, j) for c in g.args)
        if isinstance(g, ir.Always):
            vals = [cached(g.arg, i) for i in window(times, j, g.a, g.b)]
            return min(vals) if vals else INF
        if isinstance(g, ir.Eventually):
            vals = [cached(g.arg, i) for i in window(times, j, g.a, g.b)]
            return max(vals) if vals else -INF
        if isinstance(g, ir.Until):
            best = -INF
            for i in window(times, j, g.a, g.b):
                left = min(cached(g.left, m) for m in range(j, i + 1))
                best = max(best, min(cached(g.right, i), left))
            return best
        raise TypeError(type(g).__name__)

    return [cached(f, k) for k in range(len(times))]
