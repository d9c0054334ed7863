"""Time windows of the tube bounds, shared by :mod:`.delta1` and :mod:`.linearised`.

* :func:`aligned_dt` puts the window ends on the sample grid: the largest ``dt ≤ dt0`` that
  divides both a and b, so that a window over samples ``{k : t_k ∈ [a, b]}`` starts and ends at
  the window's ends;
* :func:`rho_at_zero` is ρ(ψ, 0) of a windowed formula over literals, from the literals'
  sampled signals (the only time the bounds need).

Both lived in :mod:`.delta1` (which re-exports them); :mod:`.linearised` imported them from
there while :mod:`.delta1` imported :mod:`.linearised`, an import cycle.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..spec import ir

__all__ = ["aligned_dt", "rho_at_zero"]


def aligned_dt(a: float, b: float, dt0: float) -> float | None:
    """The largest dt ≤ dt0 with a/dt and b/dt integers (None if there is none ≥ dt0/100)."""
    if b <= 0:
        return dt0
    n0 = max(1, math.ceil(b / dt0 - 1e-9))
    for n in range(n0, 100 * n0 + 1):
        dt = b / n
        k = a / dt
        if abs(k - round(k)) <= 1e-9 * max(1.0, k):
            return dt
    return None


def rho_at_zero(formula: ir.Formula, t: NDArray, sig: dict) -> NDArray:
    """ρ(ψ, 0) for ψ = G/F[a,b] (∧ literals) or (∧ literals) U[a,b] (∧ literals), per trace.

    The general engine computes the whole robustness signal; the bounds only need t = 0, where

        ρ(G[a,b] ω, 0) = min_{k : t_k ∈ [a,b]} ω_k,     ρ(F[a,b] ω, 0) = max_{k : t_k ∈ [a,b]} ω_k,
        ρ(ω₁ U[a,b] ω₂, 0) = max_{k : t_k ∈ [a,b]} min(ω₂,k, min_{j ≤ k} ω₁,j)   (closed until),

    with ω_k = min over the literals.  The test suite checks this against the engine.
    """
    from ..numerics.robustness import window_bounds

    def conj_signal(f):
        if isinstance(f, ir.And):
            return np.minimum.reduce([sig[p] for p in f.args])
        if isinstance(f, ir.TrueF):
            return np.full(next(iter(sig.values())).shape, np.inf)
        return sig[f]

    lo, hi = window_bounds(t, formula.a, formula.b)
    k0, k1 = int(lo[0]), int(hi[0])
    if isinstance(formula, ir.Until):
        left = np.minimum.accumulate(conj_signal(formula.left), axis=1)
        inner = np.minimum(conj_signal(formula.right), left)
        win = inner[:, k0:k1 + 1]
        return np.max(win, axis=1) if win.shape[1] else np.full(inner.shape[0], -np.inf)
    w = conj_signal(formula.arg)[:, k0:k1 + 1]
    if isinstance(formula, ir.Always):
        return np.min(w, axis=1) if w.shape[1] else np.full(w.shape[0], np.inf)
    return np.max(w, axis=1) if w.shape[1] else np.full(w.shape[0], -np.inf)
