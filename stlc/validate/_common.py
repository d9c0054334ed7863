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


class Scorer:
    """The formula's predicates, their kernels, and robustness of simulated signals."""

    def __init__(self, task) -> None:
        self.formula = task.spec.formula
        self.preds = ir.predicates(self.formula)
        self.kernels = [task.kernels.for_pred(p) for p in self.preds]
        self.horizon = float(ir.horizon(self.formula))
        self.names = [k.name for k in self.kernels]

    def h_all(self, X: FArray) -> FArray:
        """``(N, P)`` predicate values."""
        with np.errstate(all="ignore"):
            return np.stack([np.asarray(k.h(X), dtype=np.float64).reshape(X.shape[0])
                             for k in self.kernels], axis=1) if self.kernels else np.empty((X.shape[0], 0))

    def record(self) -> dict[int, Callable[[FArray], FArray]]:
        return {j: k.h for j, k in enumerate(self.kernels)}

    def score(self, times: FArray, signals: dict[int, FArray]) -> tuple[FArray, NDArray[np.bool_]]:
        """Robustness ρ(φ, t₀) per row and the verdict (ρ > 0, or the Boolean semantics at ρ = 0).

        Rows with a NaN signal (blown-up trials) get ρ = NaN and satisfied = False.
        """
        from ..numerics.robustness import robustness_at_start

        B = next(iter(signals.values())).shape[0] if signals else 1
        bad = np.zeros(B, dtype=bool)
        for s in signals.values():
            bad |= np.isnan(s).any(axis=1)
        sig = {p: np.where(bad[:, None], 0.0, signals[j]) for j, p in enumerate(self.preds)}
        rho = np.array(robustness_at_start(self.formula, times, sig, batch=B), dtype=np.float64)
        sat = rho > 0
        zero = (rho == 0) & ~bad
        if zero.any():
            boolean = {p: np.where((sig[p] > 0) if p.strict else (sig[p] >= 0), 1.0, -1.0)
                       for p in self.preds}
            bval = np.asarray(robustness_at_start(self.formula, times, boolean, batch=B))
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
