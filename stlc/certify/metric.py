"""An optimised contraction metric for the ``contraction`` δ¹ variant (issue 6, "An optimised
contraction metric").

The contraction variant of :mod:`stlc.certify.delta1` bounds the deviation of a disturbed
trajectory in the metric ‖e‖_P = ‖M e‖, P = MᵀM, by ‖M‖ δ (e^{μ_P t} − 1)/μ_P, where
μ_P = max_E μ_P(Df_cl) is *proved* by interval branch and bound on a P-ellipsoid
E_c = {x : (x − x*)ᵀ P (x − x*) ≤ c} (:func:`stlc.certify.sound.max_matrix_measure`).  Which P
and c it uses decides whether it certifies anything; this module chooses them.

**Only the choice.**  :func:`optimise_ellipsoid` maximises a cheap, *sampled* surrogate of the
δ the variant could certify.  The surrogate is not a bound of anything: the caller proves μ_P,
the dual Lipschitz constants of the literals and the tube conditions soundly on the returned
ellipsoid, so a poor surrogate (missed samples, a wrong local optimum) can cost tightness, never
soundness.  The ellipsoid itself is guaranteed to satisfy X₀ ⊆ E_c ⊆ X (exactly, from
:func:`regions.c_min_containing` and :func:`regions.c_max_in_box`, with c in
[c₀, (1 − 10⁻⁹) c_max]).

**The surrogate** of a metric (P, c), scale-normalised so that λ_max(P) = 1 (‖M‖ = 1; the
variant's δ is invariant under P → sP, c → sc):

* points: seeded, fixed ("common random numbers") points z of the unit ball, half of them on the
  sphere, mapped to x = x* + √c M⁻¹ z ∈ E_c, plus x* itself;
* μ̂ = max_x λ_max(sym(M Df_cl(x) M⁻¹)) (the sampled μ_P on E_c, :func:`max_lam_max_sym`);
* L̂_ℓ = max_x ‖M⁻ᵀ ∇ℓ(x)‖ per literal ℓ (the sampled dual-norm Lipschitz constant on E_c, the
  constant the variant proves, delta1 step 3);
* tube centres p(t) and initial radius w₀:

  - ``tube="nominal"`` (default, the form delta1's contraction variant checks): RK4 nominal
    trajectories from the vertices of X₀'s box, its centre and seeded points of X₀, and
    w₀(t) = e^{μ̂t} ‖M‖ r_cell with delta1's default cell radius;
  - ``tube="equilibrium"``: p(t) = x* and w₀(t) = e^{μ̂t} r₀, r₀ = max_{v vertex of X₀'s box}
    ‖M(v − x*)‖ (exact: a norm is convex), i.e. ‖x(t) − x*‖_P ≤ e^{μ̂t} r₀ + ‖M‖ δ Φ(t);

* the tube ‖M(x(t) − p(t))‖ ≤ R(t) = w₀(t) + ‖M‖ δ Φ(t), Φ(t) = (e^{μ̂t} − 1)/μ̂ (= t at μ̂ = 0),
  valid while it stays in E_c;
* containment ‖M(p(t) − x*)‖ + R(t) ≤ √c gives δ ≤ δ_E(t) = (√c − ‖M(p − x*)‖ − w₀)/(‖M‖Φ);
* a literal holds on the P-ball of radius R(t) around p(t) if ℓ(p(t)) − L̂_ℓ R(t) ≥ 0 (mean value
  theorem on the convex ball: a sampled-Lipschitz lower bound of ℓ on the ball, the same form
  the variant uses), giving δ ≤ δ_ℓ(t) = (ℓ(p)/L̂_ℓ − w₀)/(‖M‖Φ); ω(t) = min over ω's literals;
* per conjunct and tube centre on the time grid of its window W = [a, b] (Φ(0) = 0 makes a
  condition that holds at t = 0 free, +∞, as in the time-resolved bound), then the minimum over
  the centres::

      G[a,b] ω:     δ̂ = min( min_{t∈W} ω(t), min_{t≤b} δ_E(t) )
      F[a,b] ω:     δ̂ = max_{t∈W} min( ω(t), min_{s≤t} δ_E(s) )
      ω₁ U[a,b] ω₂: δ̂ = max_{t∈W} min( ω₂(t), min_{s≤t} min(ω₁(s), δ_E(s)) );

* the score is min over the conjuncts (monitor-only ones excluded).  If every conjunct is
  unbounded (+∞) the score is min_t δ_E(t), how large a tube fits, as a tie-breaker.

Left out, because they do not depend on the metric or only shift the score: delta1's RK4 defect
δ_def (the variant needs δ + δ_def below the bound, so the certified δ is roughly the score minus
δ_def), the inter-sample margin, and the gap between the sampled μ̂ and the sound μ_P.

**The search.**  P = L Lᵀ with L lower triangular, L_ii = e^{θ_ii} (so P > 0 for every θ), then
P ← P/λ_max(P); c = c₀ + (c_max − c₀)·σ(s) (σ the logistic function, c₀ the smallest c with
X₀ ⊆ E_c, c_max the largest with E_c ⊆ X).  A metric whose c₀ ≥ c_max is infeasible and scores a
penalty graded by log(c₀/c_max), so the simplex can walk out of it.  From every matrix of
:func:`delta0.lyapunov_matrices` (the controller's Riccati P and the Lyapunov solutions) the
best c of a coarse grid of s is the start of a Nelder–Mead search over (θ, s) with
``scipy.optimize.minimize``; the best point of that round is searched again from a fresh simplex
(Nelder–Mead stalls on this non-smooth objective).  The best point over all starts *and the
starts themselves* is returned, so the result never scores below its best start.  A start whose
ellipsoids cannot contain X₀ inside X (c₀ ≥ c_max) is skipped.

**Cost.**  One surrogate evaluation is a Jacobian at ``samples`` points and max λ_max over them
(:func:`max_lam_max_sym`, which avoids a LAPACK call per matrix); about 5–10 ms for the
4-state Segway at 4000 samples, ≈ 500 evaluations at the defaults.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from .regions import Ellipsoid, c_max_in_box, c_min_containing

_INFEASIBLE = 1e6     # objective floor of a metric whose ellipsoids cannot contain X₀ inside X
_C_SHRINK = 1e-9      # keep c strictly below c_max (E_c ⊆ X despite rounding)
_EXACT_FEW = 32       # max_lam_max_sym: this few candidates left, eigvalsh decides


@dataclass(frozen=True)
class _Cond:
    """One conjunct's shape for the surrogate: operator, window, literal indices."""

    operator: str                 # "G", "F" or "U"
    a: float
    b: float
    right: tuple[int, ...]        # literals of ω (of ω₂ for U)
    left: tuple[int, ...]         # literals of ω₁ (U only)
    text: str


