"""Naive STL semantics straight from the definitions: the oracle for stlc.numerics.robustness.

Recursive and per-sample on purpose (small formulas, short traces only).  Written from the
definitions in ARCHITECTURE.md "Domain conventions" and the module docstring of
stlc.numerics.robustness, without reusing any code of the fast path:

    W_k[a,b]         = { j : t_k + a − ε ≤ t_j ≤ t_k + b + ε },  ε = 1e-6 · min step
    P_k[a,b]         = { j : t_k − b − ε ≤ t_j ≤ t_k − a + ε }            (past window)
    ρ(G[a,b] φ, k)   = min over W_k of ρ(φ, j)                      (+∞ if W_k is empty)
    ρ(F[a,b] φ, k)   = max over W_k of ρ(φ, j)                      (−∞ if W_k is empty)
    ρ(φ U[a,b] ψ, k) = max_{j ∈ W_k} min(ρ(ψ, j), min_{k ≤ i ≤ j} ρ(φ, i))
    ρ(H[a,b] φ, k)   = min over P_k of ρ(φ, j)                      (+∞ if P_k is empty)
    ρ(O[a,b] φ, k)   = max over P_k of ρ(φ, j)                      (−∞ if P_k is empty)
    ρ(φ S[a,b] ψ, k) = max_{j ∈ P_k} min(ρ(ψ, j), min_{j ≤ i ≤ k} ρ(φ, i))
    ρ(X φ, k)        = ρ(φ, k+1), +∞ at the last sample;  ρ(prev φ, k) = ρ(φ, k−1), +∞ at k = 0
    rise(φ)          = φ ∧ prev ¬φ,   fall(φ) = ¬φ ∧ prev φ
    φ ↔ ψ            = (φ ∧ ψ) ∨ (¬φ ∧ ¬ψ),   φ xor ψ = ¬(φ ↔ ψ)

An unbounded operator has b = ∞ (the comparisons above handle it as is).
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


def past_window(times: Sequence[float], k: int, a: float, b: float) -> list[int]:
    eps = tolerance(times)
    return [j for j in range(len(times)) if times[k] - b - eps <= times[j] <= times[k] - a + eps]


def _level(f: ir.Formula, k: int, times: Sequence[float], sub: Callable[[ir.Formula, int], float],
           pred_value: Callable[[ir.Pred, int], float]) -> float:
    """One level of the definition at sample k; ``sub(g, j)`` is ρ(g, t_j) of a child."""
    n = len(times)
    if isinstance(f, ir.TrueF):
        return INF
    if isinstance(f, ir.FalseF):
        return -INF
    if isinstance(f, ir.Pred):
        return float(pred_value(f, k))
    if isinstance(f, ir.Not):
        return -sub(f.arg, k)
    if isinstance(f, ir.And):
        return min(sub(g, k) for g in f.args)
    if isinstance(f, ir.Or):
        return max(sub(g, k) for g in f.args)
    if isinstance(f, ir.Always):
        vals = [sub(f.arg, j) for j in window(times, k, f.a, f.b)]
        return min(vals) if vals else INF
    if isinstance(f, ir.Eventually):
        vals = [sub(f.arg, j) for j in window(times, k, f.a, f.b)]
        return max(vals) if vals else -INF
    if isinstance(f, ir.Until):
        best = -INF
        for j in window(times, k, f.a, f.b):
            left = min(sub(f.left, i) for i in range(k, j + 1))
            best = max(best, min(sub(f.right, j), left))
        return best
    if isinstance(f, ir.Historically):
        vals = [sub(f.arg, j) for j in past_window(times, k, f.a, f.b)]
        return min(vals) if vals else INF
    if isinstance(f, ir.Once):
        vals = [sub(f.arg, j) for j in past_window(times, k, f.a, f.b)]
        return max(vals) if vals else -INF
    if isinstance(f, ir.Since):
        best = -INF
        for j in past_window(times, k, f.a, f.b):
            left = min(sub(f.left, i) for i in range(j, k + 1))
            best = max(best, min(sub(f.right, j), left))
        return best
    if isinstance(f, ir.Next):
        return sub(f.arg, k + 1) if k + 1 < n else INF
    if isinstance(f, ir.Prev):
        return sub(f.arg, k - 1) if k >= 1 else INF
    if isinstance(f, ir.Rise):
        before = -sub(f.arg, k - 1) if k >= 1 else INF      # prev ¬φ
        return min(sub(f.arg, k), before)
    if isinstance(f, ir.Fall):
        before = sub(f.arg, k - 1) if k >= 1 else INF       # prev φ
        return min(-sub(f.arg, k), before)
    if isinstance(f, (ir.Iff, ir.Xor)):
        x, y = sub(f.left, k), sub(f.right, k)
        v = max(min(x, y), min(-x, -y))
        return v if isinstance(f, ir.Iff) else -v
    raise TypeError(type(f).__name__)


def rho(f: ir.Formula, k: int, times: Sequence[float], pred_value: Callable[[ir.Pred, int], float]) -> float:
    """ρ(f, t_k) for one trace; ``pred_value(pred, j)`` is h(t_j).  Fully recursive, no memo."""
    return _level(f, k, times, lambda g, j: rho(g, j, times, pred_value), pred_value)


def sat(f: ir.Formula, k: int, times: Sequence[float], pred_value: Callable[[ir.Pred, int], float]) -> bool:
    """Boolean satisfaction of f at t_k (h ≥ 0, or h > 0 for a strict predicate)."""
    n = len(times)

    def s(g, j):
        return sat(g, j, times, pred_value)

    if isinstance(f, ir.TrueF):
        return True
    if isinstance(f, ir.FalseF):
        return False
    if isinstance(f, ir.Pred):
        h = float(pred_value(f, k))
        return h > 0 if f.strict else h >= 0
    if isinstance(f, ir.Not):
        return not s(f.arg, k)
    if isinstance(f, ir.And):
        return all(s(g, k) for g in f.args)
    if isinstance(f, ir.Or):
        return any(s(g, k) for g in f.args)
    if isinstance(f, ir.Always):
        return all(s(f.arg, j) for j in window(times, k, f.a, f.b))
    if isinstance(f, ir.Eventually):
        return any(s(f.arg, j) for j in window(times, k, f.a, f.b))
    if isinstance(f, ir.Until):
        return any(s(f.right, j) and all(s(f.left, i) for i in range(k, j + 1))
                   for j in window(times, k, f.a, f.b))
    if isinstance(f, ir.Historically):
        return all(s(f.arg, j) for j in past_window(times, k, f.a, f.b))
    if isinstance(f, ir.Once):
        return any(s(f.arg, j) for j in past_window(times, k, f.a, f.b))
    if isinstance(f, ir.Since):
        return any(s(f.right, j) and all(s(f.left, i) for i in range(j, k + 1))
                   for j in past_window(times, k, f.a, f.b))
    if isinstance(f, ir.Next):
        return s(f.arg, k + 1) if k + 1 < n else True
    if isinstance(f, ir.Prev):
        return s(f.arg, k - 1) if k >= 1 else True
    if isinstance(f, ir.Rise):
        return s(f.arg, k) and (k == 0 or not s(f.arg, k - 1))
    if isinstance(f, ir.Fall):
        return (not s(f.arg, k)) and (k == 0 or s(f.arg, k - 1))
    if isinstance(f, ir.Iff):
        return s(f.left, k) == s(f.right, k)
    if isinstance(f, ir.Xor):
        return s(f.left, k) != s(f.right, k)
    raise TypeError(type(f).__name__)


def signal(f: ir.Formula, times: Sequence[float], pred_value: Callable[[ir.Pred, int], float]) -> list[float]:
    """[ρ(f, t_k) for every k] (memoised per node and sample, otherwise the definition)."""
    memo: dict[tuple[int, int], float] = {}

    def cached(g: ir.Formula, j: int) -> float:
        key = (id(g), j)
        if key not in memo:
            memo[key] = _level(g, j, times, cached, pred_value)
        return memo[key]

    return [cached(f, k) for k in range(len(times))]
