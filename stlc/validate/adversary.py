"""The optimal-control (Pontryagin) adversary, shared by the falsifier and Monte Carlo.

**Problem.**  For ``ẋ = f_cl(x) + d(t)``, ``‖d(t)‖₂ ≤ δ``, held per step as in
:func:`stlc.numerics.simulate.simulate`, find x₀ and d that drive the robustness ρ(φ, 0) below 0.

**Targets.**  ρ is a tree of min and max.  The adversary (a minimiser) may *choose* at a min
node: which conjunct of an ``∧`` fails, and at which time ``t' ∈ [t + a, t + b]`` a ``G[a,b]``
fails.  A *target* fixes those choices along the root's chain of min nodes (the root ``∧``, the
first ``G`` window, on a grid of :data:`GRID_T` sample times, and the ``∧`` of literals below
it) and ends at a node and sample ``(ψ, t_e)``; its value ``v = ρ(ψ, t_e)`` bounds ρ from above,
so ``v < 0`` is a violation.  Below the end the adversary has to push *every* branch of a max
(``∨``, ``F``, ``U``) down, and the min nodes it meets there are smoothed too: the objective is
the soft robustness

    softmin_τ(v₁..v_m) = −τ log Σ e^{−v_i/τ},   softmax_τ = −softmin_τ(−v),

with τ = :data:`SOFT` × the spread of the values it combines (so the weights concentrate on the
extreme values, and follow them as the trajectory changes).  Its gradient with respect to the
predicate samples is a set of weights ``w_{μ,k} ≥ 0`` (signed under negation): products of
softmax weights along the tree (:meth:`FormulaGraph.weights`), and the objective is, to first
order, ``J = Σ_{μ,k} w_{μ,k} h_μ(x(t_k))``.  Across sweeps the weights are the running mean of
these soft best responses (:func:`average_step`): at the adversary's optimum the branches of a
max that it pushes down are equal, and the weights that balance them are the minimax
multipliers (Danskin), which memoryless soft weights would not find (they split equal values
evenly); the mean is fictitious play on that inner game.  An ∨ at a target's end also gets the
pure strategies, one target per disjunct pushed alone (``Target.focus``).

**Pontryagin's principle.**  With the Hamiltonian ``λᵀ(f_cl(x) + d)``, the minimising d is
``d(t) = −δ λ(t)/‖λ(t)‖`` (under a disturbance channel, ``ẋ = f_cl + B_d d``: the minimiser
of ``λᵀB_d d`` over the p-ball, ``−δ B_dᵀλ/‖B_dᵀλ‖₂`` or ``−δ sign(B_dᵀλ)``, and the tables
hold d ∈ ℝᵐ); the costate obeys ``λ̇ = −Df_cl(x)ᵀ λ`` between samples with jumps
``λ(t_k⁻) = λ(t_k⁺) + Σ_μ w_{μ,k} ∇h_μ(x(t_k))`` and ``λ(T⁺) = 0`` (for one point weight at T′ it
is the textbook ``λ(T′) = ∇h(x(T′))``); ``∂J/∂x₀ = λ(0⁻)``.  A *sweep* is a forward simulation
with the current table D, the backward costate along it (Heun), and the update
``D ← δ·normalise(D + α_s(D* − D))``, D* = the minimiser above, with the damping
``α_s = max(0.1, 1/(1 + s/2))`` of sweep s (:func:`damping`; a fixed damping cycles around the
optimum of a nonsmooth objective).

**The radius, by Newton.**  At the optimum, ``dJ/dδ = −∫‖λ(t)‖dt =: −S`` (envelope theorem;
exact for a linear system, where J is affine in δ).  The falsifier therefore updates each row's
radius with the sweep, ``δ ← δ + v/S`` (bounded to a factor 4 per sweep), so that a row
converges to the smallest δ at which its target can be violated: for a linear system and a
point target, in two sweeps.  x₀ moves with the sweep to the vertex of the box X₀ that −λ(0)
points to (constrained X₀: the point of a pool that minimises λ(0)ᵀx₀).  Monte Carlo instead
keeps δ and its random x₀ fixed (:class:`OptimalControlFamily`).

**Screening.**  The first sweep runs at D = 0, where the trajectory does not depend on the
target: one simulation per start serves every target, and the linear prediction of the critical
radius ``v/S`` ranks the (start, target) pairs; only the best rows are iterated further.

Everything is row-wise (no reduction across rows, explicit sums over the state index), so a row's
result does not depend on the other rows of its batch: chunked Monte Carlo stays bit-identical.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from ..numerics.disturbances import DisturbanceFamily
from ..spec import ir

__all__ = ["FormulaGraph", "Target", "Sweeper", "OptimalControlFamily", "SOFT", "GRID_T"]

FArray = NDArray[np.float64]
#: soft-min / soft-max temperature, as a fraction of the spread of the combined values
SOFT = 0.05
#: target times per G window
GRID_T = 12

_TINY = 1e-300
_SCALES = 8
#: counter-based draw tag of the adversarial family's choice of conjunct (beside FAMILY_TAGS)
ADVERSARY_TAG = 5


@dataclass(frozen=True)
class Target:
    """The adversary's choices along the root's min chain.

    ``path``: ``(node, sample, choice)`` triples (node positions in :attr:`FormulaGraph.nodes`;
    the choice is a child index for ∧, a sample index for G); ``end``: ``(node, sample)`` where
    the soft objective starts; ``conjunct``: the root ∧'s child index (0 when the root is not
    an ∧); ``window``: for a target that chose a G time, ``(node, k, lo, hi)`` of that window
    (for refining the time), else None; ``focus``: for a target that ends at an ∨, the child
    all the weight goes to (a pure strategy: push that disjunct alone), else None; the value is
    still the ∨'s.
    """

    path: tuple[tuple[int, int, int], ...]
    end: tuple[int, int]
    conjunct: int
    window: tuple[int, int, int, int] | None = None
    focus: int | None = None

    def with_time(self, j: int) -> "Target":
        """The same target with its G time moved to sample j (the ∧ choices below it kept)."""
        if self.window is None:
            raise ValueError("this target chose no time")
        node, k, _, _ = self.window
        i = next(i for i, (p, s, _) in enumerate(self.path) if p == node and s == k)
        path = self.path[:i] + ((node, k, int(j)),) + tuple((p, int(j), c) for (p, _, c) in self.path[i + 1:])
        return Target(path, (self.end[0], int(j)), self.conjunct, self.window, self.focus)

    @property
    def time_index(self) -> int | None:
        """The sample the target's G time chose (None if it chose none)."""
        if self.window is None:
            return None
        node, k, _, _ = self.window
        return next(c for (p, s, c) in self.path if p == node and s == k)