@dataclass
class _Problem:
    """Everything the surrogate needs that does not depend on the metric."""

    names: tuple[str, ...]
    tube: str                     # "nominal" or "equilibrium"
    centre: NDArray               # (n,) x*
    vertices: NDArray             # (V, n) vertices of X₀'s box, minus x*
    Z: NDArray                    # (S, n) fixed points of the unit ball
    t: NDArray                    # (T,) time grid on [0, H]
    D: NDArray                    # (Nt, T, n) tube centres minus x* (nominal trajectories, or 0)
    signals: NDArray              # (K, Nt, T) literal values on the tube centres
    r_cell: float                 # nominal tube: radius of delta1's cells of X₀
    conds: list[_Cond]
    lit_grad: list[Callable]      # ∇ℓ(X) -> (N, n)
    jac: Callable                 # Df_cl(X) -> (N, n, n)
    initial_box: Any
    domain: Any


def _unit_ball(rng: np.random.Generator, samples: int, n: int) -> NDArray:
    """``samples`` seeded points of the closed unit ball: half on the sphere, half uniform."""
    Z = rng.normal(size=(samples, n))
    Z /= np.maximum(np.linalg.norm(Z, axis=1), 1e-300)[:, None]
    half = samples // 2
    Z[half:] *= (rng.random(samples - half) ** (1.0 / n))[:, None]
    return np.concatenate([np.zeros((1, n)), Z])


