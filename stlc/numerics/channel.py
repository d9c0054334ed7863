"""The disturbance channel: where the disturbance enters the closed loop, and how it is measured.

A model may declare ``ẋ = f_cl(x) + B_d d`` with ``B_d ∈ ℝ^{n×m}`` (n states, m disturbance
inputs) and ``‖d(t)‖_p ≤ δ`` for ``p ∈ {2, ∞}``.  The default channel is the paper's
(Akella & Ames, §II): ``B_d = I`` and the 2-norm, kept on a fast path that computes exactly what
stlc computed before channels existed, so every result under the default is bit-identical.

Every bound that used ``‖d‖₂ ≤ δ`` in the state space needs one of two facts (``q`` the dual
exponent of ``p``: q = 2 for p = 2, q = 1 for p = ∞):

* **support** — for a row vector v, ``max_{‖d‖_p ≤ δ} v·B_d d = δ ‖B_dᵀ vᵀ‖_q`` (Hölder, with
  equality).  Where a proof only knows ``M ≥ |V|`` entrywise, ``|V B_d d|_i ≤ (M |B_d|)_i·|d|``
  and so ``≤ δ ‖(M |B_d|)_i‖_q`` (:meth:`Channel.support_of_magnitudes`, what a tube needs);
* **gain** — ``‖B_d d‖₂ ≤ g δ`` with ``g ≥ ‖B_d‖_{p→2}`` (:meth:`Channel.gain`): the largest
  singular value for p = 2, and ``‖(Σ_j |B_ij|)_i‖₂`` for p = ∞ (exact when m = 1 or the
  columns' sign patterns agree, an upper bound always).  A state-space bound δ_w on ``‖w‖₂``
  for ``w = B_d d`` then holds for every ``‖d‖_p ≤ δ_w / g``; a zero gain (``B_d = 0``) means
  the disturbance cannot act at all.

Every quantity returned is rounded upward (outward rounding of :mod:`stlc.numerics.interval`),
so it is a true upper bound of the real number it names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray

from ..errors import UsageError

__all__ = ["Channel", "NORMS", "MAX_INPUTS", "identity_channel"]

#: the norms a channel may use, as written in a model file (``norm: 2`` or ``norm: inf``)
NORMS = ("2", "inf")
#: at most this many disturbance inputs m (columns of B_d)
MAX_INPUTS = 64
#: relative margin on a computed largest singular value (LAPACK's error is ~ n·u·σ_max)
_SVD_MARGIN = 1e-12
_U = 2.0 ** -53


def _up(x):
    from . import interval as iv

    return iv.round_up(x)


def _sum_up(x, axis):
    """Σ of non-negative terms, rounded up; an exact zero stays zero (a sum of non-negative
    floats is zero only when every term is)."""
    from . import interval as iv

    x = np.asarray(x, dtype=np.float64)
    return np.where(np.all(x == 0.0, axis=axis), 0.0, iv.sum_up(x, axis))


def _prod_up(a, b):
    """a·b ≥ 0 rounded up, exactly zero where a factor is zero (never an underflowed zero)."""
    return np.where((a == 0.0) | (b == 0.0), 0.0, _up(a * b))


@dataclass(frozen=True)
class Channel:
    """``B_d`` (``matrix``, n rows of m entries, exact floats) and the norm ``"2"`` or ``"inf"``.

    ``default`` is True for the paper's channel (identity, 2-norm): then every helper takes the
    fast path that computes exactly what the code computed without channels."""

    matrix: tuple[tuple[float, ...], ...]
    norm: str = "2"
    default: bool = False

    def __post_init__(self) -> None:
        if self.norm not in NORMS:
            raise UsageError(f"unknown disturbance norm {self.norm!r}", hint="one of: 2, inf")
        B = np.array(self.matrix, dtype=float)
        if B.ndim != 2 or B.shape[0] < 1 or B.shape[1] < 1:
            raise UsageError("a disturbance matrix is n rows of m ≥ 1 numbers")
        if not np.all(np.isfinite(B)):
            raise UsageError("a disturbance matrix has finite entries only")
        if B.shape[1] > MAX_INPUTS:
            raise UsageError(f"a disturbance matrix has at most {MAX_INPUTS} columns, got {B.shape[1]}")
        if self.default and not (self.norm == "2" and B.shape[0] == B.shape[1]
                                 and np.array_equal(B, np.eye(B.shape[0]))):
            raise UsageError("only the identity with the 2-norm is the default channel")

    # ------------------------------------------------------------------ shape
    @property
    def n(self) -> int:
        return len(self.matrix)

    @property
    def m(self) -> int:
        return len(self.matrix[0])

    @property
    def B(self) -> NDArray[np.float64]:
        return np.array(self.matrix, dtype=np.float64)

    @property
    def identity(self) -> bool:
        """Is B_d the identity with the 2-norm (the paper's channel, written or defaulted)?"""
        return self.norm == "2" and self.n == self.m and bool(np.array_equal(self.B, np.eye(self.n)))

    @property
    def q(self) -> float:
        """The dual exponent: 2 for the 2-norm, 1 for the ∞-norm."""
        return 2.0 if self.norm == "2" else 1.0

    # ------------------------------------------------------------------ the disturbance itself
    def apply(self, D: NDArray[np.float64]) -> NDArray[np.float64]:
        """``B_d d`` for every row d of ``D`` (shape (..., m)) → (..., n).  The identity returns
        ``D`` itself (no copy, no rounding)."""
        if self.identity:
            return D
        D = np.asarray(D, dtype=np.float64)
        return D @ self.B.T

    def project(self, D: NDArray[np.float64], delta: float) -> NDArray[np.float64]:
        """Each row of ``D`` (..., m) moved into the closed p-ball of radius δ, exactly: the
        2-norm by :func:`stlc.numerics.disturbances.project_to_ball`, the ∞-norm by clipping
        each entry to [−δ, δ] (exact in floating point)."""
        if self.norm == "2":
            from .disturbances import project_to_ball

            return project_to_ball(D, delta)
        D = np.array(D, dtype=np.float64, copy=True)
        D = np.where(np.isfinite(D), D, 0.0)
        return np.clip(D, -float(delta), float(delta))

    def from_unit_2ball(self, D: NDArray[np.float64], delta: float) -> NDArray[np.float64]:
        """Map draws from the 2-ball of radius δ (rows of ``D``, (..., m)) onto the p-ball: the
        identity for the 2-norm, and for the ∞-norm the radial map ``d ↦ d ‖d‖₂/‖d‖_∞`` (a
        bijection of the 2-ball onto the ∞-ball that keeps directions and the ratio ‖d‖/δ), then
        clipped to δ so that rounding cannot leave the ball."""
        if self.norm == "2":
            return D
        D = np.asarray(D, dtype=np.float64)
        two = np.sqrt(np.add.reduce(D * D, axis=-1))
        inf = np.max(np.abs(D), axis=-1)
        with np.errstate(all="ignore"):
            s = np.where(inf > 0, two / np.where(inf > 0, inf, 1.0), 0.0)
        return np.clip(D * s[..., None], -float(delta), float(delta))

    def steepest(self, G: NDArray[np.float64], delta: float) -> NDArray[np.float64]:
        """The disturbance that pushes ``v·B_d d`` down fastest for each row v of ``G`` (N, n),
        i.e. ``argmin_{‖d‖_p ≤ δ} v·B_d d``: ``−δ g/‖g‖₂`` (2-norm) or ``−δ sign(g)`` (∞-norm)
        with ``g = B_dᵀvᵀ``; 0 where g = 0 or is not finite.  Returns (N, m), inside the ball."""
        G = np.asarray(G, dtype=np.float64)
        g = G if self.identity else G @ self.B
        with np.errstate(all="ignore"):
            if self.norm == "2":
                nrm = np.sqrt(np.add.reduce(g * g, axis=-1))
                ok = np.isfinite(nrm) & (nrm > 0.0)
                D = np.zeros(g.shape)
                D[ok] = -float(delta) * (g[ok] / nrm[ok, None])
            else:
                ok = np.all(np.isfinite(g), axis=-1)
                D = np.zeros(g.shape)
                D[ok] = -float(delta) * np.sign(g[ok])
        return self.project(D, delta)

    # ------------------------------------------------------------------ sound helpers
    def support(self, V: NDArray[np.float64]) -> NDArray[np.float64]:
        """``‖B_dᵀ vᵀ‖_q`` for every row v of ``V`` (..., n), rounded up: the largest value of
        ``v·B_d d`` over ``‖d‖_p ≤ 1``.  The default channel returns ``‖v‖₂`` computed as numpy
        does (the fast path, bit-identical to the code before channels)."""
        V = np.asarray(V, dtype=np.float64)
        if self.default:
            return np.sqrt(np.add.reduce(V * V, axis=-1))
        # g = V B_d in floating point, then |g_j| ≤ |fl(g_j)| + γ (|V||B_d|)_j with
        # γ = 2(n + 2)u ≥ γ_n (Higham, §3.1: any summation order of n products), rounded up
        g = V @ self.B
        err = self.support_bound_terms(np.abs(V))
        G = np.where(err == 0.0, np.abs(g), _up(np.abs(g) + _up(err * (2.0 * (self.n + 2) * _U))))
        if self.norm == "2":
            r = np.sqrt(_sum_up(_prod_up(G, G), -1))
            return np.where(r == 0.0, 0.0, _up(r))
        return _sum_up(G, -1)

    def support_bound_terms(self, M: NDArray[np.float64]) -> NDArray[np.float64]:
        """``M |B_d|`` per row (..., m), every product and partial sum rounded up (exact zeros
        kept)."""
        return _sum_up(_prod_up(np.asarray(M, dtype=np.float64)[..., :, None], np.abs(self.B)), -2)

    def support_of_magnitudes(self, M: NDArray[np.float64]) -> NDArray[np.float64]:
        """An upper bound of ``‖B_dᵀ vᵀ‖_q`` over every row v with ``|v| ≤ M`` entrywise (rows of
        ``M``, shape (..., n)): ``‖M |B_d|‖_q`` per row, rounded up.  For a tube with
        ``U_m ≥ |e^{Aτ}|``, ``|(e^{Aτ} B_d d)_i| ≤ δ · support_of_magnitudes(U_m)[i]``."""
        P = self.support_bound_terms(M)
        if self.norm == "2":
            r = np.sqrt(_sum_up(_prod_up(P, P), -1))
            return np.where(r == 0.0, 0.0, _up(r))
        return _sum_up(P, -1)

    def gain(self) -> float:
        """An upper bound of ``‖B_d‖_{p→2} = max_{‖d‖_p ≤ 1} ‖B_d d‖₂`` (1 for the default).

        2-norm: the largest singular value σ₁, computed by LAPACK and enlarged by the relative
        margin 1e-12 (its backward error is a few n·u·σ₁), and never above the Frobenius norm
        rounded up (a bound that needs no trust in LAPACK).  ∞-norm: ``‖B_d d‖₂ ≤ ‖|B_d|·1‖₂``."""
        if self.default or self.identity:
            return 1.0
        absB = np.abs(self.B)
        if not absB.any():
            return 0.0
        if self.norm == "inf":
            row = _sum_up(absB, 1)
            return float(_up(np.sqrt(_sum_up(_up(row * row), 0))))
        fro = float(_up(np.sqrt(_sum_up(_up(absB * absB).ravel(), 0))))
        sig = float(np.linalg.svd(self.B, compute_uv=False)[0])
        sig = float(_up(sig * (1.0 + _SVD_MARGIN) + 4.0 * _U * fro))
        return min(sig, fro) if math.isfinite(sig) else fro

    # ------------------------------------------------------------------ text and JSON
    def to_json(self) -> dict[str, Any]:
        return {"matrix": [[float(v) for v in row] for row in self.matrix], "norm": self.norm,
                "default": bool(self.default)}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "Channel":
        return cls(tuple(tuple(float(v) for v in r) for r in d["matrix"]), str(d.get("norm", "2")),
                   bool(d.get("default", False)))

    def describe(self) -> str:
        """One line for people: ``d enters every state (B_d = I), ‖d‖₂ ≤ δ`` or the matrix."""
        nm = "‖d‖₂" if self.norm == "2" else "‖d‖∞"
        if self.identity:
            return f"d enters every state (B_d = I), {nm} ≤ δ" + (" (the default)" if self.default else "")
        rows = "; ".join(" ".join(f"{v:g}" for v in r) for r in self.matrix)
        return f"ẋ = f_cl(x) + B_d d with B_d = [{rows}] ({self.n}×{self.m}), {nm} ≤ δ"


def identity_channel(n: int) -> Channel:
    """The paper's channel for n states: B_d = I, the 2-norm, marked as the default."""
    return Channel(tuple(tuple(1.0 if i == j else 0.0 for j in range(n)) for i in range(n)), "2", True)
