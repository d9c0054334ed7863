"""Sound extrema over regions by interval branch and bound (stlc.numerics.interval).

Every "max over a region" (or min) that feeds a certificate comes from here, as an upper (or
lower) bound that holds for every point of the region, not as a sample extremum.  A region is a
root box, optionally cut by *membership barriers* ``b_j(x) ≥ 0``: a box on which the interval
enclosure of some ``b_j`` is entirely negative holds no point of the region and is discarded.
The bound therefore covers the union of the kept boxes, a cover of the region.

Saturation slopes (free variables ``dsat_*`` of the IR Jacobian) are given the interval [0, 1].
"""

from __future__ import annotations

from collections import abc
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from ..numerics import interval as iv
from ..spec import ir

_INF = np.inf


@dataclass(frozen=True)
class Region:
    """A root box plus membership barriers ``b_j(x) ≥ 0`` (IR), e.g. ellipsoid or predicates."""

    names: tuple[str, ...]
    lo: NDArray[np.float64]
    hi: NDArray[np.float64]
    barriers: tuple[ir.Expr, ...] = ()
    label: str = ""

    def box(self) -> dict[str, tuple[float, float]]:
        return {n: (float(a), float(b)) for n, a, b in zip(self.names, self.lo, self.hi)}


@dataclass(frozen=True)
class Bound:
    """A sound bound with its evidence: ``value`` is the rigorous bound, ``sampled`` the best
    value at a sampled point (so ``gap`` says how tight it is)."""

    value: float
    sampled: float
    at: dict[str, float]
    boxes: int
    converged: bool
    domain_ok: bool

    @property
    def gap(self) -> float:
        return abs(self.sampled - self.value)

    def detail(self) -> str:
        state = "converged" if self.converged else "budget reached"
        return (f"interval branch and bound over {self.boxes} boxes ({state}); sampled "
                f"{self.sampled:.6g}, gap {self.gap:.3g}")


class SaturationSlopes(abc.Mapping):
    """The saturation slopes ``dsat_u`` of a Jacobian, with their range *per box*.

    As a mapping it is the static range ``var → (0, 1)`` (valid everywhere).  On boxes,
    :meth:`ranges` sharpens it from an interval enclosure of the unsaturated law k(x): the slope
    is 1 on a box where ``lo < k < hi`` holds throughout (sat is the identity there), 0 where k
    lies strictly beyond one limit throughout (sat is constant), and [0, 1] otherwise (a kink:
    the Clarke Jacobian is the hull of both branches, and the Jacobian is affine in the slope).
    A law that cannot be evaluated on the boxes keeps [0, 1].
    """

    def __init__(self, saturation: Sequence[Any], parameters: Mapping[str, float] | None = None) -> None:
        self.sat = tuple(saturation)
        self.parameters = dict(parameters or {})
        self._prog = iv.compile_interval(*[s.law for s in self.sat]) if self.sat else None

    def __getitem__(self, key: str) -> tuple[float, float]:
        for s in self.sat:
            if s.var == key:
                return (0.0, 1.0)
        raise KeyError(key)

    def __iter__(self):
        return iter(s.var for s in self.sat)

    def __len__(self) -> int:
        return len(self.sat)

    def ranges(self, env: Mapping[str, object], k: int) -> dict[str, tuple]:
        if self._prog is None:
            return {}
        known = {**{nm: np.float64(v) for nm, v in self.parameters.items()}, **env}
        if any(nm not in known for nm in self._prog.names):
            return _extra_env(dict(self), k)
        vals = self._prog.evaluate({nm: known[nm] for nm in self._prog.names})
        out: dict[str, tuple] = {}
        for s, r in zip(self.sat, vals):
            lo_lim = -_INF if s.lo is None else float(s.lo)
            hi_lim = _INF if s.hi is None else float(s.hi)
            lo = np.broadcast_to(r.lo, (k,))
            hi = np.broadcast_to(r.hi, (k,))
            ok = np.broadcast_to(r.ok, (k,))
            inside = ok & (lo > lo_lim) & (hi < hi_lim)
            beyond = ok & ((hi < lo_lim) | (lo > hi_lim))
            out[s.var] = (np.where(inside, 1.0, 0.0), np.where(beyond, 0.0, 1.0))
        return out