def _problem(task, *, seed: int, samples: int, tube: str = "nominal", dt: float = 0.01,
             starts: int = 32) -> _Problem | None:
    """The metric-independent data: conjuncts, literals, sample points, and the tube centres.

    ``tube="nominal"``: RK4 trajectories (step ``dt``, as delta1's default) from the vertices of
    X₀'s box (up to 2⁸ of them), its centre and ``starts`` seeded points of X₀, with delta1's
    default cell radius r_cell (≈ 4096 cells over X₀).  ``tube="equilibrium"``: the single
    centre x*, the tube then starting at radius r₀.
    """
    from ..numerics.simulate import simulate
    from ..spec import ir
    from ..spec.fragments import MONITOR_ONLY, classify
    from .delta0 import _centre

    if tube not in ("nominal", "equilibrium"):
        raise ValueError(f"tube must be 'nominal' or 'equilibrium', not {tube!r}")
    K = task.kernels
    n = len(task.state_names)
    centre = _centre(task)
    box = task.initial.box
    if n <= 12:
        V = box.vertices(limit=12)
    else:
        # 2ⁿ vertices are too many: the farthest corner per coordinate bounds r₀ from above
        V = np.stack([np.where(np.abs(box.hi - centre) >= np.abs(box.lo - centre), box.hi, box.lo)])
    lit_index: dict[tuple[Any, bool], int] = {}
    lit_h: list[Callable] = []
    lit_grad: list[Callable] = []

    def index(lit) -> int:
        key = (lit.pred, bool(lit.negated))
        if key not in lit_index:
            pk = K.for_pred(lit.pred)
            sgn = -1.0 if lit.negated else 1.0
            lit_index[key] = len(lit_h)
            lit_h.append(lambda X, pk=pk, s=sgn: s * pk.h(X))
            lit_grad.append(lambda X, pk=pk, s=sgn: s * pk.grad_h(X))
        return lit_index[key]

    conds = []
    for cj in classify(task.spec.formula):
        if cj.fragment == MONITOR_ONLY or cj.operator not in ("G", "F", "U"):
            continue
        right = tuple(index(lit) for lit in cj.omega)
        left = tuple(index(lit) for lit in cj.omega_left) if cj.operator == "U" else ()
        conds.append(_Cond(cj.operator, float(cj.a), float(cj.b), right, left, cj.text))
    if not conds:
        return None
    H = max(max(c.b for c in conds), float(ir.horizon(task.spec.formula)), 1e-6)
    rng = np.random.default_rng(seed)
    Z = _unit_ball(rng, samples, n)
    if tube == "nominal":
        cand = [V[:256], 0.5 * (box.lo + box.hi)[None, :],
                box.lo + rng.random((starts, n)) * (box.hi - box.lo)]
        X0 = np.concatenate(cand)
        X0 = X0[task.initial.contains(X0)]
        if X0.shape[0] == 0:
            X0 = 0.5 * (box.lo + box.hi)[None, :]
        res = simulate(K.f_cl, X0, H, dt, record="full")
        t = np.asarray(res.times, float)
        traj = np.asarray(res.states, float)                      # (Nt, T, n)
        m = max(2, int(math.floor(4096 ** (1.0 / n))))
        r_cell = float(np.sqrt(np.sum((box.width / (2 * m)) ** 2)))
    else:
        t = np.linspace(0.0, H, 201)
        t = np.unique(np.concatenate([t, [c.a for c in conds], [c.b for c in conds]]))
        traj = np.broadcast_to(centre, (1, t.size, n)).copy()
        r_cell = 0.0
    Nt, T, _ = traj.shape
    flat = traj.reshape(-1, n)
    with np.errstate(all="ignore"):
        sig = np.stack([f(flat).reshape(Nt, T) for f in lit_h])
    sig = np.where(np.isfinite(sig), sig, -np.inf)
    return _Problem(tuple(task.state_names), tube, centre, V - centre, Z, t, traj - centre, sig,
                    r_cell, conds, lit_grad, K.jac_f_cl, box, task.domain)


