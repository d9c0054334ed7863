"""A reach tube by linearisation along a reference trajectory (δ¹, ``tvlin``).

The linearised tube of :mod:`stlc.certify.linearised` linearises once, at the equilibrium x*:
its remainder ``f_cl(x) − A(x − x*)`` grows with the distance between the tube and x*, so on a
nonlinear loop that starts far from x* (a saturated transient, a swing-up, a reach task) the
tube is wide long before the trajectory is near x*.  This module linearises along the
trajectory instead.

**Reference.**  From the centre c of X₀'s box (or of a cell of a paving) a reference y(t) is
computed by an adaptive integrator, evaluated on a fine grid (``SUB`` nodes per tube step) and
taken as the *polyline* through its nodes; nothing about y needs to be accurate, only known
exactly.  On each segment
the polyline has the slope s_j, and

    ẏ(t) = f_cl(y(t)) + η(t),     |η(t)| ≤ η̂_k = max_j max_{F ∈ [f_cl](hull(y_j, y_{j+1}))} |s_j − F|

componentwise over the segments j of tube step k (interval arithmetic, slopes enclosed with
outward rounding): the defect of the polyline, bounded rigorously.  The polyline stays in the
box hull Y_k of the nodes of step k.

**Deviation.**  A disturbed trajectory ``ẋ = f_cl(x) + d``, ``‖d‖₂ ≤ δ``, from x₀ ∈ X₀ has the
deviation e = x − y with

    ė = A(t) e + q(t) − η(t) + d(t),     q = f_cl(y + e) − f_cl(y) − A(t) e,

where A(t) = A_k on step k is a float matrix, ``Df_cl`` at the reference's midpoint in the step
(any matrix is sound; this one makes q small).  By the mean value theorem along the segment
from y(t) to y(t) + e(t) (with the saturation slopes of a clipped law in their Clarke hull,
:class:`stlc.certify.sound.SaturationSlopes`)
``|q| ≤ |[Df_cl](Y_k + E⁰_k) − A_k| · β_k``, where E_k is the deviation's box on step k,
E⁰_k its hull with 0 and β_k ≥ |e| on it.  With Φ(t, s) the transition matrix of ė = A(t)e,

    e(t) = Φ(t, 0) e₀ + ∫₀ᵗ Φ(t, s) (q(s) − η(s) + d(s)) ds,     e₀ = x₀ − c.

**Enclosures.**  For t in step k and s in step m < k, Φ(t, s) = e^{A_k(t − t_k)} Φ(t_k, t_{m+1})
e^{A_m(t_{m+1} − s)}, and Φ(t, s) = e^{A_k(t − s)} for m = k.  So entrywise |Φ(t, s)| ≤ U(k, m)
with

    U(k, m) = S_k · |[Φ(t_k, t_{m+1})]| · S_m   (m < k),     U(k, k) = S_k,

* ``[Φ(t_k, t_{m+1})]`` the interval product of the step exponentials ``[e^{A_j h_j}]``
  (:func:`stlc.numerics.interval.expm_enclosure`), accumulated step by step;
* ``S_k ≥ |e^{A_k σ}|`` for every σ ∈ [0, h']: σ lies in a piece [σ_p, σ_p + h'/P] of the step
  and ``|e^{A_k σ}| ≤ |[e^{A_k σ_p}]| · e^{|A_k| h'/P}`` (``|e^{Aτ}| ≤ e^{|A|τ}``, compare the
  series), so a step costs ``‖A‖h'/P`` relatively, not ``‖A‖h'``.

Then, componentwise on step k,

    e(t) ∈ L_k ± r_k,    r_k = δ Σ_{m ≤ k} h' ρ(k, m) + Σ_{m ≤ k} h' U(k, m) (q̂_m + η̂_m),

* ``ρ(k, m)_i = ‖row_i U(k, m)‖₂ ≥ ‖row_i Φ(t, s)‖₂`` (Cauchy–Schwarz against ‖d‖₂ ≤ δ); under a
  disturbance channel (d ∈ ℝᵐ entering as B_d d, ‖d‖_p ≤ δ) ``‖row_i U(k, m) |B_d|‖_q`` instead
  (Hölder, q the dual exponent);
* ``L_k ∋ Φ(t, 0) e₀`` for t in step k and e₀ in X₀'s box minus c: with P_k = [Φ(t_k, 0)] e₀
  (an interval matrix–vector product), ``e^{A_k σ} P_k`` over each piece p of the step lies in
  ``[e^{A_k σ_p}] (P_k ± (e^{|A_k| h'/P} − I)|P_k|)``; L_k is the hull over the pieces.

**The tube is proved by the first-exit argument** of the linearised module: given radii r_k,
bound q on the boxes ``E_k = L_k ± r_k`` and compute r'_k; if r'_k < r_k for every k the
trajectory never leaves ``y(t) + E(t)``: at the first time t* it would, every bound used holds
on [0, t*], so e(t*) ∈ L_k ± r'_k, strictly inside E_k — a contradiction.  r comes from the
monotone iteration ``r ← max(r, 1.02 r')``.  Every box ``Y_k + E_k`` must lie in the domain X
and every interval evaluation be defined on it.

**Robustness** is that of :class:`stlc.certify.linearised.TubeRobustness` on the boxes
``Y_k + L_k ± r'_k`` (each holds x(t) on the whole step), and the certified δ is the largest
that :func:`stlc.certify.linearised.largest_delta` verifies.  A paving of X₀
(:mod:`stlc.certify.paving`) gives each cell its own reference from its own centre.

**Rounding.**  Exponentials, products, sums and boxes are rounded outwards; the sums of
non-negative products over (m, j) computed by a contraction are multiplied by
``1 + 4(Nn + 2)u``, which exceeds the relative error of any summation order of Nn + 1 terms, and
rounded up.  The polyline's node times are floats, and its slopes are enclosed with the
rounding of the subtraction and the division.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..numerics import interval as iv
from ..spec import ir
from .linearised import LinearisedOptions, Tube, _TubeProof, interval_ends
from .sound import SaturationSlopes

_U = 2.0 ** -53
_TINY = 1e-290

#: reference nodes per tube step (the polyline's defect shrinks with its segment)
SUB = 8
#: pieces per tube step in the enclosures of e^{A_k σ}, σ ∈ [0, h]
PIECES = 8
#: memory of U(k, m): at most this many bytes, else the method declines (it says so)
MAX_BYTES = 400 * 2 ** 20


class _TVContext(_TubeProof):
    """Everything that does not depend on δ, for one initial box: the reference, the A_k, the
    enclosures U(k, m), ρ and the linear part.  Same interface as the linearised module's
    context (``times``, ``names``, ``extra``, ``_boxes``, ``tube``, ``set_initial``), so
    :func:`largest_delta`, :class:`TubeRobustness` and the paving use it unchanged."""

    def __init__(self, task, b: float, opts: LinearisedOptions, *, points: tuple[float, ...] | None = None,
                 initial: tuple[NDArray, NDArray] | None = None):
        K = task.kernels
        self.task = task
        self.names = task.state_names
        self.n = len(self.names)
        self.domain = task.domain
        self.opts = opts
        self.b = float(b)
        self.points = tuple(points) if points is not None else (b,)
        self.extra = SaturationSlopes(K.saturation, dict(getattr(task.model, "parameters", ()) or ()))
        self.f = K.f_cl
        self.jac = K.jac_f_cl
        self.fprog = iv.compile_interval(*K.f_cl_expr)
        self.jprog = iv.compile_interval(*[e for row in K.jac_f_cl_expr for e in row])
        self.lit_progs: dict = {}
        self.evaluations = 0
        from .sets import initial_hull

        self.set_initial(*(initial if initial is not None else initial_hull(task)))
        if self.failed:
            raise ValueError(self.failed)

    # ------------------------------------------------------------------ setup per initial box
    def set_initial(self, lo: NDArray, hi: NDArray) -> None:
        """A new initial box (a cell of a paving): a new reference from its centre and
        everything built on it.  A box whose reference cannot be built fails every tube, with
        the reason (``failed``)."""
        self.failed = ""
        try:
            self._build(lo, hi)
        except ValueError as exc:
            self.failed = str(exc)

    def _build(self, lo: NDArray, hi: NDArray) -> None:
        from ..numerics.simulate import aligned_step

        n = self.n
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        c = 0.5 * (lo + hi)
        self.initial = (lo.copy(), hi.copy())
        self.c = c
        J0 = np.asarray(self.jac(c[None, :]), float)[0]
        if not np.all(np.isfinite(J0)):
            raise ValueError("Df_cl is not finite at the centre of X₀")
        normA = float(np.max(np.sum(np.abs(J0), axis=1)))
        # PIECES sub-points per step keep the enclosure loss at ‖A‖h/PIECES: a step PIECES/2 times
        # the linearised tube's (which loses ‖A‖h) costs half its loss
        h0 = self.opts.h or min(0.01, 0.05 * PIECES / max(normA, 1e-12))
        h = aligned_step(self.points + (self.b,), h0) if self.b > 0 else h0
        if h is None:
            raise ValueError("the interval ends " + ", ".join(f"{p:g}" for p in sorted(set(self.points)))
                             + f" have no common step near {h0:g}")
        N = int(round(self.b / h))
        N1 = N + 1                                       # steps 0..N, step k = [t_k, t_k + h]
        need = 8.0 * N1 * N1 * n * n * 2
        if need > MAX_BYTES:
            raise ValueError(f"the time-varying tube needs {need / 2 ** 20:.0f} MiB for {N1:,} steps "
                             f"(limit {MAX_BYTES / 2 ** 20:.0f} MiB)")
        self.h, self.N = h, N
        T = np.arange(N1 + 1) * h                        # step ends t_0 … t_{N+1}
        self.times = T[:-1]
        steps = np.diff(T)
        hp = float(iv._up(np.max(steps)))
        self.hp = hp
        # ---- the reference polyline: RK4 from c on SUB nodes per step
        frac = np.arange(SUB) / SUB
        tn = np.append((T[:-1, None] + steps[:, None] * frac[None, :]).reshape(-1), T[-1])
        Y = _reference(self.f, c, tn)
        if not np.all(np.isfinite(Y)):
            raise ValueError("the reference trajectory from the centre of X₀ is not finite")
        self.Y = Y
        a, bnodes = Y[:-1], Y[1:]
        slo_n, shi_n = np.minimum(a, bnodes), np.maximum(a, bnodes)
        Ylo = slo_n.reshape(N1, SUB, n).min(axis=1)
        Yhi = shi_n.reshape(N1, SUB, n).max(axis=1)
        self.Ylo, self.Yhi = iv._dn(Ylo), iv._up(Yhi)
        # ---- the polyline's defect per segment, maxed per step
        dt_seg = np.diff(tn)
        tlo, thi = iv._dn(dt_seg), iv._up(dt_seg)
        diff = bnodes - a
        dlo, dhi = iv._dn(diff), iv._up(diff)
        with np.errstate(all="ignore"):
            s_lo = iv._dn(np.minimum(dlo / tlo[:, None], dlo / thi[:, None]))
            s_hi = iv._up(np.maximum(dhi / tlo[:, None], dhi / thi[:, None]))
        M = a.shape[0]
        env: dict[str, Any] = {nm: (slo_n[:, i], shi_n[:, i]) for i, nm in enumerate(self.names)}
        env.update({k: (np.full(M, u), np.full(M, v)) for k, (u, v) in self.extra.items()})
        vals = self.fprog.evaluate(env)
        eta = np.empty((M, n))
        with np.errstate(all="ignore"):
            for i, v in enumerate(vals):
                e = np.maximum(iv._up(s_hi[:, i] - v.lo), iv._up(v.hi - s_lo[:, i]))
                eta[:, i] = np.where(v.ok & np.isfinite(e), np.maximum(e, 0.0), np.inf)
        eta = eta.reshape(N1, SUB, n).max(axis=1)
        if not np.all(np.isfinite(eta)):
            k = int(np.argmax(~np.all(np.isfinite(eta), axis=1)))
            raise ValueError(f"f_cl is not defined on the reference trajectory at t = {self.times[k]:.3g}")
        self.eta = eta
        # ---- A_k at each step's midpoint node, and the enclosures
        A = np.asarray(self.jac(Y[SUB // 2::SUB][:N1]), float)
        if not np.all(np.isfinite(A)):
            raise ValueError("Df_cl is not finite on the reference trajectory")
        self.A = A
        E = iv.expm_enclosure(A, steps)                                   # e^{A_k h_k}, (N1, n, n)
        sig = np.arange(PIECES) * (hp / PIECES)
        Ep = iv.expm_enclosure(np.repeat(A, PIECES, axis=0), np.tile(sig, N1))   # e^{A_k σ_p}
        Ep = iv.Interval(Ep.lo.reshape(N1, PIECES, n, n), Ep.hi.reshape(N1, PIECES, n, n))
        # e^{|A_k| τ_P} with τ_P ≥ every piece's length (σ_p are rounded products: a margin)
        G = iv.expm_enclosure(np.abs(A), np.array([iv._up(hp / PIECES * (1 + 1e-9))])).hi
        magEp = np.maximum(np.abs(Ep.lo), np.abs(Ep.hi)).max(axis=1)                      # (N1, n, n)
        S = _matmul_up(magEp, G)                                                          # ≥ |e^{A_k σ}|
        # R[j] = Φ(t_k, t_j) for j = 0 … k, in midpoint–radius form, accumulated step by step:
        # Φ(t_{k+1}, ·) = e^{A_k h} Φ(t_k, ·) and Φ(t_{k+1}, t_{k+1}) = I
        U = np.zeros((N1, N1, n, n))
        eye = np.eye(n)
        Ec = 0.5 * (E.lo + E.hi)
        Er = iv._up(np.maximum(iv._up(E.hi - Ec), iv._up(Ec - E.lo)))
        Rc = eye[None].copy()
        Rr = np.zeros((1, n, n))
        Phi0c = np.empty((N1, n, n))
        Phi0r = np.empty((N1, n, n))
        for k in range(N1):
            if k:
                Rc, Rr = _mr_matmul(Ec[k - 1], Er[k - 1], Rc, Rr)
                Rc = np.concatenate([Rc, eye[None]])
                Rr = np.concatenate([Rr, np.zeros((1, n, n))])
                mag = iv._up(np.abs(Rc[1:]) + Rr[1:])                                  # |Φ(t_k, t_{m+1})|, m < k
                U[k, :k] = _matmul_up(_matmul_up(np.broadcast_to(S[k], mag.shape), mag), S[:k])
            U[k, k] = S[k]
            Phi0c[k], Phi0r[k] = Rc[0], Rr[0]
        if not np.all(np.isfinite(U)):
            raise ValueError("the transition matrix along the reference is not finite")
        # h'U(k, m) as one (N1·n, N1·n) matrix: row (k, i), column (m, j) — a matrix–vector
        # product per convolution
        # (exact zeros stay zero: rounded up they would be subnormal, and subnormal operands make
        # the product five times slower; tiny entries are raised to 1e-290, still upper bounds)
        Uh = np.where(U > 0, np.maximum(iv._up(U * hp), _TINY), 0.0)
        self.Uh = np.ascontiguousarray(Uh.transpose(0, 2, 1, 3).reshape(N1 * n, N1 * n))
        # ρ(k, m)_i ≥ max_{‖d‖_p ≤ 1} |(Φ(t, s) B_d d)_i|: ‖row_i U(k, m)‖₂ for the default
        # channel, else ‖row_i U(k, m) |B_d|‖_q (Hölder; :mod:`stlc.numerics.channel`)
        channel = getattr(self.task, "channel", None)
        if channel is None or channel.default:
            rho = iv._up(np.sqrt(iv._sum_up(iv._up(U * U), 3)))                       # (N1, N1, n)
        else:
            rho = channel.support_of_magnitudes(U)
        self.cum_rho = iv._sum_up(iv._up(rho * hp), 1)                                  # (N1, n)
        self.conv_factor = 1.0 + 4.0 * (N1 * n + 2) * _U
        # ---- the linear part Φ(t, 0) e₀ over each step, e₀ ∈ box − c
        V = iv.Interval(iv._dn(lo - c), iv._up(hi - c))
        Vc = 0.5 * (V.lo + V.hi)
        Vr = iv._up(np.maximum(iv._up(V.hi - Vc), iv._up(Vc - V.lo)))
        Pc, Pr = _mr_matmul(Phi0c, Phi0r, np.broadcast_to(Vc[:, None], (N1, n, 1)),
                            np.broadcast_to(Vr[:, None], (N1, n, 1)))
        Pl, Ph = iv._dn(Pc[:, :, 0] - Pr[:, :, 0]), iv._up(Pc[:, :, 0] + Pr[:, :, 0])          # (N1, n)
        magP = np.maximum(np.abs(Pl), np.abs(Ph))
        Gm = np.maximum(iv._up(G - eye), 0.0)                                            # ≥ |e^{A s} − I|
        spread = iv._sum_up(iv._up(Gm * magP[:, None, :]), 2)                             # (N1, n)
        W = iv.Interval(iv._dn(Pl - spread), iv._up(Ph + spread))                       # (N1, n)
        L = iv.imatmul(Ep, iv.Interval(W.lo[:, None, :, None], W.hi[:, None, :, None]))  # (N1, P, n, 1)
        Plo, Phi_hi = L.lo[..., 0].min(axis=1), L.hi[..., 0].max(axis=1)
        self.lin_lo, self.lin_hi = Plo, Phi_hi
        self.eta_term = self.convolve(eta)

    # ------------------------------------------------------------------ pieces
    def convolve(self, w: NDArray) -> NDArray:
        """``Σ_{m ≤ k} h' U(k, m) w_m`` per step k (an upper bound), w ≥ 0 of shape (N+1, n): one
        matrix–vector product, O(N²n²)."""
        w = np.where((w > 0) & (w < _TINY), _TINY, w)
        out = (self.Uh @ w.reshape(-1)).reshape(w.shape)
        # + 1e-300 covers the underflow of products of tiny terms (≤ 2⁻¹⁰⁷⁴ each)
        return iv._up(iv._up(out * self.conv_factor) + 1e-300)

    def _boxes(self, off_lo: NDArray, off_hi: NDArray) -> tuple[NDArray, NDArray]:
        return iv._dn(self.Ylo + off_lo), iv._up(self.Yhi + off_hi)

    @property
    def centre(self) -> NDArray:
        """The reference's start (the centre of the initial box)."""
        return self.c

    def absolute(self, tube: Tube) -> tuple[NDArray, NDArray]:
        return self._boxes(tube.lo, tube.hi)

    def _base(self, delta: float) -> NDArray:
        # the disturbance's term and the reference's defect, both convolved already
        return iv._up(iv._up(self.cum_rho * delta) + self.eta_term)


