"""δ⁰ for ``G[0,b] ω`` (Akella & Ames, Theorem 1), estimated as the paper does and certified.

The paper's quantity (eq. ``candidate_bound_Gbase``) is

    δ⁰ = min_{x ∈ C_ω} max_e e   s.t.  ∇h_μ·f_cl(x) − ‖∇h_μ(x)‖ e ≥ −α_μ(h_μ(x))  ∀ μ ∈ P(ω)
       = min_{x ∈ C_ω} min_{μ ∈ P(ω)} q_μ(x),      q_μ(x) = (∇h_μ·f_cl + α_μ(h_μ)) / ‖∇h_μ‖,

the inner max over e being in closed form.  Where ∇h_μ = 0 inside C_ω the constraint on e is
vacuous (q_μ = +∞); on the boundary h_μ = 0 it breaks the regular-value assumption of the
theorem, which is then reported as violated.

``paper``: q evaluated on a grid of C_ω (chunked: memory bounded at any resolution), refined by
SLSQP from the best grid points with the box bounds and every h ≥ 0 as constraints; the argmin
is reported.  With ``alpha auto`` the linear gains α(h) = γh are swept over several decades;
each γ is a valid choice, so the best over the sweep is too.  This is an *estimate*: a grid
minimum overestimates the true minimum.

``certified``: the theorem's conclusion holds only while the trajectory stays where the
inequality was checked.  The certificate is computed on a set S that provably keeps its
trajectories, one of

* ``inside`` — C_ω lies strictly inside the domain X: on every face of X some h_μ < 0
  (verified by interval branch and bound), so a trajectory cannot reach ∂X without leaving C_ω;
* ``faces`` — the faces of X are added as barriers h = x_max,i − x_i and h = x_i − x_min,i;
* ``lyapunov`` — a Lyapunov ellipsoid E_c = {(x − x*)ᵀP(x − x*) ≤ c} ⊆ X of the controller's P
  is added as a barrier, so S = C_ω ∩ E_c; c ranges from the smallest ellipsoid containing the
  initial set to the largest inside X;

or the user's ``assume invariant`` (reported as *assumed*).  On S every barrier b (predicates and
region barriers, each with its own α_b = γ_b h_b) gets a *sound lower bound* of
``min_{x ∈ S} q_b(x)`` by interval branch and bound (:func:`stlc.certify.sound.min_quotient`):
boxes that surely miss S are discarded, and on the others q is bounded below from enclosures of
∇h·f, h and ‖∇h‖ with outward rounding.  This is the "margin for the space between grid points":
instead of a Lipschitz constant times the cell radius, the enclosure of q over each cell.  Then

    δ⁰_certified = min_b max_{γ_b tried} lower_bound(min_{x ∈ S} q_b),

a lower bound on the true min-max, valid on S, and a certificate for ``G[0,b] ω`` from every
initial state in S (Theorem 1 applied to the barriers defining S).
"""

from __future__ import annotations

import hashlib
import pickle
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from ..parallel import WorkerCache, is_serial
from ..results import Assumption
from ..spec import ir
from ..spec.fragments import Conjunct
from ..task import task_from_recipe, task_recipe
from ..spec.printer import print_expr
from . import grid as G
from . import sound
from .regions import Ellipsoid, c_max_in_box, c_min_containing, face_barriers

GAMMAS = tuple(float(g) for g in np.logspace(-2, 4, 19))


@dataclass(frozen=True)
class Barrier:
    """One barrier b(x) ≥ 0 with its gradient (callables and IR) and its α."""

    label: str
    kind: str                                  # predicate | face | ellipsoid
    h: Callable[[NDArray], NDArray]
    grad: Callable[[NDArray], NDArray]
    h_expr: ir.Expr | None
    grad_expr: tuple[ir.Expr, ...] | None
    alpha: str = "auto"                        # "auto" or the text of the user's α(h)
    alpha_fn: Callable[[NDArray], NDArray] | None = None
    alpha_expr: ir.Expr | None = None          # the user's α as IR in the variable h


def _with_parameters(e: ir.Expr, task) -> ir.Expr:
    """``e`` with the model's parameters replaced by their values (for interval arithmetic)."""
    values = dict(getattr(task.model, "parameters", ()) or ())
    if not values:
        return e
    return ir.fold_expr(e, lambda n, k: ir.Num(float(values[n.name])) if (
        isinstance(n, ir.Var) and n.name in values) else ir.rebuild(n, k))


def _neg(fn):
    return lambda X: -fn(X)


def literal_h(lit, task) -> ir.Expr | None:
    """The literal's function over the states alone: the predicate's closed-loop form (its
    inputs replaced by the saturated control law, the parameters by their values), negated for
    a negated literal; None when the predicate has no IR form (a Python model's)."""
    pk = task.kernels.for_pred(lit.pred)
    if pk.h_expr is None:
        return None
    return ir.mk_neg(pk.h_expr) if lit.negated else pk.h_expr


def literal_barriers(conj: Conjunct, task) -> list[Barrier]:
    K = task.kernels
    out = []
    for lit in conj.omega:
        pk = K.for_pred(lit.pred)
        label = lit.label
        h, gr = (pk.h, pk.grad_h) if not lit.negated else (_neg(pk.h), _neg(pk.grad_h))
        h_expr = literal_h(lit, task)
        g_expr = None
        if pk.grad_h_expr is not None:
            g_expr = tuple(pk.grad_h_expr) if not lit.negated else tuple(ir.mk_neg(g) for g in pk.grad_h_expr)
        alpha_spec = task.spec.alpha_for(lit.pred.name) if lit.pred.name else None
        if alpha_spec is None or alpha_spec == "auto":
            out.append(Barrier(label, "predicate", h, gr, h_expr, g_expr))
        else:
            out.append(Barrier(label, "predicate", h, gr, h_expr, g_expr, print_expr(alpha_spec),
                               pk.alpha, _with_parameters(alpha_spec, task)))
    return out


def smooth_pieces(h: ir.Expr) -> list[ir.Expr]:
    """h ≥ 0 as a conjunction of functions without the kinks that a minimum makes:
    ``min(a, b, …) → a, b, …`` and ``g − c·|e| = min(g − c e, g + c e) → g − c e, g + c e``
    (c > 0, also ``g − |e|`` and ``−|e| + g``), recursively.  The set {h ≥ 0} is the
    intersection of the pieces' sets, so Theorem 1 on the pieces proves the same invariance, with
    gradients that exist everywhere where the pieces are smooth (``0.8 − |x| ≥ 0`` becomes the
    half-spaces ``0.8 − x ≥ 0`` and ``0.8 + x ≥ 0``)."""
    from .sound import _split_terms

    out: list[ir.Expr] = []
    stack = [h]
    while stack:
        e = stack.pop()
        if isinstance(e, ir.Call) and e.fn == "min":
            stack.extend(reversed(e.args))
            continue
        terms = _split_terms(e)
        kinks = []
        for i, (sgn, t) in enumerate(terms):
            c, arg = None, None
            if isinstance(t, ir.Call) and t.fn == "abs":
                c, arg = 1.0, t.args[0]
            elif isinstance(t, ir.BinOp) and t.op == "*":
                for k, other in ((t.left, t.right), (t.right, t.left)):
                    if isinstance(k, ir.Num) and isinstance(other, ir.Call) and other.fn == "abs":
                        c, arg = k.value, other.args[0]
            if c is not None and sgn * c < 0:
                kinks.append((i, -sgn * c, arg))
        if not kinks:
            out.append(e)
            continue
        i, c, arg = kinks[0]
        rest = [(sgn, t) for j, (sgn, t) in enumerate(terms) if j != i]

        def total(sign: float, extra: ir.Expr) -> ir.Expr:
            acc: ir.Expr | None = None
            for sg, t in rest + [(sign, extra)]:
                if acc is None:
                    acc = t if sg > 0 else ir.mk_neg(t)
                else:
                    acc = ir.BinOp("+" if sg > 0 else "-", acc, t)
            return acc if acc is not None else ir.Num(0.0)

        ce = arg if c == 1.0 else ir.BinOp("*", ir.Num(c), arg)
        stack.append(total(1.0, ce))
        stack.append(total(-1.0, ce))
    return out


