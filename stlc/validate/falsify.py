"""Falsification: search the smallest disturbance radius δ that breaks the task.

Goal: an empirical upper bound on the rejectable radius,

    δ_upper = min { δ : ∃ x₀ ∈ X₀, d with ‖d(t)‖₂ ≤ δ, such that ρ(φ, x(·; x₀, d)) < 0 },

so that ``certified δ ≤ true radius ≤ δ_upper``.  A violation found at ``δ ≤ certified`` means
the certificate is wrong (``contradicts_certificate``).

**Disturbance semantics (held per step).**  Every disturbance here is a table
``D ∈ ℝ^{T×n}``: ``d(t) = D[k]`` on ``[t_k, t_{k+1})``, ``t_k = k·dt``, exactly the
zero-order hold of :func:`stlc.numerics.simulate.simulate`.  Every row is projected into the
ball (:func:`stlc.numerics.disturbances.project_to_ball`), so ``‖D[k]‖₂ ≤ δ`` exactly.  A
counterexample reports this table; simulating it again reproduces the trajectory bit for bit.

**Outer loop.**  Bracket, then bisect on δ, per method.  The bracket grows δ geometrically (×2)
from ``cap·2⁻¹²`` until a method finds a violation or ``cap`` is reached (the optimal-control
search starts instead from the greedy result and shrinks it by factors of 8); the default cap is
``10 · max ‖f_cl(x)‖₂`` over a sample of the domain (vertices and 256 seeded points): a
disturbance ten times stronger than the fastest closed-loop motion overrides the controller
anywhere, so a task that survives it is, for practical purposes, not falsifiable by size alone.
The bisection is the Illinois variant of regula falsi on the attack's objective (negative once
violated), safeguarded to the middle 80 % of the bracket, and stops at relative width ``rtol``
(1e-3) or at the budget.

**Inner loop** (an attack at fixed δ; stops at the first verified violation):

1. ``greedy``: the state feedback ``d = −δ ∇h_{j*}/‖∇h_{j*}‖``, ``j* = argmin_j h_j(x)`` of
   :class:`~stlc.numerics.disturbances.AdversarialDisturbance`, from the worst nominal initial
   states and the vertices of X₀: a cheap baseline.
2. ``optimal_control``: Pontryagin's principle for ``min J = s·Σ_k w_k h_j(x(t_k))`` over
   ``‖d‖ ≤ δ`` and x₀.  With the Hamiltonian ``λᵀ(f_cl(x) + d)``, the minimiser is
   ``d(t) = −δ λ(t)/‖λ(t)‖`` and the costate obeys ``λ̇ = −Df_cl(x)ᵀ λ`` with jumps
   ``λ(t_k⁻) = λ(t_k⁺) + s·w_k ∇h_j(x(t_k))``, ending at ``λ(T⁺) = 0``.  For a single weight
   at ``T′`` this is the textbook ``λ(T′) = ∇h(x(T′))``.  ``∂J/∂x₀ = λ(0)``, so x₀ moves to the
   vertex of the box X₀ that ``−λ(0)`` points to (for a constrained X₀: the point of a seeded
   pool of members, with the feasible vertices, that minimises ``λ(0)ᵀx₀``).  Each sweep is a
   forward simulation with the current d, a backward costate integration along it (Heun), and
   the update ``d ← δ·normalise(d + α(d_new − d))`` (α = 1, then 0.6).  Where ``λ = 0`` (after
   the last weighted sample) d is the greedy direction of the target predicate.

   Objectives come from the formula (a heuristic: every candidate is scored by the exact
   robustness, so a poor objective only costs time).  Each predicate occurrence gets its
   polarity s (−1 under an odd number of negations) and its innermost temporal operator with
   the time range accumulated from the root.  Under ``G[a,b]`` (or ``F`` under negation) the
   binding time is any ``T′`` of the window: one objective per ``T′`` on a grid of up to 10
   times, ``w = e_{T′}``.  Under ``F[a,b]`` the value is a max over the window, and lowering
   one sample only moves the max, so the objective is the soft-max
   ``w_k ∝ exp((h_k − max h)/τ)`` over the window (``τ`` = 5 % of the current spread of h
   there), recomputed at every sweep: it pushes the whole window down, mostly where it is
   highest.  ``U`` is treated as ``G`` for its left and ``F`` for its right operand.  All
   objectives and several x₀ starts (the worst nominal initial states) run as one batch.
3. ``differential_evolution``: :func:`scipy.optimize.differential_evolution` (seeded,
   ``polish=False``, vectorised) over ``z = (u, v_1..v_K)``: ``x₀ = lo + u ⊙ (hi − lo)``,
   ``u ∈ [0,1]ⁿ``, and K = 10 pieces ``v_j ∈ [−1, 1]ⁿ`` mapped onto the ball by
   ``d_j = δ·v_j / max(1, ‖v_j‖)`` (most of the cube maps to the sphere, where worst cases
   live).  The initial population holds the optimal-control solution (averaged per piece), the
   worst nominal initial states, the caller's ``hints`` and seeded uniform points.  It refines
   the bracket below the best δ found by the cheaper methods, each attack bounded by a slice
   of the remaining budget and 60 generations.  Below the best δ found so far it line-searches
   ``δ = δ_best·(1 − s)`` with s = 1 %, doubled after a success and quartered after a failure,
   and stops after a failure at s = 1 % (so its resolution is 1 %).

**Verification.**  A candidate counts only after an independent re-simulation (a fresh
:func:`simulate` call on the exact table D, one trial) gives ``ρ < 0`` (or a Boolean violation
at ρ = 0) with the robustness recomputed.  The reported counterexample is also integrated by
``solve_ivp`` with the same held values (``robustness_reference``).  Blown-up runs are never
counterexamples.

Seeded: all draws come from ``seed``.  Bounded: every loop checks the deadline
``budget_s`` and returns the best verified result so far (which then depends on machine speed);
the one ``solve_ivp`` reference run of the reported counterexample happens after the search.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from ..errors import UsageError
from ..spec import ir
from ._common import Scorer, pick_dt, set_view, x0_dict

__all__ = ["falsify", "objectives", "Objective"]

FArray = NDArray[np.float64]
METHODS = ("nominal", "greedy", "optimal_control", "differential_evolution")
_PIECES = 10
_SWEEPS = 12
_GRID_T = 10
_RTOL = 1e-3
_DE_STEP = 0.01
_DE_GENERATIONS = 60


class _Timeout(Exception):
    pass


class _Found(Exception):
    def __init__(self, cand: "_Cand") -> None:
        self.cand = cand


@dataclass
class _Cand:
    """A candidate (or verified) counterexample: x₀, the held table D (T, n), at radius delta."""

    x0: FArray
    D: FArray
    delta: float
    rho: float
    method: str
    objective: float = math.nan  # the attack's own objective (for the δ root search)


@dataclass(frozen=True)
class Objective:
    """``J = s · Σ_k w_k h_j(x(t_k))``: point weight at ``t`` (kind "point") or a soft-max
    over ``[t + a, t + b]`` (kind "softmax")."""

    pred: int
    sign: float
    kind: str
    t: float
    a: float = 0.0
    b: float = 0.0


def objectives(formula: ir.Formula, preds: tuple[ir.Pred, ...], horizon: float,
               grid: int = _GRID_T) -> list[Objective]:
    """The optimal-control objectives of a formula (see the module docstring), deduplicated."""
    index = {p: j for j, p in enumerate(preds)}
    out: list[Objective] = []
    seen: set[tuple] = set()
    # (node, lo, hi, sign, inner) with inner = None | ("G", a, b) | ("F", a, b)
    stack: list[tuple[Any, float, float, float, Any]] = [(formula, 0.0, 0.0, 1.0, None)]

    def add(o: Objective) -> None:
        key = (o.pred, o.sign, o.kind, round(o.t, 12), round(o.a, 12), round(o.b, 12))
        if key not in seen:
            seen.add(key)
            out.append(o)

    def grid_of(lo: float, hi: float) -> np.ndarray:
        lo, hi = min(lo, horizon), min(hi, horizon)
        return np.array([lo]) if hi <= lo else np.linspace(lo, hi, grid)

    while stack:
        node, lo, hi, s, inner = stack.pop()
        if isinstance(node, ir.Pred):
            j = index.get(node)
            if j is None:
                continue
            kind = None if inner is None else inner[0]
            if kind is not None and s < 0:
                kind = "F" if kind == "G" else "G"
            if kind == "F":
                a, b = inner[1], inner[2]
                for t in grid_of(lo, hi):
                    add(Objective(j, s, "softmax", float(t), a, b))
            else:
                a, b = (inner[1], inner[2]) if inner is not None else (0.0, 0.0)
                for t in grid_of(lo + a, hi + b):
                    add(Objective(j, s, "point", float(t)))
        elif isinstance(node, ir.Not):
            stack.append((node.arg, lo, hi, -s, inner))
        elif isinstance(node, (ir.And, ir.Or)):
            for ch in node.args:
                stack.append((ch, lo, hi, s, inner))
        elif isinstance(node, ir.Always):
            if isinstance(node.arg, ir.Pred):
                stack.append((node.arg, lo, hi, s, ("G", node.a, node.b)))
            else:
                stack.append((node.arg, lo + node.a, hi + node.b, s, None))
        elif isinstance(node, ir.Eventually):
            if isinstance(node.arg, ir.Pred):
                stack.append((node.arg, lo, hi, s, ("F", node.a, node.b)))
            else:
                stack.append((node.arg, lo + node.a, hi + node.b, s, None))
        elif isinstance(node, ir.Until):
            stack.append((node.left, lo, hi, s, ("G", 0.0, node.b)) if isinstance(node.left, ir.Pred)
                         else (node.left, lo, hi + node.b, s, None))
            stack.append((node.right, lo, hi, s, ("F", node.a, node.b)) if isinstance(node.right, ir.Pred)
                         else (node.right, lo + node.a, hi + node.b, s, None))
    return out


class _Table:
    """``d(t, X) = D[:, k]`` with ``k = round((t − t₀)/dt)``: the held-per-step table."""

    state_feedback = False
    piecewise_constant = False

    def __init__(self, D: FArray, t0: float, dt: float) -> None:
        self.D = D
        self.t0 = t0
        self.dt = dt

    def breakpoints(self) -> FArray:
        return np.empty(0)

    def __call__(self, t: float, X: FArray | None = None) -> FArray:
        k = int(round((float(t) - self.t0) / self.dt))
        return self.D[:, min(max(k, 0), self.D.shape[1] - 1)]


class _Recorded:
    """Wrap a bound state-feedback disturbance and keep every held value it returned."""

    def __init__(self, inner, N: int, T: int, n: int, t0: float, dt: float) -> None:
        self.inner = inner
        self.D = np.zeros((N, max(T, 1), n))
        self.t0, self.dt, self.T = t0, dt, T

    def __call__(self, t: float, X: FArray) -> FArray:
        D = np.asarray(self.inner(t, X), dtype=np.float64)
        k = int(round((float(t) - self.t0) / self.dt))
        if 0 <= k < self.T:
            self.D[:, k] = D
        return D


class _Problem:
    """Everything an attack needs, plus the evaluation counter and the deadline."""

    def __init__(self, task, dt: float, initial: Any, deadline: float, seed: int) -> None:
        from ..numerics.simulate import n_steps

        self.task = task
        self.scorer = Scorer(task)
        self.f_cl = task.kernels.f_cl
        self.jac = task.kernels.jac_f_cl
        self.n = len(task.state_names)
        self.dt = dt
        self.H = self.scorer.horizon
        self.T = n_steps(self.H, dt)
        self.domain = (task.domain.lo, task.domain.hi)
        self.set = set_view(task, initial)
        self.deadline = deadline
        self.seed = seed
        self.evaluations = 0
        self.times = dt * np.arange(self.T + 1)
        self.objectives = objectives(self.scorer.formula, self.scorer.preds, self.H)

    def check_time(self) -> None:
        if time.perf_counter() > self.deadline:
            raise _Timeout()

    def simulate(self, X0: FArray, D: FArray | None, *, states: bool = False):
        """Run rows ``X0`` with tables ``D`` (N, T, n) (None: no disturbance); returns
        ``(rho, satisfied, result)``; blown-up rows have ρ = NaN."""
        from ..numerics.simulate import simulate

        dist = None if D is None or self.T == 0 else _Table(D, 0.0, self.dt)
        rec = "full" if states else self.scorer.record()
        res = simulate(self.f_cl, X0, self.H, self.dt, disturbance=dist, domain=self.domain, record=rec)
        self.evaluations += X0.shape[0]
        return (*self._score(res, states), res)

    def _score(self, res, states: bool):
        if not self.scorer.kernels:
            N = res.final.shape[0]
            return np.full(N, np.inf), np.ones(N, dtype=bool)
        if states:
            S = res.states
            N, K, n = S.shape
            Hh = self.scorer.h_all(S.reshape(N * K, n)).reshape(N, K, -1)
            sig = {j: Hh[:, :, j] for j in range(Hh.shape[2])}
        else:
            sig = res.signals
        return self.scorer.score(res.times, sig)

    def verify(self, cand: _Cand) -> _Cand | None:
        """Independent re-simulation of one candidate with its exact table; None if not violated."""
        from ..numerics.disturbances import project_to_ball

        D = project_to_ball(cand.D, cand.delta)
        if not np.array_equal(D, cand.D):
            return None
        if not self.set.contains(cand.x0[None])[0]:
            return None
        rho, sat, res = self.simulate(cand.x0[None].copy(), D[None].copy())
        if sat[0] or not np.isfinite(rho[0]) or res.blew_up[0]:
            return None
        return _Cand(cand.x0.copy(), D, cand.delta, float(rho[0]), cand.method)


# --------------------------------------------------------------------------------------------
# attacks
# --------------------------------------------------------------------------------------------

def _unit(V: FArray) -> tuple[FArray, NDArray[np.bool_]]:
    nrm = np.sqrt(np.sum(V * V, axis=-1))
    ok = np.isfinite(nrm) & (nrm > 1e-300)
    U = np.zeros_like(V)
    U[ok] = V[ok] / nrm[ok][..., None]
    return U, ok


def _ball(D: FArray, delta: float) -> FArray:
    from ..numerics.disturbances import project_to_ball

    return project_to_ball(D, delta)


def _best_row(rho: FArray) -> int:
    key = np.where(np.isfinite(rho), rho, np.inf)
    return int(np.argmin(key))


def _greedy(P: _Problem, delta: float, starts: FArray) -> _Cand:
    from ..numerics.disturbances import AdversarialDisturbance
    from ..numerics.simulate import simulate

    P.check_time()
    N = starts.shape[0]
    fam = AdversarialDisturbance(delta, [(k.h, k.grad_h) for k in P.scorer.kernels])
    bound = fam.bind(np.arange(N), P.n, 0.0, P.H)
    rec = _Recorded(bound, N, P.T, P.n, 0.0, P.dt)
    res = simulate(P.f_cl, starts, P.H, P.dt, disturbance=rec if P.T else None, domain=P.domain,
                   record=P.scorer.record())
    P.evaluations += N
    rho, sat = P._score(res, False)
    i = _best_row(np.where(sat, np.inf, rho)) if (~sat).any() else _best_row(rho)
    return _Cand(starts[i].copy(), rec.D[i].copy(), delta, float(rho[i]), "greedy")


def _weights(P: _Problem, objs: list[Objective], Hv: FArray) -> FArray:
    """``(N, T+1)`` weights of each row's objective given its predicate values ``Hv`` (N, T+1)."""
    t = P.times
    W = np.zeros_like(Hv)
    tol = 1e-6 * P.dt
    for r, o in enumerate(objs):
        if o.kind == "point":
            k = int(np.argmin(np.abs(t - o.t)))
            W[r, k] = 1.0
        else:
            m = (t >= o.t + o.a - tol) & (t <= o.t + o.b + tol)
            if not m.any():
                m[int(np.argmin(np.abs(t - (o.t + o.a))))] = True
            h = o.sign * Hv[r, m]
            h = np.where(np.isfinite(h), h, -np.inf)
            spread = float(np.max(h) - np.min(h[np.isfinite(h)])) if np.isfinite(h).any() else 0.0
            tau = max(0.05 * spread, 1e-12)
            e = np.exp((h - np.max(h)) / tau) if np.isfinite(np.max(h)) else np.ones_like(h)
            W[r, m] = e / e.sum()
    return W