def _phi(r: float, t: NDArray) -> NDArray:
    """(e^{rt} − 1)/r, = t at r = 0."""
    if abs(r) < 1e-12:
        return t.copy()
    return np.expm1(r * t) / r


def _ratio(num: NDArray, den: NDArray) -> NDArray:
    """num/den for den ≥ 0, with x/0 = +∞ for x ≥ 0 and −∞ for x < 0 (the δ-free conditions)."""
    pos = den > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        out = num / np.where(pos, den, 1.0)
    return np.where(pos, out, np.where(num >= 0, np.inf, -np.inf))


def _conjunct_delta(cond: _Cond, t: NDArray, dE: NDArray, dl: NDArray) -> float:
    """δ̂ of one conjunct from δ_E (Nt, T) and the per-literal δ_ℓ (K, Nt, T): the condition per
    tube centre, then the minimum over the centres."""
    W = (t >= cond.a - 1e-9) & (t <= cond.b + 1e-9)
    upto = t <= cond.b + 1e-9
    right = np.min(dl[list(cond.right)], axis=0) if cond.right else np.full(dE.shape, np.inf)
    if cond.operator == "G":
        per = np.minimum(np.min(right[:, W], axis=1), np.min(dE[:, upto], axis=1))
    else:
        left = dE if cond.operator == "F" else np.minimum(dE, np.min(dl[list(cond.left)], axis=0))
        acc = np.minimum.accumulate(left, axis=1)
        per = np.max(np.minimum(right, acc)[:, W], axis=1)
    return float(np.min(per))


def _mm(A: NDArray, B: NDArray) -> NDArray:
    """Batched product of matrices stored entry-major, (n, n, N) × (n, n, N) -> (n, n, N)."""
    n = A.shape[0]
    out = np.empty_like(A)
    for i in range(n):
        for j in range(n):
            out[i, j] = np.einsum("kn,kn->n", A[i], B[:, j])
    return out