def _reference(f, c: NDArray, tn: NDArray) -> NDArray:
    """The reference's nodes y(t_j) from c: an adaptive Dormand–Prince solution evaluated at the
    node times by its dense output (about a tenth of the right-hand-side calls of a fixed step
    at the node spacing).  Its accuracy is a matter of tightness only — the polyline through
    these nodes is what the tube is built on, and its defect is bounded rigorously — so a
    failed solve falls back to fixed-step RK4 on the nodes."""
    from scipy.integrate import solve_ivp

    n = c.size
    with np.errstate(all="ignore"):
        try:
            sol = solve_ivp(lambda t, y: f(y[None, :])[0], (float(tn[0]), float(tn[-1])), c, method="DOP853",
                            rtol=1e-10, atol=1e-12, dense_output=True)
            if sol.status == 0:
                Y = np.asarray(sol.sol(tn), float).T.copy()
                Y[0] = c
                if Y.shape == (tn.size, n) and np.all(np.isfinite(Y)):
                    return Y
        except (ValueError, ArithmeticError):
            pass
        Y = np.empty((tn.size, n))
        Y[0] = c
        y = c[None, :].copy()
        for j in range(tn.size - 1):
            tau = tn[j + 1] - tn[j]
            k1 = f(y)
            k2 = f(y + 0.5 * tau * k1)
            k3 = f(y + 0.5 * tau * k2)
            k4 = f(y + tau * k3)
            y = y + tau / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            Y[j + 1] = y[0]
    return Y