def _optimal_control(P: _Problem, delta: float, starts: FArray, pool: FArray | None,
                     sweeps: int = _SWEEPS) -> _Cand:
    """Forward–backward sweeps of the Pontryagin adversary, batched over objectives × starts."""
    objs_all = P.objectives
    if not objs_all or P.T == 0:
        return _greedy(P, delta, starts)
    rows = [(o, x) for x in starts for o in objs_all]
    objs = [o for o, _ in rows]
    X0 = np.array([x for _, x in rows], dtype=np.float64)
    N, n, T, dt = X0.shape[0], P.n, P.T, P.dt
    sign = np.array([o.sign for o in objs])
    pj = np.array([o.pred for o in objs])
    D = np.zeros((N, T, n))
    best = _Cand(X0[0].copy(), D[0].copy(), delta, math.inf, "optimal_control")
    stall = 0
    best_J = np.full(N, np.inf)
    for sweep in range(sweeps):
        P.check_time()
        rho, sat, res = P.simulate(X0, D, states=True)
        S = res.states  # (N, T+1, n)
        i = _best_row(np.where(sat, np.inf, rho)) if (~sat).any() else _best_row(rho)
        if np.isfinite(rho[i]) and (rho[i] < best.rho or not sat[i]):
            best = _Cand(X0[i].copy(), D[i].copy(), delta, float(rho[i]), "optimal_control")
        if not sat[i] and np.isfinite(rho[i]):
            best.objective = min(float(np.min(best_J)), best.rho)
            return best
        # predicate values and gradients along each row's trajectory, for its own predicate
        flat = S.reshape(N * (T + 1), n)
        finite_rows = np.isfinite(flat).all(axis=1)
        flat_safe = np.where(finite_rows[:, None], flat, 0.0)
        Hv = np.empty((N, T + 1))
        G = np.zeros((N, T + 1, n))
        with np.errstate(all="ignore"):
            for j, k in enumerate(P.scorer.kernels):
                sel = pj == j
                if not sel.any():
                    continue
                Xs = flat_safe.reshape(N, T + 1, n)[sel].reshape(-1, n)
                Hv[sel] = np.asarray(k.h(Xs), dtype=np.float64).reshape(-1, T + 1)
                G[sel] = np.asarray(k.grad_h(Xs), dtype=np.float64).reshape(-1, T + 1, n)
            A = np.asarray(P.jac(flat_safe), dtype=np.float64).reshape(N, T + 1, n, n)
        G = np.where(np.isfinite(G), G, 0.0)
        A = np.where(np.isfinite(A), A, 0.0)
        W = _weights(P, objs, Hv) * sign[:, None]
        # stall test on the rows' own objectives J_r = s·Σ_k w_k h(x_k) (the full ρ may be
        # clipped by another conjunct and not move at all)
        J = np.sum(W * np.where(np.isfinite(Hv), Hv, 0.0), axis=1)
        J = np.where(np.isfinite(rho), J, np.inf)
        gain = best_J - J > 1e-6 * (1.0 + np.abs(J))
        best_J = np.minimum(best_J, J)
        stall = 0 if gain.any() else stall + 1
        if stall >= 2:
            break
        # backward costate: λ̇ = −Aᵀλ, jumps λ(t_k⁻) = λ(t_k⁺) + w_k ∇h(x_k)  (Heun, backwards)
        lam = W[:, T, None] * G[:, T]
        lam0_dir = np.zeros((N, T, n))
        for k in range(T - 1, -1, -1):
            a1 = np.einsum("nji,nj->ni", A[:, k + 1], lam)
            mid = lam + dt * a1
            a0 = np.einsum("nji,nj->ni", A[:, k], mid)
            new = lam + 0.5 * dt * (a1 + a0)
            lam0_dir[:, k] = 0.5 * (lam + new)
            lam = new + W[:, k, None] * G[:, k]
        lam = np.where(np.isfinite(lam), lam, 0.0)
        U, ok = _unit(lam0_dir)
        Dnew = -delta * U
        # where the costate vanishes: the greedy direction of the row's predicate
        gU, gok = _unit(G[:, :T] * sign[:, None, None])
        fill = ~ok & gok
        Dnew[fill] = -delta * gU[fill]
        keep = ~ok & ~gok
        Dnew[keep] = D[keep]
        alpha = 1.0 if sweep == 0 else 0.6
        mix, mok = _unit(D + alpha * (Dnew - D))
        D = np.where(mok[..., None], delta * mix, Dnew)
        D = _ball(D, delta)
        X0 = _move_x0(P, X0, lam, pool)
    best.objective = float(np.min(best_J)) if np.isfinite(best_J).any() else best.rho
    return best