def _extra_env(extra: Mapping[str, tuple[float, float]] | None, k: int) -> dict[str, tuple]:
    out = {}
    for n, (a, b) in (extra or {}).items():
        out[n] = (np.full(k, float(a)), np.full(k, float(b)))
    return out


def _membership(prog_vals: Sequence, start: int, count: int, k: int) -> NDArray[np.bool_]:
    """True where the box may hold a point of the region (no barrier surely negative)."""
    inside = np.ones(k, bool)
    for j in range(start, start + count):
        r = prog_vals[j]
        inside &= ~(r.hi < 0)
    return inside


def _with_region(region: Region, exprs: Sequence[ir.Expr],
                 extra: Mapping[str, tuple[float, float]] | None):
    prog = iv.compile_interval(*exprs, *region.barriers)

    def evaluate(boxes: Mapping[str, iv.Interval], *, surely: bool = False):
        """(values, may the box hold a region point) — and, with ``surely``, whether every
        point of the box is in the region (each barrier's lower bound ≥ 0)."""
        k = next(iter(boxes.values())).lo.shape[0]
        env: dict[str, object] = _extra_env(extra, k)
        env.update({n: (b.lo, b.hi) for n, b in boxes.items()})
        if isinstance(extra, SaturationSlopes):
            env.update(extra.ranges(env, k))
        vals = prog.evaluate(env)
        inside = _membership(vals, len(exprs), len(region.barriers), k)
        if not surely:
            return vals[: len(exprs)], inside
        sure = np.ones(k, bool)
        for r in vals[len(exprs):]:
            sure &= r.lo >= 0
        return vals[: len(exprs)], inside, sure

    return evaluate


def _to_bound(r, is_max: bool) -> Bound:
    if is_max:
        return Bound(r.upper, r.lower_sampled, r.argmax, r.boxes_used, r.converged, r.domain_ok)
    return Bound(r.lower, r.upper_sampled, r.argmin, r.boxes_used, r.converged, r.domain_ok)


def bound_expr(expr: ir.Expr, region: Region, *, maximize: bool, tol: float, max_boxes: int = 200_000,
               extra: Mapping[str, tuple[float, float]] | None = None,
               sample_fn: Callable | None = None) -> Bound:
    """A sound max (or min) of one expression over the region."""
    evaluate = _with_region(region, [expr], extra)
    fill = -_INF if maximize else _INF

    def fn(boxes):
        (r,), inside = evaluate(boxes)
        lo = np.where(inside, r.lo, fill)
        hi = np.where(inside, r.hi, fill)
        ok = r.ok | ~inside
        lo = np.where(ok, lo, -_INF)
        hi = np.where(ok, hi, _INF)
        return lo, hi, ok

    b = region.box()
    if maximize:
        return _to_bound(iv.bound_max_fn(fn, b, tol=tol, max_boxes=max_boxes, sample_fn=sample_fn), True)
    return _to_bound(iv.bound_min_fn(fn, b, tol=tol, max_boxes=max_boxes, sample_fn=sample_fn), False)