class FormulaGraph:
    """The formula's distinct nodes (children first), their windows on a time grid, the
    forward semantics on ``(B, T+1)`` signals and the soft weights of a target."""

    def __init__(self, formula: ir.Formula, preds: tuple[ir.Pred, ...], times: FArray) -> None:
        from ..numerics.robustness import time_tolerance, window_bounds

        self.formula = formula
        self.preds = preds
        self.times = np.asarray(times, dtype=np.float64)
        pos: dict[int, int] = {}
        nodes: list[ir.Formula] = []
        stack: list[tuple[ir.Formula, bool]] = [(formula, False)]
        while stack:
            node, done = stack.pop()
            if id(node) in pos:
                continue
            kids = ir.formula_children(node)
            if done or not kids:
                pos[id(node)] = len(nodes)
                nodes.append(node)
                continue
            stack.append((node, True))
            for ch in reversed(kids):
                if id(ch) not in pos:
                    stack.append((ch, False))
        self.nodes = nodes
        self.pos = pos
        self.root = pos[id(formula)]
        self.children = [tuple(pos[id(c)] for c in ir.formula_children(n)) for n in nodes]
        pidx = {p: j for j, p in enumerate(preds)}
        self.pred_of = [pidx.get(n) if isinstance(n, ir.Pred) else None for n in nodes]
        tol = time_tolerance(self.times)
        self.windows: list[tuple[NDArray[np.int64], NDArray[np.int64]] | None] = []
        for n in nodes:
            if isinstance(n, ir.TEMPORAL_TYPES):
                lo, hi = window_bounds(self.times, n.a, n.b, tol)
                self.windows.append((np.asarray(lo, dtype=np.int64), np.asarray(hi, dtype=np.int64)))
            else:
                self.windows.append(None)

    # ------------------------------------------------------------------ forward
    def forward(self, H: FArray) -> list[FArray]:
        """Every node's robustness signal ``(B, T+1)`` from the predicate values ``H`` ``(B, P, T+1)``."""
        from ..numerics.robustness import sliding_max, sliding_min, until_signal

        B, _, T1 = H.shape
        vals: list[FArray] = []
        for i, n in enumerate(self.nodes):
            ch = self.children[i]
            if isinstance(n, ir.TrueF):
                v = np.full((B, T1), np.inf)
            elif isinstance(n, ir.FalseF):
                v = np.full((B, T1), -np.inf)
            elif isinstance(n, ir.Pred):
                j = self.pred_of[i]
                v = H[:, j, :] if j is not None else np.full((B, T1), np.nan)
            elif isinstance(n, ir.Not):
                v = -vals[ch[0]]
            elif isinstance(n, ir.And):
                v = vals[ch[0]].copy()
                for c in ch[1:]:
                    np.minimum(v, vals[c], out=v)
            elif isinstance(n, ir.Or):
                v = vals[ch[0]].copy()
                for c in ch[1:]:
                    np.maximum(v, vals[c], out=v)
            elif isinstance(n, ir.Always):
                v = np.asarray(sliding_min(vals[ch[0]], *self.windows[i]))
            elif isinstance(n, ir.Eventually):
                v = np.asarray(sliding_max(vals[ch[0]], *self.windows[i]))
            else:
                lo, hi = self.windows[i]
                v = np.asarray(until_signal(vals[ch[0]], vals[ch[1]], lo, hi))
            vals.append(np.asarray(v, dtype=np.float64))
        return vals

    # ------------------------------------------------------------------ targets
    def targets(self, grid: int = GRID_T) -> list[Target]:
        """The targets of the root's min chain (module docstring), in a fixed order."""
        out: list[Target] = []
        queue: list[tuple[int, int, tuple, int, Any, bool]] = [(self.root, 0, (), 0, None, False)]
        while queue:
            p, k, path, conj, window, g_used = queue.pop(0)
            n = self.nodes[p]
            if isinstance(n, ir.And):
                for c_i, c in enumerate(self.children[p]):
                    cj = c_i if p == self.root else conj
                    queue.append((c, k, path + ((p, k, c_i),), cj, window, g_used))
                continue
            if isinstance(n, ir.Always) and not g_used:
                lo, hi = (int(v[k]) for v in self.windows[p])  # type: ignore[union-attr]
                if lo <= hi:
                    js = np.unique(np.round(np.linspace(lo, hi, max(1, min(grid, hi - lo + 1)))).astype(int))
                    for j in js:
                        queue.append((self.children[p][0], int(j), path + ((p, k, int(j)),), conj,
                                      (p, k, lo, hi), True))
                    continue
            out.append(Target(path, (p, k), conj, window))
            if isinstance(n, ir.Or):
                # the pure strategies of the ∨: push one disjunct alone (the soft target above
                # mixes them); which one works best depends on the dynamics
                out.extend(Target(path, (p, k), conj, window, c) for c in range(len(self.children[p])))
        return out

    # ------------------------------------------------------------------ backward
    def weights(self, vals: list[FArray], target: Target, rows: NDArray[np.intp] | None = None,
                soft: float = SOFT) -> tuple[FArray, FArray]:
        """``(v, W)``: the target's value ``v`` ``(B,)`` and the weights ``W`` ``(B, P, T+1)`` of
        the predicate samples in its soft objective (module docstring), for the rows ``rows``
        of ``vals`` (default: all)."""
        sel = slice(None) if rows is None else rows
        V = [v[sel] for v in vals]
        B, T1 = V[self.root].shape
        P = len(self.preds)
        W = np.zeros((B, P, T1))
        e_node, e_k = target.end
        v = V[e_node][:, e_k].copy()
        if target.focus is not None:
            e_node = self.children[e_node][target.focus]
        acc: dict[int, FArray] = {e_node: np.zeros((B, T1))}
        acc[e_node][:, e_k] = 1.0
        # nodes below the end, parents first (positions are children-first, so descending)
        below = self._descendants(e_node)
        for i in sorted(below, reverse=True):
            w = acc.pop(i, None)
            if w is None or not w.any():
                continue
            n = self.nodes[i]
            ch = self.children[i]
            if isinstance(n, ir.Pred):
                j = self.pred_of[i]
                if j is not None:
                    W[:, j, :] += w
            elif isinstance(n, ir.Not):
                self._add(acc, ch[0], -w)
            elif isinstance(n, (ir.And, ir.Or)):
                X = np.stack([V[c] for c in ch])  # (C, B, T1)
                S = _soft_weights(X, axis=0, maximum=isinstance(n, ir.Or), soft=soft)
                for c_i, c in enumerate(ch):
                    self._add(acc, c, w * S[c_i])
            elif isinstance(n, (ir.Always, ir.Eventually)):
                lo, hi = self.windows[i]  # type: ignore[misc]
                cw = np.zeros((B, T1))
                x = V[ch[0]]
                for k in np.flatnonzero(np.any(w != 0, axis=0)):
                    a, b = int(lo[k]), int(hi[k])
                    if a > b:
                        continue
                    s = _soft_weights(x[:, a:b + 1], axis=1, maximum=isinstance(n, ir.Eventually), soft=soft)
                    cw[:, a:b + 1] += w[:, k:k + 1] * s
                self._add(acc, ch[0], cw)
            elif isinstance(n, ir.Until):
                lo, hi = self.windows[i]  # type: ignore[misc]
                lw, rw = np.zeros((B, T1)), np.zeros((B, T1))
                phi, psi = V[ch[0]], V[ch[1]]
                for k in np.flatnonzero(np.any(w != 0, axis=0)):
                    a, b = int(lo[k]), int(hi[k])
                    if a > b:
                        continue
                    seg = phi[:, k:b + 1]
                    run = np.minimum.accumulate(seg, axis=1)
                    idx = np.arange(seg.shape[1])
                    at = np.maximum.accumulate(np.where(seg <= run, idx[None, :], 0), axis=1)
                    run, at = run[:, a - k:], at[:, a - k:]
                    m = np.minimum(psi[:, a:b + 1], run)
                    s = _soft_weights(m, axis=1, maximum=True, soft=soft) * w[:, k:k + 1]
                    split = _soft_weights(np.stack([psi[:, a:b + 1], run]), axis=0, maximum=False, soft=soft)
                    rw[:, a:b + 1] += s * split[0]
                    rows_i = np.repeat(np.arange(B), run.shape[1])
                    np.add.at(lw, (rows_i, (k + at).ravel()), (s * split[1]).ravel())
                self._add(acc, ch[0], lw)
                self._add(acc, ch[1], rw)
        return v, W

    @staticmethod
    def _add(acc: dict[int, FArray], i: int, w: FArray) -> None:
        if i in acc:
            acc[i] = acc[i] + w
        else:
            acc[i] = np.array(w, dtype=np.float64)

    def _descendants(self, i: int) -> set[int]:
        seen = {i}
        stack = [i]
        while stack:
            for c in self.children[stack.pop()]:
                if c not in seen:
                    seen.add(c)
                    stack.append(c)
        return seen


