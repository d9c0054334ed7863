"""The global minimum of the CBF quotient over the safe set, bracketed: the paper's δ⁰ estimate.

For a barrier b of ω (a literal h_b ≥ 0), the safe set S = C_ω = X ∩ {h_μ ≥ 0 ∀ μ ∈ P(ω)} and

    q_b(x; γ) = D_b(x) + γ H_b(x),   D_b = ∇h_b·f_cl / ‖∇h_b‖,   H_b = h_b / ‖∇h_b‖ ≥ 0 on S,

or, with the spec's α, q_b = D_b + α_b(h_b)/‖∇h_b‖ (no γ); where ∇h_b = 0, q_b = +∞.  Two facts
shape the estimate:

* δ⁰_b(γ) = min_S q_b(·; γ) is non-decreasing in γ, since H_b ≥ 0 on S;
* δ⁰_b(γ) ≤ β_b = min {D_b(x) : x ∈ S, h_b(x) = 0}, the *boundary value*: at a point of S on
  h_b = 0 the α-term vanishes for every class-K α (α(0) = 0), so no α, linear or not, does
  better; and δ⁰_b(γ) → β_b as γ → ∞ (S is compact).

**Estimate.**  A pool P ⊂ S of candidate points, and U_b(γ) = min_{x ∈ P} q_b(x; γ).  Each
U_b(γ) is a value of q_b at a point of S, so U_b(γ) ≥ δ⁰_b(γ).  As a minimum over P of
non-decreasing functions of γ, U_b is non-decreasing in γ (exactly: rounding is monotone), and
since P holds the boundary point x_b with D_b(x_b) = β̂_b, U_b(γ) ≤ β̂_b at every γ.  The pool:

1. the grid minimisers of every (barrier, γ) (:func:`stlc.certify.delta0.grid_estimate`);
2. *active-set screening*: for every combination of coordinates fixed at a bound (per
   coordinate lo, hi or free: 3ⁿ combinations — the vertices, edges, …, facets and the interior
   of the box), points with the free coordinates drawn uniformly, and their Newton projections
   onto each h_b = 0 that move only the free coordinates;
3. local minimisers (SLSQP, box bounds and every h_μ ≥ 0): of q_b(·; γ) at *every* γ of the
   sweep, from the grid minimiser and the best screening points of distinct face combinations;
   and of D_b subject to h_b = 0 (the boundary value), from the best projected points.

Points within :data:`ON_TOL` of h_b = 0 count as on it (H_b = 0, α_b(h_b) = α_b(0)); points with
every h_μ ≥ −:data:`ON_TOL` count as in S.

**Bracket.**  With a symbolic model, interval branch and bound
(:func:`stlc.certify.sound.min_quotient`) gives a rigorous L_b(γ) ≤ δ⁰_b(γ); the pool's value is
its incumbent, so it stops once L_b(γ) ≥ U(γ) − tol.  At the chosen γ*,

    δ⁰(γ*) = min_b δ⁰_b(γ*) ∈ [L, U],   L = min_b L_b(γ*),  U = min_b U_b(γ*),  tolerance = U − L.

With ``alpha auto`` the reported value is the sweep's best, max_γ δ⁰(γ); that lies in [L, U] too,
since L ≤ δ⁰(γ*) ≤ max_γ δ⁰(γ) ≤ max_γ U(γ) = U (so a bound found at any γ of the sweep serves).
The boundary value: L_b(γ) ≤ δ⁰_b(γ) ≤ β_b at every γ, so the bounds of the γ rounds bracket
β_b already when they come within the tolerance of β̂_b (as when the minimum at γ* lies on
h_b = 0); otherwise a branch and bound at Γ = :data:`GAMMA_BOUNDARY` does, where only boxes
within ~tol/Γ of h_b = 0 survive, so that L_b(Γ) tends to β_b.  The branch and bound doubles as
a global search: its box centres are evaluated (for the boundary value after a Newton projection
onto h_b = 0), and a centre that beats the pool by more than the tolerance is polished, added to
the pool, and the bracket run again (at most :data:`BRACKET_ROUNDS` times).  A Python model has
no symbolic form: its estimate is the pool's, with no bracket.

Cost: one grid pass (shared with the raw grid minimum), 3ⁿ·(a few hundred) screening points,
about 2 local searches per barrier and γ, and one or two branch and bounds with a good
incumbent (on the paper's Segway domain about 1 s in all).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from ..spec import ir
from . import sound

#: |h| at most this counts as on h = 0, h ≥ −ON_TOL as in the safe set
ON_TOL = 1e-12
#: the γ of the boundary value's branch and bound (L(Γ) ≤ δ⁰(Γ) ≤ β)
GAMMA_BOUNDARY = 1e8
#: at most this many face combinations (3ⁿ for n ≤ 8; a seeded draw of them beyond)
MAX_COMBINATIONS = 3 ** 8
#: screening points over all face combinations (at least 4 per combination with free coordinates)
SCREEN_POINTS = 24_000
#: local searches per (barrier, γ) and per boundary value, from distinct face combinations
STARTS_PER_GAMMA = 2
STARTS_BOUNDARY = 4
#: rounds of (bracket, polish what the branch and bound found)
BRACKET_ROUNDS = 3
_TABLE_CHUNK = 16_384


@dataclass(frozen=True)
class SoundForm:
    """What the interval branch and bound needs of one barrier: ∇h, h and ∂(∇h·f)/∂x as IR, and
    the spec's α composed with h (None for the linear γh); ``gain`` = c when the spec's α is
    exactly α(h) = c·h (then bounded as γ = c, whose enclosure clips h at 0 on the safe set)."""

    grad: tuple[ir.Expr, ...]
    h: ir.Expr
    g_grad: tuple[ir.Expr, ...] | None = None
    alpha_of_x: ir.Expr | None = None
    gain: float | None = None


@dataclass(frozen=True)
class Symbolic:
    """The symbolic closed loop f_cl (IR), the region S (root box X, every literal's h as a
    membership barrier) and one :class:`SoundForm` per barrier."""

    f: tuple[ir.Expr, ...]
    region: sound.Region
    forms: tuple[SoundForm, ...]


def face_combinations(n: int, rng: np.random.Generator) -> NDArray[np.int8]:
    """Every combination of coordinates fixed at a bound, shape (K, n), entries −1 (at lo), +1
    (at hi) or 0 (free); all 3ⁿ of them for 3ⁿ ≤ :data:`MAX_COMBINATIONS`, else the interior,
    the 2n facets and a seeded draw of the others."""
    if 3 ** n <= MAX_COMBINATIONS:
        return np.array(list(itertools.product((0, -1, 1), repeat=n)), np.int8).reshape(-1, n)
    base = [np.zeros(n, np.int8)]
    for i in range(n):
        for s in (-1, 1):
            e = np.zeros(n, np.int8)
            e[i] = s
            base.append(e)
    drawn = rng.integers(-1, 2, size=(MAX_COMBINATIONS - len(base), n)).astype(np.int8)
    return np.unique(np.concatenate([np.array(base), drawn]), axis=0)


def face_samples(lo: NDArray, hi: NDArray, combos: NDArray, rng: np.random.Generator,
                 total: int = SCREEN_POINTS) -> tuple[NDArray, NDArray]:
    """Points on each face combination: fixed coordinates at their bound, free ones uniform.
    Returns (X (m, n), combination index (m,)); a vertex gets one point."""
    n_free = (combos == 0).sum(axis=1)
    per = max(4, total // max(1, int(np.count_nonzero(n_free))))
    counts = np.where(n_free > 0, per, 1)
    idx = np.repeat(np.arange(len(combos)), counts)
    C = combos[idx]
    X = lo + (hi - lo) * rng.random((idx.size, lo.size))
    X = np.where(C < 0, lo, np.where(C > 0, hi, X))
    return X, idx


def project(h: Callable, grad: Callable, X: NDArray, movable: NDArray, lo: NDArray, hi: NDArray,
            iters: int = 30) -> tuple[NDArray, NDArray]:
    """Newton steps x ← clip(x − h(x) g/‖g‖²) onto h = 0, g = ∇h restricted to the ``movable``
    coordinates (boolean, shape of X).  Returns (X, on) with on = |h(X)| ≤ ON_TOL."""
    X = np.array(X, float, copy=True)
    M = np.asarray(movable, bool)
    for _ in range(iters):
        with np.errstate(all="ignore"):
            hv = h(X)
            g = np.where(M, grad(X), 0.0)
            g2 = np.sum(g * g, axis=1)
            step = np.where((g2 > 0) & np.isfinite(hv), hv / np.where(g2 > 0, g2, 1.0), 0.0)
        X = np.clip(X - step[:, None] * g, lo, hi)
        if not np.any(np.abs(step) > 0):
            break
    with np.errstate(all="ignore"):
        hv = h(X)
    return X, np.abs(hv) <= ON_TOL


@dataclass
class Pool:
    """Candidate points of S with, per barrier b, D_b, H_b (0 for a spec α) and the α-term
    (0 for the linear α), so that q_b(x; γ) = D_b + γ H_b + α-term, and whether x is on h_b = 0.

    Arrays: ``X`` (m, n); ``D``, ``H``, ``Aterm`` and ``on`` (nb, m); ``group`` (m,) the face
    combination a point came from (−1: the grid, −2: a local search, −3: the branch and bound).
    """

    barriers: Sequence[Any]
    f_cl: Callable
    lo: NDArray
    hi: NDArray
    X: NDArray = field(default=None)        # type: ignore[assignment]
    D: NDArray = field(default=None)        # type: ignore[assignment]
    H: NDArray = field(default=None)        # type: ignore[assignment]
    Aterm: NDArray = field(default=None)    # type: ignore[assignment]
    on: NDArray = field(default=None)       # type: ignore[assignment]
    group: NDArray = field(default=None)    # type: ignore[assignment]

    def __post_init__(self) -> None:
        nb, n = len(self.barriers), self.lo.size
        self.X = np.empty((0, n))
        self.D = np.empty((nb, 0))
        self.H = np.empty((nb, 0))
        self.Aterm = np.empty((nb, 0))
        self.on = np.empty((nb, 0), bool)
        self.group = np.empty(0, int)

    def parts(self, X: NDArray) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:
        """(in S, D, H, α-term, on h_b = 0) at the points X (m, n), X inside the box."""
        X = np.atleast_2d(np.asarray(X, float))
        m = X.shape[0]
        nb = len(self.barriers)
        D, H, A = np.full((nb, m), np.inf), np.zeros((nb, m)), np.zeros((nb, m))
        on = np.zeros((nb, m), bool)
        inside = np.all((X >= self.lo) & (X <= self.hi), axis=1)
        with np.errstate(all="ignore"):
            F = self.f_cl(X)
            for i, b in enumerate(self.barriers):
                hv = np.asarray(b.h(X), float).reshape(m)
                gv = np.asarray(b.grad(X), float).reshape(m, -1)
                nrm = np.sqrt(np.sum(gv * gv, axis=1))
                good = nrm > 0
                inside &= hv >= -ON_TOL
                on[i] = np.abs(hv) <= ON_TOL
                h_eff = np.where(on[i], 0.0, np.maximum(hv, 0.0))
                d = np.sum(gv * F, axis=1) / nrm
                if b.alpha_fn is not None:
                    a = np.asarray(b.alpha_fn(h_eff), float).reshape(m) / nrm
                    A[i] = np.where(good & np.isfinite(a), a, 0.0)
                else:
                    H[i] = np.where(good, h_eff / nrm, 0.0)
                # ∇h = 0: no constraint on the disturbance (q = +∞); an overflow: no value
                D[i] = np.where(good & np.isfinite(d), d, np.inf)
        return inside, D, H, A, on

    def add(self, X: NDArray, group: int | NDArray) -> int:
        """Add the points of X that lie in S; returns how many."""
        X = np.atleast_2d(np.asarray(X, float))
        if X.shape[0] == 0:
            return 0
        X = np.clip(X, self.lo, self.hi)
        inside, D, H, A, on = self.parts(X)
        keep = inside
        if not np.any(keep):
            return 0
        grp = np.broadcast_to(np.asarray(group, int), (X.shape[0],))[keep]
        self.X = np.concatenate([self.X, X[keep]])
        self.D = np.concatenate([self.D, D[:, keep]], axis=1)
        self.H = np.concatenate([self.H, H[:, keep]], axis=1)
        self.Aterm = np.concatenate([self.Aterm, A[:, keep]], axis=1)
        self.on = np.concatenate([self.on, on[:, keep]], axis=1)
        self.group = np.concatenate([self.group, grp])
        return int(np.count_nonzero(keep))

    def q(self, b: int, gamma: float) -> NDArray:
        """q_b(x; γ) at every pool point (m,)."""
        return self.D[b] + gamma * self.H[b] + self.Aterm[b]

    def table(self, gammas: Sequence[float]) -> tuple[NDArray, NDArray]:
        """U[b, g] = min over the pool of q_b(·; γ_g), and the index of the point attaining it."""
        g = np.asarray(gammas, float)
        nb, m = self.D.shape
        U, idx = np.full((nb, g.size), np.inf), np.full((nb, g.size), -1)
        for b in range(nb):
            for s in range(0, m, _TABLE_CHUNK):          # memory: γ × chunk, not γ × pool
                Q = self.D[b, None, s:s + _TABLE_CHUNK] + g[:, None] * self.H[b, None, s:s + _TABLE_CHUNK] \
                    + self.Aterm[b, None, s:s + _TABLE_CHUNK]
                j = np.argmin(Q, axis=1)
                v = Q[np.arange(g.size), j]
                better = v < U[b]                          # strict: the first point wins a tie
                U[b] = np.where(better, v, U[b])
                idx[b] = np.where(better, s + j, idx[b])
        return U, idx

    def boundary(self, b: int) -> tuple[float, int]:
        """β̂_b = min of D_b over the pool points on h_b = 0, and its index (inf, −1 if none)."""
        d = np.where(self.on[b], self.D[b], np.inf)
        if d.size == 0 or not np.isfinite(d).any():
            return float("inf"), -1
        j = int(np.argmin(d))
        return float(d[j]), j

    def starts(self, values: NDArray, k: int, mask: NDArray | None = None) -> list[int]:
        """Indices of the k best points by ``values``, at most one per face combination (the
        grid, local searches and branch-and-bound points each count as their own group)."""
        v = np.where(np.isfinite(values), values, np.inf)
        if mask is not None:
            v = np.where(mask, v, np.inf)
        order = np.lexsort((v, self.group))
        first = order[np.unique(self.group[order], return_index=True)[1]]
        first = first[np.isfinite(v[first])]
        best = first[np.argsort(v[first], kind="stable")]
        return [int(i) for i in best[:k]]


# --------------------------------------------------------------------------- local searches


def _objective(b, f_cl, gamma: float | None) -> Callable[[NDArray], float]:
    """x ↦ q_b(x; γ) (the spec's α when b has one), or D_b(x) with ``gamma=None``; ∇h_b = 0
    gives a large value, so a local search moves away from it."""
    scale = 1.0 / (1.0 + (gamma or 0.0))

    def fun(x: NDArray) -> float:
        X = x[None, :]
        with np.errstate(all="ignore"):
            gv = b.grad(X)
            nrm = float(np.sqrt(np.sum(gv * gv)))
            if not nrm > 0:
                return 1e12
            num = float(np.sum(gv * f_cl(X)))
            if gamma is not None:
                hv = b.h(X)
                num += float(np.asarray(b.alpha_fn(hv)).reshape(-1)[0]) if b.alpha_fn is not None \
                    else gamma * float(np.asarray(hv).reshape(-1)[0])
        v = num / nrm * scale
        return v if np.isfinite(v) else 1e12
    return fun


def local_search(pool: Pool, bi: int, gamma: float | None, x0: NDArray) -> NDArray | None:
    """SLSQP from x0 with the box bounds and every h_μ ≥ 0: min q_b(·; γ), or with ``gamma=None``
    min D_b subject to h_b = 0.  The result is repaired onto S (Newton steps onto the h that
    it violates by rounding, onto h_b = 0 for the boundary) and returned, or None."""
    from scipy.optimize import minimize

    bars = pool.barriers
    b = bars[bi]
    cons = []
    for j, m in enumerate(bars):
        kind = "eq" if (gamma is None and j == bi) else "ineq"
        cons.append({"type": kind, "fun": (lambda x, m=m: float(np.asarray(m.h(x[None, :])).reshape(-1)[0]))})
    try:
        with np.errstate(all="ignore"):
            r = minimize(_objective(b, pool.f_cl, gamma), np.asarray(x0, float), method="SLSQP",
                         bounds=list(zip(pool.lo, pool.hi)), constraints=cons,
                         options={"maxiter": 200, "ftol": 1e-12})
    except (ValueError, FloatingPointError, np.linalg.LinAlgError):
        return None
    x = np.clip(np.asarray(r.x, float), pool.lo, pool.hi)
    if not np.all(np.isfinite(x)):
        return None
    return repair(pool, x, bi if gamma is None else None)


def repair(pool: Pool, x: NDArray, on: int | None = None) -> NDArray | None:
    """x moved onto S: Newton steps onto h_μ = 0 for each h_μ < 0 (a local search ends on its
    active constraints up to rounding), and onto h_on = 0 when ``on`` is given."""
    X = x[None, :].copy()
    movable = np.ones_like(X, bool)
    for _ in range(3):
        changed = False
        for j, m in enumerate(pool.barriers):
            hv = float(np.asarray(m.h(X)).reshape(-1)[0])
            if (j == on and abs(hv) > ON_TOL) or hv < -ON_TOL:
                if not abs(hv) < 1e-3 * (1.0 + abs(hv)) and j != on:
                    return None          # far outside S: not a rounding matter
                X, _ = project(m.h, m.grad, X, movable, pool.lo, pool.hi)
                changed = True
        if not changed:
            break
    inside, D, _, _, on_b = pool.parts(X)
    if not inside[0] or (on is not None and not on_b[on, 0]):
        return None
    return X[0]


# --------------------------------------------------------------------------- brackets


@dataclass(frozen=True)
class Bracket:
    """A rigorous lower bound of a minimum from interval branch and bound: ``lower`` ≤ the true
    minimum; ``found`` the best point value seen at its box centres (with ``found_at``), ``boxes``
    and ``converged`` (lower ≥ incumbent − tol)."""

    lower: float
    found: float
    found_at: NDArray | None
    boxes: int
    converged: bool


def bracket(pool: Pool, sym: Symbolic, bi: int, gamma: float | None, incumbent: float, tol: float,
            max_boxes: int) -> Bracket:
    """A rigorous lower bound of min_S q_b(·; γ) (γ None: of the boundary value β_b, through
    L_b(Γ) ≤ β_b at Γ = :data:`GAMMA_BOUNDARY`), with the pool's value ``incumbent`` as the
    branch and bound's best known value, so that it stops once the bound is within ``tol``."""
    form = sym.forms[bi]
    b = pool.barriers[bi]
    g = GAMMA_BOUNDARY if gamma is None else float(gamma)
    alpha = form.alpha_of_x if gamma is not None else None
    linear_gain = None
    if alpha is not None and form.gain is not None:
        alpha, linear_gain = None, float(form.gain)
    best: list[Any] = [np.inf, None]
    n = pool.lo.size
    names = sym.region.names

    def sample(centres) -> NDArray:
        X = np.stack([np.asarray(centres[nm], float) for nm in names], axis=1).reshape(-1, n)
        if gamma is None:
            X, on = project(b.h, b.grad, X, np.ones_like(X, bool), pool.lo, pool.hi, iters=8)
        inside, D, H, A, on_b = pool.parts(X)
        v = D[bi] + (0.0 if gamma is None else g) * H[bi] + (A[bi] if gamma is not None else 0.0)
        ok = inside & (on_b[bi] if gamma is None else True)
        v = np.where(ok & np.isfinite(v), v, np.inf)
        if v.size:
            j = int(np.argmin(v))
            if v[j] < best[0]:
                best[0], best[1] = float(v[j]), X[j].copy()
            # the pool's value enters as the best known one (an estimate, never used to prune)
            v = v.copy()
            v[j] = min(v[j], incumbent)
        return v

    gb = linear_gain if linear_gain is not None else (0.0 if alpha is not None else g)
    bd = sound.min_quotient(form.grad, form.h, sym.f, gb,
                            sym.region, tol=tol, max_boxes=max_boxes, sample_fn=sample,
                            alpha_of_x=alpha, g_grad=form.g_grad)
    lower = float(bd.value)
    return Bracket(lower, float(best[0]), best[1], int(bd.boxes),
                   bool(lower >= min(incumbent, best[0]) - tol))


# --------------------------------------------------------------------------- the estimate


@dataclass(frozen=True)
class Estimate:
    """The paper's δ⁰ estimate (see the module docstring).

    ``curve`` U(γ) = min_b U_b(γ) at every γ of the sweep (non-decreasing, ≤ the boundary value);
    ``gamma_index`` the chosen γ (the first that attains the curve's maximum; 0 with the spec's α);
    ``value`` = U(γ*) and ``argmin`` its point; ``lower`` the rigorous lower bound of δ⁰(γ*)
    (None without a symbolic model), ``tolerance`` = value − lower; per barrier ``boundary``
    (label, β̂_b, its point, the lower bound of β_b); counts in ``search``.
    """

    curve: tuple[float, ...]
    gamma_index: int
    value: float
    argmin: NDArray | None
    lower: float | None
    tolerance: float | None
    tolerance_target: float | None
    boundary: tuple[dict, ...]
    search: dict


def _tol(opts_tol: float, v: float) -> float:
    return float(opts_tol) * max(1.0, abs(v)) if np.isfinite(v) else float(opts_tol)


def estimate(barriers: Sequence[Any], f_cl: Callable, lo: NDArray, hi: NDArray, gammas: Sequence[float], *,
             grid_points: NDArray, rng: np.random.Generator, symbolic: Symbolic | None,
             tol: float, max_boxes: int) -> Estimate:
    """The global minimum of the paper's δ⁰ problem over the γ sweep (module docstring).

    ``grid_points`` (k, n): the grid minimisers to seed the pool with; ``tol`` the branch and
    bound's tolerance relative to max(1, |value|); ``max_boxes`` its budget per bracket.
    """
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    n, nb = lo.size, len(barriers)
    gam = np.asarray(gammas, float)
    auto = any(b.alpha_fn is None for b in barriers)
    pool = Pool(barriers, f_cl, lo, hi)
    pool.add(grid_points, -1)
    combos = face_combinations(n, rng)
    S, grp = face_samples(lo, hi, combos, rng)
    screened = pool.add(S, grp)
    free = combos[grp] == 0
    projected = 0
    for b in barriers:
        has_free = free.any(axis=1)
        P, on = project(b.h, b.grad, S[has_free], free[has_free], lo, hi)
        projected += pool.add(P[on], grp[has_free][on])
    searches = 0
    # the boundary value first: every later table is capped by it
    for bi in range(nb):
        for j in pool.starts(np.where(pool.on[bi], pool.D[bi], np.inf), STARTS_BOUNDARY):
            x = local_search(pool, bi, None, pool.X[j])
            searches += 1
            if x is not None:
                pool.add(x, -2)
    # every γ of the sweep (one row with the spec's α)
    gis = range(len(gam)) if auto else range(1)
    for bi, b in enumerate(barriers):
        done: list[NDArray] = []
        for gi in (gis if b.alpha_fn is None else range(1)):
            g = float(gam[gi]) if b.alpha_fn is None else None
            for j in pool.starts(pool.q(bi, g or 0.0), STARTS_PER_GAMMA):
                x0 = pool.X[j]
                x = local_search(pool, bi, g if g is not None else 0.0, x0)
                searches += 1
                if x is not None and not any(np.array_equal(x, y) for y in done):
                    pool.add(x, -2)
                    done.append(x)
    boxes = 0
    rounds = 0

    def choose() -> tuple[NDArray, NDArray, int]:
        U, idx = pool.table(gam)
        curve = U.min(axis=0)
        gi = int(np.flatnonzero(curve >= curve.max())[0]) if auto else 0
        return U, idx, gi

    # the bracket of the chosen γ; what its search finds enters the pool, and γ is chosen again
    U, idx, gi = choose()
    lower = None
    target = None
    low_b = [-np.inf] * nb          # per barrier, the best lower bound of β_b seen
    for rounds in range(1, (BRACKET_ROUNDS + 1) if symbolic is not None else 1):
        value = float(U[:, gi].min())
        if not np.isfinite(value):
            break
        target = _tol(tol, value)
        gb = [float(gam[gi]) if b.alpha_fn is None else 0.0 for b in barriers]
        brs = [bracket(pool, symbolic, bi, gb[bi], value, target, max_boxes) for bi in range(nb)]
        boxes += sum(br.boxes for br in brs)
        # each round's bound is one of the sweep's maximum too, since δ⁰(γ) ≤ max over the sweep;
        # and L_b(γ) ≤ δ⁰_b(γ) ≤ β_b at every γ
        low = min(br.lower for br in brs)
        lower = low if lower is None else max(lower, low)
        low_b = [max(a, br.lower) for a, br in zip(low_b, brs)]
        better = [(bi, br) for bi, br in enumerate(brs) if br.found_at is not None and br.found < value - target]
        if not better:
            break
        for bi, br in better:
            x = local_search(pool, bi, gb[bi], br.found_at)
            searches += 1
            pool.add(np.array([br.found_at] + ([x] if x is not None else [])), -3)
        U, idx, gi = choose()
    # the boundary value per barrier: bracketed by the γ rounds already when their bound is
    # within the tolerance of it, else by its own branch and bound at Γ
    boundary = []
    for bi, b in enumerate(barriers):
        bv, j = pool.boundary(bi)
        entry: dict[str, Any] = {"barrier": b.label, "value": None, "point": None, "lower_bound": None}
        if symbolic is not None and np.isfinite(low_b[bi]) and (low_b[bi] >= bv - _tol(tol, bv) or not np.isfinite(bv)):
            entry["lower_bound"] = low_b[bi]
        else:
            for _ in range(BRACKET_ROUNDS if symbolic is not None else 0):
                bv, j = pool.boundary(bi)
                bt = _tol(tol, bv)
                br = bracket(pool, symbolic, bi, None, bv, bt, max_boxes)
                boxes += br.boxes
                entry["lower_bound"] = max(br.lower, low_b[bi])
                if br.found_at is None or not br.found < bv - bt:
                    break
                x = local_search(pool, bi, None, br.found_at)
                searches += 1
                pool.add(np.array([br.found_at] + ([x] if x is not None else [])), -3)
        bv, j = pool.boundary(bi)
        if j >= 0:
            entry.update({"value": bv, "point": pool.X[j].copy()})
        if entry["lower_bound"] is not None and entry["value"] is not None:
            entry["lower_bound"] = min(entry["lower_bound"], entry["value"])
            entry["tolerance"] = entry["value"] - entry["lower_bound"]
        else:
            entry["tolerance"] = None
        boundary.append(entry)
    # boundary points found last may lower the curve at large γ (U stays ≥ the truth ≥ lower)
    U, idx, gi = choose()
    curve = U.min(axis=0)
    value = float(curve[gi])
    bstar = int(np.argmin(U[:, gi]))
    j = int(idx[bstar, gi])
    argmin = pool.X[j].copy() if j >= 0 and np.isfinite(value) else None
    if lower is not None:
        lower = min(lower, value)
    tolerance = None if lower is None else float(value - lower)
    target = None if target is None else _tol(tol, value)
    converged = None if tolerance is None or target is None else bool(tolerance <= target)
    return Estimate(
        curve=tuple(float(v) for v in curve), gamma_index=gi, value=value, argmin=argmin,
        lower=lower, tolerance=None if lower is None else float(value - lower),
        tolerance_target=target, boundary=tuple(boundary),
        search={"face_combinations": int(len(combos)), "screening_points": int(screened),
                "boundary_projections": int(projected), "local_searches": int(searches),
                "pool_points": int(pool.X.shape[0]), "boxes": int(boxes), "bracket_rounds": int(rounds),
                "converged": converged})


__all__ = ["ON_TOL", "GAMMA_BOUNDARY", "SoundForm", "Symbolic", "Pool", "Bracket", "Estimate",
           "face_combinations", "face_samples", "project", "local_search", "repair", "bracket", "estimate"]