def _mr_matmul(Ac: NDArray, Ar: NDArray, Bc: NDArray, Br: NDArray) -> tuple[NDArray, NDArray]:
    """An enclosure ``C ± C_r`` of {AB : |A − Ac| ≤ Ar, |B − Bc| ≤ Br} (batched, midpoint–radius):
    AB − AcBc = (A − Ac)B + Ac(B − Bc), so |AB − AcBc| ≤ Ar(|Bc| + Br) + |Ac|Br, and the float
    product C = fl(AcBc) is within γ_n|Ac||Bc| of AcBc; every bound rounded up."""
    n = Ac.shape[-1]
    f = 1.0 + 4.0 * (n + 2) * _U
    C = np.matmul(Ac, Bc)
    aAc = np.abs(Ac)
    rad = np.matmul(aAc, Br) + np.matmul(Ar, iv._up(np.abs(Bc) + Br))
    err = iv._up(np.matmul(aAc, np.abs(Bc)) * f) * (4.0 * (n + 2) * _U)
    return C, iv._up(iv._up(iv._up(rad * f) + iv._up(err)) + 1e-300)


def _matmul_up(a: NDArray, b: NDArray) -> NDArray:
    """An upper bound of the product of non-negative matrices (batched): the float product times
    1 + 4(n + 2)u, rounded up."""
    n = a.shape[-1]
    return iv._up(np.matmul(a, b) * (1.0 + 4.0 * (n + 2) * _U))