def max_lam_max_sym(S: NDArray) -> float:
    """max_k λ_max(S_k) over a batch S (N, n, n) of symmetric matrices, fast for small n.

    numpy's batched eigvalsh costs a LAPACK call per matrix.  Here, for n ≤ 6, per matrix the
    characteristic polynomial χ(x) = det(xI − A) of A = S − (tr S/n) I is built from the power
    traces p_k = tr Aᵏ (p₁ = 0, p₂ = ΣA∘A, p₃ = ΣA²∘A, p₄ = ΣA²∘A², p₅ = ΣA²∘A³, p₆ = ΣA³∘A³)
    by Newton's identities, e_k = (1/k) Σ_{i≤k} (−1)^{i−1} e_{k−i} p_i, χ(x) = Σ_k (−1)^k e_k
    x^{n−k}.  Newton's method starts at the Gershgorin bound, above λ_max: χ is real-rooted, so
    on [λ_max, ∞) it is increasing and convex and every iterate x is an upper bound of λ_max,
    while χ'/χ = Σ_i 1/(x − λ_i) ≤ n/(x − λ_max) makes x − n χ/χ' a lower bound.  A matrix whose
    upper bound falls below the best lower bound of the batch cannot hold the maximum and is
    dropped; eigvalsh then decides among the 32 survivors with the largest upper bounds (near a
    multiple root χ is flat and Newton slow).  Tested against eigvalsh.
    """
    S = np.asarray(S, float)
    N, n, _ = S.shape
    if N == 0:
        return -math.inf
    if n > 6:
        return float(np.max(np.linalg.eigvalsh(S)[:, -1]))
    A = np.transpose(S, (1, 2, 0)).copy()                     # (n, n, N), never a view of S
    diag = A[np.arange(n), np.arange(n)]                       # (n, N)
    shift = diag.sum(axis=0) / n
    A[np.arange(n), np.arange(n)] -= shift
    diag = A[np.arange(n), np.arange(n)]
    A2 = _mm(A, A)
    p = np.zeros((7, N))
    p[2] = np.einsum("ijn,ijn->n", A, A)
    p[3] = np.einsum("ijn,ijn->n", A2, A)
    p[4] = np.einsum("ijn,ijn->n", A2, A2)
    if n >= 5:
        A3 = _mm(A2, A)
        p[5] = np.einsum("ijn,ijn->n", A2, A3)
        p[6] = np.einsum("ijn,ijn->n", A3, A3)
    e = np.zeros((n + 1, N))
    e[0] = 1.0
    for k in range(1, n + 1):
        acc = np.zeros(N)
        for i in range(2, k + 1):              # p₁ = 0
            acc += (-1.0) ** (i - 1) * e[k - i] * p[i]
        e[k] = acc / k
    coef = np.stack([((-1.0) ** k) * e[k] for k in range(n + 1)])   # (n+1, N), of x^{n−k}
    scale = np.maximum(np.sqrt(p[2]), 1e-300)
    gersh = np.max(diag + np.sum(np.abs(A), axis=1) - np.abs(diag), axis=0)
    # λ_max(A) ≤ √((n−1)/n · ‖A‖_F²) for tr A = 0 (Wolkowicz–Styan)
    x = np.minimum(gersh, np.sqrt((n - 1) / n * p[2])) + 1e-12 * scale
    # a lower bound to prune with from the start: the exact λ_max of the most promising few
    top = np.unique(np.concatenate([np.argsort(-(x + shift))[:8],
                                    np.argsort(-(diag.max(axis=0) + shift))[:8]]))
    exact = float(np.max(np.linalg.eigvalsh(S[top])[:, -1]))
    lower = exact
    # pruning slack: near a multiple root the rounded χ makes the Laguerre bound x − nχ/χ' only
    # approximately a lower bound
    slack = 1e-6 * scale
    idx = np.flatnonzero(x + shift >= lower - slack)
    x = x[idx]
    for _ in range(200):
        c = coef[:, idx]
        f = c[0].copy()
        fp = np.zeros(idx.size)
        for k in range(1, n + 1):
            fp = fp * x + f
            f = f * x + c[k]
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(fp > 0, f / fp, 0.0)
        step = np.where(np.isfinite(step) & (step > 0), step, 0.0)
        sh = shift[idx]
        lower = max(lower, float(np.max(x - n * step + sh)))
        x = x - step
        keep = x + sh >= lower - slack[idx]
        done = bool(np.all(step[keep] <= 1e-13 * scale[idx][keep]))
        x, idx = x[keep], idx[keep]
        if done or idx.size <= _EXACT_FEW:
            break
    # the candidates with the largest upper bounds exactly (near a multiple root χ is flat and
    # the Newton iterate converges slowly from above)
    top = idx[np.argsort(-(x + shift[idx]), kind="stable")[:_EXACT_FEW]]
    return max(exact, float(np.max(np.linalg.eigvalsh(S[top])[:, -1])))


def normalise(P: NDArray) -> NDArray:
    """P/λ_max(P), symmetrised: the scale the surrogate works in (‖M‖ = 1)."""
    P = 0.5 * (P + P.T)
    return P / float(np.linalg.eigvalsh(P)[-1])


