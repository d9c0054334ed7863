"""An independent falsifier for small tasks: the test oracle of "never far above the best
violation any method finds".

Shares no code with stlc: its own batched RK4 (disturbance held per step, as stlc's), the task's
robustness written out by hand in numpy, and three searches of the smallest violating radius,
each a bisection on δ of an attack at fixed δ:

* ``constant``: d ≡ δ·(cos θ, sin θ) for 72 directions θ, from the vertices, edge midpoints and
  centre of the initial box (2-state tasks);
* ``pieces``: d piecewise constant on K = 20 pieces, on the sphere ‖d‖ = δ (angles), from the
  same starting points; a seeded (1+λ) evolution of the angles and of x₀ in the box, warm started
  at the best constant direction;
* ``feedback``: d = −δ ∇h/‖∇h‖ for the predicate with the smallest value (finite differences).

Slow and plain on purpose.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

Array = np.ndarray


def rk4(f: Callable[[Array], Array], X0: Array, D: Array, dt: float) -> Array:
    """States ``(N, T+1, n)`` of ``ẋ = f(x) + D[:, k]`` with D ``(N, T, n)`` held per step."""
    N, T, n = D.shape
    S = np.empty((N, T + 1, n))
    X = np.array(X0, dtype=float)
    S[:, 0] = X
    for k in range(T):
        d = D[:, k]
        k1 = f(X) + d
        k2 = f(X + 0.5 * dt * k1) + d
        k3 = f(X + 0.5 * dt * k2) + d
        k4 = f(X + dt * k3) + d
        X = X + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        S[:, k + 1] = X
    return S


def rk4_feedback(f, X0: Array, T: int, dt: float, d_of: Callable[[Array], Array]) -> Array:
    N, n = X0.shape
    S = np.empty((N, T + 1, n))
    X = np.array(X0, dtype=float)
    S[:, 0] = X
    for k in range(T):
        d = d_of(X)
        k1 = f(X) + d
        k2 = f(X + 0.5 * dt * k1) + d
        k3 = f(X + 0.5 * dt * k2) + d
        k4 = f(X + dt * k3) + d
        X = X + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        S[:, k + 1] = X
    return S


def _starts(lo: Array, hi: Array) -> Array:
    c = 0.5 * (lo + hi)
    pts = [c]
    for a in (lo[0], c[0], hi[0]):
        for b in (lo[1], c[1], hi[1]):
            pts.append(np.array([a, b]))
    return np.unique(np.array(pts), axis=0)


def _bisect(attack: Callable[[float], bool], hi: float, rtol: float = 1e-3) -> float | None:
    """Smallest δ ≤ hi with attack(δ) True (bracketing down from hi by halving)."""
    if not attack(hi):
        return None
    lo = hi / 2.0
    while attack(lo):
        hi, lo = lo, lo / 2.0
        if lo < 1e-9:
            return hi
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if attack(mid):
            hi = mid
        else:
            lo = mid
    return hi


def falsify_reference(f, rho: Callable[[Array], Array], lo, hi, horizon: float, dt: float,
                      hi_delta: float, grads: list[Callable[[Array], Array]] | None = None,
                      hs: list[Callable[[Array], Array]] | None = None, seed: int = 0,
                      pieces: int = 20, generations: int = 40, offspring: int = 48) -> dict:
    """``{method: smallest violating δ found (or None)}`` for a 2-state task.

    ``f(X) -> (N, 2)``; ``rho(S) -> (N,)`` the robustness of trajectories ``S`` (N, T+1, 2);
    ``hs``/``grads``: predicate values and gradients for the feedback attack.  Runs that blow up
    (NaN robustness) never count as violations.
    """
    with np.errstate(all="ignore"):
        return _falsify_reference(f, rho, lo, hi, horizon, dt, hi_delta, grads, hs, seed, pieces,
                                  generations, offspring)


def _falsify_reference(f, rho, lo, hi, horizon, dt, hi_delta, grads, hs, seed, pieces, generations,
                       offspring) -> dict:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    T = int(round(horizon / dt))
    starts = _starts(lo, hi)
    th = np.linspace(0.0, 2 * np.pi, 72, endpoint=False)
    dirs = np.stack([np.cos(th), np.sin(th)], axis=1)
    out: dict[str, float | None] = {}
    best_const: dict[str, object] = {}

    def const_attack(delta: float) -> bool:
        X0 = np.repeat(starts, len(dirs), axis=0)
        U = np.tile(dirs, (len(starts), 1))
        D = np.repeat((delta * U)[:, None, :], T, axis=1)
        r = rho(rk4(f, X0, D, dt))
        i = int(np.argmin(r))
        best_const["x0"], best_const["theta"] = X0[i], float(np.arctan2(U[i, 1], U[i, 0]))
        return bool(r[i] < 0)

    out["constant"] = _bisect(const_attack, hi_delta)
    rng = np.random.default_rng(seed)
    piece = np.minimum((np.arange(T) * pieces) // T, pieces - 1)

    def pieces_attack(delta: float) -> bool:
        # population: every start with the best constant angle, then (1+λ) evolution
        theta0 = float(best_const.get("theta", 0.0))
        pop_x = starts.copy()
        pop_a = np.full((len(starts), pieces), theta0)
        for _ in range(generations):
            k = len(pop_x)
            par = rng.integers(0, k, offspring)
            ax = pop_a[par] + rng.normal(scale=0.6, size=(offspring, pieces)) * (rng.random((offspring, 1)) < 0.8)
            xx = np.clip(pop_x[par] + rng.normal(scale=0.2, size=(offspring, 2)) * (hi - lo), lo, hi)
            A = np.vstack([pop_a, ax])
            X = np.vstack([pop_x, xx])
            U = np.stack([np.cos(A), np.sin(A)], axis=2)[:, piece, :]
            r = rho(rk4(f, X, delta * U, dt))
            if np.any(r < 0):
                return True
            keep = np.argsort(r)[:12]
            pop_a, pop_x = A[keep], X[keep]
        return False

    cap = out["constant"] if out["constant"] is not None else hi_delta
    out["pieces"] = _bisect(pieces_attack, cap)
    if hs is not None and grads is not None:
        def feedback_attack(delta: float) -> bool:
            def d_of(X):
                H = np.stack([h(X) for h in hs], axis=1)
                j = np.argmin(H, axis=1)
                G = np.stack([g(X) for g in grads], axis=1)[np.arange(len(X)), j]
                n = np.linalg.norm(G, axis=1, keepdims=True)
                return -delta * np.where(n > 0, G / np.where(n > 0, n, 1), 0)
            return bool(np.min(rho(rk4_feedback(f, starts, T, dt, d_of))) < 0)
        out["feedback"] = _bisect(feedback_attack, hi_delta)
    found = [v for v in out.values() if v is not None]
    out["best"] = min(found) if found else None
    return out