def _soft_weights(X: FArray, axis: int, maximum: bool, soft: float) -> FArray:
    """Softmax (``maximum``) or softmin weights of ``X`` along ``axis``: the gradient of
    ``softmax_τ`` with τ = ``soft`` × the spread along the axis.  +∞ entries of a max (−∞ of a
    min) take all the weight (the value does not depend on the predicates then); non-finite
    entries on the other side get none."""
    S = X if maximum else -X
    with np.errstate(invalid="ignore", over="ignore"):
        fin = np.isfinite(S)
        top = np.where(fin, S, -np.inf).max(axis=axis, keepdims=True)
        bot = np.where(fin, S, np.inf).min(axis=axis, keepdims=True)
        spread = np.where(np.isfinite(top) & np.isfinite(bot), top - bot, 0.0)
        tau = np.maximum(soft * spread, 1e-12 * (1.0 + np.abs(np.where(np.isfinite(top), top, 0.0))))
        E = np.where(fin, np.exp((np.where(fin, S, 0.0) - np.where(np.isfinite(top), top, 0.0)) / tau), 0.0)
        inf_hi = np.isposinf(S)
        any_hi = inf_hi.any(axis=axis, keepdims=True)
        E = np.where(any_hi, inf_hi.astype(np.float64), E)
        tot = E.sum(axis=axis, keepdims=True)
        out = np.where(tot > 0, E / np.where(tot > 0, tot, 1.0), 0.0)
    if np.any(any_hi):
        # a +∞ branch decides the value: no predicate sample can change it
        out = np.where(any_hi, 0.0, out)
    return out