def smooth_barriers(lits: Sequence[Barrier], task) -> list[Barrier]:
    """The literal barriers with every kinked minimum split (:func:`smooth_pieces`); a barrier
    that needs no split is kept as it is.  A piece's h and ∇h are evaluated from its IR
    (:func:`stlc.numerics.evaluate.evaluate_expr`), its gradient taken symbolically; it keeps
    the literal's α."""
    from ..numerics.evaluate import evaluate_expr
    from ..symbolic.expr import gradient_ir

    names = task.state_names
    out: list[Barrier] = []
    for b in lits:
        pieces = smooth_pieces(b.h_expr) if b.h_expr is not None else [None]
        if len(pieces) == 1:
            out.append(b)
            continue
        for k, e in enumerate(pieces, start=1):
            g = gradient_ir(e, names)

            def hf(X, e=e):
                X = np.atleast_2d(X)
                with np.errstate(all="ignore"):
                    v = evaluate_expr(e, {nm: X[:, i] for i, nm in enumerate(names)})
                return np.broadcast_to(np.asarray(v, float), (X.shape[0],)).copy()

            def gf(X, g=g):
                X = np.atleast_2d(X)
                cols = {nm: X[:, i] for i, nm in enumerate(names)}
                with np.errstate(all="ignore"):
                    return np.stack([np.broadcast_to(np.asarray(evaluate_expr(gi, cols), float), (X.shape[0],))
                                     for gi in g], axis=1) if g is not None else np.full(X.shape, np.nan)

            alpha_fn = None
            if b.alpha_expr is not None:
                def alpha_fn(hv, a=b.alpha_expr):
                    with np.errstate(all="ignore"):
                        return np.broadcast_to(np.asarray(evaluate_expr(a, {"h": np.asarray(hv, float)}), float),
                                               np.shape(hv)).copy()
            out.append(Barrier(f"{b.label}#{k}", "piece", hf, gf, e, g, b.alpha, alpha_fn, b.alpha_expr))
    return out


def region_barriers(kind: str, task, ell: Ellipsoid | None) -> list[Barrier]:
    if kind == "faces":
        out = []
        n = len(task.state_names)
        for label, h, grad in face_barriers(task.domain):
            i = [j for j, g in enumerate(grad) if not (isinstance(g, ir.Num) and g.value == 0.0)][0]
            sign = grad[i].value
            lo_or_hi = task.domain.lo[i] if sign > 0 else task.domain.hi[i]
            hf = (lambda X, i=i, s=sign, c=lo_or_hi: s * (X[:, i] - c))
            gf = (lambda X, i=i, s=sign, n=n: np.broadcast_to(np.eye(n)[i] * s, X.shape).copy())
            out.append(Barrier(label, "face", hf, gf, h, grad))
        return out
    if kind == "lyapunov" and ell is not None:
        h_e, g_e = ell.barrier()
        P, c0, c = ell.P, ell.centre, ell.c
        hf = lambda X: c - ell.value(X)  # noqa: E731
        gf = lambda X: -2.0 * (np.atleast_2d(X) - c0) @ P  # noqa: E731
        return [Barrier(f"ellipsoid c={c:.4g}", "ellipsoid", hf, gf, h_e, g_e)]
    return []


def _subst_h(alpha: ir.Expr, h: ir.Expr) -> ir.Expr:
    """α(h) with the IR of h put in for the variable h."""
    return ir.fold_expr(alpha, lambda n, k: h if (isinstance(n, ir.Var) and n.name == "h") else ir.rebuild(n, k))


# --------------------------------------------------------------------------- grid estimate


@dataclass
class GridStats:
    """Per barrier and γ: the grid minimum of q and its flat index; plus counts.

    The stats of disjoint parts of a grid merge exactly (:meth:`merge`): per key the smaller
    value wins, and on equal values the smaller flat index; counts add.  So the stats of a grid
    do not depend on how it was cut into chunks, nor on the order in which the parts arrive.
    """

    gammas: tuple[float, ...]
    best: dict[tuple[int, int], tuple[float, int]] = field(default_factory=dict)
    points_in_set: int = 0
    zero_grad_inside: int = 0
    zero_grad_boundary: int = 0
    total: int = 0

    def offer(self, key: tuple[int, int], cand: tuple[float, int]) -> None:
        prev = self.best.get(key)
        if prev is None or cand[0] < prev[0] or (cand[0] == prev[0] and cand[1] < prev[1]):
            self.best[key] = cand

    def merge(self, part: "GridStats") -> "GridStats":
        """Fold the stats of a disjoint part of the grid into these (exact; see the class)."""
        self.total += part.total
        self.points_in_set += part.points_in_set
        self.zero_grad_inside += part.zero_grad_inside
        self.zero_grad_boundary += part.zero_grad_boundary
        for key, cand in part.best.items():
            self.offer(key, cand)
        return self


@dataclass(frozen=True)
class GridSource:
    """What a worker process needs to rebuild a barrier list that cannot be pickled.

    Barriers hold compiled kernels (code made at run time), so a worker rebuilds them from the
    task's recipe ``pickle((spec IR, model))`` (:func:`task_recipe`), the
    conjunct (its literals), and the region barriers: ``region`` is None (the literals alone),
    ``"faces"`` or ``"lyapunov"`` with ``ellipsoid`` = (P, x*, c).  ``labels`` are the labels of
    the barrier list the caller holds; a worker checks that its rebuilt list has the same ones.
    """

    recipe: bytes
    conj: Conjunct
    region: str | None = None
    ellipsoid: Ellipsoid | None = None
    labels: tuple[str, ...] = ()
    smooth: bool = False            # the literals split into smooth pieces (smooth_barriers)


def grid_source(conj: Conjunct, task, barriers: Sequence[Barrier], region: str | None = None,
                ellipsoid: Ellipsoid | None = None, executor: Any = None) -> GridSource | None:
    """The :class:`GridSource` of ``barriers`` for a parallel executor; None for a serial one
    (the serial path pickles nothing)."""
    if is_serial(executor):
        return None
    return GridSource(task_recipe(task), conj, region, ellipsoid, tuple(b.label for b in barriers),
                      smooth=any(b.kind == "piece" for b in barriers))


# worker-side cache of rebuilt barrier lists (the tasks themselves: stlc.task.task_from_recipe)
_BARRIERS = WorkerCache()