def _evaluate(prob: _Problem, P: NDArray, c: float) -> tuple[float, dict]:
    """The surrogate score of E_c(P) and its parts (see the module docstring)."""
    M = np.linalg.cholesky(P).T                      # P = MᵀM
    Mi = np.linalg.inv(M)
    Mn = float(np.linalg.norm(M, 2))
    n = M.shape[0]
    sc = math.sqrt(c)
    X = prob.centre + sc * prob.Z @ Mi.T
    N = X.shape[0]
    with np.errstate(all="ignore"):
        J = prob.jac(X)
        # sym(M J M⁻¹) = sym((J M⁻¹)ᵀ Mᵀ): two flat matrix products instead of N small ones
        T1 = (J.reshape(N * n, n) @ Mi).reshape(N, n, n)
        U = (np.swapaxes(T1, 1, 2).reshape(N * n, n) @ M.T).reshape(N, n, n)
        Ssym = 0.5 * (U + np.swapaxes(U, 1, 2))
        ok = np.all(np.isfinite(Ssym), axis=(1, 2))
        mu = max_lam_max_sym(Ssym[ok]) if np.any(ok) else math.nan
        Ld = np.array([float(np.nanmax(np.linalg.norm(g(X) @ Mi, axis=1))) for g in prob.lit_grad])
    if not math.isfinite(mu):
        return -math.inf, {"mu_sampled": mu}
    Ld = np.where(np.isfinite(Ld), Ld, np.inf)
    r0 = float(np.max(np.linalg.norm(prob.vertices @ M.T, axis=1)))
    t = prob.t
    S_t = np.exp(mu * t)
    den = Mn * _phi(mu, t)                                         # (T,)
    w0 = S_t * (r0 if prob.tube == "equilibrium" else Mn * prob.r_cell)
    q = np.linalg.norm(prob.D @ M.T, axis=2)                       # (Nt, T) ‖M(p(t) − x*)‖
    dE = _ratio(sc - q - w0[None, :], den[None, :])
    with np.errstate(invalid="ignore"):
        num = prob.signals / Ld[:, None, None] - w0[None, None, :]  # ℓ(p)/L̂ − w₀
    num = np.where(np.isnan(num), np.inf, num)                     # ℓ = ∞ with L̂ = ∞: no limit
    dl = _ratio(num, np.broadcast_to(den, num.shape))
    per = [_conjunct_delta(cd, t, dE, dl) for cd in prob.conds]
    score = min(per)
    if score == math.inf:
        score = float(np.min(dE))
    return score, {"mu_sampled": mu, "r0": r0, "sqrt_c": sc, "L_dual_sampled": Ld.tolist(),
                   "delta_contain": float(np.min(dE)),
                   "delta_by_conjunct": {cd.text: v for cd, v in zip(prob.conds, per)}}


def surrogate(task, P: NDArray, c: float, *, seed: int = 0, samples: int = 4000,
              tube: str = "nominal") -> tuple[float, dict]:
    """The sampled surrogate of the contraction variant's δ for E_c(P), in P's own scale.

    The score is invariant under (P, c) → (sP, sc) up to the sampling; ``detail`` has μ̂ (the
    sampled μ_P on E_c), r₀, √c, the sampled dual Lipschitz constants, min_t δ_E(t) and δ̂ per
    conjunct, all in the scale of P/λ_max(P).
    """
    prob = _problem(task, seed=seed, samples=samples, tube=tube)
    if prob is None:
        return -math.inf, {"note": "no certifiable conjunct"}
    s = float(np.linalg.eigvalsh(0.5 * (P + P.T))[-1])
    return _evaluate(prob, normalise(np.asarray(P, float)), float(c) / s)


def _tril_index(n: int) -> tuple[NDArray, NDArray]:
    return np.tril_indices(n, -1)


def _theta_of(P: NDArray) -> NDArray:
    """(log diag L, strictly lower L) of P = L Lᵀ."""
    L = np.linalg.cholesky(P)
    il = _tril_index(P.shape[0])
    return np.concatenate([np.log(np.diag(L)), L[il]])


def _P_of(theta: NDArray, n: int) -> NDArray:
    L = np.zeros((n, n))
    L[np.diag_indices(n)] = np.exp(np.clip(theta[:n], -30.0, 30.0))
    L[_tril_index(n)] = theta[n:]
    return normalise(L @ L.T)