def min_quotient(grad: Sequence[ir.Expr], h: ir.Expr, f: Sequence[ir.Expr], gamma: float,
                 region: Region, *, tol: float, max_boxes: int = 400_000,
                 extra: Mapping[str, tuple[float, float]] | None = None,
                 sample_fn: Callable | None = None, alpha_of_x: ir.Expr | None = None,
                 g_grad: Sequence[ir.Expr] | None = None, d_expr: ir.Expr | None = None,
                 stop_below: float | None = None) -> Bound:
    """A sound lower bound on ``min_{x ∈ region} (∇h·f + γ h)/‖∇h‖`` (the δ⁰ objective, α = γh).

    ``d_expr`` replaces the denominator ‖∇h‖₂ (IR over the states): under a disturbance channel
    it is ``‖B_dᵀ∇h‖_q`` (:func:`channel_support_expr`), the largest rate at which a disturbance
    of the p-ball moves h.

    On a box B that meets the region (where h ≥ 0), with [G] ⊇ ∇h·f, [H] ⊇ h, [D] ⊇ ‖∇h‖:
    N = G + γ max(H, 0) ≥ G_lo + γ max(H_lo, 0) =: N_lo on B ∩ region, and

        q ≥ N_lo / D_hi        if N_lo ≥ 0        (+∞ if D_hi = 0: ∇h ≡ 0, no constraint)
        q ≥ N_lo / D_lo        if N_lo < 0 and D_lo > 0
        q ≥ −∞                 otherwise (the box is split further).

    Divisions are rounded outwards.  Boxes outside the region count as +∞.  With
    ``alpha_of_x`` (a user's α composed with h, as IR over the states) N = G + [α(h(x))] instead.

    With ``g_grad`` = ∂G/∂x (IR), G and H are also enclosed in the centred (mean-value) form
    G(B) ⊆ G(c) + Σ_i [∂G/∂x_i](B)·(B_i − c_i), and likewise H with ∇h, intersected with the
    natural enclosure.  Its overestimation shrinks like the square of the box width instead of
    linearly, which is what lets branch and bound converge in four or more dimensions.

    ``stop_below``: stop once a rigorous point value of q is below it (the minimum is then
    provably below it; ``sampled`` is that value, ``value`` still a lower bound).
    """
    g_expr: ir.Expr = ir.Num(0.0)
    terms = [ir.BinOp("*", gi, fi) for gi, fi in zip(grad, f)
             if not (isinstance(gi, ir.Num) and gi.value == 0.0)]
    if terms:
        g_expr = terms[0]
        for t in terms[1:]:
            g_expr = ir.BinOp("+", g_expr, t)
    if d_expr is None:
        d_expr = ir.Call("norm", tuple(grad))
    exprs = [g_expr, h, d_expr] + ([alpha_of_x] if alpha_of_x is not None else [])
    n_alpha = len(exprs)
    centred = g_grad is not None
    if centred:
        exprs = exprs + list(grad) + list(g_grad)
    evaluate = _with_region(region, exprs, extra)
    point_prog = iv.compile_interval(g_expr, h) if centred else None
    nx = len(grad)

    def fn(boxes):
        vals, inside = evaluate(boxes)
        G, H, D = vals[:3]
        if centred:
            k = inside.shape[0]
            env_c: dict[str, object] = _extra_env(extra, k)
            mids = {}
            for nm, b in boxes.items():
                c = np.clip(0.5 * b.lo + 0.5 * b.hi, b.lo, b.hi)
                mids[nm] = c
                env_c[nm] = (c, c)
            Gc, Hc = point_prog.evaluate(env_c)
            dh = vals[n_alpha:n_alpha + nx]
            dg = vals[n_alpha + nx:n_alpha + 2 * nx]
            gsum = iv.Interval(Gc.lo, Gc.hi)
            hsum = iv.Interval(Hc.lo, Hc.hi)
            okc = Gc.ok & Hc.ok
            for i, nm in enumerate(region.names):
                b = boxes[nm]
                off = iv.Interval(iv._dn(b.lo - mids[nm]), iv._up(b.hi - mids[nm]))
                gsum = iv.iadd(gsum, iv.imul(iv.Interval(dg[i].lo, dg[i].hi), off))
                hsum = iv.iadd(hsum, iv.imul(iv.Interval(dh[i].lo, dh[i].hi), off))
                okc &= dg[i].ok & dh[i].ok
            with np.errstate(invalid="ignore"):
                glo = np.where(okc & ~np.isnan(gsum.lo), np.maximum(G.lo, gsum.lo), G.lo)
                ghi = np.where(okc & ~np.isnan(gsum.hi), np.minimum(G.hi, gsum.hi), G.hi)
                hlo = np.where(okc & ~np.isnan(hsum.lo), np.maximum(H.lo, hsum.lo), H.lo)
                hhi = np.where(okc & ~np.isnan(hsum.hi), np.minimum(H.hi, hsum.hi), H.hi)
            G = iv.IntervalResult(glo, ghi, G.ok)
            H = iv.IntervalResult(hlo, hhi, H.ok)
        with np.errstate(all="ignore"):
            if alpha_of_x is not None:
                A = vals[3]
                nlo, nhi = iv._dn(G.lo + A.lo), iv._up(G.hi + A.hi)
                G = iv.IntervalResult(G.lo, G.hi, G.ok & A.ok)
            else:
                hpos_lo = np.maximum(H.lo, 0.0)
                hpos_hi = np.maximum(H.hi, 0.0)
                nlo = iv._dn(G.lo + iv._dn(gamma * hpos_lo)) if gamma else G.lo
                nhi = iv._up(G.hi + iv._up(gamma * hpos_hi)) if gamma else G.hi
            dlo, dhi = np.maximum(D.lo, 0.0), D.hi
            qlo = np.where(nlo >= 0,
                           np.where(dhi > 0, iv._dn(nlo / dhi), _INF),
                           np.where(dlo > 0, iv._dn(nlo / dlo), -_INF))
            qhi = np.where(nhi >= 0,
                           np.where(dlo > 0, iv._up(nhi / dlo), _INF),
                           np.where(dhi > 0, iv._up(nhi / dhi), _INF))
        ok = (G.ok & H.ok & D.ok) | ~inside
        qlo = np.where(inside, np.where(ok, qlo, -_INF), _INF)
        qhi = np.where(inside, np.where(ok, qhi, _INF), _INF)
        qlo = np.where(np.isnan(qlo), -_INF, qlo)
        qhi = np.where(np.isnan(qhi), _INF, qhi)
        return qlo, np.maximum(qhi, qlo), ok

    r = iv.bound_min_fn(fn, region.box(), tol=tol, max_boxes=max_boxes, sample_fn=sample_fn,
                        stop_below=stop_below)
    return _to_bound(r, False)