def _move_x0(P: _Problem, X0: FArray, lam0: FArray, pool: FArray | None) -> FArray:
    """x₀ ← the vertex that −λ(0) points to (box X₀), or the pool point minimising λ(0)ᵀx₀."""
    sv = P.set
    if sv.is_box:
        V = np.where(lam0 > 0, sv.lo, np.where(lam0 < 0, sv.hi, X0))
        return V
    if pool is None or pool.shape[0] == 0:
        return X0
    score = lam0 @ pool.T  # (N, M)
    pick = np.argmin(score, axis=1)
    return pool[pick].copy()


def _piecewise(P: _Problem, V: FArray, delta: float, K: int) -> FArray:
    """``(M, K·n)`` piece vectors in [−1, 1]ⁿ → ``(M, T, n)`` held tables on the ball."""
    M = V.shape[0]
    V = V.reshape(M, K, P.n)
    nrm = np.sqrt(np.sum(V * V, axis=2, keepdims=True))
    Dp = delta * V / np.maximum(1.0, nrm)
    piece = np.minimum((np.arange(P.T) * K) // max(P.T, 1), K - 1)
    return _ball(Dp[:, piece, :], delta)


def _to_pieces(P: _Problem, D: FArray, delta: float, K: int) -> FArray:
    """A held table (T, n) → K piece vectors (the per-piece mean direction, on the sphere)."""
    piece = np.minimum((np.arange(P.T) * K) // max(P.T, 1), K - 1)
    out = np.zeros((K, P.n))
    for j in range(K):
        m = piece == j
        if m.any():
            v = D[m].mean(axis=0) / max(delta, 1e-300)
            nv = float(np.linalg.norm(v))
            out[j] = v / nv if nv > 1e-12 else v
    return np.clip(out, -1.0, 1.0).ravel()


def _differential_evolution(P: _Problem, delta: float, warm: list[_Cand], starts: FArray,
                            hints: list[FArray], slice_s: float, rng: np.random.Generator) -> _Cand:
    """DE over (x₀, K pieces); raises nothing, returns the best candidate (verified or not)."""
    import inspect

    from scipy.optimize import differential_evolution

    K = _PIECES if P.T >= _PIECES else max(1, P.T)
    n, sv = P.n, P.set
    width = np.where(sv.hi > sv.lo, sv.hi - sv.lo, 1.0)
    S = n + K * n
    bounds = [(0.0, 1.0)] * n + [(-1.0, 1.0)] * (K * n)
    stop = min(P.deadline, time.perf_counter() + slice_s)
    best: dict[str, Any] = {"f": math.inf, "z": None}

    def decode(Z: FArray) -> tuple[FArray, FArray]:
        X0 = sv.lo + np.clip(Z[:, :n], 0.0, 1.0) * (sv.hi - sv.lo)
        return X0, _piecewise(P, Z[:, n:], delta, K)

    def func(Zt: FArray) -> FArray:
        if time.perf_counter() > stop:
            raise _Timeout()
        Z = np.atleast_2d(Zt.T) if Zt.ndim == 2 else Zt[None]
        X0, D = decode(Z)
        f = np.full(Z.shape[0], 1e6)
        inside = sv.contains(X0)
        if inside.any():
            rho, sat, _ = P.simulate(X0[inside], D[inside])
            vals = np.where(np.isfinite(rho), rho, 1e6)
            vals = np.where(sat | (rho > 0), vals, np.minimum(vals, -1e-300))
            f[inside] = vals
            viol = np.flatnonzero(inside)[~sat & np.isfinite(rho)]
            if viol.size:
                r = viol[int(np.argmin(f[viol]))]
                raise _Found(_Cand(X0[r].copy(), D[r].copy(), delta, float(f[r]), "differential_evolution"))
        i = int(np.argmin(f))
        if f[i] < best["f"]:
            best["f"], best["z"] = float(f[i]), Z[i].copy()
        return f

    # initial population: warm starts, worst nominal x0 (zero and greedy-free pieces), hints, uniform
    init = []
    for c in warm:
        u = np.where(sv.hi > sv.lo, (c.x0 - sv.lo) / width, 0.5)
        init.append(np.r_[np.clip(u, 0, 1), _to_pieces(P, c.D, delta, K)])
    for x in list(starts) + list(hints):
        u = np.clip(np.where(sv.hi > sv.lo, (np.asarray(x) - sv.lo) / width, 0.5), 0, 1)
        init.append(np.r_[u, np.zeros(K * n)])
        if warm:
            init.append(np.r_[u, _to_pieces(P, warm[0].D, delta, K)])
    M = int(min(200, max(5 * S, 40)))
    rand = rng.random((max(0, M - len(init)), S))
    rand[:, n:] = 2.0 * rand[:, n:] - 1.0
    pop = np.vstack([np.array(init).reshape(-1, S), rand])[:max(M, len(init))]
    kw: dict[str, Any] = dict(maxiter=_DE_GENERATIONS, tol=0.0, atol=0.0, polish=False, init=pop,
                              vectorized=True, updating="deferred", mutation=(0.5, 1.0),
                              recombination=0.9)
    sub_seed = int(rng.integers(0, 2**31 - 1))
    if "rng" in inspect.signature(differential_evolution).parameters:
        kw["rng"] = np.random.default_rng(sub_seed)
    else:  # pragma: no cover - older scipy
        kw["seed"] = sub_seed
    try:
        differential_evolution(func, bounds, **kw)
    except _Found as hit:
        return hit.cand
    except _Timeout:
        pass
    if best["z"] is None:
        return _Cand(starts[0].copy(), np.zeros((P.T, n)), delta, math.inf, "differential_evolution")
    X0, D = decode(best["z"][None])
    return _Cand(X0[0], D[0], delta, best["f"], "differential_evolution")


# --------------------------------------------------------------------------------------------
# the outer loop
# --------------------------------------------------------------------------------------------

def _vertices(lo: FArray, hi: FArray, rng: np.random.Generator, limit: int = 64) -> FArray:
    n = lo.size
    if n <= 6:
        bits = (np.arange(2 ** n)[:, None] >> np.arange(n)[None, :]) & 1
    else:
        bits = rng.integers(0, 2, size=(limit, n))
    return np.where(bits == 1, hi, lo).astype(np.float64)


def _default_cap(P: _Problem, rng: np.random.Generator) -> float:
    lo, hi = P.domain
    pts = np.vstack([_vertices(lo, hi, rng), lo + rng.random((256, P.n)) * (hi - lo), 0.5 * (lo + hi)[None]])
    with np.errstate(all="ignore"):
        F = np.asarray(P.f_cl(pts), dtype=np.float64)
    nrm = np.sqrt(np.sum(F * F, axis=1))
    nrm = nrm[np.isfinite(nrm)]
    m = float(nrm.max()) if nrm.size else 0.0
    return 10.0 * m if m > 0 else 1.0


def _hint_points(P: _Problem, hints: Any) -> list[FArray]:
    if hints is None:
        return []
    items = hints if isinstance(hints, (list, tuple)) else [hints]
    out = []
    for h in items:
        if isinstance(h, dict):
            try:
                x = np.array([float(h[nm]) for nm in P.task.state_names])
            except (KeyError, TypeError, ValueError):
                raise UsageError("a hint is a mapping with one number per state: "
                                 + ", ".join(P.task.state_names)) from None
        else:
            x = np.asarray(h, dtype=np.float64).reshape(-1)
            if x.size != P.n:
                raise UsageError(f"a hint needs {P.n} coordinates, got {x.size}")
        x = np.minimum(np.maximum(x, P.set.lo), P.set.hi)
        if P.set.contains(x[None])[0]:
            out.append(x)
    return out


def falsify(task, *, seed: int = 0, budget_s: float = 20.0, cap: float | None = None,
            certified: float | None = None, hints: Any = None, dt: float | None = None,
            initial: Any = None, rtol: float = _RTOL,
            progress: Callable[[str], None] | None = None) -> dict:
    """Search the smallest violating δ (module docstring); returns the ``falsification`` block.

    ``cap``: the largest δ tried (default ``10·max‖f_cl‖`` over the domain).  ``certified``: a
    claimed radius; a violation at ``δ ≤ certified`` sets ``contradicts_certificate``.
    ``hints``: initial states to seed the search with (mappings state → value or vectors, e.g.
    the δ⁰ argmin).  ``initial``: the set searched (default X₀).  ``progress(message)`` is called
    at each stage.

    Keys: delta_upper, cap, counterexample, evaluations, budget_s, elapsed_s, methods,
    contradicts_certificate, certified, seed, dt, horizon, stopped, lower_tried, semantics.
    """
    from .sampling import sample_set

    t_start = time.perf_counter()
    try:
        budget_s = float(budget_s)
    except (TypeError, ValueError):
        raise UsageError(f"the budget must be a number of seconds, got {budget_s!r}") from None
    if not (budget_s > 0 and math.isfinite(budget_s)):
        raise UsageError(f"the budget must be positive, got {budget_s!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise UsageError(f"the seed must be a non-negative integer, got {seed!r}")
    seed = int(seed)
    P = _Problem(task, pick_dt(task, dt), initial, t_start + budget_s, seed)
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2001,)))
    if cap is None:
        cap = _default_cap(P, rng)
        cap_note = "10·max‖f_cl‖ over a sample of the domain"
    else:
        cap = float(cap)
        if not (cap > 0 and math.isfinite(cap)):
            raise UsageError(f"the cap must be positive, got {cap!r}")
        cap_note = "given"
    if certified is not None:
        certified = float(certified)
    say = progress or (lambda msg: None)

    methods: dict[str, float | None] = {m: None for m in METHODS}
    attacks: dict[str, int] = {}
    found: list[_Cand] = []
    stopped = "converged"
    lower_tried = 0.0

    def accept(c: _Cand) -> _Cand | None:
        if not (np.isfinite(c.rho) and c.rho <= 0):
            return None
        v = P.verify(c)
        if v is not None:
            found.append(v)
            if methods[v.method] is None or v.delta < methods[v.method]:
                methods[v.method] = v.delta
        return v

    # nominal grid: vertices, centre and seeded members of the set, no disturbance
    sv = P.set
    grid = [sample_set((sv.lo, sv.hi), 64, member=sv.member, seed=seed,
                       what="the initial set" if initial is None else "the given set")]
    V = _vertices(sv.lo, sv.hi, rng)
    grid.append(V[sv.contains(V)])
    c = 0.5 * (sv.lo + sv.hi)
    if sv.contains(c[None])[0]:
        grid.append(c[None])
    G0 = np.vstack(grid)
    pool = None if sv.is_box else np.vstack([G0, sample_set((sv.lo, sv.hi), 256, member=sv.member,
                                                            seed=seed, start=64)])
    hint_pts = _hint_points(P, hints)
    say("nominal runs")
    rho0, sat0, _ = P.simulate(G0, None)
    order = np.argsort(np.where(np.isfinite(rho0), rho0, -np.inf), kind="stable")
    starts = G0[order[:4]]
    if hint_pts:
        starts = np.vstack([np.array(hint_pts), starts])
    delta_upper: float | None = None
    if (~sat0).any():
        i = int(order[0])
        v = accept(_Cand(G0[i].copy(), np.zeros((P.T, P.n)), 0.0, float(rho0[i]), "nominal"))
        if v is not None:
            delta_upper = 0.0

    def attack(method: str, delta: float, warm: list[_Cand], slice_s: float = 0.0) -> tuple[_Cand | None, float]:
        """One attack at δ: (the verified counterexample or None, the attack's objective value)."""
        if method == "greedy":
            gstarts = np.vstack([starts, V[sv.contains(V)]]) if sv.contains(V).any() else starts
            c = _greedy(P, delta, gstarts)
            f = c.rho
        elif method == "optimal_control":
            c = _optimal_control(P, delta, starts[:2], pool)
            f = c.objective if np.isfinite(c.objective) else c.rho
        else:
            c = _differential_evolution(P, delta, warm, starts, hint_pts, slice_s, rng)
            f = c.rho
        v = accept(c) if c.rho <= 0 else None
        attacks[method] = attacks.get(method, 0) + 1
        say(f"{method}: δ = {delta:.6g} {'violated' if v is not None else 'not violated'} "
            f"(objective {f:+.4g})")
        return v, (v.rho if v is not None else f)

    def search(method: str, hi0: float | None) -> float | None:
        """Smallest δ the method violates.

        Bracket: from ``hi0`` (if it is violated) down by factors of 8, or up from cap·2⁻¹² by
        factors of 2.  Then the Illinois variant of regula falsi on ``δ ↦ f(δ)`` (the attack's
        objective, negative once violated), safeguarded to the middle 80 % of the bracket so
        that it never does worse than a slowed bisection, down to width ``rtol·δ``.
        """
        nonlocal lower_tried
        lo, f_lo, hi, f_hi = 0.0, math.nan, None, math.nan
        if hi0 is not None:
            v, f = attack(method, hi0, [])
            if v is not None:
                hi, f_hi = hi0, f
                d = hi0 / 8.0
                while d > cap * 2.0 ** -24:
                    v, f = attack(method, d, [])
                    if v is None:
                        lo, f_lo = d, f
                        break
                    hi, f_hi, d = d, f, d / 8.0
        if hi is None:
            d = cap * 2.0 ** -12
            while True:
                v, f = attack(method, d, [])
                if v is not None:
                    hi, f_hi = d, f
                    break
                lo, f_lo = d, f
                if d >= cap:
                    return None
                d = min(cap, 2.0 * d)
        side = 0
        while hi - lo > rtol * hi:
            w = hi - lo
            if np.isfinite(f_lo) and np.isfinite(f_hi) and f_lo > 0 > f_hi:
                d = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
                d = min(max(d, lo + 0.1 * w), hi - 0.1 * w)
            else:
                d = lo + 0.5 * w
            v, f = attack(method, d, [])
            if v is not None:
                hi, f_hi = d, f
                if side == -1:
                    f_lo *= 0.5
                side = -1
            else:
                lo, f_lo = d, (f if f > 0 else abs(f_hi) * 1e-3 if np.isfinite(f_hi) else 1e-12)
                if side == 1:
                    f_hi *= 0.5
                side = 1
        lower_tried = max(lower_tried, lo)
        return hi

    try:
        if delta_upper is None:
            say("greedy adversary")
            g = search("greedy", None)
            say("optimal-control adversary")
            search("optimal_control", g)
            best = min((c for c in found), key=lambda c: c.delta, default=None)
            say("differential evolution")
            if best is not None:
                # line search below the best δ: shrink by `step`, doubling it on success and
                # quartering it on failure, until a failure at step ≤ 1 %
                hi, step, warm = best.delta, 0.01, [best]
                while True:
                    remaining = P.deadline - time.perf_counter()
                    if remaining <= 0.05:
                        raise _Timeout()
                    d = hi * (1.0 - step)
                    c, _ = attack("differential_evolution", d, warm, slice_s=max(0.5, remaining / 3.0))
                    if c is not None:
                        hi, warm, step = d, [c] + warm[:1], min(0.5, 2.0 * step)
                    elif step <= _DE_STEP:
                        break
                    else:
                        step = max(_DE_STEP, step / 4.0)
            else:
                # nothing found by the cheap methods up to the cap: let DE try the cap itself
                attack("differential_evolution", cap, [], slice_s=max(0.5, P.deadline - time.perf_counter()))
    except _Timeout:
        stopped = "budget"

    best = min(found, key=lambda c: c.delta, default=None)
    if best is not None:
        delta_upper = best.delta
    elif stopped != "budget":
        stopped = "cap"
    counterexample = _report(P, best) if best is not None else None
    contradicts = None
    if certified is not None:
        contradicts = bool(delta_upper is not None and delta_upper <= certified)
    return {
        "delta_upper": delta_upper,
        "cap": cap,
        "cap_rule": cap_note,
        "counterexample": counterexample,
        "evaluations": int(P.evaluations),
        "budget_s": budget_s,
        "elapsed_s": time.perf_counter() - t_start,
        "methods": methods,
        "attacks": attacks,
        "certified": certified,
        "contradicts_certificate": contradicts,
        "seed": seed,
        "dt": P.dt,
        "horizon": P.H,
        "stopped": stopped,
        "rtol": rtol,
        "semantics": "d(t) = disturbance[k] held on [t_k, t_{k+1}), t_k = k·dt; ‖d‖₂ ≤ δ per row",
    }