def tv_context(task, formula: ir.Formula, opts: LinearisedOptions | None,
               initial: tuple[NDArray, NDArray] | None = None) -> _TVContext:
    """The tube context of ``formula`` from X₀'s proven hull (or the box ``initial``)."""
    return _TVContext(task, float(ir.horizon(formula)), opts or LinearisedOptions(), points=interval_ends(formula),
                      initial=initial)


def jacobian_is_constant(task) -> bool:
    """Is Df_cl the same matrix on the whole domain (an affine closed loop)?  Then a reference
    trajectory linearises at the same A as the equilibrium does.  Decided by an interval
    evaluation of the Jacobian over the domain's box: every entry a point interval."""
    K = task.kernels
    if K.jac_f_cl_expr is None:
        return False
    prog = iv.compile_interval(*[e for row in K.jac_f_cl_expr for e in row])
    dom = task.domain
    env: dict[str, Any] = {nm: (np.array([a]), np.array([b])) for nm, a, b in zip(task.state_names, dom.lo, dom.hi)}
    extra = SaturationSlopes(K.saturation, dict(getattr(task.model, "parameters", ()) or ()))
    env.update({k: (np.array([a]), np.array([b])) for k, (a, b) in extra.items()})
    try:
        res = prog.evaluate(env)
    except Exception:  # noqa: BLE001 - an undefined enclosure: not known to be constant
        return False
    return all(bool(r.ok[0]) and float(r.lo[0]) == float(r.hi[0]) for r in res)


__all__ = ["tv_context", "jacobian_is_constant", "SUB", "PIECES"]