def channel_support_expr(grad: Sequence[ir.Expr], channel) -> ir.Expr:
    """``‖B_dᵀ∇h‖_q`` as IR (q = 2: ``norm(s_1, …, s_m)``, q = 1: ``Σ_j abs(s_j)``, with
    ``s_j = Σ_i B_ij ∂h/∂x_i``, zero entries of B_d left out), so that interval arithmetic
    encloses it soundly; ``‖∇h‖₂`` for the default channel."""
    if channel is None or channel.default:
        return ir.Call("norm", tuple(grad))
    B = channel.B
    cols: list[ir.Expr] = []
    for j in range(channel.m):
        terms = [ir.BinOp("*", ir.Num(float(B[i, j])), g) for i, g in enumerate(grad) if B[i, j] != 0.0
                 and not (isinstance(g, ir.Num) and g.value == 0.0)]
        if not terms:
            continue
        s = terms[0]
        for t in terms[1:]:
            s = ir.BinOp("+", s, t)
        cols.append(s)
    if not cols:
        return ir.Num(0.0)
    if channel.norm == "2":
        return ir.Call("norm", tuple(cols))
    out: ir.Expr = ir.Call("abs", (cols[0],))
    for c in cols[1:]:
        out = ir.BinOp("+", out, ir.Call("abs", (c,)))
    return out


def regular_value_margin(grad: Sequence[ir.Expr], h: ir.Expr, region: Region, *,
                         max_boxes: int = 50_000) -> Bound:
    """A sound lower bound on ``min ‖∇h‖`` over ``{h = 0} ∩ region`` (0 a regular value of h
    on the region iff this is > 0).  Boxes on which h surely has no zero count as +∞."""
    d_expr = ir.Call("norm", tuple(grad))
    evaluate = _with_region(region, [d_expr, h], None)

    def fn(boxes):
        (D, H), inside = evaluate(boxes)
        on_boundary = inside & (H.lo <= 0) & (H.hi >= 0)
        ok = D.ok | ~on_boundary
        lo = np.where(on_boundary, np.where(ok, np.maximum(D.lo, 0.0), -_INF), _INF)
        hi = np.where(on_boundary, np.where(ok, D.hi, _INF), _INF)
        return lo, hi, ok

    r = iv.bound_min_fn(fn, region.box(), tol=1e-3, max_boxes=max_boxes)
    return _to_bound(r, False)


def _matrix_fn(jac: Sequence[Sequence[ir.Expr]], region: Region,
               extra: Mapping[str, tuple[float, float]] | None, reduce: Callable):
    n = len(jac)
    flat = [e for row in jac for e in row]
    evaluate = _with_region(region, flat, extra)

    def fn(boxes):
        vals, inside = evaluate(boxes)
        k = inside.shape[0]
        jlo = np.stack([v.lo for v in vals], axis=-1).reshape(k, n, -1)
        jhi = np.stack([v.hi for v in vals], axis=-1).reshape(k, n, -1)
        ok = np.all(np.stack([v.ok for v in vals]), axis=0) | ~inside
        with np.errstate(all="ignore"):
            up = reduce(np.where(np.isfinite(jlo), jlo, -1e300), np.where(np.isfinite(jhi), jhi, 1e300))
        finite = np.isfinite(jlo).all(axis=(1, 2)) & np.isfinite(jhi).all(axis=(1, 2))
        up = np.where(finite & ok, up, _INF)
        up = np.where(inside, up, -_INF)
        lo = np.where(inside, -_INF, -_INF)
        return lo, up, ok

    return fn


