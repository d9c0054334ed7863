"""Exact rejectable radii of linear tasks (the test oracle of the falsifier on held-out tasks).

For ``ẋ = A x + d``, ``‖d(t)‖₂ ≤ δ``, ``x₀`` in the box ``[lo, hi]``, the states reachable at
time t form the convex set ``R(t) = e^{At}X₀ ⊕ δ·B_t`` with support function

    h_{R(t)}(w) = max_{x₀ ∈ X₀} wᵀ e^{At} x₀ + δ ∫₀ᵗ ‖e^{Aᵀs} w‖₂ ds

(the disturbance term is attained by ``d(s) = δ e^{Aᵀ(t−s)}w / ‖·‖``, Pontryagin's bang-bang
law).  A task ``G[t₀, t₁] (c₁ᵀx ≤ a₁ ∨ … ∨ c_mᵀx ≤ a_m)`` fails at time t iff some reachable
state has ``c_iᵀx > a_i`` for every i, i.e. ``max_{x ∈ R(t)} min_i (c_iᵀx − a_i) > 0``.  The
function is concave in x and R(t) is compact and convex, so by the minimax theorem (min over the
simplex of weights μ) this holds iff for every μ: ``h_{R(t)}(w_μ) > a_μ`` with ``w_μ = Σ μ_i c_i``,
``a_μ = Σ μ_i a_i``, i.e. iff ``δ > δ*(t) = max_μ (a_μ − H₀(μ, t)) / I(μ, t)``, with H₀ the x₀
term and I the integral.  The radius is ``min_t δ*(t)`` over the window; a conjunction of such
tasks has the smallest of their radii.

This is the radius for *continuous* disturbances, observed at the sample times of the grid; a
disturbance held per step (what stlc simulates) is a restriction, so stlc's violations can only
lie at or above it (up to the integrator's error).  Numerics: ``e^{Aᵀs}`` on a grid of step
``h = 2.5e-4`` by repeated products of ``e^{Aᵀh}`` (scipy's expm), the integral by the cumulative
trapezoid rule (error O(h²), below 1e-7 relative here), μ on a grid of 801 weights and then a
golden-section search around the best one.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm


def _powers(A: np.ndarray, h: float, M: int) -> np.ndarray:
    step = expm(A.T * h)
    E = np.empty((M + 1,) + A.shape)
    E[0] = np.eye(A.shape[0])
    for k in range(M):
        E[k + 1] = E[k] @ step
    return E


def radius(A, lo, hi, C, a, times, h: float = 2.5e-4) -> tuple[float, float]:
    """``(min_t δ*(t), argmin t)`` over the sample ``times`` (multiples of h) for the literals
    ``C[i]ᵀx ≤ a[i]`` that must all fail at once (one or two of them)."""
    A, lo, hi = np.asarray(A, float), np.asarray(lo, float), np.asarray(hi, float)
    C, a = np.atleast_2d(np.asarray(C, float)), np.atleast_1d(np.asarray(a, float))
    times = np.asarray(times, float)
    M = int(round(times.max() / h))
    E = _powers(A, h, M)                                     # e^{Aᵀ s_k}, s_k = k h
    kt = np.round(times / h).astype(int)
    c0, hw = 0.5 * (lo + hi), 0.5 * (hi - lo)

    def crit(mu: np.ndarray) -> np.ndarray:
        """δ*(t, μ) for every sample time, μ of shape (K, m): (K, len(times))."""
        W = mu @ C                                           # (K, n)
        G = np.einsum("sij,kj->ski", E, W)                   # e^{Aᵀs} w  (M+1, K, n)
        f = np.linalg.norm(G, axis=2)                        # (M+1, K)
        I = np.concatenate([np.zeros((1, f.shape[1])), np.cumsum(0.5 * h * (f[1:] + f[:-1]), axis=0)])
        g = G[kt]                                            # (T, K, n)
        H0 = g @ c0 + np.abs(g) @ hw                         # (T, K)
        need = (mu @ a)[None, :] - H0
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(I[kt] > 0, need / I[kt], np.where(need >= 0, np.inf, -np.inf))
        return r.T

    if C.shape[0] == 1:
        r = crit(np.ones((1, 1)))[0]
        k = int(np.argmin(r))
        return float(r[k]), float(times[k])
    if C.shape[0] != 2:
        raise ValueError("the reference handles one or two literals")
    grid = np.linspace(0.0, 1.0, 801)
    R = crit(np.stack([grid, 1 - grid], axis=1))             # (801, T)
    best_t = np.argsort(R.max(axis=0))[:5]
    best, at = math.inf, None
    for j in best_t:
        k = int(np.argmax(R[:, j]))
        a_, b_ = grid[max(0, k - 1)], grid[min(len(grid) - 1, k + 1)]
        g = (math.sqrt(5) - 1) / 2
        for _ in range(60):                                  # golden section: max over μ
            m1, m2 = b_ - g * (b_ - a_), a_ + g * (b_ - a_)
            f1, f2 = (crit(np.array([[m, 1 - m]]))[0, j] for m in (m1, m2))
            if f1 < f2:
                a_ = m1
            else:
                b_ = m2
        val = max(float(R[k, j]), float(crit(np.array([[0.5 * (a_ + b_), 0.5 * (2 - a_ - b_)]]))[0, j]))
        if val < best:
            best, at = val, float(times[j])
    return best, at
