"""Controllers: LQR, a linear gain, an expression law, and input saturation.

Conventions (the same for every controller type):

* the control law is ``u = k(x)``; LQR and the linear gain use
  ``k(x) = u_eq - K (x - x_eq)``  (so LQR's K is ``R⁻¹ Bᵀ P`` and the closed loop is
  ``A - B K``; for the Segway of Gurriet et al. this gives ``K ≈ [-1, -13.825, -18.565, -6.676]``,
  the values quoted in issue 3);
* input bounds saturate the law: ``sat(u)_i = clip(u_i, lo_i, hi_i) = min(max(u_i, lo_i), hi_i)``;
* LQR minimises ``∫ (x-x_eq)ᵀ Q (x-x_eq) + (u-u_eq)ᵀ R (u-u_eq) dt`` for the linearisation
  ``ẋ ≈ A (x-x_eq) + B (u-u_eq)`` at the equilibrium, through the CARE

      Aᵀ P + P A - P B R⁻¹ Bᵀ P + Q = 0,

  solved with :func:`scipy.linalg.solve_continuous_are`;
* for every other controller, ``P`` is the Lyapunov matrix of the closed-loop linearisation
  ``A_cl``: ``A_clᵀ P + P A_cl = -I`` when ``A_cl`` is Hurwitz, else ``None``.  (LQR's Riccati P
  is itself a Lyapunov matrix: ``A_clᵀ P + P A_cl = -(Q + Kᵀ R K)``.)

Everything here is numpy/scipy only; the symbolic linearisation lives in :mod:`stlc.symbolic`.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..errors import ModelError
from ..spec import ir

#: Hurwitz test: every eigenvalue has real part below -HURWITZ_TOL.
HURWITZ_TOL = 1e-9


def is_hurwitz(A: np.ndarray) -> bool:
    """True when every eigenvalue λ of A has Re λ < 0 (with a tiny tolerance)."""
    if A.size == 0:
        return True
    return bool(np.all(np.linalg.eigvals(A).real < -HURWITZ_TOL))


def uncontrollable_modes(A: np.ndarray, B: np.ndarray, *, tol: float = 1e-8) -> list[complex]:
    """Eigenvalues λ of A with Re λ ≥ 0 that fail the PBH test rank [A - λI, B] = n.

    (A, B) is stabilisable exactly when this list is empty (Hautus test).
    """
    n = A.shape[0]
    bad: list[complex] = []
    for lam in np.linalg.eigvals(A):
        if lam.real < -HURWITZ_TOL:
            continue
        M = np.hstack([A - lam * np.eye(n), B.astype(complex)])
        s = np.linalg.svd(M, compute_uv=False)
        scale = max(1.0, float(np.abs(M).max()))
        if int(np.sum(s > tol * scale)) < n:
            bad.append(complex(lam))
    return bad


def _fmt_eig(lams: Sequence[complex]) -> str:
    out = []
    for lam in lams:
        if abs(lam.imag) < 1e-12:
            out.append(f"{lam.real:.4g}")
        else:
            out.append(f"{lam.real:.4g}{lam.imag:+.4g}j")
    return ", ".join(out)


def lqr(
    A: np.ndarray,
    B: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    *,
    where: str,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """LQR gain for ``ẋ = A x + B u``: returns ``(K, P, eig(A - B K))`` with ``K = R⁻¹ Bᵀ P``.

    Raises :class:`ModelError` (naming ``where``, e.g. ``segway.yaml: controller``) when Q is
    not symmetric positive semidefinite, R not symmetric positive definite, (A, B) is not
    stabilisable, (Q, A) has an unobservable mode on the imaginary axis, or the CARE solver fails.
    """
    import scipy.linalg

    n, m = B.shape
    if not np.allclose(Q, Q.T, atol=1e-12):
        raise ModelError("controller.Q is not symmetric", where=where)
    if not np.allclose(R, R.T, atol=1e-12):
        raise ModelError("controller.R is not symmetric", where=where)
    if np.linalg.eigvalsh(Q).min() < -1e-12:
        raise ModelError("controller.Q is not positive semidefinite", where=where,
                         hint="LQR needs Q = Qᵀ ⪰ 0, e.g. a diagonal of non-negative weights")
    if np.linalg.eigvalsh(R).min() <= 0:
        raise ModelError("controller.R is not positive definite", where=where,
                         hint="LQR needs R = Rᵀ ≻ 0, e.g. a diagonal of positive weights")
    bad = uncontrollable_modes(A, B)
    if bad:
        raise ModelError(
            "controller: the linearisation (A, B) at the equilibrium is not stabilisable; "
            f"uncontrollable unstable mode(s) λ = {_fmt_eig(bad)}",
            where=where,
            hint="no linear feedback can stabilise these modes: check which states the inputs "
            "reach in 'dynamics', or choose another equilibrium",
        )
    # (Q, A) detectability on the imaginary axis: needed for a stabilising CARE solution.
    Qh = scipy.linalg.sqrtm(Q).real if n else Q
    bad_q = uncontrollable_modes(A.T, Qh.T)
    bad_q = [lam for lam in bad_q if abs(lam.real) <= 1e-9]
    if bad_q:
        raise ModelError(
            f"controller.Q leaves mode(s) λ = {_fmt_eig(bad_q)} on the imaginary axis unweighted",
            where=where,
            hint="give those states a positive weight in Q",
        )
    try:
        P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ModelError(f"controller: the Riccati equation has no stabilising solution ({exc})",
                         where=where) from None
    K = np.linalg.solve(R, B.T @ P)
    Acl = A - B @ K
    eig = np.linalg.eigvals(Acl)
    if not np.all(np.isfinite(P)) or not is_hurwitz(Acl):
        raise ModelError(
            f"controller: LQR did not stabilise the linearisation (eigenvalues {_fmt_eig(eig)})",
            where=where,
        )
    P = 0.5 * (P + P.T)
    return K, P, eig


def lyapunov_P(Acl: np.ndarray) -> np.ndarray | None:
    """P = Pᵀ ≻ 0 with ``A_clᵀ P + P A_cl = -I`` when A_cl is Hurwitz, else None."""
    import scipy.linalg

    if Acl.size == 0 or not is_hurwitz(Acl):
        return None
    n = Acl.shape[0]
    P = scipy.linalg.solve_continuous_lyapunov(Acl.T, -np.eye(n))
    return 0.5 * (P + P.T)


def linear_law(
    K: np.ndarray,
    state_names: Sequence[str],
    x_eq: Sequence[float],
    u_eq: Sequence[float],
) -> tuple[ir.Expr, ...]:
    """The IR of ``u_i = u_eq_i - Σ_j K_ij (x_j - x_eq_j)``, one expression per input.

    Zero gains are dropped and a zero offset is not written, so the law reads like the formula.
    """
    laws: list[ir.Expr] = []
    for i in range(K.shape[0]):
        acc: ir.Expr | None = None
        if u_eq[i] != 0.0:
            acc = ir.Num(float(u_eq[i]))
        for j, name in enumerate(state_names):
            k = float(K[i, j])
            if k == 0.0:
                continue
            dx: ir.Expr = ir.Var(name)
            if x_eq[j] != 0.0:
                dx = ir.BinOp("-", dx, ir.Num(float(x_eq[j])))
            term = ir.BinOp("*", ir.Num(abs(k)), dx)
            if acc is None:
                acc = ir.mk_neg(term) if k > 0 else term
            else:
                acc = ir.BinOp("-" if k > 0 else "+", acc, term)
        laws.append(acc if acc is not None else ir.Num(0.0))
    return tuple(laws)


def saturate(law: ir.Expr, lo: float | None, hi: float | None) -> ir.Expr:
    """The IR of ``clip(law, lo, hi) = min(max(law, lo), hi)`` (a missing bound is not applied)."""
    out = law
    if lo is not None:
        out = ir.Call("max", (out, ir.Num(float(lo))))
    if hi is not None:
        out = ir.Call("min", (out, ir.Num(float(hi))))
    return out


def clip(u: np.ndarray, lo: float | None, hi: float | None) -> np.ndarray:
    """Numeric saturation, elementwise: ``min(max(u, lo), hi)``."""
    return np.clip(u, -np.inf if lo is None else lo, np.inf if hi is None else hi)


def saturation_slope(u: np.ndarray, lo: float | None, hi: float | None) -> np.ndarray:
    """d sat/du on the branch the Jacobian follows: 1 where ``lo ≤ u ≤ hi`` (kinks included,
    i.e. the unsaturated side is chosen at ``u = lo`` and ``u = hi``), else 0."""
    ok = np.ones(np.shape(u), dtype=bool)
    if lo is not None:
        ok &= u >= lo
    if hi is not None:
        ok &= u <= hi
    return ok.astype(np.float64)