def _sigmoid(s: float) -> float:
    return 1.0 / (1.0 + math.exp(-s)) if s >= 0 else math.exp(s) / (1.0 + math.exp(s))


def _c_range(prob: _Problem, P: NDArray) -> tuple[float, float]:
    c0 = c_min_containing(P, prob.centre, prob.initial_box)
    cmax = c_max_in_box(P, prob.centre, prob.domain) * (1.0 - _C_SHRINK)
    return c0, cmax


def _objective(prob: _Problem, x: NDArray, n: int) -> tuple[float, NDArray, float, dict]:
    """−score (to minimise), with the metric P, c and the surrogate's detail."""
    try:
        P = _P_of(x[:-1], n)
        c0, cmax = _c_range(prob, P)
    except (np.linalg.LinAlgError, ValueError, FloatingPointError):
        return _INFEASIBLE * 10, np.eye(n), 0.0, {}
    if not (cmax > 0 and c0 < cmax) or not math.isfinite(c0):
        gap = math.log(max(c0, 1e-300) / max(cmax, 1e-300)) if cmax > 0 else 50.0
        return _INFEASIBLE * (1.0 + max(gap, 0.0)), P, 0.0, {}
    c = c0 + (cmax - c0) * _sigmoid(float(x[-1]))
    try:
        score, detail = _evaluate(prob, P, c)
    except (np.linalg.LinAlgError, ValueError, FloatingPointError):
        return _INFEASIBLE * 10, P, c, {}
    if not math.isfinite(score):
        # −∞: a condition fails at t = 0, whatever δ; +∞ cannot occur (δ_E is finite for t > 0)
        return (_INFEASIBLE * 5.0 if score < 0 else -_INFEASIBLE), P, c, detail
    return -score, P, c, detail


_S_GRID = (-3.0, -1.5, 0.0, 1.5, 3.0, 6.0)