def _report(P: _Problem, c: _Cand) -> dict:
    """The verified counterexample: one more fresh RK4 run, and a solve_ivp reference."""
    from ..numerics.simulate import simulate_scipy

    rho, sat, res = P.simulate(c.x0[None].copy(), c.D[None].copy(), states=True)
    S = res.states[0]
    ref_rho = None
    try:
        if P.T:
            rr = simulate_scipy(P.f_cl, c.x0[None], P.H, P.dt, disturbance=_Table(c.D[None], 0.0, P.dt),
                                domain=P.domain, record="full", rtol=1e-9, atol=1e-12)
            Hh = P.scorer.h_all(rr.states[0])
            r2, _ = P.scorer.score(rr.times, {j: Hh[:, j][None] for j in range(Hh.shape[1])})
            ref_rho = float(r2[0]) if np.isfinite(r2[0]) else None
    except Exception:  # noqa: BLE001 - the reference is informative only
        ref_rho = None
    Hs = P.scorer.h_all(S)
    norms = np.sqrt(np.sum(c.D * c.D, axis=1)) if c.D.size else np.zeros(0)
    return {
        "x0": x0_dict(P.task.state_names, c.x0),
        "delta": c.delta,
        "method": c.method,
        "robustness": float(rho[0]),
        "verified": bool(not sat[0]),
        "robustness_reference": ref_rho,
        "reference_integrator": "solve_ivp DOP853 (rtol 1e-9), same held values",
        "left_domain": bool(res.left_domain[0]),
        "max_norm": float(norms.max()) if norms.size else 0.0,
        "dt": P.dt,
        "times": [float(t) for t in res.times],
        "states": [[float(v) for v in row] for row in S],
        "disturbance": [[float(v) for v in row] for row in c.D],
        "predicates": {nm: [float(v) for v in Hs[:, j]] for j, nm in enumerate(P.scorer.names)},
    }
