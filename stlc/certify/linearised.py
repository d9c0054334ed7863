"""A reach tube by linearisation at the equilibrium with an interval remainder (δ¹, ``linearised``).

Theorem 2 of Akella & Ames needs a bound on how far a disturbed trajectory can drift.  The
Lipschitz and log-norm bounds of :mod:`stlc.certify.delta1` use one rate for the whole region
and grow like ``e^{L t}``; on a stabilised system most of that growth is not real.  This module
proves a much tighter, componentwise tube instead.

**Setting.**  x* is the controller's equilibrium (0 unless the model says otherwise),
``A = Df_cl(x*)`` (a float matrix, used exactly as given) and ``g(x) = f_cl(x) − A(x − x*)``.
A disturbed trajectory ``ẋ = f_cl(x) + d(t)``, ``‖d(t)‖₂ ≤ δ``, from ``x₀ ∈ X₀`` satisfies, by
variation of constants,

    x(t) − x* = e^{At}(x₀ − x*) + ∫₀ᵗ e^{Aτ} (g(x(t − τ)) + d(t − τ)) dτ.

**Componentwise bound.**  With ``|·|`` taken entrywise, for ``t`` in the step ``[t_k, t_{k+1}]``
of a grid ``t_k = k h``:

    x(t) − x* ∈ L_k ± r_k,     r_k = δ Σ_{m ≤ k} h ρ_m + Σ_{m ≤ k} h U_m ĝ_{k−m},

* ``L_k ∋ e^{Aτ}(x₀ − x*)`` for every τ in the step and x₀ in X₀'s box: the interval product
  ``[e^{At_k}] · (I ± (e^{|A|h} − I)) · (X₀ − x*)`` (``e^{Aτ} = e^{At_k} e^{As}`` and
  ``|e^{As} − I| ≤ e^{|A|h} − I``), asymmetric where X₀ is not centred at x*;

* ``U_m ≥ |e^{Aτ}|`` for every ``τ ∈ [t_m, t_{m+1}]``: ``e^{Aτ} = e^{At_m} e^{A(τ − t_m)}`` and
  ``|e^{As}| ≤ e^{|A|s}`` entrywise (compare the series), so ``U_m = |[e^{At_m}]| · e^{|A|h}``
  with both exponentials enclosed rigorously (:func:`stlc.numerics.interval.expm_enclosure`);
* ``ρ_m,i = ‖row_i U_m‖₂ ≥ ‖row_i e^{Aτ}‖₂``, so ``|(e^{Aτ} d)_i| ≤ ρ_m,i δ`` (Cauchy–Schwarz).
  Under a disturbance channel (``d`` replaced by ``B_d d`` with ``‖d‖_p ≤ δ``, see
  :mod:`stlc.numerics.channel`), ``|(e^{Aτ} B_d d)_i| ≤ Σ_k (U_m |B_d|)_{ik} |d_k|
  ≤ ‖row_i(U_m |B_d|)‖_q δ`` (Hölder, q the dual exponent), which is ρ_m,i instead;
* ``ĝ_j = max(g on steps j, j − 1, j − 2)``: for τ in step m and t in step k the time
  ``t − τ`` lies in steps ``k − m − 1`` and ``k − m`` (and, by the rounding of the float grid
  times, possibly an ulp into step ``k − m − 2``);
* ``|g(x)| ≤ |f_cl(x*)| + |[Df_cl](B) − A| · β`` with ``β ≥ |x − x*|`` on the step's box, by
  the mean value theorem along the segment from x* to x, where B is the hull of the box and x*
  (it holds the segment) and ``[Df_cl](B)`` an interval enclosure of the Jacobian over B.

**The tube is proved by a first-exit argument.**  Given radii ``r_k`` (a box
``B_k = x* + L_k ± r_k`` per step), compute the right-hand side ``r'_k`` with ``g`` bounded on
``B_j``.  If ``r'_k < r_k`` for every k, the trajectory never leaves the tube: at the first time
t* it would, it lies in ``x* + L_k ± r'_k`` (the bound only uses ``x(s) ∈ B(s)`` for ``s < t*``),
strictly inside ``B_k``, and by continuity it stays inside a little longer — a contradiction.
r is found by the monotone iteration ``r ← max(r, 1.02 r')`` from the disturbance term.  The tube must also lie in the domain X
(where the model is trusted) and every interval evaluation must be defined on it.

**Robustness.**  Each literal ℓ is bounded below on ``x* + L_k ± r'_k`` by interval arithmetic; that
value holds on the whole step ``[t_k, t_{k+1}]``.  A negation-free formula's robustness is
monotone in its literals, so ρ of these pessimistic signals (window ends on the grid) being
≥ 0 proves the conjunct for every disturbance of norm ≤ δ.  The certified δ is the largest
one for which the tube exists and the pessimistic robustness is ≥ 0, found by bisection; every
reported δ was itself verified.

**Rounding.**  The matrix exponentials, remainders, boxes and literal bounds use outward
rounding.  Sums of non-negative products computed by a matrix product in floating point are
multiplied by ``1 + 4(N + 2)u`` (u = 2⁻⁵³), which exceeds the relative error ``γ_{N+2}`` of any
summation order of N + 1 non-negative products, then rounded up.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..numerics import interval as iv
from ..spec import ir
from .sound import SaturationSlopes

_U = 2.0 ** -53
_TINY = 1e-290


@dataclass
class LinearisedOptions:
    h: float | None = None       # tube step (None: min(0.01, 0.1/‖A‖_∞), put on the window grid)
    max_iter: int = 60           # fixed-point iterations per δ
    bisect_iters: int = 22
    inflate: float = 1.02
    refine: int = 3              # a paving's binding cell: halvings of its tube's step while they gain
    refine_min_gain: float = 2e-3  # ... at least this much (relative)
    refine_max_steps: int = 8192   # ... and the finer tube has at most this many steps


@dataclass
class Tube:
    """The result of one tube proof at one δ: ``x(t) − x* ∈ [lo[k], hi[k]]`` on ``[t_k, t_{k+1}]``
    (``beta = max(|lo|, |hi|)``, the half-widths around x*)."""

    ok: bool
    lo: NDArray | None
    hi: NDArray | None
    iterations: int
    reason: str = ""

    @property
    def beta(self) -> NDArray | None:
        if self.lo is None or self.hi is None:
            return None
        return np.maximum(-self.lo, self.hi)


@dataclass
class LinearisedResult:
    delta: float | None
    note: str
    detail: dict


class _TubeProof:
    """The first-exit proof both tubes share (this module's x* tube and the reference tube of
    :mod:`stlc.certify.tvlin`).  A subclass holds, per step k, the linear part
    ``[lin_lo, lin_hi]`` of the deviation, the δ-term ``cum_rho``, the linearisation ``A`` (one
    matrix, or one per step), the Jacobian's interval program ``jprog`` and the saturation slopes
    ``extra``, and defines ``_boxes`` (deviation boxes → state boxes), ``convolve`` (the
    remainder's convolution) and ``_base(δ)`` (the forcing that does not depend on the tube).
    ``f_star`` is a constant remainder term added on every step (|f_cl(x*)|), or None."""

    failed = ""
    f_star: NDArray | None = None

    def in_domain(self, off_lo: NDArray, off_hi: NDArray) -> NDArray:
        lo, hi = self._boxes(off_lo, off_hi)
        return np.all((lo >= self.domain.lo) & (hi <= self.domain.hi), axis=1)

    def jac_dev(self, off_lo: NDArray, off_hi: NDArray) -> tuple[NDArray, NDArray]:
        """``max |[Df_cl](B_k) − A_k|`` entrywise per step (rounded up) and the ok flags, on the box
        B_k of the deviation's box hulled with 0: it holds the segment from the tube's centre
        point (x*, or the reference y(t)) to every point of the step's box, which the mean value
        theorem needs."""
        lo, hi = self._boxes(np.minimum(off_lo, 0.0), np.maximum(off_hi, 0.0))
        env: dict[str, Any] = {nm: (lo[:, i], hi[:, i]) for i, nm in enumerate(self.names)}
        M = off_lo.shape[0]
        env.update({k: (np.full(M, a), np.full(M, b)) for k, (a, b) in self.extra.items()})
        env.update(self.extra.ranges(env, M))
        res = self.jprog.evaluate(env)
        n = self.n
        Jlo = np.stack([r.lo for r in res], axis=-1).reshape(M, n, n)
        Jhi = np.stack([r.hi for r in res], axis=-1).reshape(M, n, n)
        ok = np.logical_and.reduce([r.ok for r in res])
        with np.errstate(invalid="ignore", over="ignore"):
            D = np.maximum(iv._up(Jhi - self.A), iv._up(self.A - Jlo))
        D = np.where(np.isfinite(D), D, np.inf)
        self.evaluations += 1
        return D, ok & np.all(np.isfinite(D), axis=(1, 2))

    def tube(self, delta: float) -> Tube:
        """Prove the tube at δ: the linear part [lin_lo, lin_hi] plus a symmetric part ±r with
        r = base(δ) + Σ h U ĝ (the modules' docstrings), by the monotone iteration on r."""
        if self.failed:
            return Tube(False, None, None, 0, self.failed)
        base = self._base(delta)
        r = iv._up(base * self.opts.inflate + 1e-12)
        for it in range(1, self.opts.max_iter + 1):
            off_lo, off_hi = iv._dn(self.lin_lo - r), iv._up(self.lin_hi + r)
            inside = self.in_domain(off_lo, off_hi)
            if not np.all(inside):
                k = int(np.argmin(inside))
                return Tube(False, None, None, it, f"the tube leaves the domain X at t = {self.times[k]:.3g}")
            D, ok = self.jac_dev(off_lo, off_hi)
            if not np.all(ok):
                k = int(np.argmin(ok))
                return Tube(False, None, None, it, f"Df_cl is not defined on the tube at t = {self.times[k]:.3g}")
            beta = np.maximum(np.maximum(-off_lo, off_hi), 0.0)       # ≥ |deviation| on the box
            g = iv._sum_up(iv._up(D * beta[:, None, :]), 2)
            if self.f_star is not None:
                g = iv._up(self.f_star[None, :] + g)
            new = iv._up(base + self.convolve(g))
            if not np.all(np.isfinite(new)):
                return Tube(False, None, None, it, "the remainder bound is not finite")
            if np.all(new < r):
                return Tube(True, iv._dn(self.lin_lo - new), iv._up(self.lin_hi + new), it)
            r = np.maximum(r, iv._up(new * self.opts.inflate))
        return Tube(False, None, None, self.opts.max_iter,
                    f"the tube iteration did not close in {self.opts.max_iter} steps")


class _Context(_TubeProof):
    """Everything that does not depend on δ: A, the enclosures U_m, ρ_m and the initial term."""

    def __init__(self, task, a: float, b: float, opts: LinearisedOptions, *,
                 points: tuple[float, ...] | None = None):
        """A tube from 0 to ``b`` on a grid whose step divides ``a`` and ``b`` (or every time in
        ``points``, the interval ends of a nested formula, when given)."""
        from ..numerics.simulate import aligned_step

        K = task.kernels
        self.names = task.state_names
        n = len(self.names)
        self.n = n
        self.domain = task.domain
        self.opts = opts
        self.extra = SaturationSlopes(K.saturation, dict(getattr(task.model, "parameters", ()) or ()))
        ctrl = getattr(task.model, "controller", None)
        eq = dict(getattr(ctrl, "equilibrium", None) or ())
        self.xs = np.array([float(eq.get(nm, 0.0)) for nm in self.names])
        self.A = np.asarray(K.jac_f_cl(self.xs[None, :]), dtype=np.float64)[0]
        if not np.all(np.isfinite(self.A)):
            raise ValueError("Df_cl(x*) is not finite")
        normA = float(np.max(np.sum(np.abs(self.A), axis=1)))
        h0 = opts.h or min(0.01, 0.1 / max(normA, 1e-12))
        ends = tuple(points) if points is not None else (a, b)
        h = aligned_step(ends + (b,), h0) if b > 0 else h0
        if h is None:
            what = (f"the interval [{a:g}, {b:g}]" if points is None else
                    "the interval ends " + ", ".join(f"{p:g}" for p in sorted(set(ends))))
            raise ValueError(f"{what} have no common step near {h0:g}")
        self.h = h
        N = int(round(b / h))
        self.N = N
        self.times = np.arange(N + 1) * h
        # f_cl(x*) (zero at an equilibrium, up to rounding)
        fprog = iv.compile_interval(*K.f_cl_expr)
        env: dict[str, Any] = {nm: np.array([v]) for nm, v in zip(self.names, self.xs)}
        env.update({k: (np.array([lo]), np.array([hi])) for k, (lo, hi) in self.extra.items()})
        fv = fprog.evaluate(env)
        self.f_star = np.array([max(abs(float(r.lo[0])), abs(float(r.hi[0]))) for r in fv])
        if not all(bool(r.ok[0]) for r in fv) or not np.all(np.isfinite(self.f_star)):
            raise ValueError("f_cl is not defined at the equilibrium")
        flat = [e for row in K.jac_f_cl_expr for e in row]
        self.jprog = iv.compile_interval(*flat)
        self.lit_progs: dict = {}
        # U_m ≥ |e^{Aτ}| on step m, and ρ_m (row 2-norms), with the step length h' ≥ t_{m+1} − t_m
        hp = float(iv._up(np.max(np.diff(np.append(self.times, (N + 1) * h)))))
        self.hp = hp
        E = iv.expm_enclosure(self.A, self.times)
        S = iv.expm_enclosure(np.abs(self.A), np.array([hp])).hi[0]
        magE = np.maximum(np.abs(E.lo), np.abs(E.hi))
        U = iv._sum_up(iv._up(magE[:, :, :, None] * S[None, None, :, :]), 2)   # (N+1, n, n)
        self.U = U
        self.Uh = iv._up(U * hp)
        # ρ_m,i ≥ max_{‖d‖_p ≤ 1} |(e^{Aτ} B_d d)_i|: ‖row_i U_m‖₂ for the default channel, else the
        # dual norm ‖row_i(U_m) |B_d|‖_q (:meth:`stlc.numerics.channel.Channel.support_of_magnitudes`)
        channel = task.channel
        if channel.default:
            rho = iv._up(np.sqrt(iv._sum_up(iv._up(U * U), 2)))               # (N+1, n)
        else:
            rho = channel.support_of_magnitudes(U)                             # (N+1, n)
        self.channel = channel
        self.cum_rho = _cumsum_up(iv._up(rho * hp))                               # δ-term, (N+1, n)
        self._E = E
        self._Sm = np.maximum(iv._up(S - np.eye(n)), 0.0)                       # ≥ |e^{As} − I|
        self.conv_factor = 1.0 + 4.0 * (N + 2) * _U
        self._fft = _FFTConvolution(self.Uh) if N + 1 >= FFT_MIN_STEPS else None
        self.evaluations = 0
        # x₀ ranges over the proven box hull of X₀ (its constraints included: a ball X₀ starts
        # from the ball's box); a paving sets one cell at a time (set_initial)
        from .sets import initial_hull

        self.set_initial(*initial_hull(task))

    def set_initial(self, lo: NDArray, hi: NDArray) -> None:
        """The linear part e^{Aτ}(x₀ − x*) over step k and x₀ ∈ [lo, hi], as an interval:
        e^{Aτ} = e^{At_k} e^{As} with e^{As} ∈ I ± (e^{|A|h'} − I) entrywise."""
        n, N = self.n, self.N
        V = iv.Interval(iv._dn(np.asarray(lo, float) - self.xs), iv._up(np.asarray(hi, float) - self.xs))
        magV = np.maximum(np.abs(V.lo), np.abs(V.hi))
        spread = iv._sum_up(iv._up(self._Sm * magV[None, :]), 1)                 # (n,)
        W = iv.Interval(iv._dn(V.lo - spread), iv._up(V.hi + spread))
        L = iv.imatmul(self._E, iv.Interval(np.broadcast_to(W.lo[:, None], (N + 1, n, 1)).copy(),
                                            np.broadcast_to(W.hi[:, None], (N + 1, n, 1)).copy()))
        self.lin_lo, self.lin_hi = L.lo[:, :, 0], L.hi[:, :, 0]                 # (N+1, n)
        self.initial = (np.array(lo, float), np.array(hi, float))

    # ------------------------------------------------------------------ pieces
    def _boxes(self, off_lo: NDArray, off_hi: NDArray) -> tuple[NDArray, NDArray]:
        return iv._dn(self.xs + off_lo), iv._up(self.xs + off_hi)

    def _base(self, delta: float) -> NDArray:
        return iv._up(self.cum_rho * delta)

    @property
    def centre(self) -> NDArray:
        """The point the tube is drawn around (x*)."""
        return self.xs

    def absolute(self, tube: Tube) -> tuple[NDArray, NDArray]:
        """The tube's boxes in state coordinates (for the report)."""
        return self.xs + tube.lo, self.xs + tube.hi

    def convolve(self, g: NDArray) -> NDArray:
        """``Σ_{m ≤ k} h U_m ĝ_{k−m}`` per step k (an upper bound), g of shape (N+1, n).

        Entry (k, i) is ``Σ_j Σ_{m ≤ k} hU[m, i, j] ĝ[k − m, j]``: one direct discrete
        convolution per (i, j), O(N²) operations each and O(N) memory (no (N+1)² Toeplitz
        matrix).  All terms are non-negative, so every summation order is within γ_{N+2} of the
        exact sum: the factor 1 + 4(N + 2)u and an upward rounding of each partial result cover
        it.  From ``FFT_MIN_STEPS`` steps on, by FFT with its error bound instead
        (:class:`_FFTConvolution`): O(N log N)."""
        N1 = self.N + 1
        z = np.zeros((1, self.n))
        # steps k−m and k−m−1, and k−m−2 for the ulp by which float grid times t_k − t_{m+1}
        # may fall below t_{k−m−1}
        gh = np.maximum.reduce([g, np.concatenate([z, g[:-1]]), np.concatenate([z, z, g[:-2]])[:g.shape[0]]])
        if self._fft is not None:
            return self._fft(gh)
        # raise subnormal bounds (one-ulp roundings of exact zeros) to 1e-290: still upper
        # bounds, and subnormal operands make the products two orders of magnitude slower
        gh = np.where((gh > 0) & (gh < _TINY), _TINY, gh)
        out = np.zeros((N1, self.n))
        for j in range(self.n):
            gj = gh[:, j]
            if not np.any(gj):
                continue
            for i in range(self.n):
                col = self.Uh[:, i, j]
                if not np.any(col):
                    continue
                c = np.convolve(gj, col)[:N1]
                out[:, i] = iv._up(out[:, i] + iv._up(c * self.conv_factor))
        return out

    def literal_lower(self, lit_h: ir.Expr, tube: Tube) -> NDArray:
        """A lower bound of the literal on each step's box of the tube (−∞ where not defined)."""
        prog = self.lit_progs.get(lit_h)
        if prog is None:
            prog = self.lit_progs[lit_h] = iv.compile_interval(lit_h)
        lo, hi = self._boxes(tube.lo, tube.hi)
        env: dict[str, Any] = {nm: (lo[:, i], hi[:, i]) for i, nm in enumerate(self.names)}
        M = lo.shape[0]
        env.update({k: (np.full(M, a), np.full(M, b)) for k, (a, b) in self.extra.items()})
        r = prog.evaluate(env)[0]
        return np.where(r.ok & ~np.isnan(r.lo), r.lo, -np.inf)



#: from this many steps on the tube convolves by FFT (below, directly: O(N²) is cheaper there)
FFT_MIN_STEPS = 2048


class _FFTConvolution:
    """``out[:, i] = Σ_j (g_j ∗ c_ij)[:N₁]`` for fixed non-negative columns c_ij (N₁,), by FFT, as
    an upper bound of the exact sums.

    **Error bound.**  With L a power of two ≥ 2N₁ (no wrap-around) and the unnormalised DFT
    F, ``g ∗ c = F⁻¹(Fg · Fc)``.  For a radix-2 FFT whose twiddle factors are accurate to μ,
    Higham (*Accuracy and Stability of Numerical Algorithms*, 2nd ed., Thm 24.2) gives
    ``‖F̂x − Fx‖₂ ≤ ε ‖Fx‖₂`` with ``ε = log₂L · η / (1 − log₂L · η)``, ``η = μ + γ₄(√2 + μ)``.
    ``‖Fg‖₂ = √L‖g‖₂``, ``‖Fc‖_∞ ≤ ‖c‖₁``, and the pointwise complex product adds a relative
    γ₄·√2 ≤ η, so the spectrum's error is at most ``(2ε + ε² + η(1 + ε)²) √L ‖g‖₂‖c‖₁``; the
    inverse transform (norm 1/√L, error ε) then bounds every entry's error by
    ``E = ((1 + ε)(2ε + ε² + η(1 + ε)²) + ε(1 + ε)²) ‖g‖₂‖c‖₁``, summed over j.  We take
    μ = 8u (pocketfft computes its twiddles to about u) and add 2E (a factor of two for the
    real-input transforms' extra pass) to each entry, after clipping the computed value at 0
    (the exact one is ≥ 0).  E is about 10⁻¹³ ‖g‖₂‖c‖₁ for N₁ in the thousands — far below
    the tube's radii, which contain δ·h·ρ per step."""

    def __init__(self, cols: NDArray) -> None:
        self.N1, self.n = cols.shape[0], cols.shape[1]
        L = 1 << max(1, int(math.ceil(math.log2(2 * self.N1))))
        self.L = L
        self.spec = np.fft.rfft(cols, n=L, axis=0)                          # (L/2+1, n, n)
        self.c1 = np.sum(cols, axis=0) * (1.0 + 4.0 * (self.N1 + 2) * _U)  # ≥ ‖c_ij‖₁, (n, n)
        mu = 8 * _U
        g4 = 4 * _U / (1 - 4 * _U)
        eta = mu + g4 * (math.sqrt(2) + mu)
        lg = math.log2(L) * eta
        eps = lg / (1 - lg)
        self.rel = 2.0 * ((1 + eps) * (2 * eps + eps * eps + eta * (1 + eps) ** 2) + eps * (1 + eps) ** 2)

    def __call__(self, g: NDArray) -> NDArray:
        G = np.fft.rfft(g, n=self.L, axis=0)                                   # (L/2+1, n)
        prod = self.spec[:, :, 0] * G[:, 0:1]
        for j in range(1, self.n):
            prod = prod + self.spec[:, :, j] * G[:, j:j + 1]
        out = np.fft.irfft(prod, n=self.L, axis=0)[:self.N1]
        g2 = np.sqrt(np.sum(g * g, axis=0)) * (1.0 + 4.0 * (self.N1 + 2) * _U) * (1 + 4 * _U)   # ≥ ‖g_j‖₂
        err = iv._up(iv._up(self.c1 @ g2) * (self.rel * (1 + 8 * self.n * _U)))             # (n,)
        return iv._up(np.maximum(out, 0.0) + err[None, :])


#: rough cost of one multiply-add of the tube's convolution, for the time-budget estimate only
TUBE_SECONDS_PER_MAC = 5e-10


def preflight(task, a: float, b: float, opts) -> float:
    """Refuse, before any stage runs, a tube whose convolution would exceed the memory or time
    budget: its step count N = b/h (h as :class:`_Context` chooses it) costs O(N) memory per
    convolution and about n²N² multiply-adds per iteration (n²N log N by FFT from
    ``FFT_MIN_STEPS`` steps on) (~6 iterations per δ, ~22
    bisection steps).  Returns the estimated seconds (0 when no tube can be built)."""
    from ..parallel import estimate_and_check
    from .windows import aligned_dt

    K = task.kernels
    if K.f_cl_expr is None or K.jac_f_cl_expr is None:
        return 0.0
    lin = opts.linearised if isinstance(opts.linearised, LinearisedOptions) else LinearisedOptions()
    ctrl = getattr(task.model, "controller", None)
    eq = dict(getattr(ctrl, "equilibrium", None) or ())
    xs = np.array([float(eq.get(nm, 0.0)) for nm in task.state_names])
    A = np.asarray(K.jac_f_cl(xs[None, :]), dtype=np.float64)[0]
    if not np.all(np.isfinite(A)):
        return 0.0
    normA = float(np.max(np.sum(np.abs(A), axis=1)))
    h = aligned_dt(a, b, lin.h or min(0.01, 0.1 / max(normA, 1e-12)))
    if h is None:
        return 0.0
    N = int(round(b / h)) + 1
    n = len(task.state_names)
    # direct convolution: n²N² multiply-adds; by FFT (long tubes): about n²·L·log₂L, L ≈ 2N
    macs = float(n) * n * N * N if N < FFT_MIN_STEPS else float(n) * n * 4 * N * math.log2(4 * N) * 4
    est = estimate_and_check(N, 8.0 * N + 64.0 * n * n, what=f"the linearised tube of [{a:g}, {b:g}] "
                             f"({N:,} steps of {h:.3g} s)", total_points=int(6 * lin.bisect_iters * macs),
                             seconds_per_point=TUBE_SECONDS_PER_MAC, time_budget_seconds=opts.time_budget_s,
                             hint="a horizon this long is more steps than the tube can afford; shorten "
                                  "the interval, or raise --time-budget / STLC_MEMORY_BUDGET")
    return float(est["seconds"])


def _cumsum_up(x: NDArray) -> NDArray:
    """Cumulative sum along axis 0 with every partial sum rounded up."""
    out = np.empty_like(x)
    acc = np.zeros(x.shape[1:])
    for k in range(x.shape[0]):
        acc = iv._up(acc + x[k])
        out[k] = acc
    return out


def interval_ends(formula: ir.Formula) -> tuple[float, ...]:
    """Every finite interval end of the formula's temporal operators (the tube's grid must put a
    step boundary on each, at every nesting level)."""
    out: list[float] = []
    for node in ir.postorder(formula):
        for attr in ("a", "b"):
            v = getattr(node, attr, None)
            if isinstance(v, (int, float)) and math.isfinite(v):
                out.append(float(v))
    return tuple(out)


def strict_literals(formula: ir.Formula) -> bool:
    """Does the formula (in negation normal form) assert a strict inequality somewhere: a strict
    predicate h > 0, or the negation of a non-strict one, h < 0?  Then a lower bound of its
    robustness must be > 0, not only ≥ 0, to prove it (at ρ = 0 the strictness decides)."""
    neg: dict[int, bool] = {}
    stack: list[tuple[ir.Formula, bool]] = [(formula, False)]
    while stack:
        node, negated = stack.pop()
        if isinstance(node, ir.Pred):
            if node.strict != negated:
                return True
            continue
        flip = isinstance(node, ir.Not)
        for c in ir.formula_children(node):
            stack.append((c, negated != flip))
    return False


class TubeRobustness:
    """Interval robustness of a formula over a tube of state boxes (one per step, each covering
    its whole step ``[t_k, t_{k+1}]``): every predicate's value is enclosed on each box by
    interval arithmetic (its closed-loop form, inputs replaced by the saturated law), and
    :func:`stlc.numerics.robustness.robustness_bounds` carries the enclosures through the
    formula with the monitor's windows on the step grid.  With window ends on the grid, the
    discrete windows over steps give bounds of the continuous-time robustness: for t in step k,
    ``[t + a, t + b]`` meets exactly the steps ``k + a/h … k + b/h`` (and every one of them), so
    min/max over those steps' bounds bound inf/sup over the window (likewise for U and the
    past operators, whose windows are cut at t₀ as the monitor's)."""

    def __init__(self, task, formula: ir.Formula):
        self.formula = formula
        self.preds = ir.predicates(formula)
        self.progs = [iv.compile_interval(task.predicate_expr(p)) for p in self.preds]
        self.strict = strict_literals(formula)

    def bounds(self, ctx: "_Context", tube: Tube) -> tuple[float, float]:
        """(lower, upper) bound of ρ(formula, t₀) for every trajectory in the tube."""
        from ..numerics.robustness import robustness_bounds

        lo_b, hi_b = ctx._boxes(tube.lo, tube.hi)
        M = lo_b.shape[0]
        env: dict[str, Any] = {nm: (lo_b[:, i], hi_b[:, i]) for i, nm in enumerate(ctx.names)}
        env.update({k: (np.full(M, a), np.full(M, b)) for k, (a, b) in ctx.extra.items()})
        env.update(ctx.extra.ranges(env, M))
        lower, upper = {}, {}
        for p, prog in zip(self.preds, self.progs):
            r = prog.evaluate(env)[0]
            ok = r.ok & ~np.isnan(r.lo) & ~np.isnan(r.hi)
            lower[p] = np.where(ok, r.lo, -np.inf)[None, :]
            upper[p] = np.where(ok, r.hi, np.inf)[None, :]
        lo, hi = robustness_bounds(self.formula, ctx.times, lower, upper)
        return float(lo[0, 0]), float(hi[0, 0])

    def proves(self, value: float) -> bool:
        return value > 0 if self.strict else value >= 0


def certify_linearised(task, formula: ir.Formula, opts: LinearisedOptions | None = None) -> LinearisedResult:
    """The largest δ for which the linearised tube proves ``formula`` from X₀ (see the module
    docstring): any formula of the language without sample-based or unbounded operators
    (nested temporal operators, ``|``, ``->``, ``!``, ``U``, past operators), through
    :class:`TubeRobustness`.  BLAS runs single-threaded meanwhile
    (:func:`stlc.parallel.blas_threads`): the tube's products are small, and threads only spin
    on a busy machine."""
    from ..parallel import blas_threads

    with blas_threads(1):
        return _certify_linearised(task, formula, opts)


def _certify_linearised(task, formula: ir.Formula, opts: LinearisedOptions | None = None) -> LinearisedResult:
    opts = opts or LinearisedOptions()
    t0 = time.perf_counter()
    K = task.kernels
    if K.f_cl_expr is None or K.jac_f_cl_expr is None:
        return LinearisedResult(None, "no symbolic closed loop and Jacobian", {})
    horizon = float(ir.horizon(formula))
    ends = interval_ends(formula)
    try:
        ctx = _Context(task, 0.0, horizon, opts, points=ends)
    except ValueError as exc:
        return LinearisedResult(None, str(exc), {})
    rob = TubeRobustness(task, formula)
    detail: dict[str, Any] = {
        "equilibrium": {nm: float(v) for nm, v in zip(ctx.names, ctx.xs)},
        "step": ctx.h, "steps": ctx.N, "f_at_equilibrium": float(np.max(ctx.f_star)),
        "A_inf_norm": float(np.max(np.sum(np.abs(ctx.A), axis=1)))}
    s = largest_delta(ctx, rob, opts)
    detail["pessimistic_robustness_at_0"] = s.rho0 if math.isfinite(s.rho0) else None
    if s.delta is None:
        detail["time_s"] = time.perf_counter() - t0
        return LinearisedResult(None, s.note, detail)
    beta = s.tube.beta
    detail.update({
        "delta": s.delta, "fails_at": s.fails_at, "fails_because": s.note,
        "tube_max_half_width": {nm: float(v) for nm, v in zip(ctx.names, np.max(beta, axis=0))},
        "tube_iterations": s.tube.iterations, "interval_evaluations": ctx.evaluations,
        "time_s": time.perf_counter() - t0})
    if s.delta <= 0.0:
        return LinearisedResult(None, f"no δ > 0 verified ({s.note} at δ = {s.fails_at:.3g})", detail)
    detail["tube"] = tube_summary(ctx, s.tube, s.delta)
    return LinearisedResult(s.delta, "", detail)


@dataclass
class Search:
    """The outcome of :func:`largest_delta`: ``delta`` verified (None when the task is not proved
    even at δ = 0, with ``note`` saying why), its ``tube``, the δ where the next step failed
    (``fails_at``) and why (``note``), ρ's lower bound at δ = 0 and the number of tube proofs."""

    delta: float | None
    tube: Tube | None
    fails_at: float
    note: str
    rho0: float
    checks: int


def largest_delta(ctx: _Context, rob: TubeRobustness, opts: LinearisedOptions, start: float = 0.0, *,
                  rel_tol: float = 1e-4, grow_from_start: float = 1.25) -> Search:
    """The largest δ whose tube (from ``ctx``'s current initial box) proves the formula, by
    doubling from 0.01 and bisection to a relative ``rel_tol``.  ``start`` > 0 is a warm start (a
    value expected to hold, e.g. a parent cell's δ): it is verified first, and the search grows
    from it by factors of ``grow_from_start``; if it fails, the search starts from 0 as without
    it."""
    checks = 0

    def check(delta: float) -> tuple[bool, float, Tube]:
        nonlocal checks
        checks += 1
        tb = ctx.tube(delta)
        if not tb.ok:
            return False, -math.inf, tb
        rho, _ = rob.bounds(ctx, tb)
        return rob.proves(rho), rho, tb

    def why(tb: Tube, rho: float) -> str:
        return tb.reason or f"pessimistic robustness {rho:.4g} < 0"

    ok0, rho0, tb0 = check(0.0)
    if not ok0:
        note = tb0.reason if not tb0.ok else (f"pessimistic robustness at δ = 0 is {rho0:.4g}"
                                              + (" (a strict inequality needs > 0)" if rob.strict and rho0 == 0
                                                 else " < 0"))
        return Search(None, None, 0.0, note, rho0, checks)
    lo, hi, good_tb, fail_note, grow = 0.0, 0.01, tb0, "", 2.0
    if start > 0:
        ok, rho, tb = check(start)
        if ok:
            lo, good_tb, hi, grow = start, tb, start * grow_from_start, grow_from_start
        else:
            fail_note = why(tb, rho)
    while True:
        ok, rho, tb = check(hi)
        if not ok:
            fail_note = why(tb, rho)
            break
        lo, good_tb = hi, tb
        if hi >= 1e6:
            break
        hi *= grow
    for _ in range(opts.bisect_iters):
        if hi - lo <= rel_tol * max(hi, 1e-12):
            break
        mid = 0.5 * (lo + hi)
        ok, rho, tb = check(mid)
        if ok:
            lo, good_tb = mid, tb
        else:
            hi = mid
            fail_note = why(tb, rho)
    return Search(lo, good_tb, hi, fail_note, rho0, checks)


#: the most boxes a tube written to the certificate keeps (hulls of consecutive steps beyond)
TUBE_MAX_BOXES = 300


def tube_summary(ctx: _Context, tube: Tube, delta: float, max_boxes: int = TUBE_MAX_BOXES) -> dict:
    """The proved tube at ``delta`` for the report: ``{t, lo, hi, states, delta, initial}``.

    Box j, ``[lo[j], hi[j]]`` (states in model order), holds every trajectory from the tube's
    initial box ``initial`` under every disturbance with ‖d‖ ≤ ``delta`` on the time interval
    ``[t[j], t[j+1]]`` (``len(t) = len(lo) + 1``).  With more than ``max_boxes`` steps, box j is
    the hull of the boxes of a run of ``g`` consecutive steps (the tube of a coarser time grid),
    so the drawn tube still contains the proven one.  The boxes are the proof's own, rounded
    outward (``x* + [lo_k, hi_k]``)."""
    lo, hi = ctx._boxes(tube.lo, tube.hi)                 # x* + offsets, rounded outward
    N1 = lo.shape[0]
    g = max(1, math.ceil(N1 / max_boxes))
    m = math.ceil(N1 / g)

    def grouped(a: NDArray, red) -> NDArray:
        pad = np.concatenate([a, np.repeat(a[-1:], m * g - N1, axis=0)], axis=0)
        return red(pad.reshape(m, g, -1), axis=1)

    glo, ghi = grouped(lo, np.min), grouped(hi, np.max)
    # step k covers [k h, (k + 1) h]: group j covers steps j g … min((j + 1) g, N1) − 1
    edges = [float(v) for v in np.minimum(np.arange(m + 1) * g, N1) * ctx.h]
    a0, b0 = ctx.initial
    return {"t": edges, "lo": glo.tolist(), "hi": ghi.tolist(), "states": list(ctx.names), "delta": float(delta),
            "initial": {nm: [float(a), float(b)] for nm, a, b in zip(ctx.names, a0, b0)}}
