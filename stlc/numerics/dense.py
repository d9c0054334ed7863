"""Robustness in continuous time: the predicate values between samples held or interpolated.

The time models of ``stlc monitor --interpolation``:

* ``hold`` — every predicate value ``h(t_k)`` holds on ``[t_k, t_{k+1})`` (piecewise constant,
  right-continuous; RTAMT's dense time);
* ``linear`` — ``h`` is interpolated linearly between samples (piecewise linear; Argus, STLRom).
  For a predicate linear in the columns this is the interpolation of the columns; for a
  nonlinear one it is the interpolation of its sampled values.

The trace lives on ``D = [t_0, t_{T−1}]``; windows are intervals of time cut to D, and the
operators are those of :mod:`stlc.numerics.robustness` with min/max over a continuum:

    ρ(G[a,b] φ, s) = inf_{s' ∈ [s+a, s+b] ∩ D} ρ(φ, s'),   ρ(O[a,b] φ, s) = sup_{s' ∈ [s−b, s−a] ∩ D} ρ(φ, s'),
    ρ(φ U[a,b] ψ, s) = sup_{s' ∈ [s+a, s+b] ∩ D} min(ρ(ψ, s'), inf_{[s, s']} ρ(φ)),   likewise S,

+∞ / −∞ over an empty window.  ``X``, ``prev``, ``rise`` and ``fall`` are defined on samples and
have no meaning here (:func:`dense_robustness` refuses them).

Algorithm (exact)
=================

Every signal is kept as its values on a grid τ that contains all its breakpoints: between two
grid points it is constant (hold) or linear (linear).  Each operator computes its own grid:

* ¬ keeps the grid; ∧, ∨ (and ↔, xor through their min/max form) take the union of the grids,
  plus — for linear — the crossing points of the two operands inside each segment, where min and
  max switch operand;
* a window operator with offsets ``[s + l, s + r]`` (future ``l, r = a, b``; past ``−b, −a``):
  its breakpoints lie in ``τ − l``, ``τ − r`` and the ends of D; its value at s is the min (max)
  of the operand at the two window ends (exact, by interpolation) and at the operand's grid points
  inside the window, which :func:`~stlc.numerics.robustness.sliding_min` gives on the merged
  grid.  For linear, each segment of the new grid also gets the crossing points of the three
  candidates (the value at the left end, at the right end, and the max inside, constant on the
  segment), so that the result is linear between its grid points;
* until and since by the identities (for any signals)

      φ U[a,b] ψ = G[0,a] φ ∧ F[a,a] Z ∧ F[a,b] ψ,     Z = φ U ψ   (untimed: to the end of D)
      φ S[a,b] ψ = H[0,a] φ ∧ O[a,a] Z' ∧ O[a,b] ψ,    Z' = φ S ψ  (from the start of D)

  Proof for U (S is the mirror).  Splitting inf_{[s,s']} φ at s + a gives
  ρ(φ U[a,b] ψ, s) = min(inf_{[s,s+a]} φ, W(s + a)) with W(u) = sup_{s'∈[u,u+c]} min(ψ(s'),
  inf_{[u,s']} φ), c = b − a.  W ≤ Z(u) and W ≤ sup_{[u,u+c]} ψ are clear.  Conversely let
  s'' ∈ [u, u+c] attain (or approach) sup ψ = F and s' attain Z(u) = min(ψ(s'), inf_{[u,s']} φ):
  if s' ≤ u + c then W ≥ Z(u); else inf_{[u,s'']} φ ≥ inf_{[u,s']} φ ≥ Z(u), so W ≥
  min(ψ(s''), inf_{[u,s'']} φ) ≥ min(F, Z(u)).  Hence W = min(Z, F[0,c] ψ) at u, and F[a,a]
  shifts it to s.

  with the untimed until on the union grid (plus the φ/ψ crossings) given by the recursion
  ``Z(τ_j) = min(φ_j, max(ψ_j, Z(τ_{j+1})))`` at the grid points, and inside a segment
  ``Z(s) = min(φ(s), max(ψ(s), Z(τ_{j+1})))``, which for linear adds the points where φ or ψ
  crosses the constant ``Z(τ_{j+1})``.

An infinite value (an empty window, ``true``) is never interpolated: the grid contains every
point where a signal jumps to or from ±∞, and a segment with an infinite end (or an infinite
value inside) stores its constant inside value, computed exactly at its midpoint.

Times closer than ε = TIME_RTOL · min step (the sampled semantics' tolerance) to a grid point are
that grid point.  ``tests/test_dense.py`` checks this module against the naive sampled
interpreter on refined traces.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..errors import UsageError
from ..spec import ir
from .robustness import TIME_RTOL, since_signal, sliding_max, sliding_min, until_signal

__all__ = ["dense_robustness", "value_at", "MODES"]

MODES = ("hold", "linear")
INF = np.inf

Signal = tuple[NDArray, NDArray, NDArray]
"""(grid τ strictly increasing, values v at τ, c: the constant value inside each segment where
it is infinite or an end is, NaN elsewhere — there the signal is held or interpolated)."""


class _Ctx:
    def __init__(self, t0: float, t1: float, eps: float, mode: str) -> None:
        self.t0, self.t1, self.eps, self.linear = t0, t1, eps, mode == "linear"

    def merge(self, *parts: NDArray) -> NDArray:
        """Sorted union of time points inside D, points within ε of an earlier one dropped."""
        x = np.concatenate([np.asarray(p, dtype=np.float64).ravel() for p in parts])
        x = x[np.isfinite(x)]
        x = np.unique(np.clip(x, self.t0, self.t1))
        if x.size > 1:
            x = x[np.concatenate([[True], np.diff(x) > self.eps])]
        return x

    def build(self, grid: NDArray, f) -> Signal:
        """The signal with exact values ``f(points)`` at the grid and, where infinite, inside."""
        v = f(grid)
        if grid.size < 2:
            return grid, v, np.empty(0)
        vm = f((grid[:-1] + grid[1:]) / 2)
        special = ~np.isfinite(v[:-1]) | ~np.isfinite(v[1:]) | ~np.isfinite(vm)
        return grid, v, np.where(special, vm, np.nan)


def _snap(tau: NDArray, q: NDArray, eps: float) -> NDArray:
    """q with every point within ε of a grid point moved onto it (boundary times computed in
    floating point, e.g. (τ_i − a) + a, land on τ_i)."""
    if tau.size == 1:
        return np.where(np.abs(q - tau[0]) <= eps, tau[0], q)
    i = np.clip(np.searchsorted(tau, q), 1, tau.size - 1)
    left, right = tau[i - 1], tau[i]
    q = np.where(np.abs(q - left) <= eps, left, q)
    return np.where(np.abs(q - right) <= eps, right, q)


def value_at(sig: Signal, q: NDArray, linear: bool, eps: float = 0.0) -> NDArray:
    """The signal at times q (inside its grid's span): held or interpolated between grid
    points, or the segment's constant where it has one (module docstring)."""
    tau, v, c = sig
    q = _snap(tau, np.asarray(q, dtype=np.float64), eps)
    j = np.clip(np.searchsorted(tau, q, side="right") - 1, 0, tau.size - 1)
    if tau.size == 1:
        return v[j]
    jj = np.minimum(j, tau.size - 2)
    t_a, t_b = tau[jj], tau[jj + 1]
    v_a, v_b = v[jj], v[jj + 1]
    inside = (q > t_a) & (q < t_b)
    out = v[j]
    if linear:
        fin = np.isfinite(v_a) & np.isfinite(v_b)
        w = np.where(inside & fin, (q - t_a) / (t_b - t_a), 0.0)
        with np.errstate(invalid="ignore"):
            lin = v_a + w * (v_b - v_a)
        out = np.where(inside & fin, lin, out)
    cj = c[jj]
    return np.where(inside & ~np.isnan(cj), cj, out)


def _crossings(grid: NDArray, d0: NDArray, d1: NDArray) -> NDArray:
    """Where a linear difference going from d0 to d1 on each segment changes sign strictly."""
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(d0) & np.isfinite(d1) & (d0 * d1 < 0)
    i = np.flatnonzero(ok)
    return grid[i] + (grid[i + 1] - grid[i]) * d0[i] / (d0[i] - d1[i])


def _pair(ctx: _Ctx, x: Signal, y: Signal, op) -> Signal:
    """min / max of two signals, with the crossing points for linear."""
    grid = ctx.merge(x[0], y[0])

    def f(q):
        return op(value_at(x, q, ctx.linear, ctx.eps), value_at(y, q, ctx.linear, ctx.eps))

    if ctx.linear and grid.size > 1:
        d = value_at(x, grid, True, ctx.eps) - value_at(y, grid, True, ctx.eps)
        r = _crossings(grid, d[:-1], d[1:])
        if r.size:
            grid = ctx.merge(grid, r)
    return ctx.build(grid, f)


def _neg(x: Signal) -> Signal:
    return x[0], -x[1], -x[2]


def _window(ctx: _Ctx, x: Signal, l: float, r: float, is_min: bool) -> Signal:
    """min (max) of x over [s + l, s + r] ∩ D for every s, exactly."""
    tau, v, c = x
    ident = INF if is_min else -INF
    slide = sliding_min if is_min else sliding_max
    inner = (tau[:-1] + tau[1:])[~np.isnan(c)] / 2 if tau.size > 1 else np.empty(0)

    def at(q: NDArray) -> NDArray:
        q = np.asarray(q, dtype=np.float64)
        L = np.maximum(q + l, ctx.t0)
        R = np.minimum(q + r, ctx.t1)
        empty = (q + l > ctx.t1 + ctx.eps) | (q + r < ctx.t0 - ctx.eps)
        L = _snap(tau, np.where(empty, ctx.t0, L), ctx.eps)
        R = _snap(tau, np.where(empty, ctx.t0, np.maximum(R, L)), ctx.eps)
        grid = ctx.merge(tau, L, R, inner)
        vals = value_at(x, grid, ctx.linear, ctx.eps)[None, :]
        lo = np.searchsorted(grid, L - ctx.eps, side="left")
        hi = np.searchsorted(grid, R + ctx.eps, side="right") - 1
        return np.where(empty, ident, slide(vals, lo, hi)[0])

    grid = ctx.merge([ctx.t0, ctx.t1], tau - l, tau - r, ctx.t1 - l, ctx.t0 - r)
    if ctx.linear and grid.size > 1:
        # the crossing points of the three candidates on each segment: the operand at the
        # window's left end, at its right end, and its min (max) strictly inside
        f1 = value_at(x, np.clip(grid + l, ctx.t0, ctx.t1), True, ctx.eps)
        f2 = value_at(x, np.clip(grid + r, ctx.t0, ctx.t1), True, ctx.eps)
        mid = (grid[:-1] + grid[1:]) / 2
        lo = np.searchsorted(tau, mid + l, side="right")
        hi = np.searchsorted(tau, mid + r, side="left") - 1
        f3 = slide(v[None, :], np.clip(lo, 0, tau.size), np.clip(hi, -1, tau.size - 1))[0]
        f3 = np.where(lo <= hi, f3, ident)
        extra = np.concatenate([_crossings(grid, f1[:-1] - f2[:-1], f1[1:] - f2[1:]),
                                _crossings(grid, f1[:-1] - f3, f1[1:] - f3),
                                _crossings(grid, f2[:-1] - f3, f2[1:] - f3)])
        if extra.size:
            grid = ctx.merge(grid, extra)
    return ctx.build(grid, at)


def _untimed(ctx: _Ctx, phi: Signal, psi: Signal, future: bool) -> Signal:
    """Z = φ U ψ to the end of D (future) or Z' = φ S ψ from its start, exactly."""
    grid = ctx.merge(phi[0], psi[0])
    if ctx.linear and grid.size > 1:
        d = value_at(phi, grid, True, ctx.eps) - value_at(psi, grid, True, ctx.eps)
        r = _crossings(grid, d[:-1], d[1:])
        if r.size:
            grid = ctx.merge(grid, r)
    p = value_at(phi, grid, ctx.linear, ctx.eps)
    q = value_at(psi, grid, ctx.linear, ctx.eps)
    n = grid.size
    k = np.arange(n)
    if future:
        z = until_signal(p[None, :], q[None, :], k, np.full(n, n - 1))[0]
    else:
        z = since_signal(p[None, :], q[None, :], np.zeros(n, dtype=np.int64), k)[0]
    if n < 2:
        return grid, z, np.empty(0)
    C = z[1:] if future else z[:-1]      # Z at the segment's far (future) or near (past) end

    def f(s):
        s = np.asarray(s, dtype=np.float64)
        on = np.searchsorted(grid, s)
        exact = (on < n) & (grid[np.minimum(on, n - 1)] == s)
        seg = np.clip(np.searchsorted(grid, s, side="right") - 1, 0, n - 2)
        inside = np.minimum(value_at(phi, s, ctx.linear, ctx.eps),
                            np.maximum(value_at(psi, s, ctx.linear, ctx.eps), C[seg]))
        return np.where(exact, z[np.minimum(on, n - 1)], inside)

    final = grid
    if ctx.linear:
        # inside a segment Z(s) = min(φ(s), max(ψ(s), C)): kinks where φ or ψ crosses C
        extra = np.concatenate([_crossings(grid, p[:-1] - C, p[1:] - C),
                                _crossings(grid, q[:-1] - C, q[1:] - C)])
        if extra.size:
            final = ctx.merge(grid, extra)
    return ctx.build(final, f)


def _interval_op(ctx: _Ctx, node: ir.Formula, kids: list[Signal]) -> Signal:
    if isinstance(node, (ir.Always, ir.Eventually)):
        return _window(ctx, kids[0], node.a, node.b, isinstance(node, ir.Always))
    if isinstance(node, (ir.Once, ir.Historically)):
        return _window(ctx, kids[0], -node.b, -node.a, isinstance(node, ir.Historically))
    phi, psi = kids
    future = isinstance(node, ir.Until)
    z = _untimed(ctx, phi, psi, future)
    a, b = node.a, node.b
    if future:
        parts = [_window(ctx, phi, 0.0, a, True), _window(ctx, z, a, a, False), _window(ctx, psi, a, b, False)]
    else:
        parts = [_window(ctx, phi, -a, 0.0, True), _window(ctx, z, -a, -a, False), _window(ctx, psi, -b, -a, False)]
    out = parts[0]
    for p in parts[1:]:
        out = _pair(ctx, out, p, np.minimum)
    return out


def dense_robustness(formula: ir.Formula, times: NDArray, pred_values, mode: str) -> Signal:
    """The exact robustness signal of ``formula`` under the time model ``mode`` (``hold`` or
    ``linear``), as ``(grid, values, inside)``; :func:`value_at` reads it at any time of the trace.

    ``pred_values(pred)`` gives the predicate's samples h(t_k), shape (T,).
    """
    if mode not in MODES:
        raise UsageError(f"unknown time model '{mode}'", hint="use one of: samples, " + ", ".join(MODES))
    t = np.asarray(times, dtype=np.float64)
    bad = ir.sample_based(formula)
    if bad is not None:
        from ..spec.printer import print_formula

        raise UsageError(f"`{print_formula(bad)}` is defined on samples; it has no meaning with "
                         f"--interpolation {mode}", span=bad.span,
                         hint="monitor it with --interpolation samples")
    eps = TIME_RTOL * float(np.min(np.diff(t))) if t.size > 1 else 0.0
    ctx = _Ctx(float(t[0]), float(t[-1]), eps, mode)
    with np.errstate(invalid="ignore"):       # ∞ − ∞ in crossing searches: no crossing there
        return _walk(ctx, formula, t, pred_values)


def _walk(ctx: _Ctx, formula: ir.Formula, t: NDArray, pred_values) -> Signal:
    vals: dict[int, Signal] = {}
    for node in ir.postorder(formula):
        if id(node) in vals:
            continue
        kids = [vals[id(c)] for c in ir.formula_children(node)]
        if isinstance(node, ir.Pred):
            s: Signal = (t, np.asarray(pred_values(node), dtype=np.float64), np.full(t.size - 1, np.nan))
        elif isinstance(node, ir.TrueF):
            s = (t[:1], np.array([INF]), np.empty(0))
        elif isinstance(node, ir.FalseF):
            s = (t[:1], np.array([-INF]), np.empty(0))
        elif isinstance(node, ir.Not):
            s = _neg(kids[0])
        elif isinstance(node, (ir.And, ir.Or)):
            op = np.minimum if isinstance(node, ir.And) else np.maximum
            s = kids[0]
            for k in kids[1:]:
                s = _pair(ctx, s, k, op)
        elif isinstance(node, (ir.Iff, ir.Xor)):
            x, y = kids
            both = _pair(ctx, x, y, np.minimum)
            neither = _pair(ctx, _neg(x), _neg(y), np.minimum)
            s = _pair(ctx, both, neither, np.maximum)
            if isinstance(node, ir.Xor):
                s = _neg(s)
        elif isinstance(node, ir.INTERVAL_TYPES):
            s = _interval_op(ctx, node, kids)
        else:  # pragma: no cover - sample_based refused the others
            raise UsageError(f"not a formula: {type(node).__name__}")
        vals[id(node)] = s
    return vals[id(formula)]
