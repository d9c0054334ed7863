"""Regions a certificate can hold on, and their symbolic barriers.

* the domain box X = {lo ≤ x ≤ hi};
* a Lyapunov ellipsoid E_c = {x : (x − x*)ᵀ P (x − x*) ≤ c} of the controller's P.

Both are convex, which the deviation lemmas need: a segment between two points of the region
stays in it.  Barriers are IR expressions, so that the interval layer can bound them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..spec import ir
from ..task import Box


def _num(v: float) -> ir.Expr:
    return ir.Num(float(v))


def _dx(name: str, c: float) -> ir.Expr:
    return ir.Var(name) if c == 0.0 else ir.BinOp("-", ir.Var(name), _num(c))


@dataclass(frozen=True)
class Ellipsoid:
    """E_c = {x : (x − centre)ᵀ P (x − centre) ≤ c}."""

    names: tuple[str, ...]
    P: NDArray[np.float64]
    centre: NDArray[np.float64]
    c: float

    def value(self, X: NDArray) -> NDArray:
        D = np.atleast_2d(X) - self.centre
        return np.einsum("ni,ij,nj->n", D, self.P, D)

    def contains(self, X: NDArray) -> NDArray[np.bool_]:
        return self.value(X) <= self.c

    def quad_expr(self) -> ir.Expr:
        """(x − x*)ᵀ P (x − x*) = ‖Lᵀ(x − x*)‖² with P = L Lᵀ, as IR.

        Written as a sum of squares of linear forms, each variable appears once per square, so
        interval evaluation encloses every square exactly: the naive form Σ P_ij x_i x_j would
        overestimate badly when P has large off-diagonal entries.
        """
        _, forms = self._linear_forms()
        out: ir.Expr | None = None
        for lin in forms:
            if isinstance(lin, ir.Num) and lin.value == 0.0:
                continue
            sq = ir.BinOp("^", lin, _num(2.0))
            out = sq if out is None else ir.BinOp("+", out, sq)
        return out if out is not None else _num(0.0)

    def _linear_forms(self) -> tuple[NDArray, list[ir.Expr]]:
        L = np.linalg.cholesky(self.P)
        n = len(self.names)
        d = [_dx(nm, float(self.centre[i])) for i, nm in enumerate(self.names)]
        forms = []
        for i in range(n):
            lin: ir.Expr = _num(0.0)
            for j in range(n):
                coef = float(L[j, i])
                if coef != 0.0:
                    t = ir.BinOp("*", _num(coef), d[j])
                    lin = t if (isinstance(lin, ir.Num) and lin.value == 0.0) else ir.BinOp("+", lin, t)
            forms.append(lin)
        return L, forms

    def barrier(self) -> tuple[ir.Expr, tuple[ir.Expr, ...]]:
        """h_E = c − ‖Lᵀ(x − x*)‖² and its exact gradient ∇h_E = −2 L (Lᵀ(x − x*)), as IR.

        Both come from the same float factor L, so the gradient is the derivative of this h_E
        exactly (as real functions), whatever the rounding in the Cholesky factorisation.
        """
        h = ir.BinOp("-", _num(self.c), self.quad_expr())
        L, forms = self._linear_forms()
        n = len(self.names)
        grad = []
        for j in range(n):
            acc: ir.Expr | None = None
            for i in range(n):
                coef = -2.0 * float(L[j, i])
                if coef == 0.0:
                    continue
                t = ir.BinOp("*", _num(coef), forms[i])
                acc = t if acc is None else ir.BinOp("+", acc, t)
            grad.append(acc if acc is not None else _num(0.0))
        return h, tuple(grad)

    def bounding_box(self) -> tuple[NDArray, NDArray]:
        """The smallest box containing E: centre ± sqrt(c (P⁻¹)_ii)."""
        r = np.sqrt(self.c * np.diag(np.linalg.inv(self.P)))
        return self.centre - r, self.centre + r

    def describe(self) -> dict:
        return {"type": "lyapunov ellipsoid", "c": self.c, "centre": self.centre.tolist(),
                "P": self.P.tolist(), "text": f"(x - x*)ᵀ P (x - x*) <= {self.c:.6g}"}


def c_max_in_box(P: NDArray, centre: NDArray, box: Box) -> float:
    """The largest c with E_c ⊆ box: min_i (distance to face_i)² / (P⁻¹)_ii."""
    Pinv_diag = np.diag(np.linalg.inv(P))
    d = np.minimum(box.hi - centre, centre - box.lo)
    if np.any(d <= 0):
        return 0.0
    return float(np.min(d ** 2 / Pinv_diag))


def c_min_containing(P: NDArray, centre: NDArray, box: Box) -> float:
    """The smallest c with box ⊆ E_c: the max of the convex quadratic is at a vertex."""
    n = len(box.lo)
    if n > 16:
        # 2^n vertices is too many; fall back to the sound bound via |x - x*| per coordinate
        r = np.maximum(np.abs(box.hi - centre), np.abs(box.lo - centre))
        return float(r @ np.abs(P) @ r)
    V = box.vertices(limit=16)
    D = V - centre
    return float(np.max(np.einsum("ni,ij,nj->n", D, P, D)))


def face_barriers(box: Box) -> list[tuple[str, ir.Expr, tuple[ir.Expr, ...]]]:
    """The domain's faces as barriers h = hi_i − x_i and h = x_i − lo_i, with their gradients."""
    out = []
    n = len(box.names)
    for i, nm in enumerate(box.names):
        e = [ir.Num(0.0)] * n
        up = list(e)
        up[i] = ir.Num(-1.0)
        dn = list(e)
        dn[i] = ir.Num(1.0)
        out.append((f"{nm} <= {box.hi[i]:g}", ir.BinOp("-", _num(box.hi[i]), ir.Var(nm)), tuple(up)))
        out.append((f"{nm} >= {box.lo[i]:g}", ir.BinOp("-", ir.Var(nm), _num(box.lo[i])), tuple(dn)))
    return out
