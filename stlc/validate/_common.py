"""Shared plumbing of Monte Carlo and falsification: the task's predicates, dt, sets and scoring."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from ..errors import UsageError
from ..spec import ir

FArray = NDArray[np.float64]


@dataclass(frozen=True)
class SetView:
    """A set to sample or search: a box ``(lo, hi)``, an optional membership test, a description."""

    lo: FArray
    hi: FArray
    member: Callable[[FArray], NDArray[np.bool_]] | None
    description: Any
    is_box: bool

    def contains(self, X: FArray) -> NDArray[np.bool_]:
        X = np.atleast_2d(X)
        ok = np.all((X >= self.lo) & (X <= self.hi), axis=1)
        if self.member is not None:
            with np.errstate(all="ignore"):
                ok &= np.asarray(self.member(X)).astype(bool)
        return ok


def set_view(task, initial: Any = None) -> SetView:
    """X₀ of the task, or the caller's set: an InitialSet-like object (``.box``, ``.contains``),
    a Box, or a pair ``(box, member)`` with ``member(X) -> (N,) bool`` (None: the box)."""
    if initial is None:
        initial = task.initial
    if isinstance(initial, tuple) and len(initial) == 2 and (initial[1] is None or callable(initial[1])):
        box, member = initial
        desc = {"box": _box_dict(task, box), "constraints": ["<membership function>"] if member else []}
    else:
        box = getattr(initial, "box", initial)
        member = getattr(initial, "contains", None) if getattr(initial, "constraints", ()) else None
        if hasattr(initial, "describe"):
            desc = initial.describe()
        else:
            desc = {"box": _box_dict(task, box), "constraints": []}
    lo = np.asarray(getattr(box, "lo", None) if hasattr(box, "lo") else box[0], dtype=np.float64)
    hi = np.asarray(getattr(box, "hi", None) if hasattr(box, "hi") else box[1], dtype=np.float64)
    n = len(task.state_names)
    if lo.shape != (n,) or hi.shape != (n,):
        raise UsageError(f"the set's box must have {n} bounds per side (one per state)")
    return SetView(lo.copy(), hi.copy(), member, desc, member is None)


def _box_dict(task, box) -> dict[str, list[float]]:
    lo = np.asarray(getattr(box, "lo", None) if hasattr(box, "lo") else box[0], dtype=np.float64)
    hi = np.asarray(getattr(box, "hi", None) if hasattr(box, "hi") else box[1], dtype=np.float64)
    return {name: [float(a), float(b)] for name, a, b in zip(task.state_names, lo, hi)}


def pick_dt(task, dt: float | None) -> float:
    """``dt`` if given, else :func:`default_dt` of the closed-loop eigenvalues (0.01 if unknown)."""
    from ..numerics.simulate import default_dt

    if dt is not None:
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            raise UsageError(f"dt must be a number, got {dt!r}") from None
        if not (math.isfinite(dt) and dt > 0):
            raise UsageError(f"dt must be positive and finite, got {dt!r}")
        return dt
    ctrl = getattr(task.model, "controller", None)
    eig = getattr(ctrl, "eigenvalues", None)
    if not eig:
        return 0.01
    return default_dt(eig)


def grid_dt(formula: ir.Formula, dt: float) -> float:
    """The simulation step: the largest ``dt' ≤ dt`` with a sample on every window end of the
    formula (:func:`stlc.numerics.simulate.aligned_step`), so that no window of the spec is
    ever empty on the grid.  Refuses (:class:`UsageError`) when that needs ``dt' < dt/100``."""
    from ..numerics.simulate import aligned_step

    ends: list[float] = []
    for node in ir.postorder(formula):
        if isinstance(node, ir.TEMPORAL_TYPES):
            ends.extend((float(node.a), float(node.b)))
    step = aligned_step(ends, dt)
    if step is None:
        shown = ", ".join(f"{e:g}" for e in sorted(set(e for e in ends if e > 0)))
        raise UsageError(f"cannot put a sample on every window end of the spec ({shown} s) with a "
                         f"time step between {dt / 100:g} and {dt:g} s, and a window between two "
                         "samples would be scored as if it held no time at all",
                         hint="pass --dt with a step that divides every window end, or round the "
                              "window ends of the spec")
    return step


def check_windows(formula: ir.Formula, times: FArray) -> None:
    """Refuse a grid on which a window of the formula holds no sample (it would be scored ±∞:
    a G window as satisfied, an F window as violated, whatever the trajectory does)."""
    from ..numerics.robustness import time_tolerance, window_bounds
    from ..spec.printer import print_formula

    t = np.asarray(times, dtype=np.float64)
    if t.size < 2:
        return
    tol = time_tolerance(t)
    for node in ir.postorder(formula):
        if not isinstance(node, ir.TEMPORAL_TYPES):
            continue
        lo, hi = window_bounds(t, node.a, node.b, tol)
        live = t + node.a <= t[-1] + tol
        empty = live & (np.asarray(lo) > np.asarray(hi))
        if empty.any():
            k = int(np.argmax(empty))
            raise UsageError(f"the window [{node.a:g}, {node.b:g}] of `{print_formula(node)}` holds no "
                             f"sample of the time grid (step {t[1] - t[0]:g} s) at t = {t[k]:g}",
                             hint="pass a --dt that divides every window end")