def optimise_ellipsoid(task, *, seed: int = 0, samples: int = 4000, iters: int = 200,
                       tube: str = "nominal") -> tuple[Ellipsoid | None, str, dict]:
    """The Lyapunov ellipsoid E = {(x − x*)ᵀP(x − x*) ≤ c}, X₀ ⊆ E ⊆ X, that maximises the sampled
    surrogate of the contraction variant's δ (module docstring), for
    :func:`stlc.certify.delta1.compute_rates`.

    Returns ``(ellipsoid or None, note, detail)``.  ``detail``: ``objective`` (the surrogate's
    score of the result), ``starts`` (label, start score, optimised score, iterations, evaluations
    per start), ``mu_sampled`` (the sampled μ_P on E), ``c``, ``r0``, ``delta_by_conjunct``,
    ``time_s``.  ``iters`` Nelder–Mead iterations: ⌈iters/2⌉ from every start, then ⌊iters/2⌋
    more from the best point found (a restart with a fresh simplex).  All sampling is seeded by
    ``seed``: the same arguments give the same ellipsoid.

    The surrogate only *chooses* the metric: the caller proves μ_P on the returned E by interval
    branch and bound (:func:`stlc.certify.sound.max_matrix_measure`, in
    :func:`stlc.certify.delta1.compute_rates`), and every other condition of the contraction
    variant soundly too, so a poor choice weakens the certificate but cannot make it unsound.
    """
    from scipy.optimize import minimize

    from .delta0 import lyapunov_matrices

    t0 = time.perf_counter()
    if task.kernels.jac_f_cl is None or task.kernels.jac_f_cl_expr is None:
        return None, "no symbolic Jacobian of the closed loop: μ_P cannot be proved", {"time_s": 0.0}
    prob = _problem(task, seed=seed, samples=samples, tube=tube)
    if prob is None:
        return None, "no certifiable conjunct", {"time_s": time.perf_counter() - t0}
    n = len(prob.names)
    starts = lyapunov_matrices(task)
    if not starts:
        return None, "no Lyapunov matrix P for this controller", {"time_s": time.perf_counter() - t0}
    best: tuple[float, NDArray, float, dict, str, NDArray] | None = None
    records: list[dict[str, Any]] = []
    fun = lambda x: _objective(prob, x, n)[0]  # noqa: E731

    def search(x0: NDArray, maxiter: int):
        steps = np.concatenate([np.full(n, 0.3), np.full(x0.size - n - 1, 0.15), [1.0]])
        simplex = np.vstack([x0] + [x0 + np.eye(x0.size)[i] * steps[i] for i in range(x0.size)])
        return minimize(fun, x0, method="Nelder-Mead",
                        options={"maxiter": max(1, int(maxiter)), "initial_simplex": simplex,
                                 "xatol": 1e-4, "fatol": 1e-6})

    first, second = (iters + 1) // 2, iters // 2
    runs: list[tuple[float, NDArray, dict]] = []
    for label, P0 in starts:
        try:
            th0 = _theta_of(normalise(np.asarray(P0, float)))
        except np.linalg.LinAlgError:
            records.append({"start": label, "note": "not positive definite"})
            continue
        # the start: P0 with the best c of a coarse grid
        cands = [(_objective(prob, np.append(th0, s), n), s) for s in _S_GRID]
        (f0, P_s, c_s, d_s), s0 = min(cands, key=lambda r: r[0][0])
        x0 = np.append(th0, s0)
        rec: dict[str, Any] = {"start": label, "start_objective": -f0 if f0 < _INFEASIBLE else None}
        records.append(rec)
        if best is None or f0 < best[0]:
            best = (f0, P_s, c_s, d_s, f"{label} (start)", x0)
        if f0 >= _INFEASIBLE:
            rec["note"] = "no ellipsoid of this P contains X₀ inside X"
            continue
        res = search(x0, first)
        rec.update({"iterations": int(res.nit), "evaluations": int(res.nfev)})
        f1, P1, c1, d1 = _objective(prob, res.x, n)
        rec["optimised_objective"] = -f1 if f1 < _INFEASIBLE else None
        runs.append((f1, res.x, rec))
        if f1 < best[0]:
            best = (f1, P1, c1, d1, f"{label} (optimised)", res.x)
    if runs and second > 0:
        # Nelder–Mead stalls on this non-smooth objective; a restart with a fresh simplex from
        # the best point of the first round moves it on
        f1, x1, rec = min(runs, key=lambda r: r[0])
        res = search(x1, second)
        f2, P2, c2, d2 = _objective(prob, res.x, n)
        rec["iterations"] += int(res.nit)
        rec["evaluations"] += int(res.nfev)
        rec["restarted"] = True
        if f2 < best[0]:
            rec["optimised_objective"] = -f2
            best = (f2, P2, c2, d2, f"{rec['start']} (optimised)", res.x)
    detail: dict[str, Any] = {"starts": records, "seed": seed, "samples": samples, "iters": iters}
    if best is None or best[0] >= _INFEASIBLE:
        detail["time_s"] = time.perf_counter() - t0
        return None, "no Lyapunov ellipsoid contains X₀ inside X", detail
    f, P, c, d, how, _ = best
    ell = Ellipsoid(prob.names, P, prob.centre, float(c))
    detail.update({"objective": -f, "c": float(c), "mu_sampled": d.get("mu_sampled"),
                   "r0": d.get("r0"), "delta_contain": d.get("delta_contain"),
                   "delta_by_conjunct": d.get("delta_by_conjunct"), "method": how,
                   "time_s": time.perf_counter() - t0})
    note = (f"optimised contraction metric from {how}: surrogate δ ≈ {-f:.3g}, sampled μ_P ≈ "
            f"{d.get('mu_sampled', float('nan')):.3g}, c = {c:.4g} (λ_max(P) = 1)")
    return ell, note, detail
