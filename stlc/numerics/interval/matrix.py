"""Interval matrices: products, norm and log-norm bounds, and enclosures of ``e^{Aτ}``.

* :func:`imatmul` encloses ``{A B : A ∈ [A], B ∈ [B]}``;
* :func:`norm2_upper`, :func:`norm2_lower`, :func:`frobenius_upper` bound
  ``max`` / ``min_{J ∈ [J]} ‖J‖₂`` (magnitude-matrix, Perron and centre/radius forms);
* :func:`lognorm_upper` bounds ``max_{J ∈ [J]} μ_P(J)`` (Gershgorin and a verified
  eigenvalue bound);
* :func:`interval_matrix` encloses a matrix of expressions (a Jacobian) over boxes;
* :func:`expm_enclosure` encloses ``e^{Aτ}`` by scaling and squaring.

All use only ``+ − × / sqrt`` rounded outwards (the float ``eigh`` and power iteration only
choose where to look; their errors are bounded rigorously), so every bound is rigorous under
IEEE round-to-nearest.  The bounds are derived on each function.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from ...errors import UsageError, did_you_mean
from ...spec import ir
from .arith import _INF, Interval, IntervalResult, _as_interval, iadd, imul, isub
from .program import BoxValue, compile_interval
from .rounding import round_down, round_up, sum_up

__all__ = ["imatmul", "frobenius_upper", "norm2_upper", "norm2_lower", "LogNormBound",
           "lognorm_upper", "interval_matrix", "expm_enclosure"]


def _mat(x) -> Interval:
    if isinstance(x, Interval):
        return x
    return _as_interval(x)


def imatmul(a, b) -> Interval:
    """Rigorous enclosure of {A B : A ∈ [A], B ∈ [B]} for interval (or point) matrices of shapes
    ``(…, n, k)`` and ``(…, k, m)``: ``Σ_k`` accumulated with :func:`imul` and :func:`iadd`."""
    A, B = _mat(a), _mat(b)
    k = A.lo.shape[-1]
    if B.lo.shape[-2] != k:
        raise UsageError(f"imatmul: inner dimensions {k} and {B.lo.shape[-2]} differ")
    acc = None
    for j in range(k):
        alo = A.lo[..., :, j:j + 1]
        aj = Interval(alo, alo if A.lo is A.hi else A.hi[..., :, j:j + 1])
        blo = B.lo[..., j:j + 1, :]
        bj = Interval(blo, blo if B.lo is B.hi else B.hi[..., j:j + 1, :])
        p = imul(aj, bj)
        acc = p if acc is None else iadd(acc, p)
    return acc  # type: ignore[return-value]


def _magnitude(lo: NDArray, hi: NDArray) -> NDArray:
    """|[J]| = max(|lo|, |hi|) entrywise (exact)."""
    return np.maximum(np.abs(lo), np.abs(hi))


def norm2_lower(jlo: NDArray, jhi: NDArray) -> NDArray:
    """A rigorous lower bound on ``min_{J ∈ [jlo, jhi]} ‖J‖₂`` for matrices ``(…, n, m)``.

    Every entry satisfies ``|J_ij| ≥ mig_ij`` (0 if the interval holds 0, else the smaller end's
    magnitude), and ``‖J‖₂`` is at least the 2-norm of any column or row, so ``‖J‖₂ ≥ max`` of
    the column and row norms of the mignitude matrix, rounded down.  Exact for vectors and for
    point matrices with one non-zero per row or column (e.g. the identity).
    """
    jlo = np.asarray(jlo, dtype=np.float64)
    jhi = np.asarray(jhi, dtype=np.float64)
    with np.errstate(all="ignore"):
        mig = np.where((jlo <= 0) & (jhi >= 0), 0.0, np.minimum(np.abs(jlo), np.abs(jhi)))
        mig = np.where(np.isnan(mig), 0.0, mig)
        sq = np.maximum(round_down(mig * mig), 0.0)
        # a float sum of k non-negative terms is within γ_k ≤ (k+1)·2⁻⁵³ of the exact one
        kc, kr = sq.shape[-2], sq.shape[-1]
        cols = np.sqrt(np.maximum(
            round_down(np.sum(sq, axis=-2) * (1 - (kc + 2) * 2.0 ** -52)), 0.0))
        rows = np.sqrt(np.maximum(
            round_down(np.sum(sq, axis=-1) * (1 - (kr + 2) * 2.0 ** -52)), 0.0))
        out = round_down(np.maximum(cols.max(axis=-1), rows.max(axis=-1)))
    return np.maximum(out, 0.0)


def frobenius_upper(jlo: NDArray, jhi: NDArray) -> NDArray:
    """Upper bound on ‖J‖_F over the interval matrix: √(Σ |J|²ᵢⱼ) rounded up, shape ``(…)``."""
    A = _magnitude(np.asarray(jlo, float), np.asarray(jhi, float))
    with np.errstate(over="ignore"):
        sq = round_up(A * A)
    s = sum_up(sq.reshape(sq.shape[:-2] + (-1,)), -1)
    return round_up(np.sqrt(s))


def _perron_upper(A: NDArray, iters: int = 8) -> NDArray:
    """Collatz–Wielandt bound on ‖A‖₂ for a nonnegative A of shape ``(…, n, m)``.

    ‖A‖₂ is the Perron root of the nonnegative symmetric ``[[0, A], [Aᵀ, 0]]``; for any positive
    vector ``(u, w)``, ρ ≤ max(maxᵢ (A w)ᵢ/uᵢ, maxⱼ (Aᵀu)ⱼ/wⱼ).  u, w come from a few steps of
    power iteration in floating point (any positive vectors give a valid bound; good ones give
    a tight one); the products, sums and ratios of the bound are rounded up.
    """
    At = np.swapaxes(A, -1, -2)
    w = np.ones(A.shape[:-2] + (A.shape[-1], 1))
    with np.errstate(all="ignore"):
        for _ in range(iters):
            w = At @ (A @ w)
            s = np.max(w, axis=-2, keepdims=True)
            w = w / np.where(s > 0, s, 1.0)
        u = A @ w
        su = np.max(u, axis=-2, keepdims=True)
        u = u / np.where(su > 0, su, 1.0)
        u = np.maximum(u[..., 0], 1e-12)
        w = np.maximum(w[..., 0], 1e-12)
        u = np.where(np.isfinite(u), u, 1.0)
        w = np.where(np.isfinite(w), w, 1.0)
        Aw = sum_up(round_up(A * w[..., None, :]), -1)          # (…, n)
        Atu = sum_up(round_up(A * u[..., :, None]), -2)         # (…, m)
        r1 = np.max(round_up(Aw / u), axis=-1)
        r2 = np.max(round_up(Atu / w), axis=-1)
    out = np.maximum(r1, r2)
    return np.where(np.isnan(out), _INF, out)


_NORM_METHODS = ("auto", "fast", "frobenius", "perron", "centre")


def _centre_radius(jlo: NDArray, jhi: NDArray) -> tuple[NDArray, NDArray]:
    """A float centre J_c and a radius J_r with [jlo, jhi] ⊆ [J_c − J_r, J_c + J_r] exactly."""
    with np.errstate(all="ignore"):
        jc = 0.5 * jlo + 0.5 * jhi
        jc = np.where(np.isfinite(jc), jc, 0.0)
        jr = np.maximum(round_up(jhi - jc), round_up(jc - jlo))
    return jc, jr


def _centre_norm_upper(jlo: NDArray, jhi: NDArray) -> NDArray:
    """‖J‖₂ ≤ ‖J_c‖₂ + ‖J_r‖₂ with ‖J_c‖₂² = λ_max(J_cᵀJ_c) bounded by :func:`_eig_upper` on an
    interval enclosure of J_cᵀJ_c, and ‖J_r‖₂ by the Perron bound.  Tight for narrow boxes."""
    jc, jr = _centre_radius(jlo, jhi)
    jct = np.swapaxes(jc, -1, -2)
    gram = imatmul(Interval(jct, jct), Interval(jc, jc))
    lam = np.maximum(_eig_upper(gram), 0.0)
    with np.errstate(all="ignore"):
        out = round_up(round_up(np.sqrt(lam)) + _perron_upper(jr))
    return np.where(np.isnan(out), _INF, out)


def norm2_upper(jlo: NDArray, jhi: NDArray, *, method: str = "auto") -> NDArray:
    """Sound upper bound on ``max_{J ∈ [jlo, jhi]} ‖J‖₂`` for interval matrices ``(…, n, m)``.

    With the magnitude matrix ``|[J]| = max(|lo|, |hi|)``: ``‖J‖₂ ≤ ‖ |J| ‖₂ ≤ ‖ |[J]| ‖₂``
    (the spectral norm is monotone on nonnegative matrices) ``≤ ‖ |[J]| ‖_F``.  These are not
    tight even for a point matrix with entries of mixed signs, so there is also the centre form
    ``‖J‖₂ ≤ ‖J_c‖₂ + ‖J_r‖₂`` (:func:`_centre_norm_upper`).  ``method``: ``"frobenius"``,
    ``"perron"`` (Collatz–Wielandt bound on ‖ |[J]| ‖₂), ``"centre"``, ``"fast"`` (min of
    frobenius and perron) or ``"auto"`` (min of all three; uses a batched ``eigh``).  All are
    rigorous.
    """
    jlo = np.asarray(jlo, float)
    jhi = np.asarray(jhi, float)
    if method not in _NORM_METHODS:
        raise UsageError(f"unknown norm2_upper method '{method}'",
                         hint=did_you_mean(method, _NORM_METHODS, what="methods"))
    if method == "frobenius":
        return frobenius_upper(jlo, jhi)
    if method == "centre":
        return _centre_norm_upper(jlo, jhi)
    p = _perron_upper(_magnitude(jlo, jhi))
    if method == "perron":
        return p
    out = np.minimum(p, frobenius_upper(jlo, jhi))
    if method == "auto":
        out = np.minimum(out, _centre_norm_upper(jlo, jhi))
    return out


@dataclass(frozen=True)
class LogNormBound:
    """Sound upper bounds on ``max_{J ∈ [J]} μ_P(J)``: ``upper = min(eig, gershgorin)``."""

    upper: NDArray[np.float64]
    eig: NDArray[np.float64]
    gershgorin: NDArray[np.float64]


def _sym(b: Interval) -> Interval:
    bt = Interval(np.swapaxes(b.lo, -1, -2), np.swapaxes(b.hi, -1, -2))
    s = iadd(b, bt)
    return Interval(round_down(0.5 * s.lo), round_up(0.5 * s.hi))


def _gershgorin_upper(c: Interval) -> NDArray:
    """max_i (c_ii + Σ_{j≠i} |c_ij|) over the interval symmetric matrix, rounded up."""
    n = c.lo.shape[-1]
    mag = _magnitude(c.lo, c.hi)
    idx = np.arange(n)
    mag[..., idx, idx] = c.hi[..., idx, idx]
    return np.max(sum_up(mag, -1), axis=-1)


def _eig_upper(c: Interval) -> NDArray:
    """Rigorous λ_max bound for every symmetric matrix in the interval matrix [C].

    C = C_m + D with C_m = mid[C], |D| ≤ C_r, so λ_max(C) ≤ λ_max(C_m) + ‖C_r‖₂ (Weyl).  With
    the float eigendecomposition C_m ≈ V diag(w) Vᵀ: λ_max(C_m) ≤ λ_max(V diag(w) Vᵀ) + ‖R‖₂
    with R = C_m − V diag(w) Vᵀ enclosed by interval products; by Ostrowski's theorem
    λ_k(V diag(w) Vᵀ) = θ_k w_k with θ_k ∈ [1 − η, 1 + η], η ≥ ‖VᵀV − I‖₂ (enclosed likewise),
    so λ_max(V diag(w) Vᵀ) ≤ w_max (1 + η) if w_max ≥ 0, else w_max (1 − η).
    """
    n = c.lo.shape[-1]
    with np.errstate(all="ignore"):
        cm = 0.5 * c.lo + 0.5 * c.hi
        cm = 0.5 * (cm + np.swapaxes(cm, -1, -2))  # exactly symmetric
        cr = np.maximum(round_up(c.hi - cm), round_up(cm - c.lo))
        finite = np.isfinite(cm).all(axis=(-2, -1)) & np.isfinite(cr).all(axis=(-2, -1))
        cm_safe = np.where(finite[..., None, None], cm, 0.0)
        w, V = np.linalg.eigh(cm_safe)
        Vi = Interval(V, V)
        wv = w[..., None, :]
        VW = imul(Vi, Interval(wv, wv))
        Vt = np.swapaxes(V, -1, -2)
        VT = Interval(Vt, Vt)
        rec = imatmul(VW, VT)
        R = isub(Interval(cm_safe, cm_safe), rec)
        r_norm = frobenius_upper(R.lo, R.hi)  # a margin of order 1e-15: Frobenius is enough
        E = imatmul(VT, Vi)
        eye = np.eye(n)
        E = isub(E, Interval(eye, eye))
        eta = frobenius_upper(E.lo, E.hi)
        wmax = w[..., -1]
        top = np.where(wmax >= 0, round_up(wmax * round_up(1.0 + eta)),
                       round_up(wmax * round_down(1.0 - eta)))
        cr_norm = _perron_upper(cr)
        out = round_up(round_up(top + r_norm) + cr_norm)
        out = np.where(finite & (eta < 0.5), out, _INF)
    return out


def lognorm_upper(jlo: NDArray, jhi: NDArray, T: NDArray | None = None) -> LogNormBound:
    """Sound upper bounds on ``max_{J ∈ [jlo, jhi]} μ_P(J)``, ``μ_P(J) = λ_max(sym(T J T⁻¹))``
    with ``P = TᵀT`` (T = identity: the 2-norm log-norm μ₂).  Shapes ``(…, n, n)`` → ``(…)``.

    Let S = fl(T⁻¹) and E = T⁻¹ − S.  Then T J T⁻¹ = T J S + T J E and, μ being subadditive with
    μ(X) ≤ ‖X‖₂,  μ_P(J) ≤ λ_max(sym(T J S)) + ‖T‖₂ ‖J‖₂ ‖E‖₂.  With R₀ ⊇ I − T S enclosed and
    ρ ≥ ‖R₀‖₂ < 1:  T⁻¹ = S (I − R₀)⁻¹, so ‖E‖₂ ≤ ‖S‖₂ ρ / (1 − ρ).  ``T [J] S`` is enclosed by
    interval products; its symmetric part [C] then gets two rigorous λ_max bounds:

    * ``gershgorin``: max_i (C̄_ii + Σ_{j≠i} |C|_ij);
    * ``eig``: the centre/radius form λ_max(C_m) + ‖C_r‖₂ — the interval version of
      ``λ_max(sym(T J_c T⁻¹)) + ‖ |T| J_r |T⁻¹| ‖₂`` — with λ_max(C_m) from ``eigh`` plus a
      verified error bound (see :func:`_eig_upper`).
    """
    J = Interval(np.asarray(jlo, float), np.asarray(jhi, float))
    n = J.lo.shape[-1]
    if J.lo.shape[-2] != n:
        raise UsageError("lognorm_upper needs square matrices")
    extra = 0.0
    if T is None:
        C = _sym(J)
    else:
        T = np.asarray(T, float)
        if T.shape != (n, n):
            raise UsageError(f"the metric factor T must be {n}x{n}, got {T.shape}")
        try:
            S = np.linalg.inv(T)
        except np.linalg.LinAlgError:
            raise UsageError("the metric factor T is singular") from None
        eye = np.eye(n)
        R0 = isub(Interval(eye, eye), imatmul(T, S))
        rho = float(norm2_upper(R0.lo, R0.hi, method="fast"))
        if not rho < 0.5:
            raise UsageError("the metric factor T is too ill-conditioned for a verified inverse",
                             hint="rescale P or use a better conditioned metric")
        e_inv = float(round_up(round_up(float(norm2_upper(S, S)) * rho) / round_down(1.0 - rho)))
        t_norm = float(norm2_upper(T, T))
        extra = round_up(round_up(t_norm * norm2_upper(J.lo, J.hi, method="fast")) * e_inv)
        C = _sym(imatmul(imatmul(T, J), S))
    g = round_up(_gershgorin_upper(C) + extra)
    e = round_up(_eig_upper(C) + extra)
    return LogNormBound(upper=np.minimum(g, e), eig=e, gershgorin=g)


def interval_matrix(exprs: Sequence[Sequence[ir.Expr]], boxes: Mapping[str, BoxValue]
                    ) -> IntervalResult:
    """Enclose a matrix of expressions (e.g. a Jacobian) over the boxes in one compiled program:
    ``lo, hi`` of shape ``(M, n, m)`` and ``ok`` of shape ``(M,)`` (all entries defined)."""
    rows = [list(r) for r in exprs]
    if not rows or not rows[0]:
        raise UsageError("interval_matrix needs a non-empty matrix of expressions")
    m = len(rows[0])
    if any(len(r) != m for r in rows):
        raise UsageError("interval_matrix: rows of different lengths")
    flat = [e for r in rows for e in r]
    prog = compile_interval(*flat)
    res = prog.evaluate(boxes)
    lo = np.stack([r.lo for r in res], axis=-1)
    hi = np.stack([r.hi for r in res], axis=-1)
    ok = np.logical_and.reduce([r.ok for r in res]) if res else np.ones(lo.shape[:-1], bool)
    shape = lo.shape[:-1] + (len(rows), m)
    return IntervalResult(lo.reshape(shape), hi.reshape(shape), ok)


def expm_enclosure(A: NDArray, taus: NDArray, *, order: int = 16) -> Interval:
    """Rigorous enclosures of ``e^{A τ}`` for a float matrix ``A`` (n, n) and times ``τ ≥ 0``
    (N,): an :class:`Interval` of shape ``(N, n, n)`` with ``e^{Aτ_k} ∈ [lo[k], hi[k]]``.  A
    batch of matrices ``A`` (N, n, n) with times (N,) (or one time) gives ``e^{A_k τ_k}``.

    Scaling and squaring in interval arithmetic.  With ``X = Aτ/2^s`` enclosed by outward
    rounding and ``s`` chosen so that ``ν ≥ ‖X‖_∞`` is at most 1/2,

        e^X = Σ_{m=0}^{K} X^m/m! + R,    ‖R‖_∞ ≤ ν^{K+1}/(K+1)! · 1/(1 − ν/(K+2))

    (the tail of the exponential series, bounded by a geometric series); the polynomial is
    evaluated by Horner's rule with :func:`imatmul` (so it encloses the polynomial at every
    X of the enclosure) and every entry is widened by the tail bound (``|R_ij| ≤ ‖R‖_∞``).
    Then ``e^{Aτ} = (e^X)^{2^s}`` by ``s`` interval squarings.  All operations are ``+ − × /``
    rounded outwards, so the enclosure is rigorous under IEEE round-to-nearest.
    """
    A = np.asarray(A, dtype=np.float64)
    taus = np.asarray(taus, dtype=np.float64).reshape(-1)
    if A.ndim == 3 and A.shape[1] == A.shape[2] and (A.shape[0] == taus.shape[0] or taus.shape[0] == 1):
        taus = np.broadcast_to(taus, (A.shape[0],))     # a batch: e^{A_k τ_k}
    elif A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise UsageError(f"expm_enclosure needs a square matrix, got shape {A.shape}")
    if np.any(~np.isfinite(A)) or np.any(~np.isfinite(taus)) or np.any(taus < 0):
        raise UsageError("expm_enclosure needs a finite matrix and finite times τ ≥ 0")
    n = A.shape[-1]
    N = taus.shape[0]
    X = imul(_as_interval(np.broadcast_to(A, (N, n, n)).copy()),
             _as_interval(np.broadcast_to(taus[:, None, None], (N, n, n)).copy()))
    nu = np.max(sum_up(_magnitude(X.lo, X.hi), -1), axis=-1)            # ≥ ‖X‖_∞, (N,)
    with np.errstate(divide="ignore"):
        s = np.where(nu > 0.5, np.ceil(np.log2(np.where(nu > 0, nu, 1.0) / 0.5)), 0.0).astype(int)
    # dividing by 2^s is exact unless it underflows; round outwards anyway
    X = Interval(round_down(np.ldexp(X.lo, -s[:, None, None])),
                 round_up(np.ldexp(X.hi, -s[:, None, None])))
    nu = round_up(np.ldexp(nu, -s))
    while np.any(nu > 0.5):                      # log2 rounding may leave a hair above 1/2
        bump = nu > 0.5
        s = s + bump
        X = Interval(round_down(np.where(bump[:, None, None], X.lo / 2, X.lo)),
                     round_up(np.where(bump[:, None, None], X.hi / 2, X.hi)))
        nu = round_up(np.where(bump, nu / 2, nu))
    eye = np.broadcast_to(np.eye(n), (N, n, n))
    T = _as_interval(eye.copy())
    for m in range(order, 0, -1):                # T ← I + X·T/m
        P = imatmul(X, T)
        T = Interval(round_down(eye + round_down(P.lo / m)), round_up(eye + round_up(P.hi / m)))
    # tail: ν^{K+1}/(K+1)! / (1 − ν/(K+2)), rounded up
    tail = np.ones(N)
    for m in range(1, order + 2):
        tail = round_up(round_up(tail * nu) / m)
    tail = round_up(tail / round_down(1.0 - round_up(nu / (order + 2))))
    E = Interval(round_down(T.lo - tail[:, None, None]), round_up(T.hi + tail[:, None, None]))
    for j in range(int(s.max()) if N else 0):
        sel = s > j
        if not np.any(sel):
            break
        sq = imatmul(Interval(E.lo[sel], E.hi[sel]), Interval(E.lo[sel], E.hi[sel]))
        lo, hi = E.lo.copy(), E.hi.copy()
        lo[sel], hi[sel] = sq.lo, sq.hi
        E = Interval(lo, hi)
    return E