# --------------------------------------------------------------------------------------------
# sweeps
# --------------------------------------------------------------------------------------------

class BudgetExhausted(Exception):
    """Raised by :meth:`Budget.charge` when the evaluations (``reason = "evaluations"``) or the
    time cap (``reason = "budget"``) run out."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class Budget:
    """Simulations counted and capped (deterministic), plus a wall-clock cap (reported)."""

    def __init__(self, evaluations: int | None, deadline: float | None) -> None:
        self.limit = evaluations
        self.deadline = deadline
        self.used = 0

    def charge(self, n: int) -> None:
        import time

        if self.deadline is not None and time.perf_counter() > self.deadline:
            raise BudgetExhausted("budget")
        if self.limit is not None and self.used + n > self.limit:
            raise BudgetExhausted("evaluations")
        self.used += int(n)

    def left(self) -> float:
        return math.inf if self.limit is None else self.limit - self.used


class Sweeper:
    """Forward simulation, predicate values, costates and updates for batches of rows."""

    def __init__(self, f_cl: Callable, jac: Callable, kernels: list, graph: FormulaGraph, dt: float,
                 T: int, domain: tuple[FArray, FArray], n: int, scorer=None, channel=None) -> None:
        self.f_cl = f_cl
        self.jac = jac
        self.kernels = kernels
        self.graph = graph
        self.dt = float(dt)
        self.T = int(T)
        self.H = self.T * self.dt
        self.domain = domain
        self.n = n
        self.scorer = scorer
        #: the disturbance channel (None or the identity: d ∈ ℝⁿ enters every state, 2-norm);
        #: otherwise the tables hold d ∈ ℝᵐ (``m`` columns) and the simulation applies B_d
        self.channel = None if channel is None or channel.identity else channel
        self.m = n if self.channel is None else self.channel.m

    def slope(self, Lam: FArray) -> FArray:
        """``S = ∫ max_{‖d‖_p ≤ 1} (−λᵀB_d d) dt = ∫ ‖B_dᵀλ(t)‖_q dt`` per row (``‖λ‖₂`` by
        default): −dJ/dδ at the adversary's optimum."""
        if self.channel is None:
            return self.dt * np.sqrt(np.sum(Lam * Lam, axis=2)).sum(axis=1)
        return self.dt * self.channel.support(Lam).sum(axis=1)

    def update(self, D: FArray, Lam: FArray, delta: FArray, alpha: float) -> FArray:
        """:func:`update_tables` through this sweeper's channel."""
        return update_tables(D, Lam, delta, alpha, channel=self.channel)

    # -- simulation and linearisation -------------------------------------------------------
    def simulate(self, X0: FArray, D: FArray | None, budget: Budget | None) -> Any:
        from ..numerics.disturbances import HeldTable
        from ..numerics.simulate import simulate

        if budget is not None:
            budget.charge(X0.shape[0])
        dist = None if D is None or self.T == 0 else HeldTable(D, 0.0, self.dt)
        return simulate(self.f_cl, X0, self.H, self.dt, disturbance=dist, domain=self.domain,
                        record="full", channel=self.channel)

    def along(self, S: FArray, derivatives: bool = True) -> tuple[FArray, FArray | None, FArray | None]:
        """``H`` ``(N, P, T+1)``, ``G`` ``(N, P, T+1, n)`` and ``A`` ``(N, T+1, n, n)`` along states
        ``S`` ``(N, T+1, n)``; non-finite entries (blown-up runs, ∇‖x‖ at 0) become 0 in G and A
        and NaN in H.  ``derivatives=False``: H only (G and A are None)."""
        N, T1, n = S.shape
        flat = S.reshape(N * T1, n)
        fin = np.isfinite(flat).all(axis=1)
        safe = np.where(fin[:, None], flat, 0.0)
        P = len(self.kernels)
        H = np.empty((N, P, T1))
        G = np.zeros((N, P, T1, n))
        with np.errstate(all="ignore"):
            for j, k in enumerate(self.kernels):
                h = np.asarray(k.h(safe), dtype=np.float64).reshape(N * T1)
                H[:, j, :] = np.where(fin, h, np.nan).reshape(N, T1)
                if not derivatives:
                    continue
                g = np.asarray(k.grad_h(safe), dtype=np.float64).reshape(N * T1, n)
                G[:, j] = np.where(fin[:, None] & np.isfinite(g), g, 0.0).reshape(N, T1, n)
            if not derivatives:
                return H, None, None
            A = np.asarray(self.jac(safe), dtype=np.float64).reshape(N, T1, n, n)
        A = np.where(np.isfinite(A), A, 0.0)
        return H, G, A

    def costate(self, A: FArray, G: FArray, W: FArray) -> tuple[FArray, FArray]:
        """``(Λ, λ₀)``: the step costates ``Λ`` ``(N, T, n)`` (mean of each step's end values) and
        ``λ(0⁻)`` ``(N, n)``, by Heun backwards from ``λ(T⁺) = 0`` with the jumps of ``W``."""
        N, P, T1 = W.shape
        n, T, dt = self.n, self.T, self.dt
        jump = np.zeros((N, T1, n))
        for j in range(P):
            jump += W[:, j, :, None] * G[:, j]
        lam = jump[:, T].copy()
        Lam = np.zeros((N, T, n))
        for k in range(T - 1, -1, -1):
            a1 = _matT_vec(A[:, k + 1], lam)
            mid = lam + dt * a1
            a0 = _matT_vec(A[:, k], mid)
            new = lam + 0.5 * dt * (a1 + a0)
            Lam[:, k] = 0.5 * (lam + new)
            lam = new + jump[:, k]
        Lam = np.where(np.isfinite(Lam), Lam, 0.0)
        lam = np.where(np.isfinite(lam), lam, 0.0)
        return Lam, lam

    def score(self, H: FArray, rows_targets: list[Target]) -> tuple[FArray, list[FArray]]:
        """Exact ρ(φ, 0) per row (NaN for a blown-up row) and the node signals."""
        bad = np.isnan(H).any(axis=(1, 2))
        Hs = np.where(np.isnan(H), 0.0, H)
        vals = self.graph.forward(Hs)
        rho = vals[self.graph.root][:, 0].copy()
        rho[bad] = np.nan
        return rho, vals


