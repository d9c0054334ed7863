"""A hand-written numpy batched RK4 for the Segway Monte Carlo: the baseline stlc's chunk must
stay close to (issue 16: within 1.3×), and the machine-speed yardstick of the benchmark table.

What a careful user would write for the same experiment: the closed loop of ``models/segway.yaml``
typed out in numpy (u = −K x with the task's LQR gain, passed in as numbers), classical RK4 with
the disturbance held per step, the two predicates of ``examples/segway.stl`` on every sample,
the domain exit per step, and the robustness of ``F[0,2] mu1`` (max) and ``G[0,2] mu2`` (min).
No blow-up handling, no inter-sample statistics, no per-trial seeding: the disturbance table is
given.  Shares no code with stlc.
"""

from __future__ import annotations

import time

import numpy as np


def segway_closed_loop(K: np.ndarray):
    """``f(X) -> (N, 4)`` of the reduced Segway under ``u = −K x`` (models/segway.yaml)."""
    K = np.asarray(K, dtype=np.float64).reshape(4)

    def f(X: np.ndarray) -> np.ndarray:
        v, th, w = X[:, 1], X[:, 2], X[:, 3]
        u = -(X @ K)
        s, c = np.sin(th), np.cos(th)
        out = np.empty_like(X)
        out[:, 0] = v
        out[:, 1] = (c * (-1.8 * u + 11.5 * v + 9.8 * s) - 10.9 * u + 68.4 * v - 1.2 * w * w * s) / (c - 24.7)
        out[:, 2] = w
        out[:, 3] = ((9.3 * u - 58.8 * v) * c + 38.6 * u - 243.5 * v - s * (208.3 + w * w * c)) / (c * c - 24.7)
        return out

    return f


def monte_carlo(f, X0: np.ndarray, D: np.ndarray, dt: float, lo: np.ndarray, hi: np.ndarray):
    """``(ρ, ρ_F, ρ_G, left)`` per trial for ``F[0,2] mu1 ∧ G[0,2] mu2`` with the held table
    ``D`` ``(N, T, 4)``: ``mu1 = 0.25 − ‖x‖``, ``mu2 = 10(0.3² − θ²) − 2θθ̇``."""
    N, T, _ = D.shape
    X = np.array(X0, dtype=np.float64)
    h1 = np.empty((T + 1, N))
    h2 = np.empty((T + 1, N))
    left = np.zeros(N, dtype=bool)

    def sample(k: int, X: np.ndarray) -> None:
        h1[k] = 0.25 - np.sqrt(np.sum(X * X, axis=1))
        th, w = X[:, 2], X[:, 3]
        h2[k] = 10.0 * (0.09 - th * th) - 2.0 * th * w
        left[((X < lo) | (X > hi)).any(axis=1)] = True

    sample(0, X)
    h = 0.5 * dt
    for k in range(T):
        d = D[:, k]
        k1 = f(X) + d
        k2 = f(X + h * k1) + d
        k3 = f(X + h * k2) + d
        k4 = f(X + dt * k3) + d
        X = X + dt / 6.0 * (k1 + 2.0 * (k2 + k3) + k4)
        sample(k + 1, X)
    rho_f, rho_g = h1.max(axis=0), h2.min(axis=0)
    return np.minimum(rho_f, rho_g), rho_f, rho_g, left


def yardstick(K: np.ndarray, repeats: int = 20, trials: int = 1000, seed: int = 0) -> float:
    """Seconds for ``repeats`` runs of :func:`monte_carlo` on ``trials`` Segway trials (2 s,
    dt = 0.01, a fixed random table at δ = 0.5): a measure of this machine's speed, to divide
    end-to-end times by."""
    rng = np.random.default_rng(seed)
    X0 = rng.uniform(-0.025, 0.025, (trials, 4))
    D = rng.normal(size=(trials, 200, 4))
    D *= 0.5 / np.linalg.norm(D, axis=2, keepdims=True)
    f = segway_closed_loop(K)
    lo, hi = np.array([-1.0, -1.0, -0.4, -1.5]), np.array([1.0, 1.0, 0.4, 1.5])
    t0 = time.perf_counter()
    for _ in range(repeats):
        monte_carlo(f, X0, D, 0.01, lo, hi)
    return time.perf_counter() - t0
