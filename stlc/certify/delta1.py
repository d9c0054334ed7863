"""δ¹ for ``G[a,b] ω``, ``F[a,b] ω``, ``ω₁ U[a,b] ω₂`` (Akella & Ames, Theorem 2), and its
sound, sharper variants.

**The paper's bound** (Theorem 2 with Lemma 3)::

    δ¹ = Δ_d / (L_ρ · b · e^{L_f b}),     Δ_d = min_{x₀ ∈ X₀} ρ(φ(x₀), 0),

with L_f a Lipschitz constant of f_cl and L_ρ one of the robustness in the sup norm over [0, b].
``paper`` evaluates this with Δ_d from a grid of nominal simulations of X₀ and L_f as the user
asserted it (``assume lipschitz L``) or else as the largest sampled ‖Df_cl‖₂ — the paper's
assumptions taken at face value.

**Sound variants.**  Each uses a deviation bound ‖φ_t(x₀) − φ^d_t(x₀)‖ ≤ δ·D(t) that holds while
both trajectories stay in a convex region R on which a rate was *proved* by interval branch and
bound:

* ``paper``       D(t) = t e^{L_f t}                (Lemma 3; L_f = max_R ‖Df_cl‖₂, sound)
* ``gronwall``    D(t) = (e^{L_f t} − 1)/L_f        (the exact Gronwall solution of Lemma 3's inequality)
* ``lognorm``     D(t) = (e^{μ t} − 1)/μ             (μ = max_R μ₂(Df_cl); D = t when μ = 0)
* ``contraction`` ‖e‖_P ≤ ‖M‖ δ (e^{μ_P t} − 1)/μ_P  (P = MᵀM Lyapunov metric, μ_P = max_R μ_P(Df_cl),
                                                      R a P-ellipsoid inside X)

For a metric M (M = I for the first three) and rate r write Φ(t) = (e^{rt} − 1)/r and
S(t) = e^{rt}.  Everything is computed on the piecewise-linear interpolant p of the RK4 samples
of nominal trajectories from the centres g of cells covering X₀ (half-diagonal r_cell):

1. p is an exact solution of ẋ = f_cl(x) + e(t) with ‖e‖ ≤ δ_def, the *defect*, bounded per
   step by interval arithmetic over the box hull of the step (:func:`sound.segment_defect`).
2. A trajectory from x₀ in the cell of g under ‖d‖ ≤ δ then satisfies, in the metric,
   ‖M(x(t) − p(t))‖ ≤ w_M(t) := ‖M‖ (δ + δ_def) Φ(t) + S(t) ‖M‖ r_cell, while the tube stays in R.
3. Each literal ℓ (h or −h) changes by at most L_ℓ·w_M(t), L_ℓ = max_R ‖M⁻ᵀ∇ℓ‖ (sound, the
   dual-norm Lipschitz constant), and between samples by at most L_ℓ^{(2)}·max_k‖x_{k+1} − x_k‖.
4. Robustness of a negation-free formula is monotone in each literal signal, so
   ρ(disturbed) ≥ ρ evaluated on the *pessimistic* signals ℓ(p(t_k)) − margins (time-resolved
   bound).  Samples after the tube may have left R are set to −∞.

``paper`` form of each variant: Δ_cert = min_g ρ_pessimistic(δ = 0) and δ = Δ_cert/(L_ρ‖M‖D(b));
valid if the tube at that δ stays in R.  ``*_tr`` (time-resolved): the largest δ with
min_g ρ_pessimistic(δ) ≥ 0, by bisection (it contains the paper form as the special case that
uses D(b) at every t).  When the pessimistic robustness is non-negative for every δ (e.g.
``F[0,b] μ`` already true at t = 0, where D(0) = 0) the conjunct is *unbounded*.

``certified`` is the largest variant whose conditions were all verified.  Window endpoints a and
b are put on the sample grid (dt divides them), so windows over samples plus the inter-sample
margin cover the continuous-time windows.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from ..numerics.robustness import robustness
from ..numerics.simulate import simulate
from ..parallel import WorkerCache, is_serial
from ..results import Assumption
from ..spec import ir
from ..spec.fragments import Conjunct
from ..task import task_from_recipe, task_recipe
from . import grid as G
from . import sound
from .delta0 import literal_h
from .regions import Ellipsoid, c_max_in_box, c_min_containing
from .windows import aligned_dt, rho_at_zero

CAP = 1e6


@dataclass
class Delta1Options:
    cells: int = 0               # cells per dimension over X₀ (0: ~4096 cells in all)
    dt: float | None = None
    tol: float = 0.02            # relative tolerance of the sound rate bounds
    max_boxes: int = 30_000
    bisect_iters: int = 30
    linearised: Any = True       # LinearisedOptions, True (its defaults) or False (skip it)
    chunk_floats: int = 4_000_000      # per chunk of cells: T·(n + literals + 2) floats per cell
    cache_floats: int = 16_000_000     # keep all chunks when they fit
    executor: Any = None               # stlc.parallel executor for the nominal simulations
    time_budget_s: float | None = None # refuse nominal simulations estimated to take longer


@dataclass(frozen=True)
class Rates:
    """Sound rates over one region, shared by the conjuncts of a spec."""

    region: str
    L_f: sound.Bound | None = None
    mu2: sound.Bound | None = None
    mu_P: sound.Bound | None = None
    M: NDArray | None = None
    ellipsoid: Ellipsoid | None = None


def _literal_formula(conj: Conjunct) -> tuple[ir.Formula, list[tuple[ir.Pred, Any]]]:
    """The conjunct with every literal as its own positive predicate, plus (pred, literal)."""
    lits: list[tuple[ir.Pred, Any]] = []

    def conj_of(literals):
        preds = []
        for lit in literals:
            p = ir.Pred(lit.h, False, lit.label)
            lits.append((p, lit))
            preds.append(p)
        return ir.mk_and(preds)

    right = conj_of(conj.omega)
    if conj.operator == "G":
        f = ir.Always(conj.a, conj.b, right)
    elif conj.operator == "F":
        f = ir.Eventually(conj.a, conj.b, right)
    else:
        left = conj_of(conj.omega_left)
        f = ir.Until(conj.a, conj.b, left, right)
    uniq: dict[ir.Pred, Any] = {}
    for p, lit in lits:
        uniq.setdefault(p, lit)
    return f, list(uniq.items())


def _phi(r: float, t: NDArray) -> NDArray:
    """(e^{rt} − 1)/r, = t at r = 0, computed stably."""
    if abs(r) < 1e-12:
        return t.copy()
    return np.expm1(r * t) / r


def _literal_kernels(task, lit):
    pk = task.kernels.for_pred(lit.pred)
    if lit.negated:
        return (lambda X: -pk.h(X)), (lambda X: -pk.grad_h(X)), (
            None if pk.grad_h_expr is None else tuple(ir.mk_neg(g) for g in pk.grad_h_expr))
    return pk.h, pk.grad_h, (None if pk.grad_h_expr is None else tuple(pk.grad_h_expr))


def _sampled_max_jac_norm(task, r: int = 11) -> tuple[float, dict]:
    ax = G.axes(task.domain.lo, task.domain.hi, r)
    best, arg = 0.0, 0.5 * (task.domain.lo + task.domain.hi)
    for _, X in G.grid_chunks(ax, 8192):
        J = task.kernels.jac_f_cl(X)
        s = np.linalg.norm(J, ord=2, axis=(1, 2))
        j = int(np.argmax(s))
        if s[j] > best:
            best, arg = float(s[j]), X[j]
    return best, {n: float(v) for n, v in zip(task.state_names, arg)}


def _sampled_max_grad(task, grad_fn, r: int = 11) -> float:
    ax = G.axes(task.domain.lo, task.domain.hi, r)
    best = 0.0
    for _, X in G.grid_chunks(ax, 16384):
        g = grad_fn(X)
        v = np.sqrt(np.sum(g * g, axis=1))
        v = v[np.isfinite(v)]
        if v.size:
            best = max(best, float(np.max(v)))
    return best


def _jac_sample_fn(task, kind: str, T: NDArray | None = None):
    names = task.state_names

    def f(pts):
        X = np.stack([pts[n] for n in names], axis=1)
        J = task.kernels.jac_f_cl(X)
        if kind == "norm":
            return np.linalg.norm(J, ord=2, axis=(1, 2))
        if T is not None:
            J = T @ J @ np.linalg.inv(T)
        S = 0.5 * (J + np.swapaxes(J, 1, 2))
        return np.linalg.eigvalsh(S)[:, -1]

    return f


def compute_rates(task, opts: Delta1Options, ellipsoid: Ellipsoid | None) -> dict[str, Rates]:
    """Sound L_f and μ₂ over X, and μ_P over the ellipsoid (if any)."""
    K = task.kernels
    out: dict[str, Rates] = {}
    if K.jac_f_cl_expr is None:
        return out
    extra = sound.SaturationSlopes(K.saturation, dict(getattr(task.model, "parameters", ()) or ()))
    dom = sound.Region(task.state_names, task.domain.lo, task.domain.hi, (), "domain X")
    L = sound.max_matrix_measure(K.jac_f_cl_expr, dom, "norm", tol=0.05, max_boxes=opts.max_boxes,
                                 extra=extra, sample_fn=_jac_sample_fn(task, "norm"))
    tol_mu = 0.02
    mu = sound.max_matrix_measure(K.jac_f_cl_expr, dom, "lognorm", tol=tol_mu, max_boxes=opts.max_boxes,
                                  extra=extra, sample_fn=_jac_sample_fn(task, "lognorm"))
    out["X"] = Rates("domain X", L_f=L, mu2=mu)
    if ellipsoid is not None:
        M = np.linalg.cholesky(ellipsoid.P).T     # P = MᵀM
        h_e, _ = ellipsoid.barrier()
        lo, hi = ellipsoid.bounding_box()
        w = 1e-9 * np.maximum(1.0, hi - lo)
        lo, hi = np.maximum(lo - w, task.domain.lo), np.minimum(hi + w, task.domain.hi)
        reg = sound.Region(task.state_names, lo, hi, (h_e,), "ellipsoid")
        muP = sound.max_matrix_measure(K.jac_f_cl_expr, reg, "lognorm", T=M, tol=tol_mu,
                                       max_boxes=opts.max_boxes, extra=extra,
                                       sample_fn=_jac_sample_fn(task, "lognorm", M))
        out["E"] = Rates("ellipsoid", mu_P=muP, M=M, ellipsoid=ellipsoid)
    return out


def choose_ellipsoid(task, samples: int = 4000, *, rng: np.random.Generator | None = None
                     ) -> tuple[Ellipsoid | None, str]:
    """A Lyapunov ellipsoid E ⊆ X containing X₀ for the contraction bound, chosen by a cheap,
    *sampled* estimate of the δ it could certify (only the choice uses samples; the rate on the
    chosen E is then proved by interval arithmetic).

    Candidates: the controller's P and Lyapunov solutions for several Q (delta0.lyapunov_matrices),
    each with c ∈ {¼, ½, 1}·c_max ∩ [c₀, c_max].  For each, with M = Lᵀ (P = LLᵀ), sampled
    μ̂ = max μ_P(Df_cl) on E, L̂ = max ‖M⁻ᵀ∇h‖ over the spec's predicates, Φ = (e^{μ̂H} − 1)/μ̂ at
    the horizon H and r₀ = max_{X₀} ‖M x‖, the score is
    min((√c − r₀ max(1, e^{μ̂H}))/(‖M‖Φ), 1/(2 L̂ ‖M‖ Φ)): how large a tube fits, and how much a
    unit of predicate margin buys.
    """
    from ..spec import ir as _ir
    from .delta0 import _centre, lyapunov_matrices

    centre = _centre(task)
    H = max(_ir.horizon(task.spec.formula), 1e-6)
    rng = rng if rng is not None else np.random.default_rng(7)
    n = len(task.state_names)
    box = task.initial.box
    V = box.vertices()
    grads = [pk.grad_h for pk in task.kernels.predicates]
    best, why = None, "no Lyapunov matrix P for this controller"
    for label, P in lyapunov_matrices(task):
        cmax = c_max_in_box(P, centre, task.domain)
        c0 = c_min_containing(P, centre, box)
        if cmax <= 0 or c0 > cmax:
            why = f"no {label} ellipsoid contains X₀ (c >= {c0:.4g}) and fits in X (c <= {cmax:.4g})"
            continue
        L = np.linalg.cholesky(P)
        M = L.T
        Mi = np.linalg.inv(M)
        Mn = float(np.linalg.norm(M, 2))
        r0 = float(np.max(np.linalg.norm((V - centre) @ M.T, axis=1)))
        for frac in (0.25, 0.5, 1.0):
            c = cmax * frac
            if c < c0:
                continue
            Z = rng.normal(size=(samples, n))
            Z *= (rng.random(samples) ** (1.0 / n) * math.sqrt(c) / np.linalg.norm(Z, axis=1))[:, None]
            X = centre + Z @ Mi.T
            with np.errstate(all="ignore"):
                J = task.kernels.jac_f_cl(X)
                S = M @ J @ Mi
                mu = float(np.nanmax(np.linalg.eigvalsh(0.5 * (S + np.swapaxes(S, 1, 2)))[:, -1]))
                Ld = max([float(np.nanmax(np.linalg.norm(g(X) @ Mi, axis=1))) for g in grads] or [1.0])
            phi = H if abs(mu) < 1e-12 else math.expm1(mu * H) / mu
            fit = (math.sqrt(c) - r0 * max(1.0, math.exp(mu * H))) / (Mn * phi)
            score = min(fit, 0.5 / max(Ld * Mn * phi, 1e-300))
            if best is None or score > best[0]:
                best = (score, Ellipsoid(task.state_names, P, centre, c), f"{label}, c = {frac:g}·c_max")
    if best is None:
        return None, why
    return best[1], best[2]


@dataclass
class _Nominal:
    times: NDArray
    X: NDArray                   # (Gc, T+1, n)
    centres: NDArray
    r_cell: float
    dt: float
    defect: NDArray              # (Gc,)
    step: NDArray                # (Gc,) max_k ‖x_{k+1} − x_k‖
    signals: dict                # Pred -> (Gc, T+1)
    in_initial: NDArray          # (Gc,) centre satisfies X₀'s constraints
    cells: int
    slack: dict = field(default_factory=dict)   # region -> (Gc, T+1) containment slack
    outside: NDArray | None = None               # (Gc,) cell provably outside X₀'s constraints


def _nominal(task, conj, preds, dt, C: NDArray, r_cell: float, m: int) -> _Nominal:
    n = len(task.state_names)
    res = simulate(task.kernels.f_cl, C, max(conj.b, 0.0), dt, record="full")
    X = np.ascontiguousarray(res.states)                 # (Gc, T+1, n)
    times = res.times
    Gc, T1, _ = X.shape
    flat = X.reshape(-1, n)
    signals = {}
    for p, lit in preds:
        hfn, _, _ = _literal_kernels(task, lit)
        signals[p] = hfn(flat).reshape(Gc, T1)
    if task.kernels.f_cl_expr is not None:
        extra = {s.var: (0.0, 1.0) for s in task.kernels.saturation}
        defect = sound.segment_defect(task.kernels.f_cl_expr, task.state_names, X, dt, extra=extra)
    else:
        defect = np.full(Gc, np.inf)
    step = np.max(np.linalg.norm(np.diff(X, axis=1), axis=2), axis=1) if T1 > 1 else np.zeros(Gc)
    inside = task.initial.contains(C)
    return _Nominal(times, X, C, r_cell, dt, defect, step, signals, inside, m)


def _with_signals(nom: _Nominal, task, conj, preds) -> _Nominal:
    """``nom``'s trajectories with the signals of ``preds`` (another conjunct's literals)."""
    Gc, T1, n = nom.X.shape
    flat = nom.X.reshape(-1, n)
    signals = {p: _literal_kernels(task, lit)[0](flat).reshape(Gc, T1) for p, lit in preds}
    return _Nominal(nom.times, nom.X, nom.centres, nom.r_cell, nom.dt, nom.defect, nom.step, signals,
                    nom.in_initial, nom.cells, slack=nom.slack)


_CONJ_CACHE = WorkerCache()


def _nominal_chunk(chunk_index: int, payload: tuple) -> _Nominal:
    """Worker function of :class:`_Cells`: ``payload = (key, blob, dt, C, r_cell, m)`` with
    ``blob = pickle((recipe, conj))`` and ``key`` its sha256.  The task is rebuilt from the
    recipe once per process (:func:`stlc.task.task_from_recipe`); the literals are those of
    :func:`_literal_formula`, as in the caller, so the result is the caller's ``_nominal`` of the
    same cell centres ``C``, bit for bit."""
    import pickle


    key, blob, dt, C, r_cell, m = payload

    def build():
        recipe, conj = pickle.loads(blob)
        _, preds = _literal_formula(conj)
        return task_from_recipe(recipe), conj, preds

    task, conj, preds = _CONJ_CACHE.get(key, build)
    return _nominal(task, conj, preds, dt, C, r_cell, m)


# Rough cost of one (cell, sample) of the nominal simulations with their defect, for the
# time-budget estimate only.
NOMINAL_SECONDS_PER_SAMPLE = 2e-6


class _Cells:
    """The cells covering the initial box, simulated in chunks of bounded memory.

    Chunks are cached when the whole set fits in ``cache_floats``; otherwise a chunk is
    re-simulated when it is needed again (the simulation is deterministic).

    With a parallel ``opts.executor`` the chunks are simulated by the module-level
    :func:`_nominal_chunk` through :func:`stlc.parallel.map_chunks` — all at once when they are
    cached, else a window of ``2·workers`` chunks at a time, so that the caller never holds more
    than a window.  Each chunk is the same cells as in the serial run, simulated by the same
    (recompiled) kernels: the results are bit-for-bit identical.  The memory of one chunk (per
    worker) and of the whole set of cells (in this process), and the time if
    ``opts.time_budget_s`` is set, are checked by :func:`stlc.parallel.estimate_and_check` before
    anything is simulated.
    """

    @staticmethod
    def plan(task, conj, n_preds: int, dt: float, opts: "Delta1Options") -> tuple[int, int, int, bool]:
        """(cells per dimension m, cells N = mⁿ, cells per chunk, cached?), after checking the
        memory of one chunk (per worker) and of the whole set (here), and the time, against the
        budgets (:func:`stlc.parallel.estimate_and_check`; a :class:`UsageError` with the
        estimate otherwise)."""
        from ..parallel import estimate_and_check

        n = len(task.state_names)
        m = opts.cells or max(2, int(math.floor(4096 ** (1.0 / n))))
        N = m ** n
        T1 = int(round(max(conj.b, 0.0) / dt)) + 2
        per_cell = T1 * (n + n_preds + 2)
        per = max(1, int(opts.chunk_floats // per_cell))
        cached = N * per_cell <= opts.cache_floats
        executor = None if is_serial(opts.executor) else opts.executor
        workers = int(getattr(executor, "workers", 1) or 1)
        # a worker holds one chunk: its states and signals, and as much again in simulation
        # temporaries and (to ship it back) its pickle
        estimate_and_check(min(per, N), 16.0 * per_cell,
                           what=f"Δ_d nominal simulations, chunks of {min(per, N):,} cells × {T1} samples",
                           total_points=N * T1, seconds_per_point=NOMINAL_SECONDS_PER_SAMPLE,
                           time_budget_seconds=opts.time_budget_s, workers=workers,
                           hint="use fewer --cells or a coarser dt, or raise the budget "
                                "(STLC_MEMORY_BUDGET=8GiB)")
        # this process: the cell centres, per-cell results (robustness, flags, map) and the
        # chunks it holds (all of them if cached, else one, or a window of them in parallel)
        held = N * per_cell if cached else min(N, per * (2 * workers if executor else 1)) * per_cell
        estimate_and_check(1, 8.0 * (N * (n + 6) + held),
                           what=f"Δ_d over {N:,} cells ({m} per dimension) of the initial set",
                           hint="use fewer --cells, or raise the budget (STLC_MEMORY_BUDGET=8GiB)")
        return m, N, per, cached

    def __init__(self, task, conj, preds, dt, opts: "Delta1Options", shared: dict | None = None):
        box = task.initial.box
        self.m, N, per, cached = self.plan(task, conj, len(preds), dt, opts)
        # the trajectories of a chunk depend on its cells, dt and the horizon only: conjuncts
        # with the same ones share them (``shared``, held by the context) and differ in signals
        self._shared = shared if cached else None
        self._horizon = max(float(conj.b), 0.0)
        self._executor = None if is_serial(opts.executor) else opts.executor
        self._window = 2 * int(getattr(self._executor, "workers", 1) or 1)
        ax = G.axes(box.lo, box.hi, self.m, centred=True)
        self.centres = G.points(ax, 0, G.size(ax))
        hw = box.width / (2 * self.m)
        self.r_cell = float(np.sqrt(np.sum(hw * hw)))
        # cells that X₀'s constraints provably exclude hold no initial state: no tube from them
        # needs to meet the task (cells that meet X₀ stay whole: a superset, sound)
        from .sets import cells_outside

        self.outside = cells_outside(task, self.centres - hw, self.centres + hw)
        self.ranges = [(s0, min(N, s0 + per)) for s0 in range(0, N, per)]
        self._cache: dict[int, _Nominal] | None = {} if cached else None
        self._args = (task, conj, preds, dt)
        self._blob: tuple[bytes, bytes] | None = None

    def __len__(self) -> int:
        return len(self.ranges)

    def __getstate__(self) -> dict:
        # kept on disk per conjunct: without the other conjuncts' trajectories
        return {**self.__dict__, "_shared": None}

    def _shipped(self) -> tuple[bytes, bytes]:
        if self._blob is None:
            import hashlib
            import pickle


            task, conj = self._args[0], self._args[1]
            blob = pickle.dumps((task_recipe(task), conj), protocol=pickle.HIGHEST_PROTOCOL)
            self._blob = (hashlib.sha256(blob).digest(), blob)
        return self._blob

    def _simulate(self, idx: list[int]) -> list[_Nominal]:
        """The chunks ``idx``, in order: from trajectories another conjunct simulated, here, or
        on the executor."""
        if self._shared is not None:
            keys = {i: (self._args[3], self._horizon, self.m, self.ranges[i]) for i in idx}
            have = {i: _with_signals(self._shared[keys[i]], *self._args[:3])
                    for i in idx if keys[i] in self._shared}
            todo = [i for i in idx if i not in have]
            for i, nom in zip(todo, self._simulate_fresh(todo) if todo else []):
                self._shared[keys[i]] = nom
                have[i] = nom
            return [have[i] for i in idx]
        return self._simulate_fresh(idx)

    def _simulate_fresh(self, idx: list[int]) -> list[_Nominal]:
        if self._executor is None:
            out = []
            for i in idx:
                a, b = self.ranges[i]
                out.append(_nominal(*self._args, self.centres[a:b], self.r_cell, self.m))
            return out
        from ..parallel import map_chunks

        key, blob = self._shipped()
        dt = self._args[3]
        payloads = ((key, blob, dt, self.centres[a:b], self.r_cell, self.m)
                    for a, b in (self.ranges[i] for i in idx))
        return map_chunks(_nominal_chunk, payloads, self._executor)

    def _marked(self, i: int, nom: _Nominal) -> _Nominal:
        a, b = self.ranges[i]
        nom.outside = self.outside[a:b]
        return nom

    def chunk(self, i: int) -> _Nominal:
        if self._cache is not None and i in self._cache:
            return self._cache[i]
        nom = self._marked(i, self._simulate([i])[0])
        if self._cache is not None:
            self._cache[i] = nom
        return nom

    def __iter__(self):
        if self._executor is None:
            for i in range(len(self.ranges)):
                yield self.chunk(i)
            return
        if self._cache is not None:
            missing = [i for i in range(len(self.ranges)) if i not in self._cache]
            if missing:
                self._cache.update((i, self._marked(i, nom)) for i, nom in zip(missing, self._simulate(missing)))
            for i in range(len(self.ranges)):
                yield self._cache[i]
            return
        for w0 in range(0, len(self.ranges), self._window):
            idx = list(range(w0, min(len(self.ranges), w0 + self._window)))
            window = [self._marked(i, nom) for i, nom in zip(idx, self._simulate(idx))]
            while window:
                yield window.pop(0)     # let go of each chunk once the caller has it


def preflight(conj: Conjunct, task, opts: Delta1Options) -> float:
    """Refuse, before any stage runs, a conjunct whose nominal simulations or linearised tube
    would exceed the memory or time budget (see :meth:`_Cells.plan`).  Returns the estimated
    seconds (the nominal simulations and their variants' passes, and the tube)."""
    dt = aligned_dt(conj.a, float(conj.b), opts.dt or 0.01)
    secs = 0.0
    if dt is not None:
        _, preds = _literal_formula(conj)
        m, N, _, _ = _Cells.plan(task, conj, len(preds), dt, opts)
        T1 = int(round(max(conj.b, 0.0) / dt)) + 2
        workers = 1 if is_serial(opts.executor) else int(getattr(opts.executor, "workers", 1) or 1)
        # the simulations, then ~30 bisection passes of each of ~7 variants over the same samples
        secs += N * T1 * NOMINAL_SECONDS_PER_SAMPLE / workers + 7 * 30 * N * T1 * 2e-8
    if opts.linearised is not False:
        from .linearised import preflight as tube_preflight

        secs += tube_preflight(task, float(conj.a), float(conj.b), opts)
    return secs


def _eval_all(var, cells: _Cells, formula, preds, delta, paper_form=False):
    rs, vs = [], []
    for nom in cells:
        r, v = _evaluate(var, nom, formula, preds, delta, paper_form=paper_form)
        rs.append(r)
        vs.append(v)
    return np.concatenate(rs), np.concatenate(vs)


def _bisect_all(var, cells: _Cells, formula, preds, opts) -> tuple[float | None, bool, str]:
    """min over chunks of each chunk's largest δ (the condition is a conjunction over cells)."""
    best: float = math.inf
    for nom in cells:
        d, unb, note = _bisect(var, nom, formula, preds, opts)
        if d is None and not unb:
            return None, False, note
        if not unb:
            best = min(best, d)
    if best == math.inf:
        return None, True, "pessimistic robustness stays >= 0 for every δ"
    return best, False, ""


@dataclass
class _Variant:
    name: str
    rate: float
    M: NDArray | None            # None: the 2-norm
    region: str
    ellipsoid: Ellipsoid | None  # None: R is the domain box X
    L_dual: dict                 # Pred -> Lipschitz constant in the metric's dual norm
    L_two: dict                  # Pred -> Euclidean Lipschitz constant (for inter-sample margins)
    D_form: Callable[[NDArray], NDArray]       # D(t) for the paper form
    detail: str


def _evaluate(var: _Variant, nom: _Nominal, formula, preds, delta: float, *, paper_form: bool = False
              ) -> tuple[NDArray, NDArray]:
    """Pessimistic robustness per cell at δ, and per cell whether the tube stayed in R."""
    formula_op = "F" if isinstance(formula, ir.Eventually) else "other"
    t = nom.times
    Mn = 1.0 if var.M is None else float(np.linalg.norm(var.M, 2))
    Minv = 1.0 if var.M is None else float(np.linalg.norm(np.linalg.inv(var.M), 2))
    phi = _phi(var.rate, t)
    sens = np.exp(var.rate * t)
    if paper_form:
        # the paper's form: the disturbance term at its value at b, at every t
        dist = Mn * delta * var.D_form(np.array([t[-1]]))[0] * np.ones_like(t)
        w_M = (dist[None, :] + Mn * nom.defect[:, None] * phi[None, :]
               + sens[None, :] * Mn * nom.r_cell)
    else:
        w_M = Mn * (delta + nom.defect[:, None]) * phi[None, :] + sens[None, :] * Mn * nom.r_cell
    w_M = np.maximum(w_M, 0.0)
    ok = _contained(var, nom, w_M, Minv)
    # forward-step semantics: sample k stands for the continuous values on [t_k, t_{k+1}], which
    # needs steps 0..k in R and the inter-sample margin.  Under F (a max over the window) the
    # sample value itself suffices: it needs only steps 0..k-1, and no margin.
    point = formula_op == "F"
    valid = np.logical_and.accumulate(ok, axis=1)
    if point:
        valid = np.concatenate([np.ones((valid.shape[0], 1), bool), valid[:, :-1]], axis=1)
    sig = {}
    for p, _ in preds:
        s = nom.signals[p] - _times(var.L_dual[p], w_M)
        if not point:
            s = s - _times(var.L_two[p], nom.step[:, None])
        sig[p] = np.where(valid, s, -np.inf)
    rho = rho_at_zero(formula, t, sig)
    stayed = valid.all(axis=1)
    if nom.outside is not None and nom.outside.any():
        rho = np.where(nom.outside, np.inf, rho)
        stayed = stayed | nom.outside
    return rho, stayed


def _times(L: float, w: NDArray) -> NDArray:
    """L·w with 0·∞ = 0 (no spread, no change, even without a finite Lipschitz constant)."""
    return np.where(w > 0, L * w, 0.0)


def _next(a: NDArray) -> NDArray:
    """a shifted one sample left along time (the last sample repeated)."""
    return np.concatenate([a[:, 1:], a[:, -1:]], axis=1)


def _contained(var: _Variant, nom: _Nominal, w_M: NDArray, Minv: float) -> NDArray:
    """Per (cell, step k): the tube around the polyline on [t_k, t_{k+1}] lies in R.

    The tube radius is monotone in t between samples and the polyline segment lies between its
    ends, so the larger radius and the segment's box (box R) or the larger metric norm of the
    ends (ellipsoid R, convex norm) decide.
    """
    w_step = np.maximum(w_M, _next(w_M))
    ell = var.ellipsoid
    key = ("box",) if ell is None else ("ell", float(ell.c), ell.P.tobytes(), ell.centre.tobytes())
    slack = nom.slack.get(key)
    if slack is None:
        slack = _slack(var, nom)
        nom.slack[key] = slack
    if var.ellipsoid is None:
        return Minv * w_step <= slack
    return w_step <= slack


def _slack(var: _Variant, nom: _Nominal) -> NDArray:
    """Per (cell, step): how large a tube the step's polyline segment can carry inside R —
    the distance of the segment's box to the faces of X (Euclidean), or √c minus the larger
    metric norm of the step's ends (ellipsoid, convex norm)."""
    X = nom.X
    Gc, T1, n = X.shape
    if var.ellipsoid is None:
        dom_lo, dom_hi = var._box  # type: ignore[attr-defined]
        out = np.full((Gc, T1), np.inf)
        for i in range(n):                 # per coordinate: a reduction over a short last axis is slow
            xi = np.ascontiguousarray(X[:, :, i])
            xn = _next(xi)
            np.minimum(out, np.minimum(xi, xn) - dom_lo[i], out=out)
            np.minimum(out, dom_hi[i] - np.maximum(xi, xn), out=out)
        return out
    ell = var.ellipsoid
    nrm = np.linalg.norm((X - ell.centre).reshape(-1, n) @ var.M.T, axis=1).reshape(Gc, T1)
    # ‖M(x − x*)‖² is the IR quadratic only up to the rounding of M = Lᵀ; keep a relative margin
    return math.sqrt(ell.c) - np.maximum(nrm, _next(nrm)) * (1 + 1e-9)


def _bisect(var, nom, formula, preds, opts) -> tuple[float | None, bool, str]:
    """Largest δ with min_g ρ_pess(δ) ≥ 0: (δ, unbounded, note)."""
    rho0, _ = _evaluate(var, nom, formula, preds, 0.0)
    if not np.all(rho0 >= 0):
        return None, False, f"pessimistic robustness at δ = 0 is {float(np.min(rho0)):.4g} < 0"
    rho_cap, _ = _evaluate(var, nom, formula, preds, CAP)
    if np.all(rho_cap >= 0):
        return None, True, "pessimistic robustness stays >= 0 for every δ"
    lo, hi = 0.0, 1.0
    while True:
        r, _ = _evaluate(var, nom, formula, preds, hi)
        if not np.all(r >= 0) or hi >= CAP:
            break
        lo, hi = hi, hi * 4
    for _ in range(opts.bisect_iters):
        mid = 0.5 * (lo + hi)
        r, _ = _evaluate(var, nom, formula, preds, mid)
        if np.all(r >= 0):
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-6 * max(hi, 1e-12):
            break
    return lo, False, ""


@dataclass
class NominalSet:
    """The nominal cells of one conjunct (shared by the paper's δ¹ and the polyline tubes):
    RK4 nominal trajectories from the centres of cells covering X₀'s box, their robustness,
    defects and steps."""

    formula: ir.Formula
    preds: list
    dt: float | None
    cells: Any = None
    rho_nom: NDArray | None = None
    in_initial: NDArray | None = None
    defect_max: float = 0.0
    step_max: float = 0.0
    leaving: int = 0
    ncell: int = 0
    error: str | None = None

    @property
    def details(self) -> dict:
        if self.cells is None:
            return {}
        return {"dt": self.dt, "cells": self.ncell, "cells_per_dim": self.cells.m,
                "cell_radius": self.cells.r_cell, "defect_max": self.defect_max, "max_step": self.step_max,
                "chunks": len(self.cells)}


def nominal_set(ctx, conj: Conjunct) -> NominalSet:
    """The conjunct's :class:`NominalSet`, simulated once per certification (cached in ctx)."""

    def build() -> NominalSet:
        task, opts = ctx.task, ctx.delta1
        formula, preds = _literal_formula(conj)
        b = float(conj.b)
        dt0 = opts.dt or 0.01
        dt = aligned_dt(conj.a, b, dt0)
        if dt is None:
            return NominalSet(formula, preds, None, error=(
                f"the interval [{conj.a:g}, {b:g}] has no common sample step near dt = {dt0:g}"))
        cells = _Cells(task, conj, preds, dt, opts, shared=ctx.cached("nominal_trajectories", dict))
        rho_parts, in_parts, defect_max, step_max, leaving = [], [], 0.0, 0.0, 0
        for nom in cells:
            rho_parts.append(robustness(formula, nom.times, nom.signals).value)
            in_parts.append(nom.in_initial)
            defect_max = max(defect_max, float(np.max(nom.defect)))
            step_max = max(step_max, float(np.max(nom.step)))
            leaving += int(np.sum(~np.all((nom.X >= task.domain.lo) & (nom.X <= task.domain.hi), axis=(1, 2))))
        return NominalSet(formula, preds, dt, cells, np.concatenate(rho_parts), np.concatenate(in_parts),
                          defect_max, step_max, leaving, int(cells.centres.shape[0]))

    return ctx.cached(("nominal", conj.formula), build, persist=True)


def rates_of(ctx) -> tuple[dict[str, "Rates"], str]:
    """The sound rates over X and the chosen ellipsoid (shared by every conjunct; cached)."""

    def build():
        ell, note = ellipsoid_of(ctx)
        t0 = time.perf_counter()
        r = compute_rates(ctx.task, ctx.delta1, ell)
        return r, note, time.perf_counter() - t0

    r, note, _ = ctx.cached("rates", build, persist=True)
    return r, note


def ellipsoid_of(ctx) -> tuple[Ellipsoid | None, str]:
    """The contraction variant's ellipsoid and how it was chosen (shared; cached)."""

    def build():
        task = ctx.task
        ell, note = None, ""
        if ctx.options.metric == "optimised":
            from .metric import optimise_ellipsoid

            ell, note, _ = optimise_ellipsoid(task, seed=ctx.seed_for("metric"))
        if ell is None:
            ell, why = choose_ellipsoid(task, rng=ctx.rng("ellipsoid"))
            note = f"{note}; {why}" if note else why
        return ell, note

    return ctx.cached("ellipsoid", build, persist=True)


def _rate_floors(ctx) -> dict[str, float]:
    """Lower bounds of the proved rates, from samples of Df_cl where each rate is a maximum:
    ‖Df_cl‖₂ and μ₂(Df_cl) on a grid of X, μ_P(Df_cl) at the ellipsoid's centre and the grid
    points of its bounding box that lie in it.  A maximum is ≥ its value at any point of its set;
    each float value is lowered by a relative 1e-9 against rounding.  (Cached.)"""

    def build():
        task = ctx.task
        dom = task.domain
        low = lambda v: float(v) - 1e-9 * max(1.0, abs(float(v)))  # noqa: E731
        L = mu = -math.inf
        for _, X in G.grid_chunks(G.axes(dom.lo, dom.hi, 7), 8192):
            with np.errstate(all="ignore"):
                J = task.kernels.jac_f_cl(X)
                ok = np.isfinite(J).all(axis=(1, 2))
                if ok.any():
                    J = J[ok]
                    L = max(L, float(np.max(np.linalg.norm(J, ord=2, axis=(1, 2)))))
                    S = 0.5 * (J + np.swapaxes(J, 1, 2))
                    mu = max(mu, float(np.max(np.linalg.eigvalsh(S)[:, -1])))
        out = {"L_f": low(L), "mu2": low(mu)}
        ell, _ = ellipsoid_of(ctx)
        if ell is not None:
            M = np.linalg.cholesky(ell.P).T
            Mi = np.linalg.inv(M)
            lo, hi = ell.bounding_box()
            pts = [ell.centre[None, :]]
            for _, X in G.grid_chunks(G.axes(np.maximum(lo, dom.lo), np.minimum(hi, dom.hi), 7), 8192):
                d = X - ell.centre
                pts.append(X[np.einsum("ij,jk,ik->i", d, ell.P, d) <= ell.c * (1 - 1e-9)])
            X = np.concatenate(pts)
            with np.errstate(all="ignore"):
                S = M @ task.kernels.jac_f_cl(X) @ Mi
                v = np.linalg.eigvalsh(0.5 * (S + np.swapaxes(S, 1, 2)))[:, -1]
            v = v[np.isfinite(v)]
            out["mu_P"] = low(np.max(v)) if v.size else -math.inf
        return out

    return ctx.cached("rate_floors", build, persist=True)


@dataclass
class _Floor:
    """A polyline variant with every constant its proof bounds from above replaced by a lower
    bound (:func:`polyline_ceiling`)."""

    name: str
    rate: float
    M: NDArray | None
    ellipsoid: Ellipsoid | None
    D_paper: Callable[[float], float] | None     # D(b) of its paper form (None: no paper form)
    time_resolved: bool
    _box: tuple | None = None


def polyline_ceiling(ctx, conj: Conjunct, beat: float) -> str | None:
    """Why no polyline variant can certify more than ``beat``, or None when one might.

    Each variant's pessimistic robustness at δ is the nominal robustness of signals
    h(x̄_k) − L·w_k, where the tube radius w_k = ‖M‖((δ + defect)φ(r, t_k) + e^{r t_k} r_cell)
    grows with the rate r, a sample counts only while the tube stays in the variant's region R,
    and L ≥ ‖∇h‖ (in the metric's dual norm) everywhere on R.  Replacing r by a lower bound of it
    (:func:`_rate_floors`), L at each sample whose tube segment lies in R by ‖∇h(x̄_k)‖ (x̄_k is
    then in R) and by 0 elsewhere, and dropping the inter-sample margin can only raise every
    signal and keep more samples: the result is ≥ the variant's robustness, for every δ.  So if
    it is negative at δ = beat (robustness falls with δ), the time-resolved variant certifies less
    than beat; and the paper form's δ = Δ_certified/(L_ρ‖M‖D(b)) is at most the same bound's
    Δ at δ = 0 over the largest sampled L and D(b) at the lower rate.  The nominal cells are the
    ones the paper's δ¹ already simulated."""
    task = ctx.task
    if task.kernels.jac_f_cl_expr is None or task.kernels.f_cl_expr is None:
        return None
    nomset = nominal_set(ctx, conj)
    if nomset.error:
        return None
    formula, preds, cells = nomset.formula, nomset.preds, nomset.cells
    b = float(conj.b)
    floors = _rate_floors(ctx)
    ell, _ = ellipsoid_of(ctx)
    L, mu = floors["L_f"], floors["mu2"]
    box = (task.domain.lo, task.domain.hi)
    variants = [_Floor("paper", L, None, None, lambda b: b * math.exp(min(L * b, 709.0)), False, box),
                _Floor("gronwall", L, None, None, lambda b: float(_phi(L, np.array([b]))[0]), True, box),
                _Floor("lognorm", mu, None, None, lambda b: float(_phi(mu, np.array([b]))[0]), True, box)]
    if ell is not None and "mu_P" in floors:
        mP = floors["mu_P"]
        variants.append(_Floor("contraction", mP, np.linalg.cholesky(ell.P).T, ell,
                               lambda b: float(_phi(mP, np.array([b]))[0]), True))
    grads = {p: _literal_kernels(task, lit)[1] for p, lit in preds}
    gnorms: dict = {}
    said = []
    for var in variants:
        rho0, lmax = _floor_eval(var, cells, formula, preds, 0.0, grads, gnorms)
        D0 = float(np.min(rho0)) if rho0.size else math.inf
        if var.D_paper is not None and D0 >= 0:
            Mn = 1.0 if var.M is None else float(np.linalg.norm(var.M, 2))
            den = lmax * Mn * var.D_paper(b)
            if not (den > 0 and math.isfinite(D0)) or D0 / den > beat:
                return None
        if var.time_resolved and D0 >= 0:
            rho, _ = _floor_eval(var, cells, formula, preds, beat, grads, gnorms)
            if rho.size == 0 or float(np.min(rho)) >= 0:
                return None
        said.append(f"{var.name} (rate >= {var.rate:.4g}): " +
                    ("fails at δ = 0" if D0 < 0 else f"fails at δ = {beat:.6g}"))
    return ("every polyline tube, with its rate at a sampled lower bound and its predicates' Lipschitz "
            "constants at ‖∇h‖ along the nominal trajectories, already fails: " + "; ".join(said))


def _floor_eval(var: _Floor, cells, formula, preds, delta: float, grads: dict, gnorms: dict
                ) -> tuple[NDArray, float]:
    """The robustness bound of :func:`polyline_ceiling` per cell at δ, and the largest ‖∇h‖ it
    used (at samples in R)."""
    point = isinstance(formula, ir.Eventually)
    Mn = 1.0 if var.M is None else float(np.linalg.norm(var.M, 2))
    Minv = 1.0 if var.M is None else float(np.linalg.norm(np.linalg.inv(var.M), 2))
    Mi = None if var.M is None else np.linalg.inv(var.M)
    out, lmax = [], 0.0
    for ci, nom in enumerate(cells):
        t = nom.times
        w = Mn * (delta + nom.defect[:, None]) * _phi(var.rate, t)[None, :] + np.exp(var.rate * t)[None, :] * Mn * nom.r_cell
        w = np.maximum(w, 0.0)
        ok = _contained(var, nom, w, Minv)
        valid = np.logical_and.accumulate(ok, axis=1)
        if point:
            valid = np.concatenate([np.ones((valid.shape[0], 1), bool), valid[:, :-1]], axis=1)
        sig = {}
        for p, _ in preds:
            key = (ci, p, var.M is None)
            if key not in gnorms:
                Gc, T1, n = nom.X.shape
                with np.errstate(all="ignore"):
                    g = grads[p](nom.X.reshape(-1, n))
                    g = g if Mi is None else g @ Mi
                    gn = np.sqrt(np.sum(g * g, axis=1)).reshape(Gc, T1)
                gnorms[key] = np.where(np.isfinite(gn), gn, 0.0)
            lk = np.where(ok, gnorms[key], 0.0)
            if lk.size:
                lmax = max(lmax, float(np.max(lk)))
            sig[p] = np.where(valid, nom.signals[p] - np.where(lk > 0, lk * w, 0.0), -np.inf)
        rho = rho_at_zero(formula, t, sig)
        if nom.outside is not None and nom.outside.any():
            rho = np.where(nom.outside, np.inf, rho)
        out.append(rho)
    return (np.concatenate(out) if out else np.zeros(0)), lmax


def delta_estimate(ctx, conj: Conjunct) -> tuple[float, NDArray]:
    """Δ_d = min over X₀ of the nominal robustness: the cells' minimum, refined at the box
    vertices and around the worst cell (an estimate; cached per conjunct)."""

    def build():
        nomset = nominal_set(ctx, conj)
        sel = nomset.in_initial if np.any(nomset.in_initial) else np.ones_like(nomset.in_initial)
        j = int(np.argmin(np.where(sel, nomset.rho_nom, np.inf)))
        return _refine_delta(ctx.task, nomset.formula, nomset.preds, nomset.dt, float(conj.b),
                             nomset.cells.centres[j], float(nomset.rho_nom[j]), rng=ctx.rng("delta_refine"))

    return ctx.cached(("delta_estimate", conj.formula), build, persist=True)


def paper_delta1(ctx, conj: Conjunct) -> dict:
    """The paper's δ¹ = Δ_d/(L_ρ b e^{L_f b}) (Theorem 2 with Lemma 3) with the paper's
    assumptions at face value: Δ_d from the nominal cells (refined at the box vertices and
    around the worst cell), L_f as asserted (``assume lipschitz``) or sampled, L_ρ sampled.
    Returns the values, the ``lipschitz`` assumption (violated when the asserted constant is
    false), and the nominal robustness map."""
    task = ctx.task
    nomset = nominal_set(ctx, conj)
    if nomset.error:
        return {"error": nomset.error}
    formula, preds, dt, cells = nomset.formula, nomset.preds, nomset.dt, nomset.cells
    b = float(conj.b)
    names = task.state_names
    Delta, x_worst = delta_estimate(ctx, conj)
    L_f_sampled, L_f_at = _sampled_max_jac_norm(task)
    assumptions: list[Assumption] = []
    lip = task.spec.lipschitz
    if lip is not None:
        L_f_paper = float(lip)
        if L_f_sampled > L_f_paper:
            assumptions.append(Assumption(
                "lipschitz", "violated",
                f"`assume lipschitz {L_f_paper:g}` is false: ‖Df_cl(x)‖₂ = {L_f_sampled:.4g} at "
                f"{_fmt(L_f_at)}, so no Lipschitz constant below {L_f_sampled:.4g} exists on X "
                "(the paper's value below takes the assumption at face value)"))
        else:
            assumptions.append(Assumption("lipschitz", "assumed",
                                          f"`assume lipschitz {L_f_paper:g}` (largest sampled ‖Df_cl‖₂ "
                                          f"on X is {L_f_sampled:.4g})"))
    else:
        L_f_paper = L_f_sampled
    L_rho_paper = max(_sampled_max_grad(task, _literal_kernels(task, lit)[1]) for _, lit in preds)
    paper = None
    if Delta >= 0 and L_rho_paper > 0:
        # e^{L_f b} overflows for a huge asserted L_f: the paper's value is then 0 (to double precision)
        growth = math.exp(min(L_f_paper * b, 709.0)) if L_f_paper * b <= 709.0 else math.inf
        paper = Delta / (L_rho_paper * b * growth) if b > 0 else math.inf
    return {"paper": paper, "Delta": Delta, "Delta_argmin": {n: float(v) for n, v in zip(names, x_worst)},
            "L_f": L_f_paper, "L_f_sampled": L_f_sampled, "L_rho": L_rho_paper, "b": b,
            "assumptions": assumptions, "robustness_map": _robustness_map(task, cells, nomset.rho_nom),
            "nominal": nomset.details}


def polyline_bounds(ctx, conj: Conjunct) -> dict:
    """The sound tube variants around the nominal polylines (module docstring): the paper form
    and the time-resolved form of each of paper/gronwall/lognorm/contraction, the best verified
    one, and the assumptions of that certificate."""
    task, opts = ctx.task, ctx.delta1
    K = task.kernels
    nomset = nominal_set(ctx, conj)
    if nomset.error:
        return {"error": nomset.error}
    formula, preds, cells = nomset.formula, nomset.preds, nomset.cells
    b = float(conj.b)
    rates, ellipsoid_note = rates_of(ctx)
    bounds: dict[str, float | None] = {"paper": None, "gronwall": None, "lognorm": None, "contraction": None,
                                       "gronwall_tr": None, "lognorm_tr": None, "contraction_tr": None}
    variants = _variants(task, preds, rates, opts)
    best = (None, None, False)      # value, variant name, unbounded
    var_notes: dict[str, str] = {}
    delta_cert: dict[str, float] = {}
    if K.f_cl_expr is None:
        var_notes["all"] = "no symbolic closed loop: no sound rate can be computed"
    for var in variants:
        # paper form
        rho0, _ = _eval_all(var, cells, formula, preds, 0.0)
        Dcert = float(np.min(rho0))
        delta_cert[var.name] = Dcert
        Lrho = max(var.L_dual[p] for p, _ in preds)
        Mn = 1.0 if var.M is None else float(np.linalg.norm(var.M, 2))
        Db = float(var.D_form(np.array([b]))[0])
        key_form = "paper" if var.name == "paper" else var.name
        if Dcert >= 0 and Lrho > 0 and Db > 0 and math.isfinite(Dcert):
            d_form = Dcert / (Lrho * Mn * Db)
            r_chk, valid = _eval_all(var, cells, formula, preds, d_form, paper_form=True)
            if np.all(valid) and np.all(r_chk >= -1e-12):
                bounds[key_form] = d_form
                if best[0] is None or d_form > best[0]:
                    best = (d_form, key_form, False)
            else:
                var_notes[key_form] = (f"tube at δ = {d_form:.3g} leaves {var.region} for "
                                       f"{100 * float(np.mean(~valid)):.1f}% of the cells")
        else:
            var_notes[key_form] = f"Δ_certified = {Dcert:.4g} (must be >= 0)"
        if var.name == "paper":
            continue
        d_tr, unb, note = _bisect_all(var, cells, formula, preds, opts)
        key = var.name + "_tr"
        if unb:
            bounds[key] = None
            best = (math.inf, key, True)
            var_notes[key] = note
        elif d_tr is not None:
            bounds[key] = d_tr
            if not best[2] and (best[0] is None or d_tr > best[0]):
                best = (d_tr, key, False)
        else:
            var_notes[key] = note
    certified, method, unbounded = best
    assumptions = _tube_assumptions(task, variants, method, certified, unbounded, nomset.leaving, nomset.ncell,
                                    cells, nomset.defect_max, nomset.step_max, nomset.dt, ellipsoid_note)
    Delta_est, _ = delta_estimate(ctx, conj)
    Dc = min(delta_cert.values()) if delta_cert else None
    assumptions.append(Assumption(
        "Delta >= 0", "verified" if (Delta_est >= 0 and (Dc is None or Dc >= 0 or unbounded or certified)) else "violated",
        f"nominal robustness over X₀: estimate {Delta_est:.4g}" + (f", certified lower bound {max(delta_cert.values()):.4g}"
                                                                 if delta_cert else "")))
    return {"value": None if unbounded else certified, "unbounded": bool(unbounded), "variant": method,
            "bounds": bounds, "variant_notes": var_notes, "Delta_certified": delta_cert,
            "rates": {k: _rate_json(r) for k, r in rates.items()}, "variants": [v.detail for v in variants],
            "assumptions": assumptions, "nominal": nomset.details}


def _tube_assumptions(task, variants, method, certified, unbounded, leaving, ncell, cells,
                      defect_max, step_max, dt, ellipsoid_note) -> list[Assumption]:
    """The conditions of the RK4-polyline variants (paper, gronwall, lognorm, contraction)."""
    spec = task.spec
    assumptions: list[Assumption] = []
    if certified is not None or unbounded:
        var = next(v for v in variants if method.startswith(v.name))
        assumptions.append(Assumption("lipschitz" if spec.lipschitz is None else "rate", "verified",
                                      var.detail))
        assumptions.append(Assumption("invariance", "verified",
                                      f"the tube around every nominal trajectory stays in {var.region} "
                                      "up to the horizon, where the rate was proved"
                                      if not unbounded else "the bound is attained at t = 0 (D(0) = 0)"))
    else:
        frac = leaving / max(ncell, 1)
        assumptions.append(Assumption("invariance", "violated",
                                      f"no region keeps the disturbed tube; {100 * frac:.1f}% of the "
                                      "nominal trajectories from the cells leave the domain X"
                                      + (f"; {ellipsoid_note}" if ellipsoid_note else "")))
    assumptions.append(Assumption("initial set covered", "verified",
                                  f"{ncell} cells of radius {cells.r_cell:.3g} cover the "
                                  "initial box; each cell's spread is bounded through the rate"))
    assumptions.append(Assumption("integration", "verified" if math.isfinite(defect_max) else "violated",
                                  f"RK4 at dt = {dt:.4g}: the polyline of the samples solves the system "
                                  f"with a defect <= {defect_max:.3g} (interval bound per "
                                  "step), added to the disturbance"))
    assumptions.append(Assumption("sampling", "verified",
                                  f"window ends on the sample grid; inter-sample margin L_h·max‖Δx‖ "
                                  f"(max‖Δx‖ = {step_max:.3g}) subtracted"))
    return assumptions


def _f_star(v: float) -> str:
    return "f_cl(x*) = 0 up to rounding" if v < 1e-300 else f"|f_cl(x*)| <= {v:.3g}"


def _linearised_assumptions(d: dict) -> list[Assumption]:
    """The conditions of the linearised tube (:mod:`stlc.certify.linearised`), all verified."""
    eq = _fmt(d["equilibrium"])
    widths = _fmt(d["tube_max_half_width"])
    return [
        Assumption("rate", "verified",
                   f"linearisation at x* = {eq} ({_f_star(d['f_at_equilibrium'])}); the "
                   "remainder f_cl(x) - A(x - x*) bounded by an interval enclosure of Df_cl - A on "
                   f"each step's box; e^(At) enclosed rigorously ({d['steps']} steps of {d['step']:.4g})"),
        Assumption("invariance", "verified",
                   "the componentwise reach tube closes (first-exit argument, "
                   f"{d['tube_iterations']} iterations) and stays in the domain X up to the horizon; "
                   f"largest half-widths {widths}"),
        Assumption("initial set covered", "verified",
                   "the tube starts from the box hull of X₀ around x*"),
        Assumption("integration", "verified",
                   "no numerical integration: the tube bounds the exact solution by variation of "
                   "constants"),
        Assumption("sampling", "verified",
                   "window ends on the tube's step grid; each step's literal bound (interval "
                   "arithmetic over the step's box) holds on the whole step"),
    ]


def _variants(task, preds, rates: dict[str, Rates], opts) -> list[_Variant]:
    out: list[_Variant] = []
    dom = task.domain

    rX = rates.get("X")
    if rX is not None:
        regX = sound.Region(task.state_names, dom.lo, dom.hi, (), "X")
        L2 = {p: sound.lipschitz_bound(literal_h(lit, task), _literal_kernels(task, lit)[2], task.state_names, regX,
                                       max_boxes=opts.max_boxes).value for p, lit in preds}
        L = rX.L_f.value
        mu = rX.mu2.value
        for name, rate, D, detail in (
                ("paper", L, lambda t, L=L: t * np.exp(L * t),
                 f"L_f = max_X ‖Df_cl‖₂ <= {L:.4g} ({rX.L_f.detail()}); D(t) = t e^(L_f t)"),
                ("gronwall", L, lambda t, L=L: _phi(L, t),
                 f"L_f = max_X ‖Df_cl‖₂ <= {L:.4g}; D(t) = (e^(L_f t) - 1)/L_f"),
                ("lognorm", mu, lambda t, mu=mu: _phi(mu, t),
                 f"μ₂ = max_X μ₂(Df_cl) <= {mu:.4g} ({rX.mu2.detail()}); D(t) = (e^(μt) - 1)/μ")):
            v = _Variant(name, rate, None, "the domain X", None, L2, L2, D, detail)
            v._box = (dom.lo, dom.hi)  # type: ignore[attr-defined]
            out.append(v)
    rE = rates.get("E")
    if rE is not None and rE.mu_P is not None:
        ell = rE.ellipsoid
        M = rE.M
        h_e, _ = ell.barrier()
        lo, hi = ell.bounding_box()
        w = 1e-9 * np.maximum(1.0, hi - lo)
        regE = sound.Region(task.state_names, np.maximum(lo - w, dom.lo), np.minimum(hi + w, dom.hi), (h_e,), "E")
        Minv_T = np.linalg.inv(M).T
        Ld, L2 = {}, {}
        for p, lit in preds:
            gexpr = _literal_kernels(task, lit)[2]
            Ld[p] = sound.lipschitz_bound(literal_h(lit, task), gexpr, task.state_names, regE, W=Minv_T,
                                          max_boxes=opts.max_boxes).value
            L2[p] = sound.lipschitz_bound(literal_h(lit, task), gexpr, task.state_names, regE,
                                          max_boxes=opts.max_boxes).value
        muP = rE.mu_P.value
        out.append(_Variant("contraction", muP, M, "the Lyapunov ellipsoid E", ell, Ld, L2,
                            lambda t, m=muP: _phi(m, t),
                            f"μ_P = max_E μ_P(Df_cl) <= {muP:.4g} ({rE.mu_P.detail()}) on "
                            f"E = {{(x-x*)ᵀP(x-x*) <= {ell.c:.4g}}} ⊆ X; "
                            "‖e‖_P <= ‖M‖δ(e^(μ_P t) - 1)/μ_P"))
    return out


def _refine_delta(task, formula, preds, dt, b, x0, best, *, rng: np.random.Generator | None = None):
    """Refine the grid minimum of the nominal robustness over X₀ in one batched simulation:
    the box vertices (up to 2⁸ of them) and 128 seeded points around the worst cell centre."""
    box = task.initial.box
    n = len(box.lo)
    if np.all(box.hi - box.lo == 0):
        return best, x0
    cands = []
    if n <= 8:
        cands.append(box.vertices(limit=8))
    rng = rng if rng is not None else np.random.default_rng(12345)
    cands.append(np.clip(x0 + (rng.random((128, n)) - 0.5) * box.width / 4, box.lo, box.hi))
    C = np.concatenate(cands)
    C = C[task.initial.contains(C)]
    if C.shape[0] == 0:
        return best, x0
    res = simulate(task.kernels.f_cl, C, b, dt, record="full")
    X = np.ascontiguousarray(res.states)
    Gc, T1, _ = X.shape
    sig = {}
    for p, lit in preds:
        hfn, _, _ = _literal_kernels(task, lit)
        sig[p] = hfn(X.reshape(-1, n)).reshape(Gc, T1)
    rho = robustness(formula, res.times, sig).value
    j = int(np.argmin(rho))
    if rho[j] < best:
        return float(rho[j]), C[j]
    return best, x0


def _robustness_map(task, cells: "_Cells", rho: NDArray) -> dict | None:
    n = len(task.state_names)
    m = cells.m
    if n < 1:
        return None
    R = rho.reshape((m,) * n)
    idx = [m // 2] * n
    if n == 1:
        return {"axes": [task.state_names[0], ""], "x": cells.centres[:, 0].tolist(), "y": [0.0],
                "values": [R.tolist()]}
    sl = tuple(slice(None) if k < 2 else idx[k] for k in range(n))
    Z = R[sl]
    box = task.initial.box
    ax = G.axes(box.lo, box.hi, m, centred=True)
    return {"axes": [task.state_names[0], task.state_names[1]], "x": ax[0].tolist(), "y": ax[1].tolist(),
            "values": [[float(v) for v in row] for row in Z.T]}


def _rate_json(r: Rates) -> dict:
    out: dict[str, Any] = {"region": r.region}
    for k in ("L_f", "mu2", "mu_P"):
        b = getattr(r, k)
        if b is not None:
            out[k] = {"bound": b.value, "sampled": b.sampled, "boxes": b.boxes, "converged": b.converged}
    if r.ellipsoid is not None:
        out["ellipsoid"] = r.ellipsoid.describe()
    return out


def _fmt(d: dict) -> str:
    return "(" + ", ".join(f"{k}={v:.3g}" for k, v in d.items()) + ")"