def average_step(sweep: int) -> float:
    """γ_s = 1/(1 + s): the weights after sweep s are the mean of the soft best responses."""
    return 1.0 / (1.0 + sweep)


def damping(sweep: int) -> float:
    """α_s = max(0.1, 1/(1 + s/2)): the step of the tables toward the costate's minimiser."""
    return max(0.1, 1.0 / (1.0 + 0.5 * sweep))


def _matT_vec(A: FArray, v: FArray) -> FArray:
    """``Aᵀv`` per row, ``(N, n, n) × (N, n) → (N, n)``, as explicit sums over the state index
    (row-wise and in a fixed order, so a row's result does not depend on its batch)."""
    out = A[:, 0, :] * v[:, 0:1]
    for j in range(1, v.shape[1]):
        out = out + A[:, j, :] * v[:, j:j + 1]
    return out


def unit_rows(V: FArray) -> tuple[FArray, NDArray[np.bool_]]:
    """Rows of ``V`` (..., n) scaled to unit length, and which rows had a usable length."""
    nrm = np.sqrt(np.sum(V * V, axis=-1))
    ok = np.isfinite(nrm) & (nrm > _TINY)
    U = np.zeros_like(V)
    U[ok] = V[ok] / nrm[ok][..., None]
    return U, ok