def _worker_barriers(key: bytes, blob: bytes) -> tuple[list[Barrier], list[Callable], Callable]:
    def build():
        src: GridSource = pickle.loads(blob)
        task = task_from_recipe(src.recipe)
        bars = literal_barriers(src.conj, task)
        if src.smooth:
            bars = smooth_barriers(bars, task)
        if src.region is not None:
            bars = bars + region_barriers(src.region, task, src.ellipsoid)
        labels = tuple(b.label for b in bars)
        if src.labels and labels != src.labels:
            from ..errors import InternalError
            raise InternalError(f"a worker rebuilt the barriers {labels}, the caller has {src.labels}")
        return bars, _member_fns(bars), task.kernels.f_cl

    return _BARRIERS.get(key, build)


def _grid_part(barriers: Sequence[Barrier], members: Sequence[Callable], f_cl, ax, gam: NDArray,
               start: int, stop: int, chunk: int, boundary_tol: float) -> GridStats:
    """The stats of the grid points of flat indices ``[start, stop)``, ``chunk`` at a time.

    ``start`` is a multiple of ``chunk``, so the blocks are those of the serial pass over the
    whole grid: every array has the same shape and content as there, hence the same bits.
    """
    st = GridStats(tuple(float(g) for g in gam))
    for s in range(start, stop, chunk):
        X = G.points(ax, s, min(stop, s + chunk))
        st.total += X.shape[0]
        inside = np.ones(X.shape[0], bool)
        for m in members:
            inside &= m(X) >= 0
        idx = np.flatnonzero(inside)
        st.points_in_set += idx.size
        if idx.size == 0:
            continue
        Xs = X[idx]
        F = f_cl(Xs)
        for bi, b in enumerate(barriers):
            hv = b.h(Xs)
            gv = b.grad(Xs)
            with np.errstate(all="ignore"):
                nrm = np.sqrt(np.sum(gv * gv, axis=1))
                zero = ~(nrm > 0)
                st.zero_grad_inside += int(np.count_nonzero(zero & (hv > boundary_tol)))
                st.zero_grad_boundary += int(np.count_nonzero(zero & (np.abs(hv) <= boundary_tol)))
                A = np.sum(gv * F, axis=1) / nrm
                if b.alpha_fn is not None:
                    q = ((np.sum(gv * F, axis=1) + b.alpha_fn(hv)) / nrm)[:, None]
                    gidx = [0]
                else:
                    B = hv / nrm
                    q = A[:, None] + gam[None, :] * B[:, None]
                    gidx = range(len(gam))
                q = np.where(zero[:, None], np.inf, q)
            for gi in gidx:
                # row positions map back to flat grid indices: exact, chunk-independent argmin
                col = np.where(np.isnan(q[:, gi]), np.inf, q[:, gi])
                j = int(np.argmin(col))
                st.offer((bi, gi), (float(col[j]), int(s + idx[j])))
    return st


def _grid_chunk(chunk_index: int, payload: tuple) -> GridStats:
    """Worker function of :func:`grid_estimate`: ``payload = (key, blob, ax, gammas, start, stop,
    chunk, boundary_tol)``, ``blob`` a pickled :class:`GridSource` and ``key`` its sha256."""
    key, blob, ax, gam, start, stop, chunk, tol = payload
    barriers, members, f_cl = _worker_barriers(key, blob)
    return _grid_part(barriers, members, f_cl, ax, gam, start, stop, chunk, tol)


# Rough cost of one (point, barrier) of the grid pass, for the time-budget estimate only.
GRID_SECONDS_PER_POINT = 4e-7


def _grid_budget(shape: Sequence[int], n_gammas: int, n_barriers: int, chunk: int, workers: int,
                 time_budget_s: float | None) -> None:
    """:func:`stlc.parallel.estimate_and_check` for a grid pass: the memory of one chunk (per
    worker) and, with ``time_budget_s``, the time of the whole pass."""
    from ..parallel import estimate_and_check

    total = 1
    for k in shape:
        total *= int(k)
    n = len(shape)
    # per point of a chunk: X, F, ∇b (n floats each), membership and h, ‖∇b‖, A, B and masks (~8),
    # and q, its cleaned column and the masked copy per γ (3 per γ)
    return estimate_and_check(min(chunk, total), 8.0 * (3 * n + 8 + 3 * n_gammas),
                       what=f"δ⁰ grid {' × '.join(str(int(k)) for k in shape)} = {total:,} points, "
                            f"chunks of {chunk:,}",
                       total_points=total * max(1, n_barriers), seconds_per_point=GRID_SECONDS_PER_POINT,
                       time_budget_seconds=time_budget_s, workers=workers)


def preflight(conj: Conjunct, task, opts: "Delta0Options") -> float:
    """Refuse, before any stage runs, a δ⁰ grid that would exceed the memory or time budget
    (the grid of the paper's estimate over the domain; the region passes use the same
    resolution over boxes no larger).  Returns the estimated seconds of the grid passes (the
    estimate, the inside/faces passes and the Lyapunov candidates: about eight passes)."""
    n = len(task.state_names)
    r = opts.resolution or default_resolution(n)
    workers = 1 if is_serial(opts.executor) else int(getattr(opts.executor, "workers", 1) or 1)
    est = _grid_budget([r] * n, len(opts.gammas), len(conj.omega), int(opts.chunk), workers, opts.time_budget_s)
    return 8.0 * float(est["seconds"])


