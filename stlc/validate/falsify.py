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

**Time grid.**  ``dt`` (default: from the closed-loop eigenvalues) is refined to the largest
step that puts a sample on every window end of the spec (:func:`._common.grid_dt`), so that no
window is ever empty; where that is impossible the search refuses with a clear message.

**Stages** (each counted in simulations; the search is deterministic in them):

1. ``nominal``: no disturbance, from the vertices, face centres and centre of X₀ and 64 seeded
   members; a violation there is δ_upper = 0.
2. ``optimal_control``: the Pontryagin adversary of :mod:`stlc.validate.adversary`.  The starts
   are the vertices and face centres of X₀ (64 seeded vertices above 6 states), the centre, the
   four worst nominal states and the caller's ``hints``; the targets are the adversary's choices
   (which conjunct fails, at which time of its G window, through which literal; for an ∨, the
   soft mix and each disjunct alone).  One sweep at d = 0 screens every (start, target) pair by
   the linear prediction of its critical radius; the best rows (each target's best start first)
   are iterated with δ updated by Newton's rule ``δ ← δ + v/∫‖λ‖`` and x₀ moved to the vertex
   that −λ(0) points to, until δ settles.  The time of each conjunct's best target is then
   refined between its grid neighbours (twice, on finer grids), the three best rows are refined
   along their ray (x₀ and the direction table fixed, δ by bracketing on ρ), and every screened
   row restarts at fixed radii ``δ_best·(1 − s)`` (s = 4 %, doubled after a success, halved
   after a failure, down to 1 %): Newton's continuation follows one basin of a nonconvex
   problem, a restart at a smaller δ may fall into a better one.
3. ``greedy``: the state feedback ``d = −δ ∇h_{j*}/‖∇h_{j*}‖``,
   ``j* = argmin_j h_j(x)`` (:class:`~stlc.numerics.disturbances.AdversarialDisturbance`), from
   the same starts, by bracketing (from the best δ so far) and bisection to 1 %: a baseline.
4. ``piecewise``: a seeded differential evolution (DE/rand/1/bin, counter-based draws) over
   x₀ and K = 10 constant pieces of d together (``x₀ = lo + u ⊙ (hi − lo)``, ``d_j = δ·v_j /
   max(1, ‖v_j‖)``), each attack a fixed population (≤ 48) and 20 generations; it line-searches
   ``δ = δ_best·(1 − s)`` below the best δ so far (s = 2 %, doubled after a success, quartered
   after a failure, at most :data:`_DE_ATTACKS` attacks), its first population seeded with the
   best counterexample so far.

**Verification.**  A candidate counts only after an independent re-simulation (a fresh
:func:`simulate` call on the exact table D, one trial) gives ``ρ < 0`` (or a Boolean violation
at ρ = 0), scored by the same code as Monte Carlo; the candidates a stage finds in its batches
are verified at the end, the smallest δ of each method first.  The reported counterexample is also
integrated by ``solve_ivp`` with the same held values (``robustness_reference``), and names the
predicate sample that decides ρ (``binding``, traced through the min/max choices).  Blown-up runs
are never counterexamples.

**Budgets.**  ``evaluations`` (simulated trajectories, default :data:`DEFAULT_EVALUATIONS`)
bounds the search and makes it reproducible: the same inputs and seed give the same
``delta_upper`` on any machine and under any load.  ``budget_s`` is only a cap on wall-clock
time (default :data:`DEFAULT_TIME_CAP`); hitting it stops the search early and says so
(``stopped: "budget"``), the one case whose result depends on the machine.  ``stopped`` is
``"converged"`` (every stage ran its course), ``"evaluations"`` (the evaluation budget ran out)
or ``"budget"``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from ..errors import UsageError
from ._common import Scorer, check_windows, grid_dt, pick_dt, set_view, x0_dict
from .adversary import (Budget, BudgetExhausted, FormulaGraph, Sweeper, Target, average_step, damping,
                        unit_rows, update_tables)

__all__ = ["falsify", "DEFAULT_EVALUATIONS", "DEFAULT_TIME_CAP", "STOP_REASONS"]

FArray = NDArray[np.float64]
METHODS = ("nominal", "optimal_control", "greedy", "piecewise")
STOP_REASONS = ("converged", "evaluations", "budget")
#: simulations the search may run (the reproducible budget); enough for every stage on the
#: shipped examples (the Segway's 0.3632 takes about 2,200)
DEFAULT_EVALUATIONS = 30_000
#: wall-clock cap in seconds (only a cap: hitting it is reported as stopped: "budget")
DEFAULT_TIME_CAP = 120.0
FALSIFY_TAG = 2001
_RTOL = 1e-3
_SWEEPS = 14
_ROWS = 24
_ZOOMS = 2
_RESTART_SWEEPS = 6
_RESTARTS = 6
_PIECES = 10
_DE_ATTACKS = 4
_DE_STEP = 0.02
_DE_GENERATIONS = 20


@dataclass
class _Cand:
    """A candidate (or verified) counterexample: x₀, the held table D (T, n), at radius delta."""

    x0: FArray
    D: FArray
    delta: float
    rho: float
    method: str


class _Problem:
    """Everything the stages need: kernels, grid, sets, the budget and the candidates found."""

    def __init__(self, task, dt: float, initial: Any, budget: Budget) -> None:
        from ..numerics.simulate import n_steps
        from ..spec.fragments import nnf

        self.task = task
        self.scorer = Scorer(task)
        self.f_cl = task.kernels.f_cl
        self.n = len(task.state_names)
        ch = getattr(task, "channel", None)
        #: the disturbance channel (None: the paper's, d ∈ ℝⁿ, 2-norm); the tables D hold d ∈ ℝᵐ
        self.channel = None if ch is None or ch.identity else ch
        self.m = self.n if self.channel is None else self.channel.m
        self.dt = dt
        self.H = self.scorer.horizon
        self.T = n_steps(self.H, dt)
        self.domain = (task.domain.lo, task.domain.hi)
        self.set = set_view(task, initial)
        self.budget = budget
        self.times = dt * np.arange(self.T + 1)
        check_windows(self.scorer.formula, self.times)
        self.graph = FormulaGraph(nnf(self.scorer.formula), self.scorer.preds, self.times)
        self.sweeper = Sweeper(self.f_cl, task.kernels.jac_f_cl, self.scorer.kernels, self.graph,
                               dt, self.T, self.domain, self.n, channel=self.channel)
        self.targets = self.graph.targets() if self.scorer.kernels else []
        self.found: list[_Cand] = []
        self.methods: dict[str, float | None] = {m: None for m in METHODS}

    def simulate(self, X0: FArray, D: FArray | None, *, states: bool = False):
        """Rows ``X0`` with tables ``D`` (N, T, n) (None: no disturbance), charged to the
        budget; returns ``(rho, satisfied, result)``, blown-up rows with ρ = NaN."""
        from ..numerics.disturbances import HeldTable
        from ..numerics.simulate import simulate

        self.budget.charge(X0.shape[0])
        dist = None if D is None or self.T == 0 else HeldTable(D, 0.0, self.dt)
        rec = "full" if states else self.scorer.record()
        res = simulate(self.f_cl, X0, self.H, self.dt, disturbance=dist, domain=self.domain, record=rec,
                       channel=self.channel)
        rho, sat = self._score(res, states)
        return rho, sat, res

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

    def accept(self, x0: FArray, D: FArray, delta: float, method: str) -> _Cand | None:
        """Record a violating candidate found in a batch (verified later, by :meth:`verified`);
        returns it, or None when it improves neither the best δ nor its method's."""
        from ..numerics.disturbances import project_to_ball

        best = self.best()
        mine = min((c.delta for c in self.found if c.method == method), default=math.inf)
        if best is not None and best.delta <= delta and mine <= delta:
            return None
        D = project_to_ball(D, delta) if self.channel is None else self.channel.project(D, delta)
        x0 = np.minimum(np.maximum(np.asarray(x0, dtype=np.float64), self.set.lo), self.set.hi)
        if not self.set.contains(x0[None])[0]:
            return None
        c = _Cand(x0.copy(), D, float(delta), math.nan, method)
        self.found.append(c)
        return c

    def best(self) -> _Cand | None:
        return min(self.found, key=lambda c: c.delta, default=None)

    def verified(self) -> _Cand | None:
        """Verify candidates by an independent re-simulation (one trial, a fresh
        :func:`simulate` call on the exact table), smallest δ first per method; fills
        :attr:`methods` with each method's smallest verified δ and returns the overall best.
        Not charged to the budget, so a search stopped by it still reports what it found."""
        from ..numerics.disturbances import HeldTable
        from ..numerics.simulate import simulate

        best: _Cand | None = None
        for m in METHODS:
            for c in sorted((c for c in self.found if c.method == m), key=lambda c: c.delta):
                dist = None if self.T == 0 else HeldTable(c.D[None].copy(), 0.0, self.dt)
                res = simulate(self.f_cl, c.x0[None].copy(), self.H, self.dt, disturbance=dist,
                               domain=self.domain, record=self.scorer.record(), channel=self.channel)
                rho, sat = self._score(res, False)
                if sat[0] or not np.isfinite(rho[0]) or res.blew_up[0]:
                    continue
                c.rho = float(rho[0])
                self.methods[m] = c.delta
                if best is None or c.delta < best.delta:
                    best = c
                break
        return best

    def move_x0(self, X0: FArray, lam0: FArray, pool: FArray | None) -> FArray:
        """x₀ ← the vertex of the box X₀ that −λ(0) points to (constrained X₀: the pool point
        that minimises λ(0)ᵀx₀)."""
        sv = self.set
        if sv.is_box:
            return np.where(lam0 > 0, sv.lo, np.where(lam0 < 0, sv.hi, X0))
        if pool is None or pool.shape[0] == 0:
            return X0
        return pool[np.argmin(lam0 @ pool.T, axis=1)].copy()


# --------------------------------------------------------------------------------------------
# the optimal-control stage
# --------------------------------------------------------------------------------------------

def _slope(P: _Problem, Lam: FArray) -> FArray:
    """``S = ∫‖λ(t)‖dt`` per row: −dJ/dδ at the adversary's optimum."""
    return P.sweeper.slope(Lam)


def _screen(P: _Problem, starts: FArray, targets: list[Target], pool, cap: float, keep: int):
    """One sweep at d = 0 from every start; rank the (start, target) pairs by the predicted
    critical radius ``v/S``; return the first rows ``(X0, δ, D, targets)``."""
    sw = P.sweeper
    res = sw.simulate(starts, None, P.budget)
    H, G, A = sw.along(res.states)
    _, vals = sw.score(H, [])
    S_, T_ = starts.shape[0], len(targets)
    crit = np.full((S_, T_), np.inf)
    lams: list[tuple[FArray, FArray]] = []
    for t_i, tg in enumerate(targets):
        v, W = P.graph.weights(vals, tg)
        Lam, lam0 = sw.costate(A, G, W)
        S = _slope(P, Lam)
        with np.errstate(divide="ignore", invalid="ignore"):
            c = np.where(v <= 0, 0.0, np.where(S > 1e-300, v / S, np.inf))
        crit[:, t_i] = np.where(np.isfinite(v), c, np.inf)
        lams.append((Lam, lam0))
    # each target's best start, then the best pairs overall, without repeats
    order: list[tuple[int, int]] = []
    for t_i in np.argsort(crit.min(axis=0), kind="stable"):
        s_i = int(np.argmin(crit[:, t_i]))
        if np.isfinite(crit[s_i, t_i]):
            order.append((s_i, int(t_i)))
    flat = np.argsort(crit, axis=None, kind="stable")
    for f in flat:
        s_i, t_i = divmod(int(f), T_)
        if not np.isfinite(crit[s_i, t_i]):
            break
        if (s_i, t_i) not in order:
            order.append((s_i, t_i))
        if len(order) >= max(keep, T_):
            break
    order = order[:max(keep, min(T_, 2 * keep))]
    if not order:
        return None
    N = len(order)
    X0 = np.empty((N, P.n))
    delta = np.empty(N)
    D = np.zeros((N, P.T, P.m))
    tg: list[Target] = []
    for r, (s_i, t_i) in enumerate(order):
        Lam, lam0 = lams[t_i]
        delta[r] = min(cap, max(crit[s_i, t_i], cap * 1e-9))
        D[r] = P.sweeper.update(np.zeros((1, P.T, P.m)), Lam[s_i:s_i + 1], delta[r:r + 1], 1.0)[0]
        X0[r] = P.move_x0(starts[s_i:s_i + 1], lam0[s_i:s_i + 1], pool)[0]
        tg.append(targets[t_i])
    return X0, delta, D, tg


def _iterate(P: _Problem, X0: FArray, delta: FArray, D: FArray, targets: list[Target], pool,
             cap: float, sweeps: int = _SWEEPS,
             fixed: bool = False) -> list[tuple[float, FArray, FArray, Target, float]]:
    """Newton–Pontryagin sweeps (module docstring of :mod:`.adversary`) on a batch of rows
    (``fixed``: δ kept, the sweeps only push the target down).

    Returns per row ``(δ, x₀, D, target, v)`` of its last sweep (``fixed``: of its sweep with
    the lowest v); violations met on the way are recorded by :meth:`_Problem.accept` (and
    verified at the end of the search)."""
    sw = P.sweeper
    N = X0.shape[0]
    active = np.ones(N, dtype=bool)
    out: list[Any] = [None] * N
    Wbar = np.zeros((N, len(P.scorer.kernels), P.T + 1))
    for sweep in range(sweeps):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        res = sw.simulate(X0[idx], D[idx], P.budget)
        H, G, A = sw.along(res.states)
        rho, vals = sw.score(H, [])
        v = np.empty(idx.size)
        W = np.zeros((idx.size, len(P.scorer.kernels), P.T + 1))
        tg_local = [targets[i] for i in idx]
        groups: dict[Target, list[int]] = {}
        for r, tg in enumerate(tg_local):
            groups.setdefault(tg, []).append(r)
        for tg, rows in groups.items():
            rr = np.array(rows)
            v[rr], W[rr] = P.graph.weights(vals, tg, rr)
        for r, i in enumerate(idx):
            if not fixed or out[i] is None or v[r] < out[i][4]:
                out[i] = (float(delta[i]), X0[i].copy(), D[i].copy(), targets[i], float(v[r]))
        viol = np.flatnonzero(np.isfinite(rho) & (rho < 0) & ~res.blew_up)
        if viol.size:  # record the smallest violating radius of the sweep
            r = int(viol[np.argmin(delta[idx][viol])])
            P.accept(X0[idx[r]], D[idx[r]], float(delta[idx[r]]), "optimal_control")
        # fictitious play on the weights of the max nodes (F, ∨): the running mean of the soft
        # best responses approaches the minimax multipliers (at the optimum the pushed-down
        # branches are equal, so memoryless soft weights would split them evenly, not
        # optimally); point weights are unchanged by it.  The tables' damping α decreases too:
        # a fixed damping cycles around the optimum of a nonsmooth (max) objective
        gamma = average_step(sweep)
        Wbar[idx] = Wbar[idx] + gamma * (W - Wbar[idx])
        Lam, lam0 = sw.costate(A, G, Wbar[idx])
        S = _slope(P, Lam)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(S > 1e-300, v / S, np.inf)
        d_old = delta[idx]
        d_new = np.where(np.isfinite(step), d_old + step, 2.0 * d_old)
        d_new = np.where(np.isfinite(v) & (not fixed), d_new, d_old)
        d_new = np.clip(d_new, d_old / 4.0, 4.0 * d_old)
        d_new = np.minimum(d_new, cap)
        settled = (np.abs(d_new - d_old) <= 1e-4 * d_old) & (not fixed)
        gone = (d_old >= cap) & (v > 0) & (not fixed)
        alpha = damping(sweep)
        D[idx] = P.sweeper.update(D[idx], Lam, d_new, alpha)
        delta[idx] = d_new
        X0[idx] = P.move_x0(X0[idx], lam0, pool)
        active[idx[settled | gone | ~np.isfinite(v)]] = False
    return [o for o in out if o is not None]


def _ray(P: _Problem, x0: FArray, U: FArray, guess: float, cap: float, rounds: int = 3,
         points: int = 8) -> _Cand | None:
    """The smallest violating δ along the ray ``δ·U`` from x₀ (U a unit table), near ``guess``:
    a batch of ``points`` radii in a bracket around the guess, then ``rounds − 1`` batches inside
    the first bracketing pair.  Violations found are recorded (and verified at the end)."""
    from ..numerics.disturbances import project_to_ball

    lo, hi = guess * 0.97, min(cap, guess * 1.05)
    best: _Cand | None = None
    for _ in range(rounds):
        ds = np.linspace(lo, hi, points)
        X = np.repeat(x0[None], points, axis=0)
        D = ds[:, None, None] * U[None]
        for r in range(points):
            D[r] = project_to_ball(D[r], float(ds[r])) if P.channel is None else P.channel.project(D[r], float(ds[r]))
        rho, sat, res = P.simulate(X, D)
        viol = np.flatnonzero(~sat & np.isfinite(rho) & ~res.blew_up)
        if viol.size == 0:
            return best
        j = int(viol[0])
        c = P.accept(x0, D[j], float(ds[j]), "optimal_control")
        if c is not None and (best is None or c.delta < best.delta):
            best = c
        if j == 0:
            lo, hi = max(0.0, ds[0] * 0.9), ds[0]
        else:
            lo, hi = ds[j - 1], ds[j]
        if hi - lo <= 1e-5 * hi:
            break
    return best


def _optimal_control(P: _Problem, starts: FArray, pool, cap: float, say) -> None:
    """Screen, iterate, refine the best targets' times (the best row of every conjunct), refine
    the best rows along their rays, then restart at fixed radii below the best."""
    from .adversary import GRID_T

    if not P.targets or P.T == 0:
        return
    say("optimal-control adversary: screening")
    first = _screen(P, starts, P.targets, pool, cap, _ROWS)
    if first is None:
        return
    X0, delta, D, tg = first
    say(f"optimal-control adversary: {len(tg)} rows")
    rows = _iterate(P, X0, delta, D, tg, pool, cap)

    def rank(r):  # rows that settled on their root first, by radius
        return (not np.isfinite(r[4]), r[0])

    def leaders(rows):
        """The best row of each conjunct, best first."""
        seen, out = set(), []
        for r in sorted(rows, key=rank):
            if r[3].conjunct not in seen:
                seen.add(r[3].conjunct)
                out.append(r)
        return out

    for zoom in range(_ZOOMS):
        new = []
        for dl, x0, Dt, t, _v in leaders(rows):
            j = t.time_index
            if j is None:
                continue
            _node, _k, lo, hi = t.window  # type: ignore[misc]
            step = max(1, math.ceil((hi - lo) / (GRID_T - 1) / 4 ** zoom))
            js = sorted({int(x) for x in np.round(np.linspace(max(lo, j - step), min(hi, j + step), 9))} - {j})
            new += [(x0, dl, Dt, t.with_time(jj)) for jj in js]
        if not new:
            break
        say(f"optimal-control adversary: refining the times of the best targets ({len(new)} rows)")
        rows = rows + _iterate(P, np.array([r[0] for r in new]), np.array([r[1] for r in new]),
                               np.array([r[2] for r in new]), [r[3] for r in new], pool, cap)
    for dl, x0, Dt, _t, _v in sorted(rows, key=rank)[:3]:
        if dl > 0:
            _ray(P, x0, unit_rows(Dt)[0], dl, cap)
    _restarts(P, first, pool, cap, say)


def _restarts(P: _Problem, first, pool, cap: float, say) -> None:
    """Fresh fixed-δ attacks below the best δ: every screened row restarts from its screening
    state (d from the nominal costate) at ``δ = δ_best·(1 − s)``, ``s = 4 %`` doubled after a
    success and halved after a failure, down to 1 %.  Newton's continuation follows one basin
    of a nonconvex problem; a restart at a fixed, smaller δ can fall into a better one."""
    X0, delta0, D0, tg = first
    s = 0.04
    for _ in range(_RESTARTS):
        best = P.best()
        if best is None or best.delta <= 0:
            return
        d = best.delta * (1.0 - s)
        say(f"optimal-control adversary: restarts at δ = {d:.6g}")
        U = unit_rows(D0)[0]
        _iterate(P, X0.copy(), np.full(len(tg), d), U * d, list(tg), pool, cap,
                 sweeps=_RESTART_SWEEPS, fixed=True)
        after = P.best()
        if after is not None and after.delta <= d:
            s = min(0.5, 2.0 * s)
        elif s <= 0.01:
            return
        else:
            s = max(0.01, 0.5 * s)


# --------------------------------------------------------------------------------------------
# greedy and piecewise stages
# --------------------------------------------------------------------------------------------

class _Recorded:
    """Wrap a bound state-feedback disturbance and keep every held value it returned."""

    def __init__(self, inner, N: int, T: int, n: int, dt: float) -> None:
        self.inner = inner
        self.D = np.zeros((N, max(T, 1), n))
        self.dt, self.T = dt, T

    def __call__(self, t: float, X: FArray) -> FArray:
        D = np.asarray(self.inner(t, X), dtype=np.float64)
        k = int(round(float(t) / self.dt))
        if 0 <= k < self.T:
            self.D[:, k] = D
        return D


def _greedy_attack(P: _Problem, delta: float, starts: FArray) -> tuple[bool, float]:
    from ..numerics.disturbances import AdversarialDisturbance
    from ..numerics.simulate import simulate

    N = starts.shape[0]
    P.budget.charge(N)
    fam = AdversarialDisturbance(delta, [(k.h, k.grad_h) for k in P.scorer.kernels], channel=P.channel)
    rec = _Recorded(fam.bind(np.arange(N), P.m, 0.0, P.H), N, P.T, P.m, P.dt)
    res = simulate(P.f_cl, starts, P.H, P.dt, disturbance=rec if P.T else None, domain=P.domain,
                   record=P.scorer.record(), channel=P.channel)
    rho, sat = P._score(res, False)
    key = np.where(np.isfinite(rho), rho, np.inf)
    i = int(np.argmin(key))
    if not sat[i] and np.isfinite(rho[i]) and P.accept(starts[i], rec.D[i][:P.T], delta, "greedy"):
        return True, float(rho[i])
    return False, float(key[i])


def _greedy(P: _Problem, starts: FArray, cap: float, hint: float | None, say) -> None:
    """Bracket (×2 from the hint, or from cap·2⁻¹²) and bisect to relative width 1 %."""
    if not P.scorer.kernels or P.T == 0:
        return
    say("greedy adversary")
    lo, hi = 0.0, None
    d = hint if hint is not None else cap * 2.0 ** -12
    hit, _ = _greedy_attack(P, d, starts)
    if hit:
        hi = d
        while hi > cap * 2.0 ** -24:
            d = hi / 2.0
            hit, _ = _greedy_attack(P, d, starts)
            if not hit:
                lo = d
                break
            hi = d
    else:
        lo = d
        while d < cap:
            d = min(cap, 2.0 * d)
            hit, _ = _greedy_attack(P, d, starts)
            if hit:
                hi = d
                break
            lo = d
    if hi is None:
        return
    while hi - lo > 0.01 * hi:
        d = 0.5 * (lo + hi)
        hit, _ = _greedy_attack(P, d, starts)
        if hit:
            hi = d
        else:
            lo = d


def _pieces_to_table(P: _Problem, V: FArray, delta: float, K: int) -> FArray:
    """``(M, K·n)`` piece vectors in [−1, 1]ⁿ → ``(M, T, n)`` held tables on the ball."""
    from ..numerics.disturbances import project_to_ball

    M = V.shape[0]
    V = V.reshape(M, K, P.m)
    piece = np.minimum((np.arange(P.T) * K) // max(P.T, 1), K - 1)
    if P.channel is not None and P.channel.norm == "inf":
        return P.channel.project(delta * V[:, piece, :], delta)   # [−1, 1]ᵐ is the unit box
    nrm = np.sqrt(np.sum(V * V, axis=2, keepdims=True))
    Dp = delta * V / np.maximum(1.0, nrm)
    return project_to_ball(Dp[:, piece, :], delta)


def _table_to_pieces(P: _Problem, D: FArray, delta: float, K: int) -> FArray:
    """A held table (T, n) → K piece vectors (the per-piece mean direction, on the sphere)."""
    piece = np.minimum((np.arange(P.T) * K) // max(P.T, 1), K - 1)
    out = np.zeros((K, P.m))
    for j in range(K):
        m = piece == j
        if m.any():
            v = D[m].mean(axis=0) / max(delta, 1e-300)
            nv = float(np.sqrt(np.sum(v * v)))
            out[j] = v / nv if nv > 1e-12 else v
    return np.clip(out, -1.0, 1.0).ravel()


def _de_attack(P: _Problem, delta: float, warm: list[_Cand], starts: FArray, key, attack: int) -> bool:
    """One seeded DE/rand/1/bin over (x₀, K pieces) at δ; True on a verified violation."""
    from ..numerics.disturbances import draw_uniforms

    K = _PIECES if P.T >= _PIECES else max(1, P.T)
    n, sv = P.n, P.set
    width = np.where(sv.hi > sv.lo, sv.hi - sv.lo, 1.0)
    dim = n + K * P.m
    M = int(min(48, max(16, 2 * dim)))

    def draws(gen: int, stream: int, count: int) -> FArray:
        return draw_uniforms(key, np.array([attack * 1000 + gen]), stream, count)[0]

    init = []
    for c in warm:
        u = np.where(sv.hi > sv.lo, (c.x0 - sv.lo) / width, 0.5)
        init.append(np.r_[np.clip(u, 0, 1), _table_to_pieces(P, c.D, delta, K)])
    for x in starts[:4]:
        u = np.clip(np.where(sv.hi > sv.lo, (x - sv.lo) / width, 0.5), 0, 1)
        init.append(np.r_[u, _table_to_pieces(P, warm[0].D, delta, K) if warm else np.zeros(K * P.m)])
    R = draws(0, 0, max(0, M - len(init)) * dim).reshape(-1, dim)
    R[:, n:] = 2.0 * R[:, n:] - 1.0
    pop = np.vstack([np.array(init).reshape(-1, dim), R])[:M]
    M = pop.shape[0]

    def evaluate(Z: FArray) -> FArray:
        X0 = sv.lo + np.clip(Z[:, :n], 0.0, 1.0) * (sv.hi - sv.lo)
        f = np.full(Z.shape[0], 1e6)
        inside = sv.contains(X0)
        if inside.any():
            D = _pieces_to_table(P, Z[inside, n:], delta, K)
            rho, sat, res = P.simulate(X0[inside], D)
            vals = np.where(np.isfinite(rho), rho, 1e6)
            f[inside] = np.where(sat | (vals > 0), vals, np.minimum(vals, -1e-300))
            viol = np.flatnonzero(~sat & np.isfinite(rho) & ~res.blew_up)
            for r in viol[np.argsort(f[np.flatnonzero(inside)][viol], kind="stable")][:1]:
                if P.accept(X0[inside][r], D[r], delta, "piecewise") is not None:
                    raise _Hit()
        return f

    try:
        fit = evaluate(pop)
        for gen in range(1, _DE_GENERATIONS + 1):
            U = draws(gen, 1, 3 * M).reshape(M, 3)
            picks = np.minimum((U * (M - 1)).astype(np.int64), M - 2)
            # three distinct partners ≠ i: shift past i and past each other deterministically
            a = picks[:, 0]
            a = a + (a >= np.arange(M))
            b = (a + 1 + picks[:, 1] % (M - 1)) % M
            b = np.where(b == np.arange(M), (b + 1) % M, b)
            c = (b + 1 + picks[:, 2] % (M - 1)) % M
            c = np.where((c == np.arange(M)) | (c == a), (c + 1) % M, c)
            c = np.where((c == np.arange(M)) | (c == a), (c + 1) % M, c)
            F = 0.5 + 0.5 * draws(gen, 2, M)[:, None]
            trial = pop[a] + F * (pop[b] - pop[c])
            cross = draws(gen, 3, M * dim).reshape(M, dim) < 0.9
            forced = np.minimum((draws(gen, 4, M) * dim).astype(np.int64), dim - 1)
            cross[np.arange(M), forced] = True
            trial = np.where(cross, trial, pop)
            trial[:, :n] = np.clip(trial[:, :n], 0.0, 1.0)
            trial[:, n:] = np.clip(trial[:, n:], -1.0, 1.0)
            ft = evaluate(trial)
            better = ft <= fit
            pop[better], fit[better] = trial[better], ft[better]
    except _Hit:
        return True
    return False


class _Hit(Exception):
    pass


def _piecewise(P: _Problem, starts: FArray, seed: int, say) -> None:
    from ..numerics.disturbances import draw_key

    best = P.best()
    if best is None or best.delta <= 0 or P.T == 0 or not P.scorer.kernels:
        return
    say("piecewise-constant search")
    key = draw_key(seed, FALSIFY_TAG)
    step = _DE_STEP
    hi, warm = best.delta, [best]
    for attack in range(_DE_ATTACKS):
        d = hi * (1.0 - step)
        if _de_attack(P, d, warm, starts, key, attack):
            hi, warm, step = d, [P.best()] + warm[:1], min(0.5, 2.0 * step)
        elif step <= _DE_STEP:
            break
        else:
            step = max(_DE_STEP, step / 4.0)


# --------------------------------------------------------------------------------------------
# the whole search
# --------------------------------------------------------------------------------------------

def _vertices(lo: FArray, hi: FArray, key, limit: int = 64) -> FArray:
    from ..numerics.disturbances import draw_uniforms

    n = lo.size
    if n <= 6:
        bits = (np.arange(2 ** n)[:, None] >> np.arange(n)[None, :]) & 1
    else:
        bits = (draw_uniforms(key, np.arange(limit), 0, n) < 0.5).astype(int)
    return np.where(bits == 1, hi, lo).astype(np.float64)


def _face_centres(lo: FArray, hi: FArray) -> FArray:
    c = 0.5 * (lo + hi)
    out = []
    for i in range(lo.size):
        if hi[i] > lo[i]:
            for v in (lo[i], hi[i]):
                x = c.copy()
                x[i] = v
                out.append(x)
    return np.array(out).reshape(-1, lo.size)


def _default_cap(P: _Problem, key) -> float:
    from ..numerics.disturbances import draw_uniforms

    lo, hi = P.domain
    pts = np.vstack([_vertices(lo, hi, key), lo + draw_uniforms(key, np.arange(256), 1, P.n) * (hi - lo),
                     0.5 * (lo + hi)[None]])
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


def _positive_int(name: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
        raise UsageError(f"{name} must be a positive integer, got {v!r}")
    return int(v)


def falsify(task, *, seed: int = 0, evaluations: int = DEFAULT_EVALUATIONS,
            budget_s: float | None = DEFAULT_TIME_CAP, cap: float | None = None,
            certified: float | None = None, hints: Any = None, dt: float | None = None,
            initial: Any = None, rtol: float = _RTOL,
            progress: Callable[[str], None] | None = None) -> dict:
    """Search the smallest violating δ (module docstring); returns the ``falsification`` block.

    ``evaluations``: the number of simulated trajectories the search may use (the reproducible
    budget).  ``budget_s``: a wall-clock cap in seconds (None: none); hitting it is reported as
    ``stopped: "budget"``.  ``cap``: the largest δ tried (default ``10·max‖f_cl‖`` over the
    domain).  ``certified``: a claimed radius; a violation at ``δ ≤ certified`` sets
    ``contradicts_certificate``.  ``hints``: initial states to start from (mappings state →
    value or vectors, e.g. the δ⁰ argmin).  ``initial``: the set searched (default X₀).
    ``progress(message)`` is called at each stage.

    Keys: delta_upper, cap, counterexample, evaluations, evaluations_budget, budget_s,
    elapsed_s, methods, attacks, contradicts_certificate, certified, seed, dt, dt_requested,
    horizon, stopped, rtol, semantics.
    """
    from .sampling import sample_set

    t_start = time.perf_counter()
    if budget_s is not None:
        try:
            budget_s = float(budget_s)
        except (TypeError, ValueError):
            raise UsageError(f"the time cap must be a number of seconds, got {budget_s!r}") from None
        if not (budget_s > 0 and math.isfinite(budget_s)):
            raise UsageError(f"the time cap must be positive, got {budget_s!r}")
    evaluations = _positive_int("the evaluation budget", evaluations)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise UsageError(f"the seed must be a non-negative integer, got {seed!r}")
    seed = int(seed)
    dt_req = pick_dt(task, dt)
    step = grid_dt(task.spec.formula, dt_req)
    budget = Budget(evaluations, None if budget_s is None else t_start + budget_s)
    P = _Problem(task, step, initial, budget)
    from ..numerics.disturbances import draw_key

    key = draw_key(seed, FALSIFY_TAG)
    if cap is None:
        cap = _default_cap(P, key)
        cap_note = "10·max‖f_cl‖ over a sample of the domain"
    else:
        cap = float(cap)
        if not (cap > 0 and math.isfinite(cap)):
            raise UsageError(f"the cap must be positive, got {cap!r}")
        cap_note = "given"
    if certified is not None:
        certified = float(certified)
    say = progress or (lambda msg: None)
    stopped = "converged"
    used: dict[str, int] = {}

    sv = P.set
    what = "the initial set" if initial is None else "the given set"
    V = _vertices(sv.lo, sv.hi, key)
    Fc = _face_centres(sv.lo, sv.hi)
    c = 0.5 * (sv.lo + sv.hi)[None]
    corners = np.vstack([V, Fc, c])
    corners = corners[sv.contains(corners)]
    G0 = np.vstack([corners, sample_set((sv.lo, sv.hi), 64, member=sv.member, seed=seed, what=what)])
    pool = None if sv.is_box else np.vstack([G0, sample_set((sv.lo, sv.hi), 256, member=sv.member,
                                                            seed=seed, start=64, what=what)])
    hint_pts = _hint_points(P, hints)

    def stage(name: str, fn, *args) -> None:
        before = budget.used
        try:
            fn(*args)
        finally:
            used[name] = used.get(name, 0) + budget.used - before

    try:
        say("nominal runs")
        before = budget.used
        rho0, sat0, _ = P.simulate(G0, None)
        used["nominal"] = budget.used - before
        nominal_hit = False
        if (~sat0).any():
            order = np.argsort(np.where(np.isfinite(rho0), rho0, -np.inf), kind="stable")
            for i in order[:4]:
                if not sat0[i] and P.accept(G0[i], np.zeros((P.T, P.m)), 0.0, "nominal") is not None:
                    nominal_hit = True
                    break
        if not nominal_hit:
            order = np.argsort(np.where(np.isfinite(rho0), rho0, -np.inf), kind="stable")
            worst = G0[order[:4]]
            starts = np.vstack([np.array(hint_pts).reshape(-1, P.n), corners, worst])
            starts = np.unique(starts, axis=0) if starts.size else starts
            stage("optimal_control", _optimal_control, P, starts, pool, cap, say)
            b = P.best()
            stage("greedy", _greedy, P, starts, cap, None if b is None else b.delta, say)
            stage("piecewise", _piecewise, P, starts, seed, say)
    except BudgetExhausted as stop:
        stopped = stop.reason

    best = P.verified()
    delta_upper = None if best is None else best.delta
    counterexample = _report(P, best) if best is not None else None
    contradicts = None
    if certified is not None:
        contradicts = bool(delta_upper is not None and delta_upper <= certified)
    return {
        "delta_upper": delta_upper,
        "cap": cap,
        "cap_rule": cap_note,
        "counterexample": counterexample,
        "evaluations": int(budget.used),
        "evaluations_budget": evaluations,
        "evaluations_by_stage": used,
        "budget_s": budget_s,
        "elapsed_s": time.perf_counter() - t_start,
        "methods": dict(P.methods),
        "method": None if best is None else best.method,
        "targets": len(P.targets),
        "certified": certified,
        "contradicts_certificate": contradicts,
        "seed": seed,
        "dt": P.dt,
        "dt_requested": dt_req,
        "horizon": P.H,
        "stopped": stopped,
        "rtol": rtol,
        "semantics": ("d(t) = disturbance[k] held on [t_k, t_{k+1}), t_k = k·dt; ‖d‖₂ ≤ δ per row"
                      if P.channel is None else
                      "d(t) = disturbance[k] ∈ ℝ^%d held on [t_k, t_{k+1}), t_k = k·dt, entering as B_d d; "
                      "‖d‖%s ≤ δ per row" % (P.m, "₂" if P.channel.norm == "2" else "∞")),
    }


def _report(P: _Problem, c: _Cand) -> dict:
    """The verified counterexample: one more fresh RK4 run (not charged), its binding predicate
    sample, and a solve_ivp reference."""
    from ..numerics.disturbances import HeldTable
    from ..numerics.robustness import robustness
    from ..numerics.simulate import simulate, simulate_scipy

    dist = None if P.T == 0 else HeldTable(c.D[None], 0.0, P.dt)
    res = simulate(P.f_cl, c.x0[None].copy(), P.H, P.dt, disturbance=dist, domain=P.domain, record="full",
                   channel=P.channel)
    rho, sat = P._score(res, True)
    S = res.states[0]
    ref_rho = None
    try:
        if P.T:
            rr = simulate_scipy(P.f_cl, c.x0[None], P.H, P.dt, disturbance=HeldTable(c.D[None], 0.0, P.dt),
                                domain=P.domain, record="full", rtol=1e-9, atol=1e-12, hold="sample",
                                channel=P.channel)
            Hh = P.scorer.h_all(rr.states[0])
            r2, _ = P.scorer.score(rr.times, {j: Hh[:, j][None] for j in range(Hh.shape[1])})
            ref_rho = float(r2[0]) if np.isfinite(r2[0]) else None
    except Exception:  # noqa: BLE001 - the reference is informative only
        ref_rho = None
    Hs = P.scorer.h_all(S)
    binding = None
    if P.scorer.kernels:
        sig = {p: Hs[:, j][None] for j, p in enumerate(P.scorer.preds)}
        rb = robustness(P.scorer.formula, res.times, sig, binding=True)
        pred = rb.binding_predicate[0] if rb.binding_predicate else None
        k = int(rb.binding_index[0]) if rb.binding_index is not None else -1
        if pred is not None and k >= 0:
            binding = {"predicate": P.scorer.name_of(pred), "time": float(res.times[k]),
                       "value": float(Hs[k, P.scorer.preds.index(pred)])}
    if P.channel is not None and P.channel.norm == "inf":
        norms = np.max(np.abs(c.D), axis=1) if c.D.size else np.zeros(0)
    else:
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
        "binding": binding,
        "times": [float(t) for t in res.times],
        "states": [[float(v) for v in row] for row in S],
        "disturbance": [[float(v) for v in row] for row in c.D],
        "predicates": {nm: [float(v) for v in Hs[:, j]] for j, nm in enumerate(P.scorer.names)},
    }