def max_matrix_measure(jac: Sequence[Sequence[ir.Expr]], region: Region, kind: str, *,
                       T: NDArray | None = None, tol: float, max_boxes: int = 100_000,
                       extra: Mapping[str, tuple[float, float]] | None = None,
                       sample_fn: Callable | None = None) -> Bound:
    """A sound upper bound on max over the region of ‖Df‖₂ (``kind="norm"``), μ₂(Df)
    (``kind="lognorm"``) or μ_P(Df) with P = TᵀT (``kind="lognorm"``, ``T`` given)."""
    if kind == "norm":
        reduce = lambda lo, hi: iv.norm2_upper(lo, hi)  # noqa: E731
    elif kind == "lognorm":
        reduce = lambda lo, hi: iv.lognorm_upper(lo, hi, T).upper  # noqa: E731
    else:
        raise ValueError(kind)
    fn = _matrix_fn(jac, region, extra, reduce)
    r = iv.bound_max_fn(fn, region.box(), tol=tol, max_boxes=max_boxes, sample_fn=sample_fn)
    return _to_bound(r, True)


def max_dual_gradient(grad: Sequence[ir.Expr], region: Region, *, Minv_T: NDArray | None = None,
                      tol: float, max_boxes: int = 50_000, sample_fn: Callable | None = None) -> Bound:
    """A sound upper bound on max ‖W ∇h‖₂ over the region, W = M⁻ᵀ (identity when None).

    |h(y) − h(z)| ≤ max ‖M⁻ᵀ∇h‖₂ · ‖M(y − z)‖₂ on a convex region (mean value theorem), so this
    is the Lipschitz constant of h in the P-norm, P = MᵀM.
    """
    evaluate = _with_region(region, list(grad), None)

    def fn(boxes):
        vals, inside, sure = evaluate(boxes, surely=True)
        k = inside.shape[0]
        glo = np.stack([v.lo for v in vals], axis=-1)[:, :, None]   # (k, n, 1)
        ghi = np.stack([v.hi for v in vals], axis=-1)[:, :, None]
        ok = np.all(np.stack([v.ok for v in vals]), axis=0) | ~inside
        if Minv_T is not None:
            W = np.broadcast_to(np.asarray(Minv_T, float), (k,) + np.shape(Minv_T))
            prod = iv.imatmul(iv.Interval(W, W), iv.Interval(glo, ghi))
            glo, ghi = prod.lo, prod.hi
        with np.errstate(all="ignore"):
            up = iv.norm2_upper(glo, ghi, method="frobenius")
            low = iv.norm2_lower(glo, ghi)
        up = np.where(ok & np.isfinite(up), up, _INF)
        up = np.where(inside, up, -_INF)
        # a rigorous value at the centres lets the branch and bound stop at the tolerance
        return np.where(sure & ok, low, -_INF), up, ok

    r = iv.bound_max_fn(fn, region.box(), tol=tol, max_boxes=max_boxes, sample_fn=sample_fn)
    return _to_bound(r, True)