def grid_estimate(barriers: Sequence[Barrier], members: Sequence[Callable], f_cl, ax, *,
                  gammas: Sequence[float], chunk: int = G.DEFAULT_CHUNK, boundary_tol: float = 1e-9,
                  executor: Any = None, source: GridSource | None = None,
                  time_budget_s: float | None = None) -> GridStats:
    """Chunked evaluation of q_b(γ) = (∇b·f + α_b(b))/‖∇b‖ on the grid points of S.

    S = {x on the grid : m(x) ≥ 0 for every membership function m}.  Linear α: q = A + γ B with
    A = ∇b·f/‖∇b‖ and B = b/‖∇b‖, so one pass gives every γ of the sweep.

    With a parallel ``executor`` (:func:`stlc.parallel.get_executor`) and the barriers'
    ``source`` (:func:`grid_source`), runs of consecutive chunks go to the module-level
    :func:`_grid_chunk` through :func:`stlc.parallel.map_chunks`, and the parts are merged by
    :meth:`GridStats.merge` (min, smallest flat index on ties; counts summed): the result is
    bit-for-bit that of the serial pass.  Before any work,
    :func:`stlc.parallel.estimate_and_check` refuses a chunk that would exceed the per-worker
    memory budget, or a grid whose estimated time exceeds ``time_budget_s``.
    """
    from ..errors import UsageError
    from ..parallel import map_chunks

    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1:
        raise UsageError(f"the grid chunk must be an integer ≥ 1, got {chunk!r}")
    chunk = int(chunk)
    gam = np.asarray(gammas, float)
    total = G.size(ax)
    parallel = not is_serial(executor) and source is not None
    workers = int(getattr(executor, "workers", 1) or 1) if parallel else 1
    _grid_budget([len(a) for a in ax], len(gam), len(barriers), chunk, workers, time_budget_s)
    if not parallel:
        return _grid_part(barriers, members, f_cl, ax, gam, 0, total, chunk, boundary_tol)
    blob = pickle.dumps(source, protocol=pickle.HIGHEST_PROTOCOL)
    key = hashlib.sha256(blob).digest()
    n_chunks = -(-total // chunk)
    per_task = max(1, n_chunks // (8 * workers))      # ~8 tasks per worker: balance vs overhead
    step = per_task * chunk
    payloads = ((key, blob, ax, gam, s, min(total, s + step), chunk, boundary_tol)
                for s in range(0, total, step))
    st = GridStats(tuple(float(g) for g in gam))
    map_chunks(_grid_chunk, payloads, executor, on_result=lambda i, part: st.merge(part))
    return st


# --------------------------------------------------------------------------- certification


@dataclass
class Delta0Options:
    resolution: int = 0          # grid points per dimension (0: choose from the dimension)
    gammas: tuple[float, ...] = GAMMAS
    refine_k: int = 4
    tol: float = 2e-3
    max_boxes: int = 100_000
    certify_top: int = 1
    c_candidates: int = 4
    landscape: int = 41
    chunk: int = G.DEFAULT_CHUNK
    executor: Any = None         # stlc.parallel executor for the grid passes (None: serial)
    time_budget_s: float | None = None   # refuse a grid pass estimated to take longer


def default_resolution(n: int, budget: int = 300_000) -> int:
    return int(max(5, min(101, np.floor(budget ** (1.0 / max(n, 1))))))


def _member_fns(barriers: Sequence[Barrier]) -> list[Callable]:
    return [b.h for b in barriers]


def _best_gamma_curve(st: GridStats, nb: int, barriers: Sequence[Barrier]) -> list[tuple[float, float]]:
    """The raw grid minimum of δ⁰(γ) with one γ for every barrier (the paper's sweep): an
    overestimate of the true δ⁰(γ), kept as the evidence's ``grid_minimum`` only; the curve the
    certificate reports is refined (:func:`stlc.certify.quotient.estimate`)."""
    curve = []
    for gi, g in enumerate(st.gammas):
        vals = []
        for bi, b in enumerate(barriers[:nb]):
            key = (bi, 0 if b.alpha_fn is not None else gi)
            vals.append(st.best.get(key, (np.inf, -1))[0])
        curve.append((g, float(min(vals)) if vals else float("inf")))
    return curve


def lyapunov_matrices(task) -> list[tuple[str, NDArray]]:
    """Candidate Lyapunov matrices P > 0 of the closed-loop linearisation A_cl.

    The controller's own P (Riccati or Lyapunov), and solutions of A_clᵀP + PA_cl = −Q for
    Q = I and for Q scaled by the domain, Q = diag(1/w_i²).  Any of them gives a valid region;
    their shapes differ, and the one whose ellipsoids fit both X₀ and X best wins.
    """
    from scipy.linalg import solve_continuous_lyapunov

    ctrl = getattr(task.model, "controller", None)
    out: list[tuple[str, NDArray]] = []
    P = getattr(ctrl, "P", None) if ctrl is not None else None
    if P is not None:
        out.append((f"controller P ({getattr(ctrl, 'P_kind', None) or 'given'})", np.asarray(P, float)))
    A = getattr(ctrl, "A_cl", None) if ctrl is not None else None
    if A is not None:
        A = np.asarray(A, float)
        if np.all(np.linalg.eigvals(A).real < 0):
            w = np.maximum(task.domain.width, 1e-12)
            for label, Q in (("Lyapunov, Q = I", np.eye(len(w))),
                             ("Lyapunov, Q = diag(1/width²)", np.diag(1.0 / w ** 2))):
                try:
                    Pq = solve_continuous_lyapunov(A.T, -Q)
                except (ValueError, np.linalg.LinAlgError):
                    continue
                Pq = 0.5 * (Pq + Pq.T)
                if np.all(np.linalg.eigvalsh(Pq) > 0):
                    out.append((label, Pq))
    return out


def _centre(task) -> NDArray:
    ctrl = getattr(task.model, "controller", None)
    eq = dict(getattr(ctrl, "equilibrium", None) or ())
    return np.array([float(eq.get(n, 0.0)) for n in task.state_names])


def _lyapunov_ellipsoid(task, c: float, P: NDArray | None = None) -> Ellipsoid | None:
    if P is None:
        cands = lyapunov_matrices(task)
        if not cands:
            return None
        P = cands[0][1]
    return Ellipsoid(task.state_names, np.asarray(P, float), _centre(task), float(c))


def paper_delta0(ctx, conj: Conjunct) -> dict:
    """The paper's δ⁰ of one ``G[0,b] ω`` conjunct: Theorem 1's min-max taken at face value,
    its global minimum found to a stated tolerance (:mod:`stlc.certify.quotient`), with ``alpha
    auto`` the best linear γ of the sweep.  An estimate (never certified), cached per conjunct."""
    return ctx.cached(("delta0_paper", conj.formula), lambda: _paper_delta0(ctx, conj), persist=True)


def _symbolic_form(lits: Sequence[Barrier], task) -> "quotient.Symbolic | None":
    """The IR the interval bracket needs, or None (a Python model, or a barrier without IR)."""
    from . import quotient

    f = task.kernels.f_cl_expr
    if f is None or any(b.h_expr is None or b.grad_expr is None for b in lits):
        return None
    region = sound.Region(task.state_names, np.asarray(task.domain.lo, float), np.asarray(task.domain.hi, float),
                          tuple(b.h_expr for b in lits), "C_ω")
    forms = tuple(quotient.SoundForm(tuple(b.grad_expr), b.h_expr, _g_gradient(b, task),
                                     _subst_h(b.alpha_expr, b.h_expr) if b.alpha_expr is not None else None,
                                     _linear_gain(b.alpha_expr))
                  for b in lits)
    return quotient.Symbolic(tuple(f), region, forms)


def _linear_gain(alpha: ir.Expr | None) -> float | None:
    """c when α(h) is literally c·h, h·c, h/c or h (c a positive number), else None."""
    if alpha is None:
        return None
    is_h = lambda e: isinstance(e, ir.Var) and e.name == "h"  # noqa: E731
    num = lambda e: isinstance(e, ir.Num) and np.isfinite(e.value) and e.value > 0  # noqa: E731
    if is_h(alpha):
        return 1.0
    if isinstance(alpha, ir.BinOp):
        a, b = alpha.left, alpha.right
        if alpha.op == "*" and num(a) and is_h(b):
            return float(a.value)
        if alpha.op == "*" and is_h(a) and num(b):
            return float(b.value)
        if alpha.op == "/" and is_h(a) and num(b):
            return 1.0 / float(b.value)
    return None


def _paper_delta0(ctx, conj: Conjunct) -> dict:
    from . import quotient

    t0 = time.perf_counter()
    task, opts = ctx.task, ctx.delta0
    K = task.kernels
    names = task.state_names
    n = len(names)
    dom = task.domain
    r = opts.resolution or default_resolution(n)
    lits = literal_barriers(conj, task)
    details: dict[str, Any] = {"resolution": r, "grid_points": r ** n}
    auto = any(b.alpha_fn is None for b in lits)
    ax = G.axes(dom.lo, dom.hi, r)
    members = _member_fns(lits)
    st = grid_estimate(lits, members, K.f_cl, ax, gammas=opts.gammas, chunk=opts.chunk,
                       executor=opts.executor, source=grid_source(conj, task, lits, executor=opts.executor),
                       time_budget_s=opts.time_budget_s)
    details["points_in_safe_set"] = st.points_in_set
    grid_curve = _best_gamma_curve(st, len(lits), lits)
    if st.points_in_set == 0:
        return {"paper": None, "details": details, "alpha": "auto" if auto else lits[0].alpha,
                "curve": None, "argmin": None, "landscape": [], "gamma": None,
                "reason": "the safe set C_ω has no grid point: it is empty or thinner than the grid",
                "assumptions": [Assumption("nonempty safe set", "violated",
                                           f"no point of the {r}^{n} grid satisfies every h >= 0")]}
    flats = sorted({flat for (_, _), (v, flat) in st.best.items() if flat >= 0})
    seeds = np.concatenate([G.points(ax, f, f + 1) for f in flats]) if flats else np.empty((0, n))
    sym = _symbolic_form(lits, task)
    est = quotient.estimate(lits, K.f_cl, dom.lo, dom.hi, opts.gammas, grid_points=seeds,
                            rng=ctx.rng("delta0_paper"), symbolic=sym, tol=opts.tol, max_boxes=opts.max_boxes)
    gi_best = est.gamma_index
    gamma_best = float(opts.gammas[gi_best])
    paper = est.value if np.isfinite(est.value) else None
    argmin = est.argmin
    point = (lambda x: None if x is None else {nm: float(v) for nm, v in zip(names, x)})
    bvs = [dict(e, point=point(e["point"])) for e in est.boundary]
    finite = [e for e in bvs if e["value"] is not None]
    top = min(finite, key=lambda e: e["value"]) if finite else None
    details["grid_minimum"] = float(grid_curve[gi_best][1])
    details["refined_minimum"] = paper
    details["alpha_gamma"] = gamma_best if auto else None
    details["zero_gradient_points"] = {"inside": st.zero_grad_inside, "boundary": st.zero_grad_boundary}
    details["boundary_value"] = None if top is None else top["value"]
    details["boundary_point"] = None if top is None else top["point"]
    details["boundary_barrier"] = None if top is None else top["barrier"]
    details["boundary_values"] = bvs
    details["lower_bound"] = est.lower
    details["tolerance"] = est.tolerance
    details["tolerance_target"] = est.tolerance_target
    details["tolerance_method"] = _tolerance_method(est, sym is not None, opts)
    details["search"] = est.search
    details["estimate_time_s"] = time.perf_counter() - t0
    alpha_text = (f"auto (linear α(h) = γh, best γ = {gamma_best:.4g} over "
                  f"{len(opts.gammas)} gains in [{opts.gammas[0]:g}, {opts.gammas[-1]:g}])"
                  if auto else lits[0].alpha)
    return {"paper": paper, "details": details, "alpha": alpha_text, "gamma": gamma_best if auto else None,
            "curve": tuple((float(g), None if not np.isfinite(v) else float(v))
                           for g, v in zip(opts.gammas, est.curve)),
            "argmin": point(argmin),
            "landscape": landscape(lits, task, argmin, gamma_best, opts.landscape),
            "reason": None, "assumptions": []}


def _tolerance_method(est, symbolic: bool, opts: "Delta0Options") -> str:
    """How the estimate's tolerance was obtained, in words."""
    if not symbolic:
        return ("none: the model has no symbolic form (a Python model), so no interval bound "
                "brackets the sampled estimate (grid, face screening and local searches)")
    if est.lower is None:
        return "none: the estimate is not finite"
    s = est.search
    state = "converged" if s.get("converged") else "budget reached"
    return (f"interval branch and bound ({s.get('boxes', 0)} boxes, {state}; target "
            f"{opts.tol:g} x max(1, |δ⁰|)): the global minimum lies in [lower_bound, value], the value "
            f"attained at argmin")


def region_delta0(ctx, conj: Conjunct) -> dict:
    """Theorem 1 made sound (module docstring): a rigorous lower bound of the min-max on a set
    that provably keeps its trajectories (``inside``, ``faces``, ``lyapunov``, or the user's
    ``assume invariant``).  Returns the value, why not, its details and assumptions."""
    cert, reason, details, assumptions = _certified(*_region_args(ctx, conj), None, memo=_region_memo(ctx, conj))
    assumptions = list(assumptions)
    if cert is None:
        paper = paper_delta0(ctx, conj).get("paper")
        if paper is not None and paper < 0:
            assumptions.append(Assumption(
                "delta0 >= 0", "violated",
                f"the paper's δ⁰ is negative ({paper:.4g}) on C_ω over the domain: Theorem 1 needs δ⁰ ≥ 0"))
    return {"value": cert, "reason": reason, "details": details, "assumptions": assumptions,
            "region": details.get("region") if cert is not None else None}


def region_ceilings(ctx, conj: Conjunct) -> list[tuple[str, float | None, str]]:
    """What each region of :func:`region_delta0` could certify at most, from its cheap stage
    alone (the structural checks and the grid of q on the region, shared with the full run
    through the context's cache): ``(region, ceiling, why)``, ceiling None when the region fails
    whatever the sound stage gives.  The certified value of a region is ≤ its ceiling, the
    smallest over its barriers of the grid minimum of q at the γ the sound stage would try (a
    sound lower bound of a minimum is ≤ the value of q at any point of the set)."""
    return _certified(*_region_args(ctx, conj), None, memo=_region_memo(ctx, conj), ceilings=True)


def _region_args(ctx, conj: Conjunct) -> tuple:
    """(conj, task, barriers, options, grid resolution) of the regions' certification."""
    task, opts = ctx.task, ctx.delta0
    lits = smooth_barriers(literal_barriers(conj, task), task)
    return conj, task, lits, opts, opts.resolution or default_resolution(len(task.state_names))


def _region_memo(ctx, conj: Conjunct) -> Callable[[Any, Callable[[], Any]], Any]:
    """The context's cache (kept on disk) for the stages of one conjunct's regions: their grid
    statistics and structural checks, computed once whether the ceilings or the full run asks."""
    return lambda key, build: ctx.cached(("delta0_region_stage", conj.formula, key), build, persist=True)


def _nomemo(key: Any, build: Callable[[], Any]) -> Any:
    return build()


def _sound_min(b: Barrier, gamma: float, region: sound.Region, task, opts: Delta0Options) -> sound.Bound | None:
    if b.h_expr is None or b.grad_expr is None or task.kernels.f_cl_expr is None:
        return None
    alpha_x = _subst_h(b.alpha_expr, b.h_expr) if b.alpha_expr is not None else None
    ch = getattr(task, "channel", None)
    d_expr = None if ch is None or ch.default else sound.channel_support_expr(b.grad_expr, ch)
    # Theorem 1 needs δ⁰ ≥ 0: once a rigorous point value of the quotient is negative, so is
    # every lower bound of its minimum, and the search can stop there
    return sound.min_quotient(b.grad_expr, b.h_expr, task.kernels.f_cl_expr, gamma, region,
                              tol=opts.tol, max_boxes=opts.max_boxes, alpha_of_x=alpha_x,
                              g_grad=_g_gradient(b, task), d_expr=d_expr, stop_below=0.0)


def _g_gradient(b: Barrier, task) -> tuple[ir.Expr, ...] | None:
    """∂(∇b·f_cl)/∂x as IR, for the centred form (None if it has no IR form)."""
    from ..symbolic.expr import gradient_ir

    f = task.kernels.f_cl_expr
    terms = [ir.BinOp("*", gi, fi) for gi, fi in zip(b.grad_expr, f)
             if not (isinstance(gi, ir.Num) and gi.value == 0.0)]
    if not terms:
        return tuple(ir.Num(0.0) for _ in f)
    g = terms[0]
    for t in terms[1:]:
        g = ir.BinOp("+", g, t)
    try:
        return gradient_ir(g, task.state_names)
    except Exception:  # a derivative sympy cannot form: fall back to the natural enclosure
        return None


def _certify_on(barriers: list[Barrier], region_label: str, task, opts: Delta0Options,
                root_lo, root_hi, r: int, source: GridSource | None = None, *,
                memo: Callable = _nomemo, ceiling: bool = False, stats: GridStats | None = None
                ) -> tuple[float | None, dict]:
    """min over barriers of (max over the top γ of) a sound lower bound of min_S q_b.

    The grid minimum of q_b at each γ bounds what its sound stage can give (a lower bound of the
    minimum is ≤ q at a point of S), so once one barrier's grid value is negative the region
    fails and no barrier is bounded.  ``ceiling``: return that bound (the smallest over the
    barriers of the grid value at the γ tried) without the sound stage."""
    names = task.state_names
    ax = G.axes(root_lo, root_hi, r)
    key = ("grid", region_label, tuple(b.label for b in barriers), np.asarray(root_lo, float).tobytes().hex(),
           np.asarray(root_hi, float).tobytes().hex(), r, tuple(opts.gammas))
    st = stats if stats is not None else memo(key, lambda: grid_estimate(barriers, _member_fns(barriers), task.kernels.f_cl, ax, gammas=opts.gammas,
                                         chunk=opts.chunk, executor=opts.executor, source=source,
                                         time_budget_s=opts.time_budget_s))
    region = sound.Region(names, np.asarray(root_lo, float), np.asarray(root_hi, float),
                          tuple(b.h_expr for b in barriers), region_label)
    plans = []
    for bi, b in enumerate(barriers):
        if b.alpha_fn is not None:
            tried = [(0, None)]
        else:
            ests = [(st.best.get((bi, gi), (np.inf, -1))[0], gi) for gi in range(len(opts.gammas))]
            ests.sort(key=lambda t: -t[0])
            tried = [(gi, opts.gammas[gi]) for _, gi in ests[: opts.certify_top]]
        est_best = max(st.best.get((bi, gi), (np.inf, -1))[0] for gi, _ in tried)
        plans.append((b, tried, est_best))
    top = min((e for _, _, e in plans), default=np.inf)
    if ceiling:
        return float(top), {"points_in_set": st.points_in_set, "from_grid": True}
    if top < 0:
        # a sound lower bound is <= the true minimum <= this grid value < 0: the region fails,
        # and no barrier of it needs bounding
        per_barrier = [{"barrier": b.label, "gamma": tried[0][1], "lower_bound": None, "sampled": e,
                        "boxes": 0, "converged": False, "estimate": e} for b, tried, e in plans]
        return float(top), {"barriers": per_barrier, "points_in_set": st.points_in_set, "from_grid": True}
    per_barrier = []
    value = np.inf
    for bi, (b, tried, _) in enumerate(plans):
        best_b, best_info = -np.inf, None
        for gi, gamma in tried:
            bd = _sound_min(b, gamma or 0.0, region, task, opts)
            if bd is None:
                why = ("the model has no symbolic closed loop (a Python model), and sound bounds need "
                       "the expression IR" if task.kernels.f_cl_expr is None else
                       f"the gradient of {b.label} has no closed form: it uses abs, min, max or norm where "
                       "they are not differentiable, and Theorem 1 needs ∇h on the safe set")
                return None, {"error": why}
            if bd.value > best_b:
                best_b = bd.value
                best_info = {"barrier": b.label, "gamma": gamma, "lower_bound": bd.value,
                             "sampled": bd.sampled, "boxes": bd.boxes, "converged": bd.converged,
                             "estimate": st.best.get((bi, gi), (np.inf, -1))[0]}
        per_barrier.append(best_info)
        value = min(value, best_b)
    return float(value), {"barriers": per_barrier, "points_in_set": st.points_in_set}


def _initial_in(barriers: list[Barrier], task, ell: Ellipsoid | None, opts) -> tuple[bool, str]:
    """X₀ ⊆ S: each barrier is ≥ 0 on X₀ (its box and constraints; interval branch and bound),
    and X₀ lies in the ellipsoid."""
    from .sets import c_min_initial, nonnegative_on_initial

    worst = []
    for b in barriers:
        if b.kind == "ellipsoid":
            continue
        if b.h_expr is None:
            return False, "no symbolic form to check X₀ ⊆ S"
        ok, why, v = nonnegative_on_initial(b.h_expr, task, b.label)
        worst.append(why)
        if not ok:
            return False, why
    if ell is not None:
        c0 = c_min_initial(ell.P, ell.centre, task)
        if c0 * (1 + 1e-9) > ell.c:
            return False, f"the initial set needs c >= {c0:.4g} but the ellipsoid has c = {ell.c:.4g}"
    detail = ", ".join(worst) or "no predicate barrier"
    if task.spec.initial_constraints:
        detail += " on X₀ (its box and constraints)"
    return True, detail


def _inside_verified(lits: list[Barrier], task) -> tuple[bool, str]:
    """C_ω ∩ ∂X = ∅: on each face of X, max_x min_μ h_μ(x) < 0 (sound)."""
    if any(b.h_expr is None for b in lits):
        return False, "no symbolic form"
    hmin = ir.Call("min", tuple(b.h_expr for b in lits)) if len(lits) > 1 else lits[0].h_expr
    dom = task.domain
    for i, nm in enumerate(task.state_names):
        for side, val in (("max", dom.hi[i]), ("min", dom.lo[i])):
            lo, hi = dom.lo.copy(), dom.hi.copy()
            lo[i] = hi[i] = val
            bd = sound.bound_expr(hmin, sound.Region(task.state_names, lo, hi), maximize=True,
                                  tol=1e-4, max_boxes=20_000)
            if not bd.value < 0:
                return False, (f"the safe set reaches the face {nm} = {val:g} of the domain "
                               f"(max of min h there >= {bd.sampled:.4g})")
    return True, "on every face of X some predicate is negative (interval branch and bound)"


def _regular_value(b: Barrier, task) -> tuple[float, int, dict]:
    """(margin, boxes, near) of ‖∇h‖ on {h = 0} ∩ X (:func:`sound.regular_value_margin`)."""
    dom = task.domain
    rv = sound.regular_value_margin(b.grad_expr, b.h_expr, sound.Region(task.state_names, dom.lo, dom.hi),
                                    max_boxes=30_000)
    return float(rv.value), int(rv.boxes), dict(rv.at) if rv.at is not None else {}


def _certified(conj, task, lits, opts, r, L_f_sound, *, memo: Callable = _nomemo, ceilings: bool = False):
    """Every region of the module docstring tried in turn, the best verified one kept.  With
    ``ceilings``, only the cheap stage runs and the result is :func:`region_ceilings`'s list."""
    spec = task.spec
    dom = task.domain
    notes: list[Assumption] = []
    details: dict[str, Any] = {}
    if task.kernels.f_cl_expr is None:
        if ceilings:
            return [("all", None, "the model has no symbolic closed loop")]
        return None, ("not certified: the model has no symbolic closed loop (a Python model), so "
                      "no sound bound can be computed"), details, [
            Assumption("sound minimum", "violated", "no expression IR for interval arithmetic")]
    # regular value on the boundary of each literal
    reg_ok = True
    for b in lits:
        if b.h_expr is None or b.grad_expr is None:
            continue
        rv_value, rv_boxes, rv_at = memo(("regular", b.label), lambda b=b: _regular_value(b, task))
        if rv_value > 0:
            notes.append(Assumption(f"regular value ({b.label})", "verified",
                                    f"‖∇h‖ >= {rv_value:.3g} on {{h = 0}} ∩ X ({rv_boxes} boxes)"))
        else:
            reg_ok = False
            notes.append(Assumption(f"regular value ({b.label})", "violated",
                                    f"∇h may vanish on the boundary h = 0 (near {_fmt_pt(rv_at)}); "
                                    "Theorem 1 needs 0 to be a regular value"))
    if ceilings and not reg_ok:
        return [("all", None, "0 is not a regular value of a predicate")]
    candidates: list[tuple[str, float | None, dict, list[Assumption]]] = []
    order = [spec.region] if spec.region not in (None, "auto") else ["inside", "faces", "lyapunov"]
    initial = lambda ell=None: memo(("initial", None if ell is None else (float(ell.c), ell.P.tobytes().hex())),  # noqa: E731
                                    lambda: _initial_in(lits, task, ell, opts))
    if spec.invariant:
        v, info = _certify_on(lits, "assumed invariant", task, opts, dom.lo, dom.hi, r,
                              grid_source(conj, task, lits, executor=opts.executor), memo=memo, ceiling=ceilings)
        a = [Assumption("invariance", "assumed", "`assume invariant`: trajectories are taken to stay in "
                        "the domain X, as the paper does")]
        ok, why = initial()
        a.append(Assumption("initial set in certified set", "verified" if ok else "violated", why))
        candidates.append(("assumed", v, {**info, "set": "C_ω (invariance assumed)"}, a))
    else:
        for kind in order:
            if kind == "inside":
                ok, why = memo(("inside",), lambda: _inside_verified(lits, task))
                if not ok:
                    candidates.append(("inside", None, {"why": why}, [Assumption("invariance", "violated", why)]))
                    continue
                v, info = _certify_on(lits, "C_ω", task, opts, dom.lo, dom.hi, r,
                                      grid_source(conj, task, lits, executor=opts.executor), memo=memo,
                                      ceiling=ceilings)
                a = [Assumption("invariance", "verified", "C_ω lies strictly inside the domain: " + why)]
                ok0, why0 = initial()
                a.append(Assumption("initial set in certified set", "verified" if ok0 else "violated", why0))
                candidates.append(("inside", v, {**info, "set": "C_ω"}, a))
            elif kind == "faces":
                bars = lits + region_barriers("faces", task, None)
                v, info = _certify_on(bars, "C_ω with the domain faces as barriers", task, opts, dom.lo, dom.hi, r,
                                      grid_source(conj, task, bars, "faces", executor=opts.executor), memo=memo,
                                      ceiling=ceilings)
                good = v is not None and v >= 0
                a = [Assumption("invariance", "verified" if good else "violated",
                                "the domain's faces are barriers of the certificate"
                                + ("" if good else (f"; q is {v:.4g} at a grid point of the set, so their "
                                                    "bound is negative") if info.get("from_grid") else
                                   f"; their bound is negative ({v:.4g})" if v is not None else ""))]
                ok0, why0 = initial()
                a.append(Assumption("initial set in certified set", "verified" if ok0 else "violated", why0))
                candidates.append(("faces", v, {**info, "set": "C_ω (faces of X as barriers)"}, a))
            elif kind == "lyapunov":
                cand = _lyapunov_candidate(lits, task, opts, r, conj, memo=memo, ceiling=ceilings)
                candidates.append(cand)
    if ceilings:
        out = []
        for kind, v, info, a in candidates:
            bad = [x.detail for x in a if x.status == "violated"]
            if v is None or bad:
                out.append((kind, None, "; ".join(bad) or info.get("why") or info.get("error") or "fails"))
            else:
                out.append((kind, v, f"q at grid points of its set is as low as {v:.6g}"))
        return out
    # the best candidate whose conditions all hold
    best = None
    for kind, v, info, a in candidates:
        good = v is not None and v >= 0 and all(x.status != "violated" for x in a) and reg_ok
        if good and (best is None or v > best[1]):
            best = (kind, v, info, a)
    details["regions_tried"] = [{"region": k, "value": v, **{kk: vv for kk, vv in i.items() if kk not in ("barriers", "from_grid")}}
                                for k, v, i, _ in candidates]
    if best is None:
        # report the most informative failure
        reasons = []
        for kind, v, info, a in candidates:
            bad = [x.detail for x in a if x.status == "violated"]
            if v is not None and v < 0 and info.get("from_grid"):
                if kind != "faces":          # the faces' invariance assumption says it already
                    bad.append(f"δ⁰ on that set is negative (q is {v:.4g} at a grid point of it)")
            elif v is not None and v < 0:
                pts = [x.get("sampled") for x in (info.get("barriers") or []) if isinstance(x, dict)
                       and isinstance(x.get("sampled"), (int, float)) and x.get("sampled") < 0]
                bad.append(f"δ⁰ on that set is negative (the quotient is {min(pts):.4g} at a point; a sound "
                           f"lower bound is {v:.4g})" if pts else
                           f"the sound δ⁰ bound on that set is negative ({v:.4g})")
            if "error" in info:
                bad.append(info["error"])
            reasons.append(f"{kind}: " + ("; ".join(bad) if bad else "no verified bound"))
        if not reg_ok:
            reasons.append("regular value violated")
        all_a = notes + [x for _, _, _, a in candidates for x in a]
        return None, "not certified: no invariance region could be verified (" + " | ".join(reasons) + ")", \
            details, _dedupe(all_a)
    kind, v, info, a = best
    details.update({"region": kind, "certified_set": info.get("set"), "barriers": info.get("barriers"),
                    "ellipsoid": info.get("ellipsoid")})
    a = a + [Assumption("sound minimum", "verified",
                        "the certified value is a lower bound of min_S q from interval enclosures "
                        "(branch and bound), not a grid minimum: " + "; ".join(
                            f"{bi['barrier']}: >= {bi['lower_bound']:.4g} (sampled {bi['sampled']:.4g}, "
                            f"{bi['boxes']} boxes)" for bi in info.get("barriers", []) if bi))]
    a.append(_class_k_assumption(lits, task))
    if L_f_sound is not None:
        a.append(Assumption("lipschitz", "verified",
                            f"f_cl is C¹ on X with ‖Df_cl‖₂ <= {L_f_sound:.4g} (interval bound): solutions "
                            "exist and are unique"))
    return v, None, details, notes + a


def _class_k_assumption(lits: list[Barrier], task) -> Assumption:
    """Every barrier's α is class-K on the range of its h: the automatic linear γh (γ > 0) is by
    construction; a spec's `alpha` line is checked (:func:`sound.class_k_check`)."""
    user = [b for b in lits if b.alpha_expr is not None]
    if not user:
        return Assumption("class-K alpha", "verified", "linear α(h) = γh with γ > 0 for every barrier")
    dom = sound.Region(task.state_names, task.domain.lo, task.domain.hi)
    details = []
    for b in user:
        if b.h_expr is None:
            return Assumption("class-K alpha", "violated", f"{b.label}: no symbolic h to check α on")
        ok, why = sound.class_k_check(b.alpha_expr, b.h_expr, dom)
        if not ok:
            return Assumption("class-K alpha", "violated", f"alpha {b.label} = {b.alpha}: {why}")
        details.append(f"{b.label}: α = {b.alpha}: {why}")
    if len(user) < len(lits):
        details.append("the other barriers use the linear α(h) = γh, γ > 0")
    return Assumption("class-K alpha", "verified", "; ".join(details))


def _lyapunov_candidate(lits, task, opts, r, conj=None, *, memo: Callable = _nomemo, ceiling: bool = False):
    from .sets import c_min_initial

    cands = lyapunov_matrices(task)
    if not cands:
        return ("lyapunov", None, {"why": "the controller has no Lyapunov matrix P"},
                [Assumption("invariance", "violated", "region lyapunov needs the controller's P (LQR or a "
                            "Hurwitz linearisation)")])
    centre = _centre(task)
    fitting = []
    whys = []
    for label, P in cands:
        cmax = c_max_in_box(P, centre, task.domain)
        c0 = c_min_initial(P, centre, task)
        if cmax <= 0:
            whys.append(f"{label}: the equilibrium is on the domain boundary")
        elif c0 > cmax:
            whys.append(f"{label}: an ellipsoid containing the initial set needs c >= {c0:.4g}, "
                        f"one inside the domain c <= {cmax:.4g}")
        else:
            fitting.append((label, P, c0, cmax))
    if not fitting:
        why = "no Lyapunov ellipsoid both contains the initial set and fits in the domain (" + "; ".join(whys) + ")"
        return ("lyapunov", None, {"why": why}, [Assumption("invariance", "violated", why)])
    # choose (P, c) by the grid estimate (cheap), certify the best
    best = None
    for label, P, c0, cmax in fitting:
        cs = np.geomspace(max(c0, cmax * 1e-4), cmax, opts.c_candidates) if c0 < cmax else np.array([cmax])
        for c in cs:
            ell = _lyapunov_ellipsoid(task, float(c), P)
            bars = lits + region_barriers("lyapunov", task, ell)
            lo, hi = ell.bounding_box()
            lo, hi = np.maximum(lo, task.domain.lo), np.minimum(hi, task.domain.hi)
            ax = G.axes(lo, hi, r)
            src = None if conj is None else grid_source(conj, task, bars, "lyapunov", ell, opts.executor)
            st = memo(("lyapunov grid", label, float(c), r, tuple(opts.gammas)),
                      lambda: grid_estimate(bars, _member_fns(bars), task.kernels.f_cl, ax, gammas=opts.gammas,
                                            chunk=opts.chunk, executor=opts.executor, source=src,
                                            time_budget_s=opts.time_budget_s))
            est = min(max(st.best.get((bi, gi), (-np.inf, -1))[0] for gi in range(len(opts.gammas)))
                      for bi in range(len(bars)))
            if best is None or est > best[0]:
                best = (est, float(c), ell, bars, lo, hi, label, c0, cmax, st)
    est, c, ell, bars, lo, hi, label, c0, cmax, st = best
    # the root box must cover the ellipsoid soundly: widen the float bounding box slightly
    w = 1e-9 * np.maximum(1.0, np.abs(hi - lo))
    lo, hi = np.maximum(lo - w, task.domain.lo), np.minimum(hi + w, task.domain.hi)
    v, info = _certify_on(bars, f"C_ω ∩ E(c={c:.4g})", task, opts, lo, hi, r,
                          None if conj is None else grid_source(conj, task, bars, "lyapunov", ell, opts.executor),
                          memo=memo, ceiling=ceiling, stats=st)
    a = [Assumption("invariance", "verified",
                    f"certificate on C_ω ∩ E_c, E_c = {{(x-x*)ᵀP(x-x*) <= {c:.4g}}} ⊆ X with P = {label} "
                    f"(c in [{c0:.4g}, {cmax:.4g}]); the ellipsoid is a barrier of the certificate")]
    ok0, why0 = memo(("initial", (float(ell.c), ell.P.tobytes().hex())), lambda: _initial_in(lits, task, ell, opts))
    a.append(Assumption("initial set in certified set", "verified" if ok0 else "violated", why0))
    return ("lyapunov", v, {**info, "set": f"C_ω ∩ {{(x-x*)ᵀP(x-x*) <= {c:.6g}}}",
                            "ellipsoid": {**ell.describe(), "P_label": label}, "c_range": [c0, cmax],
                            "c_estimate": est}, a)


def _dedupe(items: list[Assumption]) -> list[Assumption]:
    seen = set()
    out = []
    for a in items:
        k = (a.name, a.status, a.detail)
        if k not in seen:
            seen.add(k)
            out.append(a)
    return out


def _fmt_pt(d: dict) -> str:
    return "(" + ", ".join(f"{k}={v:.3g}" for k, v in d.items()) + ")"


def landscape(lits: Sequence[Barrier], task, argmin, gamma: float, m: int) -> list[dict]:
    """2-D slices of min_b q_b through the argmin, for the report (NaN outside C_ω → null)."""
    if argmin is None or m <= 1 or len(task.state_names) < 2:
        return []  # a slice needs two axes; a 1-D task has its curve in δ0_by_gamma instead
    names = task.state_names
    n = len(names)
    dom = task.domain
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    # the two pairs with the widest spread of the objective are the most telling; keep it simple:
    # the first pair and the pair of the last two states
    chosen = [pairs[0]] + ([pairs[-1]] if len(pairs) > 1 else [])
    out = []
    K = task.kernels
    for i, j in chosen:
        xs = np.linspace(dom.lo[i], dom.hi[i], m)
        ys = np.linspace(dom.lo[j], dom.hi[j], m)
        XX, YY = np.meshgrid(xs, ys, indexing="xy")
        P = np.tile(np.asarray(argmin, float), (m * m, 1))
        P[:, i] = XX.ravel()
        P[:, j] = YY.ravel()
        F = K.f_cl(P)
        qs, hs = [], []
        for b in lits:
            hv = b.h(P)
            gv = b.grad(P)
            with np.errstate(all="ignore"):
                nrm = np.sqrt(np.sum(gv * gv, axis=1))
                alpha = b.alpha_fn(hv) if b.alpha_fn is not None else gamma * hv
                q = (np.sum(gv * F, axis=1) + alpha) / nrm
            qs.append(np.where(nrm > 0, q, np.inf))
            hs.append(hv)
        q = np.min(qs, axis=0)
        h = np.min(hs, axis=0)
        q = np.where(h >= 0, q, np.nan)
        q = np.where(np.isfinite(q), q, np.nan)
        out.append({"axes": [names[i], names[j]], "x": xs.tolist(), "y": ys.tolist(),
                    "values": [[None if not np.isfinite(v) else float(v) for v in row] for row in q.reshape(m, m)],
                    "h": [[float(v) for v in row] for row in h.reshape(m, m)],
                    "argmin": [float(argmin[i]), float(argmin[j])]})
    return out
