"""Branch and bound: sound bounds on the maximum (or minimum) of a function over a box.

:func:`bound_max_fn` keeps a list of boxes covering the root box, each with an interval
enclosure ``[l_k, u_k]`` of f; a box whose ``u_k`` is below a rigorous lower bound of the
maximum (an enclosure's lower end at a point) cannot hold the maximiser and is dropped, and the
boxes with the largest ``u_k`` are bisected.  Since the kept boxes always cover every
maximiser,

    upper = max_k u_k ≥ max_{x ∈ B} f(x)

whatever the accuracy of the sampled estimate that steers the splitting.
:func:`bound_min_fn` is the same on ``−f``; :func:`bound_max` and :func:`bound_min` take an
:mod:`stlc.spec.ir` expression.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np
from numpy.typing import NDArray

from ...errors import UsageError, did_you_mean
from ...spec import ir
from .arith import _INF, Interval, IntervalResult
from .program import BoxValue, compile_interval

__all__ = ["BoundResult", "MinBoundResult", "IntervalFn", "SampleFn",
           "bound_max", "bound_min", "bound_max_fn", "bound_min_fn"]

_RIGOROUS_SAMPLES = 64   # centres per branch-and-bound step evaluated rigorously for pruning


@dataclass(frozen=True)
class BoundResult:
    """A sound bound on ``max_{x ∈ B} f(x)``.

    ``upper ≥ f(x)`` for every x ∈ B where f is defined (everywhere, when ``domain_ok``).
    ``lower_sampled`` is the best value seen at a sampled point ``argmax`` (an estimate of the
    max from below); ``converged`` means ``upper − lower_sampled ≤ tol``.  ``boxes_used``
    counts interval evaluations of boxes (centre samples not included).
    """

    upper: float
    lower_sampled: float
    argmax: dict[str, float]
    boxes_used: int
    converged: bool
    domain_ok: bool = True
    iterations: int = 0

    @property
    def gap(self) -> float:
        return self.upper - self.lower_sampled


@dataclass(frozen=True)
class MinBoundResult:
    """A sound bound on ``min_{x ∈ B} f(x)``: ``lower ≤ f(x)`` on B (see :class:`BoundResult`)."""

    lower: float
    upper_sampled: float
    argmin: dict[str, float]
    boxes_used: int
    converged: bool
    domain_ok: bool = True
    iterations: int = 0

    @property
    def gap(self) -> float:
        return self.upper_sampled - self.lower


IntervalFn = Callable[[Mapping[str, Interval]], object]
SampleFn = Callable[[Mapping[str, NDArray]], NDArray]


def _unpack_fn_result(r) -> tuple[NDArray, NDArray, NDArray]:
    if isinstance(r, IntervalResult):
        return r.lo, r.hi, r.ok
    if len(r) == 3:
        lo, hi, ok = r
        return np.asarray(lo, float), np.asarray(hi, float), np.asarray(ok, bool)
    lo, hi = r
    lo = np.asarray(lo, float)
    return lo, np.asarray(hi, float), np.ones(lo.shape, bool)


def _read_root_box(box: Mapping[str, tuple[float, float]]) -> tuple[list[str], NDArray, NDArray]:
    names = list(box)
    if not names:
        raise UsageError("branch and bound needs a box with at least one variable")
    lo = np.empty(len(names))
    hi = np.empty(len(names))
    for i, n in enumerate(names):
        try:
            a, b = box[n]
            a, b = float(a), float(b)
        except (TypeError, ValueError):
            raise UsageError(f"the box for '{n}' must be a pair (lo, hi) of numbers") from None
        if not (math.isfinite(a) and math.isfinite(b)) or a > b:
            raise UsageError(f"the box for '{n}' must be finite with lo <= hi, got ({a}, {b})")
        lo[i], hi[i] = a, b
    return names, lo, hi


def bound_max_fn(fn: IntervalFn, box: Mapping[str, tuple[float, float]], *, tol: float,
                 max_boxes: int, sample_fn: SampleFn | None = None,
                 batch: int = 4096, stop_above: float | None = None) -> BoundResult:
    """Branch and bound on an interval function: a sound ``upper ≥ max_{x ∈ box} f(x)``.

    ``fn(boxes)`` gets a dict name → :class:`Interval` with arrays of shape ``(K,)`` and returns
    ``(lo, hi)``, ``(lo, hi, ok)`` or an :class:`IntervalResult` enclosing f over each box (so a
    caller can bound ‖J‖ or a log-norm built from several interval entries).

    Algorithm.  Keep a list of boxes covering the root box, each with its enclosure ``[l_k, u_k]``.
    The rigorous lower bound ``L = max_k l(c_k)`` uses ``fn`` on the degenerate boxes at the
    centres ``c_k`` (``l(c) ≤ f(c) ≤ max f``); a box with ``u_k < L`` cannot hold the maximiser
    and is dropped.  With a ``sample_fn``, only the 64 centres it rates highest in each step are
    evaluated rigorously (pruning needs a good L, not every centre's).  The estimate ``S ≥ L`` is the best of L and, if given, ``sample_fn`` (point
    values, need not be rigorous, e.g. a compiled kernel) at the centres.  Each iteration bisects,
    along its widest side (measured relative to the root box), up to ``batch`` of the boxes with
    the largest ``u_k`` among those with ``u_k > S + tol`` or not ``ok``.  It stops when
    ``max_k u_k − S ≤ tol`` and all kept boxes are ok, or when ``max_boxes`` box evaluations
    are used.  Soundness: the kept boxes always cover every maximiser, so ``upper = max_k u_k``
    is an upper bound whatever the accuracy of ``sample_fn``.

    ``stop_above``: stop as soon as the rigorous lower bound L exceeds it (the maximum is then
    provably above it, which is all a caller that only needs "max ≤ stop_above?" can use); the
    result is marked not converged and ``upper`` is still an upper bound.
    """
    if not (tol >= 0):
        raise UsageError(f"tol must be >= 0, got {tol}")
    if max_boxes < 1:
        raise UsageError(f"max_boxes must be >= 1, got {max_boxes}")
    names, root_lo, root_hi = _read_root_box(box)
    scale = root_hi - root_lo
    scale = np.where(scale > 0, scale, 1.0)

    def evaluate(lo: NDArray, hi: NDArray):
        boxes = {n: Interval(lo[:, i], hi[:, i]) for i, n in enumerate(names)}
        return _unpack_fn_result(fn(boxes))

    def sample(lo: NDArray, hi: NDArray):
        c = np.clip(0.5 * lo + 0.5 * hi, lo, hi)
        if sample_fn is None:
            plo, phi, pok = evaluate(c, c)
            rig = np.where(pok, plo, -_INF)
            return c, rig, rig
        s = np.asarray(sample_fn({n: c[:, i] for i, n in enumerate(names)}), dtype=float)
        s = np.where(np.isfinite(s), np.broadcast_to(s, (c.shape[0],)), -_INF)
        # the rigorous point values only prune; take them at the most promising centres alone
        # (−∞, a valid lower bound, elsewhere): the splitting is driven by the estimate
        top = np.argsort(-s, kind="stable")[:_RIGOROUS_SAMPLES]
        rig = np.full(c.shape[0], -_INF)
        plo, phi, pok = evaluate(c[top], c[top])
        rig[top] = np.where(pok, plo, -_INF)
        return c, rig, np.fmax(rig, s)

    lo = root_lo[None, :].copy()
    hi = root_hi[None, :].copy()
    _, ub, ok = evaluate(lo, hi)
    used = 1
    c, rig, est = sample(lo, hi)
    best_rig = float(np.max(rig))
    best_est = float(np.max(est))
    arg = c[int(np.argmax(est))]
    iterations = 0
    stopped = False
    while True:
        keep = (ub >= best_rig) | ~ok
        lo, hi, ub, ok = lo[keep], hi[keep], ub[keep], ok[keep]
        upper = float(np.max(ub))
        if upper - best_est <= tol and ok.all():
            break
        if stop_above is not None and best_rig > stop_above:
            stopped = True
            break
        splittable = (hi > lo).any(axis=1)
        cand = np.flatnonzero(((ub > best_est + tol) | ~ok) & splittable)
        if cand.size == 0:
            break
        k = min(cand.size, batch, (max_boxes - used) // 2)
        if k <= 0:
            break
        if k < cand.size:
            order = np.argpartition(-np.where(ok[cand], ub[cand], _INF), k - 1)[:k]
            cand = cand[order]
        iterations += 1
        plo, phi = lo[cand], hi[cand]
        dim = np.argmax((phi - plo) / scale, axis=1)
        rows = np.arange(cand.size)
        mid = np.clip(0.5 * plo[rows, dim] + 0.5 * phi[rows, dim], plo[rows, dim], phi[rows, dim])
        left_hi = phi.copy()
        left_hi[rows, dim] = mid
        right_lo = plo.copy()
        right_lo[rows, dim] = mid
        clo = np.concatenate([plo, right_lo])
        chi = np.concatenate([left_hi, phi])
        _, cub, cok = evaluate(clo, chi)
        used += clo.shape[0]
        cc, crig, cest = sample(clo, chi)
        if crig.size and float(np.max(crig)) > best_rig:
            best_rig = float(np.max(crig))
        j = int(np.argmax(cest))
        if float(cest[j]) > best_est:
            best_est = float(cest[j])
            arg = cc[j]
        mask = np.ones(lo.shape[0], bool)
        mask[cand] = False
        lo = np.concatenate([lo[mask], clo])
        hi = np.concatenate([hi[mask], chi])
        ub = np.concatenate([ub[mask], cub])
        ok = np.concatenate([ok[mask], cok])
    upper = float(np.max(ub))
    domain_ok = bool(ok.all())
    return BoundResult(
        upper=upper, lower_sampled=best_est, argmax={n: float(arg[i]) for i, n in enumerate(names)},
        boxes_used=used, converged=bool(upper - best_est <= tol and domain_ok and not stopped),
        domain_ok=domain_ok, iterations=iterations)


def bound_min_fn(fn: IntervalFn, box: Mapping[str, tuple[float, float]], *, tol: float,
                 max_boxes: int, sample_fn: SampleFn | None = None,
                 batch: int = 4096, stop_below: float | None = None) -> MinBoundResult:
    """A sound ``lower ≤ min_{x ∈ box} f(x)``: :func:`bound_max_fn` on ``−f`` (``stop_below``:
    stop once a rigorous point value is below it)."""

    def neg(boxes):
        lo, hi, ok = _unpack_fn_result(fn(boxes))
        return -hi, -lo, ok

    neg_sample = None if sample_fn is None else (lambda pts: -np.asarray(sample_fn(pts), float))
    r = bound_max_fn(neg, box, tol=tol, max_boxes=max_boxes, sample_fn=neg_sample, batch=batch,
                     stop_above=None if stop_below is None else -stop_below)
    return MinBoundResult(lower=-r.upper, upper_sampled=-r.lower_sampled, argmin=r.argmax,
                          boxes_used=r.boxes_used, converged=r.converged,
                          domain_ok=r.domain_ok, iterations=r.iterations)


def _expr_fn(expr: ir.Expr, box: Mapping[str, tuple[float, float]],
             fixed: Mapping[str, BoxValue] | None):
    prog = compile_interval(expr)
    fixed = dict(fixed or {})
    overlap = set(fixed) & set(box)
    if overlap:
        raise UsageError(f"names given both a box and a fixed value: {sorted(overlap)}")
    missing = [n for n in prog.names if n not in box and n not in fixed]
    if missing:
        raise UsageError(f"no box or fixed value for '{missing[0]}'",
                         hint=did_you_mean(missing[0], list(box) + list(fixed)))

    def fn(boxes: Mapping[str, Interval]) -> IntervalResult:
        env: dict[str, object] = dict(fixed)
        env.update({n: (iv.lo, iv.hi) for n, iv in boxes.items()})
        if not prog.names:  # constant expression: one value per box
            k = next(iter(boxes.values())).lo.shape
            r = prog.evaluate({})[0]
            return IntervalResult(np.broadcast_to(r.lo, k), np.broadcast_to(r.hi, k),
                                  np.broadcast_to(r.ok, k))
        r = prog.evaluate(env)[0]
        return r

    return fn


def bound_max(expr: ir.Expr, box: Mapping[str, tuple[float, float]], *, tol: float,
              max_boxes: int, sample_fn: SampleFn | None = None, batch: int = 4096,
              fixed: Mapping[str, BoxValue] | None = None) -> BoundResult:
    """Sound ``upper ≥ max_{x ∈ box} expr(x)`` by branch and bound (:func:`bound_max_fn`).

    ``box`` maps each varying name to ``(lo, hi)``; ``fixed`` maps other names (parameters) to a
    float or a ``(lo, hi)`` interval that is not split.
    """
    return bound_max_fn(_expr_fn(expr, box, fixed), box, tol=tol, max_boxes=max_boxes,
                        sample_fn=sample_fn, batch=batch)


def bound_min(expr: ir.Expr, box: Mapping[str, tuple[float, float]], *, tol: float,
              max_boxes: int, sample_fn: SampleFn | None = None, batch: int = 4096,
              fixed: Mapping[str, BoxValue] | None = None) -> MinBoundResult:
    """Sound ``lower ≤ min_{x ∈ box} expr(x)`` by branch and bound (:func:`bound_min_fn`)."""
    return bound_min_fn(_expr_fn(expr, box, fixed), box, tol=tol, max_boxes=max_boxes,
                        sample_fn=sample_fn, batch=batch)
