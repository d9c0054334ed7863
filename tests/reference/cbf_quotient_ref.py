"""Plain-numpy references for the paper's δ⁰ quotient (no stlc code).

* :func:`quotient`: q(x) = (∇h·f + α(h))/‖∇h‖ at one point, written out;
* :func:`table`: U[b, g] = min over points of q_b(x; γ_g), a loop over points and γ;
* :func:`segway_f_cl`: the closed loop of ``models/segway.yaml`` (reduced Segway, LQR with
  Q = I, R = 1) from its equations: the linearisation at the upright equilibrium by central
  differences, the gain K = R⁻¹BᵀP from scipy's CARE, u = −Kx.
"""

from __future__ import annotations

import math

import numpy as np


def quotient(grad_h: np.ndarray, f: np.ndarray, h: float, alpha: float) -> float:
    """(∇h·f + α)/‖∇h‖ with α = α(h(x)) given, by explicit sums."""
    num = sum(float(g) * float(v) for g, v in zip(grad_h, f)) + float(alpha)
    nrm = math.sqrt(sum(float(g) ** 2 for g in grad_h))
    return num / nrm


def table(D: np.ndarray, H: np.ndarray, A: np.ndarray, gammas) -> np.ndarray:
    """U[b, g] = min_j D[b, j] + γ_g H[b, j] + A[b, j], one point at a time."""
    nb, m = D.shape
    out = np.full((nb, len(gammas)), math.inf)
    for b in range(nb):
        for gi, g in enumerate(gammas):
            for j in range(m):
                v = D[b, j] + g * H[b, j] + A[b, j]
                if v < out[b, gi]:
                    out[b, gi] = v
    return out


def segway_open_loop(x: np.ndarray, u: float) -> np.ndarray:
    """ẋ of models/segway.yaml at the state (x, v, θ, θ̇) and input u."""
    _, v, th, dth = (float(s) for s in x)
    c, s = math.cos(th), math.sin(th)
    dv = (c * (-1.8 * u + 11.5 * v + 9.8 * s) - 10.9 * u + 68.4 * v - 1.2 * dth ** 2 * s) / (c - 24.7)
    ddth = ((9.3 * u - 58.8 * v) * c + 38.6 * u - 243.5 * v - s * (208.3 + dth ** 2 * c)) / (c ** 2 - 24.7)
    return np.array([v, dv, dth, ddth])


def segway_lqr_gain() -> np.ndarray:
    """K of the LQR (Q = I₄, R = 1) on the linearisation at x = 0, u = 0 (central differences)."""
    from scipy.linalg import solve_continuous_are

    e = 1e-6
    A = np.zeros((4, 4))
    for i in range(4):
        d = np.zeros(4)
        d[i] = e
        A[:, i] = (segway_open_loop(d, 0.0) - segway_open_loop(-d, 0.0)) / (2 * e)
    B = ((segway_open_loop(np.zeros(4), e) - segway_open_loop(np.zeros(4), -e)) / (2 * e)).reshape(4, 1)
    P = solve_continuous_are(A, B, np.eye(4), np.eye(1))
    return (B.T @ P).reshape(4)


def segway_f_cl(x: np.ndarray) -> np.ndarray:
    K = segway_lqr_gain()
    return segway_open_loop(x, float(-K @ np.asarray(x, float)))