def segment_defect(f: Sequence[ir.Expr], names: Sequence[str], X: NDArray, dt: float, *,
                   extra: Mapping[str, tuple[float, float]] | None = None,
                   chunk: int = 65_536) -> NDArray[np.float64]:
    """Per trajectory, a sound bound on the defect of the piecewise-linear interpolant.

    For samples x_k (shape (G, T+1, n)) the polyline p(t) has slope s_k = (x_{k+1} − x_k)/dt on
    step k and stays in the box hull B_k of x_k and x_{k+1}.  So ṗ = f(p) + e(t) with
    ‖e(t)‖₂ ≤ max_{F ∈ [f](B_k)} ‖s_k − F‖₂ — the polyline is an exact solution of the system
    disturbed by e, and ``max_k`` of this bound is returned per trajectory.
    """
    G, T1, n = X.shape
    prog = iv.compile_interval(*f)
    a = X[:, :-1, :].reshape(-1, n)
    b = X[:, 1:, :].reshape(-1, n)
    out = np.empty(a.shape[0])
    for s in range(0, a.shape[0], chunk):
        lo = np.minimum(a[s:s + chunk], b[s:s + chunk])
        hi = np.maximum(a[s:s + chunk], b[s:s + chunk])
        slope = (b[s:s + chunk] - a[s:s + chunk]) / dt
        # the slope itself is a rounded quotient: enclose it
        slo, shi = iv._dn(slope), iv._up(slope)
        k = lo.shape[0]
        env: dict[str, object] = _extra_env(extra, k)
        env.update({nm: (lo[:, i], hi[:, i]) for i, nm in enumerate(names)})
        vals = prog.evaluate(env)
        mag = np.zeros(k)
        with np.errstate(all="ignore"):
            for i, v in enumerate(vals):
                m = np.maximum(np.abs(iv._up(shi[:, i] - v.lo)), np.abs(iv._dn(slo[:, i] - v.hi)))
                m = np.where(v.ok & np.isfinite(m), m, _INF)
                mag = iv._up(mag + iv._up(m * m))
            out[s:s + chunk] = iv._up(np.sqrt(mag))
    return out.reshape(G, T1 - 1).max(axis=1) if T1 > 1 else np.zeros(G)


def _split_terms(e: ir.Expr) -> list[tuple[float, ir.Expr]]:
    """e = Σ sign_k · term_k over the top-level + and − (and unary minus), explicit stack."""
    out: list[tuple[float, ir.Expr]] = []
    stack: list[tuple[float, ir.Expr]] = [(1.0, e)]
    while stack:
        s, n = stack.pop()
        if isinstance(n, ir.BinOp) and n.op in "+-":
            stack.append((s, n.left))
            stack.append((s if n.op == "+" else -s, n.right))
        elif isinstance(n, ir.Neg):
            stack.append((-s, n.arg))
        else:
            out.append((s, n))
    return out


def _norm_term(t: ir.Expr) -> tuple[float, tuple[ir.Expr, ...]] | None:
    """c · norm(args) (or norm(args) · c) with a constant c → (c, args)."""
    if isinstance(t, ir.Call) and t.fn in ("norm", "abs"):   # abs(a) = norm(a)
        return 1.0, t.args
    if isinstance(t, ir.BinOp) and t.op == "*":
        for k, other in ((t.left, t.right), (t.right, t.left)):
            if isinstance(k, ir.Num) and isinstance(other, ir.Call) and other.fn in ("norm", "abs"):
                return k.value, other.args
    return None


def lipschitz_bound(h: ir.Expr, grad: Sequence[ir.Expr] | None, names: Sequence[str], region: Region, *,
                    W: NDArray | None = None, tol: float = 0.02, max_boxes: int = 50_000) -> Bound:
    """A sound bound on max over the region of ‖W ∇h‖₂ (W = I when None), h's Lipschitz constant.

    First the interval enclosure of ∇h.  Where that is not finite — ∇ norm(a) = J_aᵀ a/‖a‖ is
    undefined at a = 0 although h is Lipschitz there — h is split into its top-level terms:
    a term c·norm(a₁, …, a_k) contributes |c|·max ‖W J_aᵀ‖₂ (a/‖a‖ is a unit vector, so the
    bound holds at a = 0 too, as a bound on h's Lipschitz constant), the remaining terms their
    interval gradient; the triangle inequality adds them.
    """
    from ..symbolic.expr import gradient_ir

    if grad is not None:
        bd = max_dual_gradient(grad, region, Minv_T=W, tol=tol, max_boxes=max_boxes)
        if np.isfinite(bd.value):
            return bd
    total, sampled, boxes = 0.0, 0.0, 0
    rest: ir.Expr | None = None
    for s, t in _split_terms(h):
        nt = _norm_term(t)
        if nt is None:
            term = t if s > 0 else ir.Neg(t)
            rest = term if rest is None else ir.BinOp("+", rest, term)
            continue
        c, args = nt
        rows = []
        for a in args:
            g = gradient_ir(a, names)
            if g is None:
                return Bound(np.inf, np.inf, {}, 0, False, False)
            rows.append(list(g))            # J_a: (k, n)
        # ‖W J_aᵀ‖₂ over the region, by the interval matrix of J_a
        evaluate = _with_region(region, [e for r in rows for e in r], None)
        k, n = len(rows), len(names)

        def fn(boxes, k=k, n=n, evaluate=evaluate):
            vals, inside, sure = evaluate(boxes, surely=True)
            m = inside.shape[0]
            jlo = np.stack([v.lo for v in vals], axis=-1).reshape(m, k, n)
            jhi = np.stack([v.hi for v in vals], axis=-1).reshape(m, k, n)
            JT = iv.Interval(np.swapaxes(jlo, 1, 2), np.swapaxes(jhi, 1, 2))
            if W is not None:
                Wm = np.broadcast_to(np.asarray(W, float), (m,) + np.shape(W))
                JT = iv.imatmul(iv.Interval(Wm, Wm), JT)
            up = iv.norm2_upper(JT.lo, JT.hi)
            low = iv.norm2_lower(JT.lo, JT.hi)
            ok = np.all(np.stack([v.ok for v in vals]), axis=0) | ~inside
            up = np.where(ok & np.isfinite(up), up, _INF)
            return np.where(sure & ok, low, -_INF), np.where(inside, up, -_INF), ok

        r = iv.bound_max_fn(fn, region.box(), tol=tol, max_boxes=max_boxes)
        total = iv._up(total + iv._up(abs(c) * r.upper))
        sampled += abs(c) * r.lower_sampled
        boxes += r.boxes_used
    if rest is not None:
        g = gradient_ir(rest, names)
        if g is None:
            return Bound(np.inf, np.inf, {}, boxes, False, False)
        bd = max_dual_gradient(g, region, Minv_T=W, tol=tol, max_boxes=max_boxes)
        total = iv._up(total + bd.value)
        sampled += bd.sampled
        boxes += bd.boxes
    return Bound(float(total), float(sampled), {}, boxes, True, bool(np.isfinite(total)))