def update_tables(D: FArray, Lam: FArray, delta: FArray, alpha: float, channel=None) -> FArray:
    """``D ← δ·normalise(D + α(D* − D))``, ``D* = −δ Λ/‖Λ‖``; where Λ = 0 the old direction is
    kept (scaled to δ).  Rows are projected into their balls.

    Under a ``channel`` (not the identity) the tables hold d ∈ ℝᵐ and ``D*`` minimises
    ``λᵀB_d d`` over the p-ball: ``−δ B_dᵀλ/‖B_dᵀλ‖₂`` (2-norm, then normalised as above) or
    ``−δ sign(B_dᵀλ)`` (∞-norm: the convex mix ``D + α(D* − D)`` stays in the box, clipped)."""
    from ..numerics.disturbances import project_to_ball

    if channel is not None and not channel.identity:
        N, T, n = Lam.shape
        star = channel.steepest(Lam.reshape(N * T, n), 1.0).reshape(N, T, channel.m)
        if channel.norm == "2":
            Dstar = delta[:, None, None] * star
            has = np.any(star != 0.0, axis=-1)
            old, _ = unit_rows(D)
            Dold = delta[:, None, None] * old
            Dstar = np.where(has[..., None], Dstar, Dold)
            mix, mok = unit_rows(Dold + alpha * (Dstar - Dold))
            out = np.where(mok[..., None], delta[:, None, None] * mix, Dstar)
        else:
            Dstar = delta[:, None, None] * star
            has = np.any(star != 0.0, axis=-1)
            Dstar = np.where(has[..., None], Dstar, D)
            out = D + alpha * (Dstar - D)
        for d in np.unique(delta):
            rows = delta == d
            out[rows] = channel.project(out[rows], float(d))
        return out

    U, ok = unit_rows(Lam)
    Dstar = -delta[:, None, None] * U
    old, old_ok = unit_rows(D)
    Dold = delta[:, None, None] * old
    Dstar = np.where(ok[..., None], Dstar, Dold)
    mix, mok = unit_rows(Dold + alpha * (Dstar - Dold))
    out = np.where(mok[..., None], delta[:, None, None] * mix, Dstar)
    for d in np.unique(delta):  # one projection per distinct radius (MC: a single one)
        rows = delta == d
        out[rows] = project_to_ball(out[rows], float(d))
    return out


