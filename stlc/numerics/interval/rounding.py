"""Outward rounding: a float on the far side of a round-to-nearest result.

IEEE 754 round-to-nearest gives ``fl(a ∘ b)`` within half an ulp of the exact ``a ∘ b`` for
``+ − × /`` and ``sqrt``, so

    round_down(fl(a ∘ b)) ≤ a ∘ b ≤ round_up(fl(a ∘ b)),

including on overflow (``fl = ±inf``) and underflow.  Every interval operation of this package
follows each such operation by one of these steps.  The functions are elementwise on float64
arrays (or floats) and never move a value inwards:

* :func:`round_up` / :func:`round_down` — at least one ulp outwards (``≥ nextafter(x, +∞)``,
  ``≤ nextafter(x, −∞)``), by arithmetic rather than ``numpy.nextafter`` (seven times slower);
  at most one ulp further than ``nextafter``.
* :func:`round_up_ulps` / :func:`round_down_ulps` — exactly ``k`` ulps outwards (``k`` steps of
  ``nextafter``), for the results of libm functions that are accurate to a few ulps but not
  correctly rounded (:data:`LIBM_ULPS` by default).
* :func:`sum_up` — a sum along an axis with every partial sum rounded up: an upper bound of the
  exact sum of the floats.

These are the package's public rounding helpers; the names ``_up``, ``_dn``, ``_up_k``,
``_dn_k`` and ``_sum_up`` are kept as aliases for older callers.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["LIBM_ULPS", "round_up", "round_down", "round_up_ulps", "round_down_ulps", "sum_up"]

#: ulps by which results of exp, log, sin, cos, tan, tanh, atan2 and non-integer power are
#: widened (twice the worst documented float64 error of numpy / glibc; see the package docstring)
LIBM_ULPS = 4

_INF = np.inf
_EPS = 2.0 ** -52          # ≥ ulp(x)/|x| for every normal x
_ETA = 2.0 ** -1074        # the smallest subnormal: the ulp of every subnormal and of 0
_MAX = float(np.finfo(np.float64).max)


def round_up(x):
    """A float ≥ the successor of x (≥ ``nextafter(x, +∞)``), seven times faster than nextafter.

    ``x + (|x|·2⁻⁵² + 2⁻¹⁰⁷⁴)``: for normal x the step ``|x|·2⁻⁵²`` is at least ulp(x) (the
    product by a power of two rounds to a value ≥ ulp(x), which is representable), for zero and
    subnormal x the added 2⁻¹⁰⁷⁴ is the ulp; so the exact sum is at least the next float above
    x, and round-to-nearest, being monotone, keeps it there.  It may land one ulp further (a
    looser bound, never a wrong one).  +∞ stays +∞, overflow gives +∞, and −∞ (where the sum is
    NaN) becomes −max, exactly as ``nextafter`` does.  NaN stays NaN.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        y = x + (np.abs(x) * _EPS + _ETA)
    if np.isnan(y).any():
        y = np.where(x == -_INF, -_MAX, y)
    return y


def round_down(x):
    """A float ≤ the predecessor of x: ``−round_up(−x)`` (see :func:`round_up`)."""
    with np.errstate(over="ignore", invalid="ignore"):
        y = x - (np.abs(x) * _EPS + _ETA)
    if np.isnan(y).any():
        y = np.where(x == _INF, _MAX, y)
    return y


def round_down_ulps(x, k: int = LIBM_ULPS):
    """x moved exactly ``k`` floats towards −∞ (``k`` steps of ``nextafter``; −∞ stays −∞).

    For a libm result ``fl(g(a))`` accurate to ``k`` ulps, ``round_down_ulps(fl(g(a))) ≤ g(a)``.
    """
    for _ in range(k):
        x = np.nextafter(x, -_INF)
    return x


def round_up_ulps(x, k: int = LIBM_ULPS):
    """x moved exactly ``k`` floats towards +∞ (see :func:`round_down_ulps`)."""
    for _ in range(k):
        x = np.nextafter(x, _INF)
    return x


def sum_up(x: NDArray, axis: int) -> NDArray:
    """Σ along an axis with every partial sum rounded up (an upper bound of the exact sum).

    ``acc₁ = x₁``, ``acc_j = round_up(acc_{j−1} + x_j)``: by induction ``acc_j ≥ Σ_{i≤j} x_i``
    (exact, of the floats given).  The axis must not be empty.
    """
    x = np.moveaxis(x, axis, -1)
    acc = x[..., 0]
    for j in range(1, x.shape[-1]):
        acc = round_up(acc + x[..., j])
    return acc


# the private names certify used before the package had public ones (kept as aliases)
_up = round_up
_dn = round_down
_up_k = round_up_ulps
_dn_k = round_down_ulps
_sum_up = sum_up