def class_k_check(alpha: ir.Expr, h: ir.Expr, region: Region, *, var: str = "h",
                  max_boxes: int = 20_000) -> tuple[bool, str]:
    """Is α (an expression in ``var``) a class-K function on the range of h over the region?

    Theorem 1 needs α continuous, α(0) = 0 and α strictly increasing on [0, h_max], h_max the
    largest value of h on the region.  Checked: h_max by interval branch and bound; α(0) = 0
    by evaluating α at the point 0 (exactly 0 in floating point); α' ≥ 0 on [0, h_max] by interval branch and
    bound of the symbolic derivative; α > 0 on (0, h_max] from α(0) = 0, α' ≥ 0 and α > 0 on
    [h_max/2¹⁰, h_max] (branch and bound).  Returns (ok, detail).
    """
    from ..symbolic.expr import gradient_ir

    hmax = bound_expr(h, region, maximize=True, tol=1e-3, max_boxes=max_boxes)
    if not np.isfinite(hmax.value):
        return False, "h is unbounded on the region, so α cannot be checked on its range"
    top = max(float(hmax.value), 0.0)
    from ..numerics.evaluate import evaluate_expr

    with np.errstate(all="ignore"):
        a0 = float(np.asarray(evaluate_expr(alpha, {var: np.zeros(1)}), float).reshape(-1)[0])
    if a0 != 0.0:
        return False, f"α(0) = {a0:.4g}, but a class-K function has α(0) = 0"
    if top == 0.0:
        return True, "h <= 0 on the region: only α(0) = 0 matters"
    d = gradient_ir(alpha, [var])
    if d is None:
        return False, "α has no symbolic derivative to check that it increases"
    one = Region((var,), np.array([0.0]), np.array([top]))
    dmin = bound_expr(d[0], one, maximize=False, tol=1e-6, max_boxes=max_boxes)
    # −1e-300: the outward rounding of an exact 0 (e.g. α' = 2h at h = 0) is a subnormal below 0
    if not dmin.value >= -1e-300:
        at = dmin.at.get(var)
        return False, (f"α decreases on [0, {top:.4g}] (α' can be {dmin.sampled:.4g}"
                       + (f" at h = {at:.4g})" if at is not None else ")"))
    pos = Region((var,), np.array([top * 2.0 ** -10]), np.array([top]))
    amin = bound_expr(alpha, pos, maximize=False, tol=1e-9, max_boxes=max_boxes)
    if not amin.value > 0:
        return False, f"α is not positive on (0, {top:.4g}]"
    return True, (f"α(0) = 0, α' >= {dmin.value:.3g} on [0, {top:.4g}] = [0, max h] "
                  "(interval arithmetic)")