class Scorer:
    """The formula's predicates, their kernels, its top-level conjuncts (in the order of
    :func:`stlc.spec.fragments.classify`, which is the certificate's), and robustness of
    simulated signals."""

    def __init__(self, task) -> None:
        from ..spec.fragments import classify

        self.formula = task.spec.formula
        self.preds = ir.predicates(self.formula)
        self.kernels = [task.kernels.for_pred(p) for p in self.preds]
        self.horizon = float(ir.horizon(self.formula))
        self.names = [k.name for k in self.kernels]
        self.conjuncts = [(c.text, c.formula) for c in classify(self.formula)]

    def name_of(self, pred: ir.Pred | None) -> str | None:
        """The kernel name of a predicate of the formula (as in ``predicates`` of a trajectory)."""
        if pred is None:
            return None
        for p, nm in zip(self.preds, self.names):
            if p == pred:
                return nm
        return pred.name

    def h_all(self, X: FArray) -> FArray:
        """``(N, P)`` predicate values."""
        with np.errstate(all="ignore"):
            return np.stack([np.asarray(k.h(X), dtype=np.float64).reshape(X.shape[0])
                             for k in self.kernels], axis=1) if self.kernels else np.empty((X.shape[0], 0))

    def score_conjuncts(self, times: FArray, signals: dict[int, FArray]) -> tuple[FArray, NDArray[np.bool_]]:
        """``(ρ, sat)`` of every top-level conjunct, each ``(B, C)``, with the conventions of
        :meth:`score`; ``min_c ρ_c`` and ``all_c sat_c`` are the formula's own (ρ of an ∧ is the
        min of its arguments, and the negation normal form keeps ρ exactly)."""
        bad, sig = self._prepare(signals)
        cols = [self._score(f, times, signals, bad, sig) for _, f in self.conjuncts]
        return np.stack([c[0] for c in cols], axis=1), np.stack([c[1] for c in cols], axis=1)

    def record(self) -> dict[int, Callable[[FArray], FArray]]:
        return {j: k.h for j, k in enumerate(self.kernels)}

    def score(self, times: FArray, signals: dict[int, FArray]) -> tuple[FArray, NDArray[np.bool_]]:
        """Robustness ρ(φ, t₀) per row and the verdict (ρ > 0, or the Boolean semantics at ρ = 0).

        Rows with a NaN signal (blown-up trials) get ρ = NaN and satisfied = False.
        """
        return self._score(self.formula, times, signals)

    def _prepare(self, signals: dict[int, FArray]) -> tuple[NDArray[np.bool_], dict]:
        """Rows with a NaN sample, and the signals by predicate with those rows zeroed."""
        B = next(iter(signals.values())).shape[0] if signals else 1
        bad = np.zeros(B, dtype=bool)
        for s in signals.values():
            bad |= np.isnan(s).any(axis=1)
        if bad.any():
            sig = {p: np.where(bad[:, None], 0.0, signals[j]) for j, p in enumerate(self.preds)}
        else:
            sig = {p: signals[j] for j, p in enumerate(self.preds)}
        return bad, sig

    def _score(self, formula: ir.Formula, times: FArray, signals: dict[int, FArray],
               bad: NDArray[np.bool_] | None = None,
               sig: dict | None = None) -> tuple[FArray, NDArray[np.bool_]]:
        from ..numerics.robustness import robustness_at_start

        if bad is None or sig is None:
            bad, sig = self._prepare(signals)
        B = bad.size
        rho = np.array(robustness_at_start(formula, times, sig, batch=B), dtype=np.float64)
        sat = rho > 0
        zero = (rho == 0) & ~bad
        if zero.any():
            boolean = {p: np.where((sig[p] > 0) if p.strict else (sig[p] >= 0), 1.0, -1.0)
                       for p in self.preds}
            bval = np.asarray(robustness_at_start(formula, times, boolean, batch=B))
            sat = np.where(zero, bval > 0, sat)
        rho[bad] = np.nan
        sat[bad] = False
        return rho, sat


def grad_norms(kernels, X: FArray) -> FArray:
    """``max_j ‖∇h_j(x)‖₂`` per row (non-finite gradients, e.g. of a norm at 0, ignored)."""
    out = np.zeros(X.shape[0])
    with np.errstate(all="ignore"):
        for k in kernels:
            G = np.asarray(k.grad_h(X), dtype=np.float64).reshape(X.shape[0], -1)
            g = np.sqrt(np.sum(G * G, axis=1))
            out = np.fmax(out, np.where(np.isfinite(g), g, 0.0))
    return out


def downsample_index(T1: int, max_samples: int = 400) -> NDArray[np.int64]:
    """Sample indices ``0, s, 2s, …`` and the last one, at most ``max_samples`` of them."""
    if T1 <= max_samples:
        return np.arange(T1, dtype=np.int64)
    s = math.ceil((T1 - 1) / (max_samples - 1))
    return np.unique(np.r_[np.arange(0, T1, s), T1 - 1]).astype(np.int64)


def x0_dict(names, x) -> dict[str, float]:
    return {n: float(v) for n, v in zip(names, x)}