# --------------------------------------------------------------------------------------------
# Monte Carlo's adversarial family
# --------------------------------------------------------------------------------------------

class OptimalControlFamily(DisturbanceFamily):
    """The ``adversarial`` family of Monte Carlo: per trial, the Pontryagin adversary at the
    fixed radius δ from the trial's own (random) initial state.

    Each trial attacks one top-level conjunct, chosen by the counter-based draw 0 of stream 0
    under the tag :data:`ADVERSARY_TAG` (uniform over the conjuncts that have targets), so that
    every conjunct's margin is probed, not only the one the other conjuncts hide.
    ``bind(trials, dim, t0, t_end, x0)`` screens that conjunct's targets from x₀ (one simulation
    at d = 0, one costate per target), keeps the target with the lowest linear prediction ``v − δS``,
    and runs ``sweeps − 1`` more sweeps on it; the table D of the best sweep (lowest value of
    the target) is scaled to the smallest ``s·D``, ``s ∈ {1/8, …, 1}``, that violates the spec
    (D itself if none does): the trial's disturbance, held per step
    (:class:`~stlc.numerics.disturbances.HeldTable`).  So above the true radius the family shows
    violations just past the boundary, which is where a certificate's claim is decided.
    No random draw: the trial's randomness is its x₀.  Every row is computed independently of
    the others, so chunks give identical tables.
    """

    name = "adversarial"
    needs_x0 = True
    state_feedback = False

    def __init__(self, delta: float, sweeper: Sweeper, targets: list[Target], *, seed: object = 0,
                 sweeps: int = 8) -> None:
        from ..errors import UsageError
        from ..numerics.disturbances import _check_delta, draw_key

        self.delta = _check_delta(delta)
        if not targets:
            raise UsageError("the adversarial family needs at least one predicate in the formula")
        self.sweeper = sweeper
        self.targets = targets
        self.sweeps = int(sweeps)
        self.conjuncts = sorted({t.conjunct for t in targets})
        self._key = draw_key(seed, ADVERSARY_TAG)

    def conjunct_of(self, trials) -> NDArray[np.int64]:
        """The top-level conjunct each trial attacks."""
        from ..numerics.disturbances import draw_uniforms

        k = len(self.conjuncts)
        u = draw_uniforms(self._key, np.asarray(trials, dtype=np.int64), 0, 1)[:, 0]
        return np.array(self.conjuncts, dtype=np.int64)[np.minimum((u * k).astype(np.int64), k - 1)]

    def tables(self, X0: FArray, trials) -> FArray:
        """``(N, T, n)`` held tables, one per trial and initial state."""
        sw = self.sweeper
        N, n, T = X0.shape[0], sw.m, sw.T
        if N == 0 or T == 0 or self.delta == 0.0:
            return np.zeros((N, T, n))
        conj = self.conjunct_of(trials)
        delta = np.full(N, self.delta)
        res = sw.simulate(X0, None, None)
        H, G, A = sw.along(res.states)
        _, vals = sw.score(H, [])
        best_pred = np.full(N, np.inf)
        Dbest = np.zeros((N, T, n))
        chosen = np.zeros(N, dtype=np.int64)
        for t_i, tg in enumerate(self.targets):
            mine = conj == tg.conjunct
            if not mine.any():
                continue
            v, W = sw.graph.weights(vals, tg)
            Lam, _ = sw.costate(A, G, W)
            S = sw.slope(Lam)
            pred = np.where(np.isfinite(v) & mine, v - self.delta * S, np.inf)
            better = pred < best_pred
            if better.any():
                best_pred[better] = pred[better]
                chosen[better] = t_i
                Dbest[better] = sw.update(np.zeros((int(better.sum()), T, n)), Lam[better],
                                          delta[better], 1.0)
        D = Dbest
        keep = D.copy()
        keep_v = np.full(N, np.inf)
        Wbar = None
        for sweep in range(1, self.sweeps):
            res = sw.simulate(X0, D, None)
            last = sweep == self.sweeps - 1
            H, G, A = sw.along(res.states, derivatives=not last)
            _, vals = sw.score(H, [])
            v = np.empty(N)
            W = np.zeros((N, len(sw.kernels), T + 1))
            for t_i in np.unique(chosen):
                rows = np.flatnonzero(chosen == t_i)
                v[rows], W[rows] = sw.graph.weights(vals, self.targets[int(t_i)], rows)
            v = np.where(np.isfinite(v), v, np.inf)
            better = v < keep_v
            keep[better] = D[better]
            keep_v[better] = v[better]
            if last:
                break
            Wbar = W if Wbar is None else Wbar + average_step(sweep) * (W - Wbar)
            Lam, _ = sw.costate(A, G, Wbar)
            D = sw.update(D, Lam, delta, damping(sweep))
        # the least aggressive violating scale s·D, s ∈ {1/8, …, 1}: a violation just past the
        # boundary (which tends to stay in the model's domain), not the deepest one at δ
        s = np.arange(1, _SCALES + 1) / _SCALES
        Xs = np.repeat(X0, _SCALES, axis=0)
        Ds = (keep[:, None] * s[None, :, None, None]).reshape(N * _SCALES, T, n)
        res = sw.simulate(Xs, Ds, None)
        H, _, _ = sw.along(res.states, derivatives=False)
        rho, _ = sw.score(H, [])
        viol = (np.isfinite(rho) & (rho < 0)).reshape(N, _SCALES)
        j = np.where(viol.any(axis=1), np.argmax(viol, axis=1), _SCALES - 1)
        return keep * s[j][:, None, None]

    def bind(self, trials, dim, t0=0.0, t_end=0.0, x0=None):
        from ..errors import UsageError
        from ..numerics.disturbances import HeldTable

        if x0 is None:
            raise UsageError("the adversarial family needs the trials' initial states")
        X0 = np.asarray(x0, dtype=np.float64).reshape(-1, self.sweeper.n)
        if abs(float(t_end) - float(t0) - self.sweeper.H) > 1e-9 * max(1.0, self.sweeper.H):
            raise UsageError("the adversarial family was built for another horizon")
        ok = np.isfinite(X0).all(axis=1)
        D = np.zeros((X0.shape[0], self.sweeper.T, self.sweeper.m))
        if ok.any():
            D[ok] = self.tables(X0[ok], np.asarray(trials, dtype=np.int64)[ok])
        return HeldTable(D, float(t0), self.sweeper.dt)

    def __repr__(self) -> str:
        return f"OptimalControlFamily(delta={self.delta!r})"
