"""Sound interval arithmetic over the expression IR, vectorised over many boxes.

Every "max over a region" that feeds a certificate (issue 6, "Sound maxima by interval
arithmetic": L_f, μ, ‖∇h‖, the δ⁰ objective) must be a true upper bound.  This module gives

* :class:`Interval` — a pair ``(lo, hi)`` of float64 arrays of one (broadcast) shape ``(M,)``;
  box ``m`` is ``[lo[m], hi[m]]``.  The interval operations ``iadd``, ``imul``, ``isin``, …
  take and return intervals;
* :func:`eval_interval` / :func:`eval_interval_checked` / :func:`compile_interval` — an
  enclosure of an :mod:`stlc.spec.ir` expression over many boxes at once (an explicit
  instruction list, no recursion, common subexpressions evaluated once);
* :func:`bound_max`, :func:`bound_min`, :func:`bound_max_fn`, :func:`bound_min_fn` — branch and
  bound: a sound bound on ``max_{x ∈ B} f(x)`` refined until it is within ``tol`` of a value
  attained at a sampled point;
* :func:`imatmul`, :func:`norm2_upper`, :func:`lognorm_upper` — interval matrices: sound upper
  bounds on ``max_{J ∈ [J]} ‖J‖₂`` and ``max_{J ∈ [J]} μ_P(J)``.

Enclosure property
------------------
For an expression ``f`` and a box ``B``, ``eval_interval`` returns ``[lo, hi]`` with

    f(x) ∈ [lo, hi]   for every x ∈ B at which f is defined (every sub-operation is in its domain).

:func:`eval_interval_checked` also returns ``ok``: ``ok[m]`` is True only if every operation is
defined on the *whole* box ``m`` (no sqrt/log/real power of a possibly negative number, no
division by an interval containing 0, no tan pole, no atan2 at the origin).  Where an argument
box leaves a domain only in part, the enclosure is of the part inside the domain (``sqrt`` of
``[-1, 4]`` is ``[0, 2]``); where it lies wholly outside, the value is ``[-inf, inf]``.  ``ok``
is conservative: a box flagged because of overestimation becomes ok when bisected, a box that
really leaves the domain never does.  A caller maps ``ok == False`` to "not certified"; with
``strict=True`` the evaluator raises :class:`IntervalDomainError` instead.

Rounding (what is rigorous and what relies on libm accuracy)
------------------------------------------------------------
IEEE 754 round-to-nearest gives ``fl(a ∘ b)`` within half an ulp of ``a ∘ b`` for ``+ − × /``
and ``sqrt``, so ``nextafter(fl(a∘b), −∞) ≤ a∘b ≤ nextafter(fl(a∘b), +∞)``, including on
overflow (``fl = ±inf``) and underflow.  Every such operation is followed by one step outwards
(:func:`_up` / :func:`_dn`: at least one ulp, computed with arithmetic instead of
``numpy.nextafter``, which is seven times slower).  Negation, ``abs``, ``min``, ``max`` and comparisons are exact.
Integer powers use repeated squaring with outward rounding at each product (rigorous).
Constants: a :class:`~stlc.spec.ir.Num` is the point interval of its float (the value the point
evaluator uses), except ``Num(math.pi)``, which is widened to ``[fl(π), fl(π)⁺]`` so that it
contains the real π; constant subtrees are folded at compile time with the same operations.

``exp log sin cos tan tanh atan2`` and non-integer ``^`` (numpy ``power``) are not correctly
rounded.  NumPy's own accuracy tests (``numpy/_core/tests/data/umath-validation-set-*.csv``)
demand ≤ 1 ulp against the correctly rounded value for float64 ``exp log sin cos tan`` and
≤ 2 ulp for ``tanh``; the GNU C Library manual ("Known Maximum Errors in Math Functions") lists
≤ 1–2 ulp for these on x86_64.  We widen their results by :data:`LIBM_ULPS` ``= 4`` ulps each
way: twice the worst documented error, which also covers the factor 2 of an ulp measured at
the computed instead of the true value near a power of two.  The results are then clamped to
the function's true range (``[-1, 1]`` for sin, cos, tanh, ``[0, ∞)`` for exp, ``[-π, π]`` for
atan2).  ``tests/test_interval.py`` measures the error of these functions on this machine
against mpmath and fails if it exceeds 2 ulp, so a less accurate libm is caught.  The critical
points of sin/cos/tan (multiples of π/2) are located with an outward enclosure of ``x/π`` (π
itself enclosed by ``[fl(π), fl(π)⁺]``), so a critical point is never missed; arguments with
``|x/π| ≥ 2⁵²`` get the full range.  Everything else in this module, including the matrix
bounds, uses only correctly rounded operations with outward rounding; so the bounds are
rigorous given (a) IEEE round-to-nearest (numpy's default; no flush-to-zero) and (b) the
≤ 4 ulp accuracy of the seven libm functions above.

The matrix bounds are documented on :func:`norm2_upper` and :func:`lognorm_upper`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping, NamedTuple, Sequence, Union

import numpy as np
from numpy.typing import NDArray

from ..errors import UsageError, did_you_mean
from ..spec import ir

__all__ = [
    "LIBM_ULPS", "Interval", "IntervalResult", "IntervalDomainError", "IntervalProgram",
    "compile_interval", "eval_interval", "eval_interval_checked",
    "iadd", "isub", "ineg", "imul", "idiv", "isqr", "ipow_int", "ipow", "isqrt", "iexp",
    "ilog", "isin", "icos", "itan", "itanh", "iatan2", "iabs", "imin", "imax", "inorm",
    "BoundResult", "MinBoundResult", "bound_max", "bound_min", "bound_max_fn", "bound_min_fn",
    "imatmul", "frobenius_upper", "norm2_upper", "norm2_lower", "LogNormBound", "lognorm_upper",
    "interval_matrix", "expm_enclosure",
]

#: ulps by which results of exp, log, sin, cos, tan, tanh, atan2 and non-integer power are
#: widened (twice the worst documented float64 error of numpy / glibc; see the module docstring)
LIBM_ULPS = 4

_INF = np.inf
_PI_LO = math.pi                       # fl(π) < π
_PI_HI = math.nextafter(math.pi, math.inf)  # > π
_BIG = 2.0**52                         # beyond this, x/π has no reliable fractional part
_MAX_INT_POW = 2**31


class IntervalDomainError(ArithmeticError):
    """An operation may be applied outside its domain on some box (strict mode only).

    ``fn`` names the first offending operation, ``count`` how many boxes were affected.
    Callers map it to "not certified"; it is not an input error.
    """

    def __init__(self, fn: str, count: int) -> None:
        super().__init__(f"'{fn}' may leave its domain on {count} box(es)")
        self.fn = fn
        self.count = count


class Interval(NamedTuple):
    """Boxes ``[lo[m], hi[m]]``: two float64 arrays of one broadcast shape (``lo ≤ hi``)."""

    lo: NDArray[np.float64]
    hi: NDArray[np.float64]

    @property
    def mid(self) -> NDArray[np.float64]:
        """A float inside each box (not rounded: use for sampling only)."""
        with np.errstate(all="ignore"):
            m = 0.5 * self.lo + 0.5 * self.hi
        return np.clip(np.where(np.isfinite(m), m, np.where(np.isfinite(self.lo), self.lo, self.hi)),
                       self.lo, self.hi)

    @property
    def width(self) -> NDArray[np.float64]:
        return self.hi - self.lo

    def contains(self, x: NDArray | float) -> NDArray[np.bool_]:
        return (self.lo <= x) & (x <= self.hi)


@dataclass(frozen=True)
class IntervalResult:
    """An enclosure ``[lo, hi]`` and ``ok`` (every operation defined on the whole box)."""

    lo: NDArray[np.float64]
    hi: NDArray[np.float64]
    ok: NDArray[np.bool_]

    def __iter__(self):  # (lo, hi) unpacking, like eval_interval's result
        return iter((self.lo, self.hi))


# --------------------------------------------------------------------------- rounding


_RIGOROUS_SAMPLES = 64   # centres per branch-and-bound step evaluated rigorously for pruning
_EPS = 2.0 ** -52          # ≥ ulp(x)/|x| for every normal x
_ETA = 2.0 ** -1074        # the smallest subnormal: the ulp of every subnormal and of 0
_MAX = float(np.finfo(np.float64).max)


def _up(x):
    """A float ≥ the successor of x (≥ ``nextafter(x, +∞)``), seven times faster than nextafter.

    ``x + (|x|·2⁻⁵² + 2⁻¹⁰⁷⁴)``: for normal x the step ``|x|·2⁻⁵²`` is at least ulp(x) (the
    product by a power of two rounds to a value ≥ ulp(x), which is representable), for zero and
    subnormal x the added 2⁻¹⁰⁷⁴ is the ulp; so the exact sum is at least the next float above
    x, and round-to-nearest, being monotone, keeps it there.  It may land one ulp further (a
    looser bound, never a wrong one).  +∞ stays +∞, overflow gives +∞, and −∞ (where the sum is
    NaN) becomes −max, exactly as ``nextafter`` does.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        y = x + (np.abs(x) * _EPS + _ETA)
    if np.isnan(y).any():
        y = np.where(x == -_INF, -_MAX, y)
    return y


def _dn(x):
    """A float ≤ the predecessor of x: ``−_up(−x)`` (see :func:`_up`)."""
    with np.errstate(over="ignore", invalid="ignore"):
        y = x - (np.abs(x) * _EPS + _ETA)
    if np.isnan(y).any():
        y = np.where(x == _INF, _MAX, y)
    return y


def _dn_k(x, k: int = LIBM_ULPS):
    for _ in range(k):
        x = np.nextafter(x, -_INF)
    return x


def _up_k(x, k: int = LIBM_ULPS):
    for _ in range(k):
        x = np.nextafter(x, _INF)
    return x


class _Dom:
    """Accumulates the per-box "an operation may leave its domain" flag."""

    __slots__ = ("bad", "first")

    def __init__(self) -> None:
        self.bad: NDArray[np.bool_] | bool = False
        self.first: str | None = None

    def flag(self, fn: str, mask) -> None:
        mask = np.asarray(mask)
        if mask.any():
            if self.first is None:
                self.first = fn
            self.bad = self.bad | mask


def _flag(dom: _Dom | None, fn: str, mask) -> None:
    if dom is not None:
        dom.flag(fn, mask)


def _as_interval(x) -> Interval:
    if isinstance(x, tuple):
        return Interval(np.asarray(x[0], dtype=np.float64), np.asarray(x[1], dtype=np.float64))
    a = np.asarray(x, dtype=np.float64)
    return Interval(a, a)


# --------------------------------------------------------------------------- elementary operations


def ineg(a: Interval) -> Interval:
    """−[a, b] = [−b, −a] (exact)."""
    return Interval(-a.hi, -a.lo)


def iadd(a: Interval, b: Interval) -> Interval:
    """[a] + [b] = [a.lo + b.lo, a.hi + b.hi], rounded outwards."""
    return Interval(_dn(a.lo + b.lo), _up(a.hi + b.hi))


def isub(a: Interval, b: Interval) -> Interval:
    """[a] − [b] = [a.lo − b.hi, a.hi − b.lo], rounded outwards."""
    return Interval(_dn(a.lo - b.hi), _up(a.hi - b.lo))


def imul(a: Interval, b: Interval) -> Interval:
    """[a]·[b] = [min, max] of the four endpoint products, rounded outwards.

    ``0 · ∞`` is NaN in IEEE but 0 for the reals an unbounded interval stands for: ``fmin`` /
    ``fmax`` skip such NaN products (another product then carries the sign of the bound), and a
    result that is NaN only because every product was ``0 · ∞`` is 0.  A point operand (``lo is
    hi``) takes a cheaper path with the same result.
    """
    with np.errstate(invalid="ignore", over="ignore"):
        if a.lo is a.hi and b.lo is b.hi:
            p = a.lo * b.lo
            lo = hi = p
        elif a.lo is a.hi or b.lo is b.hi:
            c, iv_ = (a.lo, b) if a.lo is a.hi else (b.lo, a)
            p1 = c * iv_.lo
            p2 = c * iv_.hi
            lo = np.fmin(p1, p2)
            hi = np.fmax(p1, p2)
        else:
            p1 = a.lo * b.lo
            p2 = a.lo * b.hi
            p3 = a.hi * b.lo
            p4 = a.hi * b.hi
            lo = np.fmin(np.fmin(p1, p2), np.fmin(p3, p4))
            hi = np.fmax(np.fmax(p1, p2), np.fmax(p3, p4))
    if np.isnan(lo).any():
        lo = np.where(np.isnan(lo), 0.0, lo)
    if hi is not lo and np.isnan(hi).any():
        hi = np.where(np.isnan(hi), 0.0, hi)
    return Interval(_dn(lo), _up(hi))


def _scale(a: Interval, c: float) -> Interval:
    """c·[a] for a float c (one product per end)."""
    with np.errstate(invalid="ignore", over="ignore"):
        if c >= 0:
            lo, hi = a.lo * c, a.hi * c
        else:
            lo, hi = a.hi * c, a.lo * c
    if c == 0:
        return Interval(np.zeros_like(lo), np.zeros_like(hi))
    return Interval(_dn(lo), _up(hi))


def isqr(a: Interval) -> Interval:
    """[a]² = [0, max(a.lo², a.hi²)] when 0 ∈ [a], else the squares of the ends, ordered."""
    with np.errstate(over="ignore"):
        l2 = a.lo * a.lo
        h2 = a.hi * a.hi
    lo = np.where(a.lo > 0, l2, np.where(a.hi < 0, h2, 0.0))
    hi = np.fmax(l2, h2)
    return Interval(np.maximum(_dn(lo), 0.0), _up(hi))


def _recip_onesided(b: Interval) -> Interval:
    """1/[b] over the nonzero part of a [b] with one end exactly 0 (the other end nonzero)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        pos = b.lo == 0  # [0, h]: 1/[b] = [1/h, ∞)
        lo = np.where(pos, _dn(1.0 / b.hi), -_INF)
        hi = np.where(pos, _INF, _up(1.0 / b.lo))
    return Interval(lo, hi)


def idiv(a: Interval, b: Interval, dom: _Dom | None = None) -> Interval:
    """[a]/[b]: the four endpoint quotients when 0 ∉ [b]; [a]·(1/[b]) over the nonzero part
    when one end of [b] is exactly 0; ``[-inf, inf]`` when [b] straddles 0.  Any [b] ∋ 0 is
    flagged (division by zero is possible)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        q1 = a.lo / b.lo
        q2 = a.lo / b.hi
        q3 = a.hi / b.lo
        q4 = a.hi / b.hi
        lo = _dn(np.fmin(np.fmin(q1, q2), np.fmin(q3, q4)))
        hi = _up(np.fmax(np.fmax(q1, q2), np.fmax(q3, q4)))
    has0 = (b.lo <= 0) & (b.hi >= 0)
    if np.any(has0):
        _flag(dom, "/", has0)
        onesided = has0 & ((b.lo == 0) != (b.hi == 0))
        if np.any(onesided):
            r = imul(a, _recip_onesided(b))
            lo = np.where(onesided, r.lo, lo)
            hi = np.where(onesided, r.hi, hi)
        full = has0 & ~onesided
        lo = np.where(full, -_INF, lo)
        hi = np.where(full, _INF, hi)
    lo = np.where(np.isnan(lo), -_INF, lo)
    hi = np.where(np.isnan(hi), _INF, hi)
    return Interval(lo, hi)


def _pow_nonneg(x, n: int, up: bool):
    """x**n for x ≥ 0 and n ≥ 1 by repeated squaring, each product rounded up (or down)."""
    rnd = _up if up else _dn
    result = None
    base = x
    with np.errstate(over="ignore"):
        while True:
            if n & 1:
                result = base if result is None else rnd(result * base)
            n >>= 1
            if not n:
                break
            base = rnd(base * base)
    out = np.maximum(result, 0.0)
    return out


def ipow_int(a: Interval, n: int, dom: _Dom | None = None) -> Interval:
    """[a]ⁿ for an integer n: even n uses the magnitude interval (so [-1, 2]² = [0, 4]), odd n
    is monotone, n < 0 is 1/[a]^|n|, n = 0 is 1.  Rigorous (products only)."""
    if n == 0:
        return Interval(np.ones_like(a.lo), np.ones_like(a.hi))
    if abs(n) > _MAX_INT_POW:
        raise UsageError(f"integer exponent {n} is too large for interval evaluation",
                         hint=f"use an exponent of magnitude at most {_MAX_INT_POW}")
    m = abs(n)
    if m == 1:
        r = a
    elif m % 2 == 0:
        if m == 2:
            r = isqr(a)
        else:
            al, ah = np.abs(a.lo), np.abs(a.hi)
            straddle = (a.lo < 0) & (a.hi > 0)
            mlo = np.where(straddle, 0.0, np.minimum(al, ah))
            mhi = np.maximum(al, ah)
            r = Interval(_pow_nonneg(mlo, m, False), _pow_nonneg(mhi, m, True))
    else:
        al, ah = np.abs(a.lo), np.abs(a.hi)
        lo = np.where(a.lo < 0, -_pow_nonneg(al, m, True), _pow_nonneg(al, m, False))
        hi = np.where(a.hi < 0, -_pow_nonneg(ah, m, False), _pow_nonneg(ah, m, True))
        r = Interval(lo, hi)
    if n < 0:
        one = Interval(np.ones(()), np.ones(()))
        return idiv(one, r, dom)
    return r


def isqrt(a: Interval, dom: _Dom | None = None) -> Interval:
    """√[a] on [a] ∩ [0, ∞) (flagged where a.lo < 0; ``[-inf, inf]`` where a.hi < 0)."""
    neg = a.lo < 0
    _flag(dom, "sqrt", neg)
    with np.errstate(invalid="ignore"):
        lo = np.maximum(_dn(np.sqrt(np.maximum(a.lo, 0.0))), 0.0)
        hi = _up(np.sqrt(a.hi))
    out = a.hi < 0
    return Interval(np.where(out, -_INF, lo), np.where(out, _INF, hi))


def iexp(a: Interval) -> Interval:
    """exp[a] = [exp a.lo, exp a.hi] widened by LIBM_ULPS, lo ≥ 0."""
    with np.errstate(over="ignore"):
        lo = np.maximum(_dn_k(np.exp(a.lo)), 0.0)
        hi = _up_k(np.exp(a.hi))
    return Interval(lo, hi)


def ilog(a: Interval, dom: _Dom | None = None) -> Interval:
    """log[a] on [a] ∩ (0, ∞): lo = −∞ when a.lo ≤ 0 (flagged); ``[-inf, inf]`` when a.hi ≤ 0."""
    nonpos = a.lo <= 0
    _flag(dom, "log", nonpos)
    with np.errstate(divide="ignore", invalid="ignore"):
        lo = np.where(nonpos, -_INF, _dn_k(np.log(np.where(nonpos, 1.0, a.lo))))
        hi = _up_k(np.log(a.hi))
    out = a.hi <= 0
    return Interval(np.where(out, -_INF, lo), np.where(out, _INF, hi))


def _over_pi(a: Interval, shift: float) -> Interval:
    """An outward enclosure of {x/π − shift : x ∈ [a]} (π ∈ [fl(π), fl(π)⁺])."""
    with np.errstate(invalid="ignore", over="ignore"):
        tlo = _dn(np.where(a.lo >= 0, a.lo / _PI_HI, a.lo / _PI_LO))
        thi = _up(np.where(a.hi >= 0, a.hi / _PI_LO, a.hi / _PI_HI))
        if shift:
            tlo = _dn(tlo - shift)
            thi = _up(thi - shift)
    return Interval(tlo, thi)


def _extrema_flags(t: Interval):
    """(contains an even integer, contains an odd integer, too big/unbounded) for [t]."""
    big = ~((np.abs(t.lo) < _BIG) & (np.abs(t.hi) < _BIG))
    tl = np.where(big, 0.0, t.lo)
    th = np.where(big, 0.0, t.hi)
    klo = np.ceil(tl)
    khi = np.floor(th)
    count = khi - klo + 1
    even_lo = np.mod(klo, 2.0) == 0
    has_even = (count >= 2) | ((count == 1) & even_lo)
    has_odd = (count >= 2) | ((count == 1) & ~even_lo)
    return has_even, has_odd, big


def _periodic(a: Interval, fn, shift: float) -> Interval:
    """sin or cos: endpoint values widened, then ±1 where the interval holds a critical point.

    cos has its maxima at x/π = 2k and minima at x/π = 2k + 1; sin(x) = cos(x − π/2), so its
    critical points are where x/π − 1/2 is an integer (even: max, odd: min).
    """
    t = _over_pi(a, shift)
    has_even, has_odd, big = _extrema_flags(t)
    with np.errstate(invalid="ignore"):
        v1 = fn(a.lo)
        v2 = fn(a.hi)
    lo = _dn_k(np.fmin(v1, v2))
    hi = _up_k(np.fmax(v1, v2))
    lo = np.where(has_odd | big, -1.0, np.maximum(lo, -1.0))
    hi = np.where(has_even | big, 1.0, np.minimum(hi, 1.0))
    return Interval(lo, hi)


def icos(a: Interval) -> Interval:
    """cos[a]; [-1, 1] when the width is ≥ 2π."""
    return _periodic(a, np.cos, 0.0)


def isin(a: Interval) -> Interval:
    """sin[a]; [-1, 1] when the width is ≥ 2π."""
    return _periodic(a, np.sin, 0.5)


def itan(a: Interval, dom: _Dom | None = None) -> Interval:
    """tan[a]: increasing between poles (x = π/2 + kπ); ``[-inf, inf]`` (flagged) over a pole."""
    t = _over_pi(a, 0.5)
    has_even, has_odd, big = _extrema_flags(t)
    pole = has_even | has_odd | big
    _flag(dom, "tan", pole)
    with np.errstate(invalid="ignore"):
        lo = _dn_k(np.tan(a.lo))
        hi = _up_k(np.tan(a.hi))
    return Interval(np.where(pole, -_INF, lo), np.where(pole, _INF, hi))


def itanh(a: Interval) -> Interval:
    """tanh[a] (increasing), widened, within [-1, 1]."""
    lo = np.maximum(_dn_k(np.tanh(a.lo)), -1.0)
    hi = np.minimum(_up_k(np.tanh(a.hi)), 1.0)
    return Interval(lo, hi)


def iatan2(y: Interval, x: Interval, dom: _Dom | None = None) -> Interval:
    """atan2([y], [x]) ⊆ [-π, π].

    The angle jumps across the cut {y = 0, x < 0}: a box that meets it (x.lo < 0 and
    0 ∈ [y]) gets the full range [-π, π].  Otherwise the box lies in a region where the angle is
    continuous and, the box being convex and not containing the origin in its interior, the
    extreme angles are at corners.  A box containing the origin is flagged (atan2(0, 0) is
    undefined) and gets the full range.  Signed zeros are made +0 first.
    """
    ylo, yhi = y.lo + 0.0, y.hi + 0.0
    xlo, xhi = x.lo + 0.0, x.hi + 0.0
    yzero = (ylo <= 0) & (yhi >= 0)
    origin = yzero & (xlo <= 0) & (xhi >= 0)
    _flag(dom, "atan2", origin)
    full = (yzero & (xlo < 0)) | origin
    with np.errstate(invalid="ignore"):
        c1 = np.arctan2(ylo, xlo)
        c2 = np.arctan2(ylo, xhi)
        c3 = np.arctan2(yhi, xlo)
        c4 = np.arctan2(yhi, xhi)
    lo = _dn_k(np.fmin(np.fmin(c1, c2), np.fmin(c3, c4)))
    hi = _up_k(np.fmax(np.fmax(c1, c2), np.fmax(c3, c4)))
    lo = np.where(full | np.isnan(lo), -_PI_HI, np.maximum(lo, -_PI_HI))
    hi = np.where(full | np.isnan(hi), _PI_HI, np.minimum(hi, _PI_HI))
    return Interval(lo, hi)


def iabs(a: Interval) -> Interval:
    """|[a]| = [0, max] when 0 ∈ [a], else the magnitudes ordered (exact)."""
    al, ah = np.abs(a.lo), np.abs(a.hi)
    straddle = (a.lo < 0) & (a.hi > 0)
    return Interval(np.where(straddle, 0.0, np.minimum(al, ah)), np.maximum(al, ah))


def imin(*args: Interval) -> Interval:
    """Elementwise min over the arguments (exact)."""
    lo, hi = args[0]
    for a in args[1:]:
        lo = np.minimum(lo, a.lo)
        hi = np.minimum(hi, a.hi)
    return Interval(lo, hi)


def imax(*args: Interval) -> Interval:
    """Elementwise max over the arguments (exact)."""
    lo, hi = args[0]
    for a in args[1:]:
        lo = np.maximum(lo, a.lo)
        hi = np.maximum(hi, a.hi)
    return Interval(lo, hi)


def inorm(*args: Interval) -> Interval:
    """‖(a₁, …, aₙ)‖₂ = √(Σ aᵢ²), each square by :func:`isqr`; one argument gives |a| exactly."""
    if len(args) == 1:
        return iabs(args[0])
    s = isqr(args[0])
    for a in args[1:]:
        s = iadd(s, isqr(a))
    # a sum of squares is ≥ 0: clipping the rounded-down end at 0 is exact, not a domain issue
    s = Interval(np.maximum(s.lo, 0.0), s.hi)
    return isqrt(s)


def ipow(a: Interval, r: Interval, dom: _Dom | None = None) -> Interval:
    """[a]^[r] for a real exponent interval, defined for a ≥ 0 (a < 0 is flagged and clipped;
    a base that may be 0 with an exponent that may be ≤ 0 is flagged).

    x ↦ x^r is monotone in x for each r and in r for each x, so over the rectangle the extremes
    are at the four corners.  Corner values come from ``numpy.power`` widened by LIBM_ULPS.
    """
    neg = a.lo < 0
    _flag(dom, "^", neg | ((a.lo <= 0) & (r.lo <= 0)))
    out = a.hi < 0
    blo = np.maximum(a.lo, 0.0)
    bhi = np.maximum(a.hi, 0.0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        c1 = np.power(blo, r.lo)
        c2 = np.power(blo, r.hi)
        c3 = np.power(bhi, r.lo)
        c4 = np.power(bhi, r.hi)
    lo = np.maximum(_dn_k(np.fmin(np.fmin(c1, c2), np.fmin(c3, c4))), 0.0)
    hi = _up_k(np.fmax(np.fmax(c1, c2), np.fmax(c3, c4)))
    lo = np.where(np.isnan(lo), 0.0, lo)
    hi = np.where(np.isnan(hi), _INF, hi)
    return Interval(np.where(out, -_INF, lo), np.where(out, _INF, hi))


# --------------------------------------------------------------------------- compiling the IR


def _const_interval(value: float) -> tuple[float, float]:
    if math.isnan(value):
        raise UsageError("a NaN constant cannot be enclosed in an interval")
    if value == math.pi:
        return _PI_LO, _PI_HI
    if value == -math.pi:
        return -_PI_HI, -_PI_LO
    return value, value


_Instr = tuple  # (op, out_slot, arg_slots, param)


@dataclass(frozen=True)
class IntervalProgram:
    """A compiled interval evaluator for one or more expressions (see :func:`compile_interval`).

    ``names`` are the free names in first-use order; ``outputs`` the slots of the expressions.
    Call :meth:`evaluate` with a mapping name → interval ``(lo, hi)`` or point array.
    """

    names: tuple[str, ...]
    code: tuple[_Instr, ...]
    consts: tuple[tuple[int, float, float], ...]
    var_slots: tuple[tuple[int, str], ...]
    outputs: tuple[int, ...]
    release: tuple[tuple[int, ...], ...]
    nslots: int
    const_bad: str | None = field(default=None)

    def evaluate(self, boxes: Mapping[str, object]) -> list[IntervalResult]:
        """One :class:`IntervalResult` per compiled expression, all of the broadcast shape of
        the inputs.  A value in ``boxes`` is a ``(lo, hi)`` tuple (an interval) or anything else
        array-like (a point, i.e. ``lo = hi``)."""
        env = _read_boxes(boxes, self.names)
        vals: list[Interval | None] = [None] * self.nslots
        for slot, lo, hi in self.consts:
            vals[slot] = Interval(np.float64(lo), np.float64(hi))
        for slot, name in self.var_slots:
            vals[slot] = env[name]
        dom = _Dom()
        if self.const_bad is not None:
            dom.flag(self.const_bad, np.bool_(True))
        with np.errstate(all="ignore"):
            for i, (op, out, args, param) in enumerate(self.code):
                vals[out] = _OPS[op](vals, args, param, dom)
                for s in self.release[i]:
                    vals[s] = None
        shape = _box_shape(boxes, env)
        results = []
        for s in self.outputs:
            v = vals[s]
            lo = np.broadcast_to(v.lo, shape).astype(np.float64, copy=True)
            hi = np.broadcast_to(v.hi, shape).astype(np.float64, copy=True)
            ok = ~np.broadcast_to(np.asarray(dom.bad), shape)
            results.append(IntervalResult(lo, hi, ok.copy()))
        return results

    def first_domain_issue(self, boxes: Mapping[str, object]) -> str | None:
        """The first operation that may leave its domain on some box, or None."""
        env = _read_boxes(boxes, self.names)
        vals: list[Interval | None] = [None] * self.nslots
        for slot, lo, hi in self.consts:
            vals[slot] = Interval(np.float64(lo), np.float64(hi))
        for slot, name in self.var_slots:
            vals[slot] = env[name]
        dom = _Dom()
        if self.const_bad is not None:
            return self.const_bad
        with np.errstate(all="ignore"):
            for op, out, args, param in self.code:
                vals[out] = _OPS[op](vals, args, param, dom)
        return dom.first


def _box_shape(boxes: Mapping[str, object], env: Mapping[str, Interval]) -> tuple[int, ...]:
    """The broadcast shape of every value given (used or not), so that a constant expression
    still gets one result per box."""
    shapes = [np.shape(v.lo) for v in env.values()] + [np.shape(v.hi) for v in env.values()]
    for name, v in boxes.items():
        if name not in env:
            parts = v if isinstance(v, tuple) else (v,)
            shapes.extend(np.shape(p) for p in parts)
    try:
        return np.broadcast_shapes(*shapes) if shapes else ()
    except ValueError:
        raise UsageError("the boxes and points do not broadcast to one shape",
                         hint="give every name arrays of the same shape (M,) or scalars") from None


def _read_boxes(boxes: Mapping[str, object], names: Sequence[str]) -> dict[str, Interval]:
    env: dict[str, Interval] = {}
    for name in names:
        if name not in boxes:
            raise UsageError(f"no box or value given for '{name}'",
                             hint=did_you_mean(name, boxes.keys()))
        iv = _as_interval(boxes[name])
        lo, hi = iv
        if np.isnan(lo).any() or np.isnan(hi).any():
            raise UsageError(f"the box for '{name}' contains NaN")
        if (lo > hi).any():
            raise UsageError(f"the box for '{name}' has lo > hi",
                             hint="each box is given as (lo, hi) with lo <= hi")
        if (lo == _INF).any() or (hi == -_INF).any():
            raise UsageError(f"the box for '{name}' is empty (lo = +inf or hi = -inf)")
        env[name] = iv
    return env


def _op_neg(v, a, p, dom):
    return ineg(v[a[0]])


def _op_add(v, a, p, dom):
    return iadd(v[a[0]], v[a[1]])


def _op_sub(v, a, p, dom):
    return isub(v[a[0]], v[a[1]])


def _op_mul(v, a, p, dom):
    return imul(v[a[0]], v[a[1]])


def _op_scale(v, a, p, dom):
    return _scale(v[a[0]], p)


def _op_div(v, a, p, dom):
    return idiv(v[a[0]], v[a[1]], dom)


def _op_sqr(v, a, p, dom):
    return isqr(v[a[0]])


def _op_powi(v, a, p, dom):
    return ipow_int(v[a[0]], p, dom)


def _op_pow(v, a, p, dom):
    return ipow(v[a[0]], v[a[1]], dom)


def _op_call(v, a, p, dom):
    fn = p
    args = [v[s] for s in a]
    if fn in ("sqrt", "log", "tan"):
        return _UNARY_DOM[fn](args[0], dom)
    if fn == "atan2":
        return iatan2(args[0], args[1], dom)
    if fn in _UNARY:
        return _UNARY[fn](args[0])
    return _NARY[fn](*args)


_UNARY = {"abs": iabs, "exp": iexp, "sin": isin, "cos": icos, "tanh": itanh}
_UNARY_DOM = {"sqrt": isqrt, "log": ilog, "tan": itan}
_NARY = {"min": imin, "max": imax, "norm": inorm}

_OPS: dict[str, Callable] = {
    "neg": _op_neg, "add": _op_add, "sub": _op_sub, "mul": _op_mul, "scale": _op_scale,
    "div": _op_div, "sqr": _op_sqr, "powi": _op_powi, "pow": _op_pow, "call": _op_call,
}


def compile_interval(*exprs: ir.Expr) -> IntervalProgram:
    """Compile expressions into one :class:`IntervalProgram`.

    Postorder with an explicit stack (no recursion); structurally equal subexpressions share one
    slot (so ``e*e`` becomes the square of ``e``, which is tight); constant subtrees are folded at
    compile time with the same interval operations; slots are released after their last use.
    """
    if not exprs:
        raise UsageError("compile_interval needs at least one expression")
    keys: dict[tuple, int] = {}
    by_id: dict[int, int] = {}
    is_const: dict[int, tuple[float, float]] = {}
    var_slots: list[tuple[int, str]] = []
    code: list[list] = []
    names: dict[str, None] = {}
    const_dom = _Dom()
    nslots = 0
    keepalive: list[object] = []

    def new_slot(key) -> tuple[int, bool]:
        nonlocal nslots
        if key in keys:
            return keys[key], False
        s = nslots
        nslots += 1
        keys[key] = s
        return s, True

    def emit(key, op, args, param):
        slot, fresh = new_slot(key)
        if not fresh:
            return slot
        if all(a in is_const for a in args):
            vals = {a: Interval(np.float64(is_const[a][0]), np.float64(is_const[a][1])) for a in args}
            with np.errstate(all="ignore"):
                r = _OPS[op](vals, args, param, const_dom)
            is_const[slot] = (float(r.lo), float(r.hi))
        else:
            code.append([op, slot, tuple(args), param])
        return slot

    outputs: list[int] = []
    for root in exprs:
        stack: list[tuple[object, bool]] = [(root, False)]
        while stack:
            node, expanded = stack.pop()
            if id(node) in by_id:
                continue
            if not expanded:
                stack.append((node, True))
                for c in reversed(ir.expr_children(node)):  # type: ignore[arg-type]
                    if id(c) not in by_id:
                        stack.append((c, False))
                continue
            keepalive.append(node)
            kids = [by_id[id(c)] for c in ir.expr_children(node)]  # type: ignore[arg-type]
            if isinstance(node, ir.Num):
                lo, hi = _const_interval(float(node.value))
                slot, fresh = new_slot(("N", lo, hi))
                if fresh:
                    is_const[slot] = (lo, hi)
            elif isinstance(node, ir.Var):
                slot, fresh = new_slot(("V", node.name))
                if fresh:
                    var_slots.append((slot, node.name))
                    names.setdefault(node.name, None)
            elif isinstance(node, ir.Neg):
                slot = emit(("neg", kids[0]), "neg", kids, None)
            elif isinstance(node, ir.BinOp):
                l, r = kids
                op = node.op
                if op == "+":
                    slot = emit(("add",) + tuple(sorted(kids)), "add", kids, None)
                elif op == "-":
                    slot = emit(("sub", l, r), "sub", kids, None)
                elif op == "*":
                    if l == r:
                        slot = emit(("sqr", l), "sqr", [l], None)
                    else:
                        c = _point_const(is_const, l), _point_const(is_const, r)
                        if c[0] is not None and r not in is_const:
                            slot = emit(("scale", r, c[0]), "scale", [r], c[0])
                        elif c[1] is not None and l not in is_const:
                            slot = emit(("scale", l, c[1]), "scale", [l], c[1])
                        else:
                            slot = emit(("mul",) + tuple(sorted(kids)), "mul", kids, None)
                elif op == "/":
                    slot = emit(("div", l, r), "div", kids, None)
                elif op == "^":
                    n = _point_const(is_const, r)
                    if n is not None and float(n).is_integer() and abs(n) <= _MAX_INT_POW:
                        k = int(n)
                        if k == 2:
                            slot = emit(("sqr", l), "sqr", [l], None)
                        else:
                            slot = emit(("powi", l, k), "powi", [l], k)
                    elif n == 0.5:
                        slot = emit(("call", "sqrt", l), "call", [l], "sqrt")
                    else:
                        slot = emit(("pow", l, r), "pow", kids, None)
                else:
                    raise UsageError(f"unknown operator '{op}' in expression")
            elif isinstance(node, ir.Call):
                fn = node.fn
                if fn not in ir.FUNCTIONS:
                    raise UsageError(f"unknown function '{fn}'",
                                     hint=did_you_mean(fn, ir.FUNCTIONS))
                amin, amax = ir.FUNCTIONS[fn]
                if len(kids) < amin or (amax is not None and len(kids) > amax):
                    raise UsageError(f"'{fn}' called with {len(kids)} argument(s)")
                if fn in ("min", "max") and len(kids) == 1:
                    slot = kids[0]
                else:
                    ordered = tuple(sorted(kids)) if fn in ("min", "max", "norm") else tuple(kids)
                    slot = emit(("call", fn) + ordered, "call", kids, fn)
            else:
                raise UsageError(f"not an expression node: {type(node).__name__}")
            by_id[id(node)] = slot
        outputs.append(by_id[id(root)])

    # last use of each slot -> release after that instruction (outputs are kept)
    last: dict[int, int] = {}
    for i, (_, _, args, _) in enumerate(code):
        for a in args:
            last[a] = i
    keep = set(outputs) | set(is_const)
    release: list[list[int]] = [[] for _ in code]
    for s, i in last.items():
        if s not in keep:
            release[i].append(s)
    consts = tuple((s, lo, hi) for s, (lo, hi) in is_const.items())
    return IntervalProgram(
        names=tuple(names),
        code=tuple((op, out, args, param) for op, out, args, param in code),
        consts=consts,
        var_slots=tuple(var_slots),
        outputs=tuple(outputs),
        release=tuple(tuple(r) for r in release),
        nslots=nslots,
        const_bad=const_dom.first if np.any(const_dom.bad) else None,
    )


def _point_const(is_const: dict[int, tuple[float, float]], slot: int) -> float | None:
    c = is_const.get(slot)
    if c is not None and c[0] == c[1] and math.isfinite(c[0]):
        return c[0]
    return None


BoxValue = Union[tuple, NDArray, float]


def eval_interval_checked(expr: ir.Expr, boxes: Mapping[str, BoxValue], *,
                          strict: bool = False) -> IntervalResult:
    """Enclosure of ``expr`` over the boxes, with the per-box ``ok`` flag (module docstring).

    ``boxes[name]`` is a ``(lo, hi)`` tuple of arrays (intervals) or a point array/float; all
    broadcast to one shape ``(M,)``.  ``strict=True`` raises :class:`IntervalDomainError` when
    some box is not ok.
    """
    prog = compile_interval(expr)
    res = prog.evaluate(boxes)[0]
    if strict and not res.ok.all():
        raise IntervalDomainError(prog.first_domain_issue(boxes) or "?", int((~res.ok).sum()))
    return res


def eval_interval(expr: ir.Expr, boxes: Mapping[str, BoxValue], *,
                  strict: bool = False) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(lo, hi)`` with ``expr(x) ∈ [lo[m], hi[m]]`` for every x in box m where expr is defined.

    Mixed boxes and points: a name bound to a ``(lo, hi)`` tuple is an interval, a name bound to
    an array or float is a point (``lo = hi``).
    """
    res = eval_interval_checked(expr, boxes, strict=strict)
    return res.lo, res.hi


# --------------------------------------------------------------------------- branch and bound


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
                 batch: int = 4096) -> BoundResult:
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
    while True:
        keep = (ub >= best_rig) | ~ok
        lo, hi, ub, ok = lo[keep], hi[keep], ub[keep], ok[keep]
        upper = float(np.max(ub))
        if upper - best_est <= tol and ok.all():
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
        boxes_used=used, converged=bool(upper - best_est <= tol and domain_ok),
        domain_ok=domain_ok, iterations=iterations)


def bound_min_fn(fn: IntervalFn, box: Mapping[str, tuple[float, float]], *, tol: float,
                 max_boxes: int, sample_fn: SampleFn | None = None,
                 batch: int = 4096) -> MinBoundResult:
    """A sound ``lower ≤ min_{x ∈ box} f(x)``: :func:`bound_max_fn` on ``−f``."""

    def neg(boxes):
        lo, hi, ok = _unpack_fn_result(fn(boxes))
        return -hi, -lo, ok

    neg_sample = None if sample_fn is None else (lambda pts: -np.asarray(sample_fn(pts), float))
    r = bound_max_fn(neg, box, tol=tol, max_boxes=max_boxes, sample_fn=neg_sample, batch=batch)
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


# --------------------------------------------------------------------------- interval matrices


def _mat(x) -> Interval:
    if isinstance(x, Interval):
        return x
    return _as_interval(x)


def imatmul(a, b) -> Interval:
    """Rigorous enclosure of {A B : A ∈ [A], B ∈ [B]} for interval (or point) matrices of shapes
    ``(…, n, k)`` and ``(…, k, m)``: ``Σ_k`` accumulated with :func:`imul` and :func:`iadd`."""
    A, B = _mat(a), _mat(b)
    k = A.lo.shape[-1]
    if B.lo.shape[-2] != k:
        raise UsageError(f"imatmul: inner dimensions {k} and {B.lo.shape[-2]} differ")
    acc = None
    for j in range(k):
        alo = A.lo[..., :, j:j + 1]
        aj = Interval(alo, alo if A.lo is A.hi else A.hi[..., :, j:j + 1])
        blo = B.lo[..., j:j + 1, :]
        bj = Interval(blo, blo if B.lo is B.hi else B.hi[..., j:j + 1, :])
        p = imul(aj, bj)
        acc = p if acc is None else iadd(acc, p)
    return acc  # type: ignore[return-value]


def _magnitude(lo: NDArray, hi: NDArray) -> NDArray:
    """|[J]| = max(|lo|, |hi|) entrywise (exact)."""
    return np.maximum(np.abs(lo), np.abs(hi))


def _sum_up(x: NDArray, axis: int) -> NDArray:
    """Σ along an axis with every partial sum rounded up (an upper bound of the exact sum)."""
    x = np.moveaxis(x, axis, -1)
    acc = x[..., 0]
    for j in range(1, x.shape[-1]):
        acc = _up(acc + x[..., j])
    return acc


def norm2_lower(jlo: NDArray, jhi: NDArray) -> NDArray:
    """A rigorous lower bound on ``min_{J ∈ [jlo, jhi]} ‖J‖₂`` for matrices ``(…, n, m)``.

    Every entry satisfies ``|J_ij| ≥ mig_ij`` (0 if the interval holds 0, else the smaller end's
    magnitude), and ``‖J‖₂`` is at least the 2-norm of any column or row, so ``‖J‖₂ ≥ max`` of
    the column and row norms of the mignitude matrix, rounded down.  Exact for vectors and for
    point matrices with one non-zero per row or column (e.g. the identity).
    """
    jlo = np.asarray(jlo, dtype=np.float64)
    jhi = np.asarray(jhi, dtype=np.float64)
    with np.errstate(all="ignore"):
        mig = np.where((jlo <= 0) & (jhi >= 0), 0.0, np.minimum(np.abs(jlo), np.abs(jhi)))
        mig = np.where(np.isnan(mig), 0.0, mig)
        sq = np.maximum(_dn(mig * mig), 0.0)
        # a float sum of k non-negative terms is within γ_k ≤ (k+1)·2⁻⁵³ of the exact one
        kc, kr = sq.shape[-2], sq.shape[-1]
        cols = np.sqrt(np.maximum(_dn(np.sum(sq, axis=-2) * (1 - (kc + 2) * 2.0 ** -52)), 0.0))
        rows = np.sqrt(np.maximum(_dn(np.sum(sq, axis=-1) * (1 - (kr + 2) * 2.0 ** -52)), 0.0))
        out = _dn(np.maximum(cols.max(axis=-1), rows.max(axis=-1)))
    return np.maximum(out, 0.0)


def frobenius_upper(jlo: NDArray, jhi: NDArray) -> NDArray:
    """Upper bound on ‖J‖_F over the interval matrix: √(Σ |J|²ᵢⱼ) rounded up, shape ``(…)``."""
    A = _magnitude(np.asarray(jlo, float), np.asarray(jhi, float))
    with np.errstate(over="ignore"):
        sq = _up(A * A)
    s = _sum_up(sq.reshape(sq.shape[:-2] + (-1,)), -1)
    return _up(np.sqrt(s))


def _perron_upper(A: NDArray, iters: int = 8) -> NDArray:
    """Collatz–Wielandt bound on ‖A‖₂ for a nonnegative A of shape ``(…, n, m)``.

    ‖A‖₂ is the Perron root of the nonnegative symmetric ``[[0, A], [Aᵀ, 0]]``; for any positive
    vector ``(u, w)``, ρ ≤ max(maxᵢ (A w)ᵢ/uᵢ, maxⱼ (Aᵀu)ⱼ/wⱼ).  u, w come from a few steps of
    power iteration in floating point (any positive vectors give a valid bound; good ones give
    a tight one); the products, sums and ratios of the bound are rounded up.
    """
    At = np.swapaxes(A, -1, -2)
    w = np.ones(A.shape[:-2] + (A.shape[-1], 1))
    with np.errstate(all="ignore"):
        for _ in range(iters):
            w = At @ (A @ w)
            s = np.max(w, axis=-2, keepdims=True)
            w = w / np.where(s > 0, s, 1.0)
        u = A @ w
        su = np.max(u, axis=-2, keepdims=True)
        u = u / np.where(su > 0, su, 1.0)
        u = np.maximum(u[..., 0], 1e-12)
        w = np.maximum(w[..., 0], 1e-12)
        u = np.where(np.isfinite(u), u, 1.0)
        w = np.where(np.isfinite(w), w, 1.0)
        Aw = _sum_up(_up(A * w[..., None, :]), -1)          # (…, n)
        Atu = _sum_up(_up(A * u[..., :, None]), -2)         # (…, m)
        r1 = np.max(_up(Aw / u), axis=-1)
        r2 = np.max(_up(Atu / w), axis=-1)
    out = np.maximum(r1, r2)
    return np.where(np.isnan(out), _INF, out)


_NORM_METHODS = ("auto", "fast", "frobenius", "perron", "centre")


def _centre_radius(jlo: NDArray, jhi: NDArray) -> tuple[NDArray, NDArray]:
    """A float centre J_c and a radius J_r with [jlo, jhi] ⊆ [J_c − J_r, J_c + J_r] exactly."""
    with np.errstate(all="ignore"):
        jc = 0.5 * jlo + 0.5 * jhi
        jc = np.where(np.isfinite(jc), jc, 0.0)
        jr = np.maximum(_up(jhi - jc), _up(jc - jlo))
    return jc, jr


def _centre_norm_upper(jlo: NDArray, jhi: NDArray) -> NDArray:
    """‖J‖₂ ≤ ‖J_c‖₂ + ‖J_r‖₂ with ‖J_c‖₂² = λ_max(J_cᵀJ_c) bounded by :func:`_eig_upper` on an
    interval enclosure of J_cᵀJ_c, and ‖J_r‖₂ by the Perron bound.  Tight for narrow boxes."""
    jc, jr = _centre_radius(jlo, jhi)
    jct = np.swapaxes(jc, -1, -2)
    gram = imatmul(Interval(jct, jct), Interval(jc, jc))
    lam = np.maximum(_eig_upper(gram), 0.0)
    with np.errstate(all="ignore"):
        out = _up(_up(np.sqrt(lam)) + _perron_upper(jr))
    return np.where(np.isnan(out), _INF, out)


def norm2_upper(jlo: NDArray, jhi: NDArray, *, method: str = "auto") -> NDArray:
    """Sound upper bound on ``max_{J ∈ [jlo, jhi]} ‖J‖₂`` for interval matrices ``(…, n, m)``.

    With the magnitude matrix ``|[J]| = max(|lo|, |hi|)``: ``‖J‖₂ ≤ ‖ |J| ‖₂ ≤ ‖ |[J]| ‖₂``
    (the spectral norm is monotone on nonnegative matrices) ``≤ ‖ |[J]| ‖_F``.  These are not
    tight even for a point matrix with entries of mixed signs, so there is also the centre form
    ``‖J‖₂ ≤ ‖J_c‖₂ + ‖J_r‖₂`` (:func:`_centre_norm_upper`).  ``method``: ``"frobenius"``,
    ``"perron"`` (Collatz–Wielandt bound on ‖ |[J]| ‖₂), ``"centre"``, ``"fast"`` (min of
    frobenius and perron) or ``"auto"`` (min of all three; uses a batched ``eigh``).  All are
    rigorous.
    """
    jlo = np.asarray(jlo, float)
    jhi = np.asarray(jhi, float)
    if method not in _NORM_METHODS:
        raise UsageError(f"unknown norm2_upper method '{method}'",
                         hint=did_you_mean(method, _NORM_METHODS, what="methods"))
    if method == "frobenius":
        return frobenius_upper(jlo, jhi)
    if method == "centre":
        return _centre_norm_upper(jlo, jhi)
    p = _perron_upper(_magnitude(jlo, jhi))
    if method == "perron":
        return p
    out = np.minimum(p, frobenius_upper(jlo, jhi))
    if method == "auto":
        out = np.minimum(out, _centre_norm_upper(jlo, jhi))
    return out


@dataclass(frozen=True)
class LogNormBound:
    """Sound upper bounds on ``max_{J ∈ [J]} μ_P(J)``: ``upper = min(eig, gershgorin)``."""

    upper: NDArray[np.float64]
    eig: NDArray[np.float64]
    gershgorin: NDArray[np.float64]


def _sym(b: Interval) -> Interval:
    bt = Interval(np.swapaxes(b.lo, -1, -2), np.swapaxes(b.hi, -1, -2))
    s = iadd(b, bt)
    return Interval(_dn(0.5 * s.lo), _up(0.5 * s.hi))


def _gershgorin_upper(c: Interval) -> NDArray:
    """max_i (c_ii + Σ_{j≠i} |c_ij|) over the interval symmetric matrix, rounded up."""
    n = c.lo.shape[-1]
    mag = _magnitude(c.lo, c.hi)
    idx = np.arange(n)
    mag[..., idx, idx] = c.hi[..., idx, idx]
    return np.max(_sum_up(mag, -1), axis=-1)


def _eig_upper(c: Interval) -> NDArray:
    """Rigorous λ_max bound for every symmetric matrix in the interval matrix [C].

    C = C_m + D with C_m = mid[C], |D| ≤ C_r, so λ_max(C) ≤ λ_max(C_m) + ‖C_r‖₂ (Weyl).  With
    the float eigendecomposition C_m ≈ V diag(w) Vᵀ: λ_max(C_m) ≤ λ_max(V diag(w) Vᵀ) + ‖R‖₂
    with R = C_m − V diag(w) Vᵀ enclosed by interval products; by Ostrowski's theorem
    λ_k(V diag(w) Vᵀ) = θ_k w_k with θ_k ∈ [1 − η, 1 + η], η ≥ ‖VᵀV − I‖₂ (enclosed likewise),
    so λ_max(V diag(w) Vᵀ) ≤ w_max (1 + η) if w_max ≥ 0, else w_max (1 − η).
    """
    n = c.lo.shape[-1]
    with np.errstate(all="ignore"):
        cm = 0.5 * c.lo + 0.5 * c.hi
        cm = 0.5 * (cm + np.swapaxes(cm, -1, -2))  # exactly symmetric
        cr = np.maximum(_up(c.hi - cm), _up(cm - c.lo))
        finite = np.isfinite(cm).all(axis=(-2, -1)) & np.isfinite(cr).all(axis=(-2, -1))
        cm_safe = np.where(finite[..., None, None], cm, 0.0)
        w, V = np.linalg.eigh(cm_safe)
        Vi = Interval(V, V)
        wv = w[..., None, :]
        VW = imul(Vi, Interval(wv, wv))
        Vt = np.swapaxes(V, -1, -2)
        VT = Interval(Vt, Vt)
        rec = imatmul(VW, VT)
        R = isub(Interval(cm_safe, cm_safe), rec)
        r_norm = frobenius_upper(R.lo, R.hi)  # a margin of order 1e-15: Frobenius is enough
        E = imatmul(VT, Vi)
        eye = np.eye(n)
        E = isub(E, Interval(eye, eye))
        eta = frobenius_upper(E.lo, E.hi)
        wmax = w[..., -1]
        top = np.where(wmax >= 0, _up(wmax * _up(1.0 + eta)), _up(wmax * _dn(1.0 - eta)))
        cr_norm = _perron_upper(cr)
        out = _up(_up(top + r_norm) + cr_norm)
        out = np.where(finite & (eta < 0.5), out, _INF)
    return out


def lognorm_upper(jlo: NDArray, jhi: NDArray, T: NDArray | None = None) -> LogNormBound:
    """Sound upper bounds on ``max_{J ∈ [jlo, jhi]} μ_P(J)``, ``μ_P(J) = λ_max(sym(T J T⁻¹))``
    with ``P = TᵀT`` (T = identity: the 2-norm log-norm μ₂).  Shapes ``(…, n, n)`` → ``(…)``.

    Let S = fl(T⁻¹) and E = T⁻¹ − S.  Then T J T⁻¹ = T J S + T J E and, μ being subadditive with
    μ(X) ≤ ‖X‖₂,  μ_P(J) ≤ λ_max(sym(T J S)) + ‖T‖₂ ‖J‖₂ ‖E‖₂.  With R₀ ⊇ I − T S enclosed and
    ρ ≥ ‖R₀‖₂ < 1:  T⁻¹ = S (I − R₀)⁻¹, so ‖E‖₂ ≤ ‖S‖₂ ρ / (1 − ρ).  ``T [J] S`` is enclosed by
    interval products; its symmetric part [C] then gets two rigorous λ_max bounds:

    * ``gershgorin``: max_i (C̄_ii + Σ_{j≠i} |C|_ij);
    * ``eig``: the centre/radius form λ_max(C_m) + ‖C_r‖₂ — the interval version of
      ``λ_max(sym(T J_c T⁻¹)) + ‖ |T| J_r |T⁻¹| ‖₂`` — with λ_max(C_m) from ``eigh`` plus a
      verified error bound (see :func:`_eig_upper`).
    """
    J = Interval(np.asarray(jlo, float), np.asarray(jhi, float))
    n = J.lo.shape[-1]
    if J.lo.shape[-2] != n:
        raise UsageError("lognorm_upper needs square matrices")
    extra = 0.0
    if T is None:
        C = _sym(J)
    else:
        T = np.asarray(T, float)
        if T.shape != (n, n):
            raise UsageError(f"the metric factor T must be {n}x{n}, got {T.shape}")
        try:
            S = np.linalg.inv(T)
        except np.linalg.LinAlgError:
            raise UsageError("the metric factor T is singular") from None
        eye = np.eye(n)
        R0 = isub(Interval(eye, eye), imatmul(T, S))
        rho = float(norm2_upper(R0.lo, R0.hi, method="fast"))
        if not rho < 0.5:
            raise UsageError("the metric factor T is too ill-conditioned for a verified inverse",
                             hint="rescale P or use a better conditioned metric")
        e_inv = float(_up(_up(float(norm2_upper(S, S)) * rho) / _dn(1.0 - rho)))
        t_norm = float(norm2_upper(T, T))
        extra = _up(_up(t_norm * norm2_upper(J.lo, J.hi, method="fast")) * e_inv)
        C = _sym(imatmul(imatmul(T, J), S))
    g = _up(_gershgorin_upper(C) + extra)
    e = _up(_eig_upper(C) + extra)
    return LogNormBound(upper=np.minimum(g, e), eig=e, gershgorin=g)


def interval_matrix(exprs: Sequence[Sequence[ir.Expr]], boxes: Mapping[str, BoxValue]
                    ) -> IntervalResult:
    """Enclose a matrix of expressions (e.g. a Jacobian) over the boxes in one compiled program:
    ``lo, hi`` of shape ``(M, n, m)`` and ``ok`` of shape ``(M,)`` (all entries defined)."""
    rows = [list(r) for r in exprs]
    if not rows or not rows[0]:
        raise UsageError("interval_matrix needs a non-empty matrix of expressions")
    m = len(rows[0])
    if any(len(r) != m for r in rows):
        raise UsageError("interval_matrix: rows of different lengths")
    flat = [e for r in rows for e in r]
    prog = compile_interval(*flat)
    res = prog.evaluate(boxes)
    lo = np.stack([r.lo for r in res], axis=-1)
    hi = np.stack([r.hi for r in res], axis=-1)
    ok = np.logical_and.reduce([r.ok for r in res]) if res else np.ones(lo.shape[:-1], bool)
    shape = lo.shape[:-1] + (len(rows), m)
    return IntervalResult(lo.reshape(shape), hi.reshape(shape), ok)


def expm_enclosure(A: NDArray, taus: NDArray, *, order: int = 16) -> Interval:
    """Rigorous enclosures of ``e^{A τ}`` for a float matrix ``A`` (n, n) and times ``τ ≥ 0``
    (N,): an :class:`Interval` of shape ``(N, n, n)`` with ``e^{Aτ_k} ∈ [lo[k], hi[k]]``.

    Scaling and squaring in interval arithmetic.  With ``X = Aτ/2^s`` enclosed by outward
    rounding and ``s`` chosen so that ``ν ≥ ‖X‖_∞`` is at most 1/2,

        e^X = Σ_{m=0}^{K} X^m/m! + R,    ‖R‖_∞ ≤ ν^{K+1}/(K+1)! · 1/(1 − ν/(K+2))

    (the tail of the exponential series, bounded by a geometric series); the polynomial is
    evaluated by Horner's rule with :func:`imatmul` (so it encloses the polynomial at every
    X of the enclosure) and every entry is widened by the tail bound (``|R_ij| ≤ ‖R‖_∞``).
    Then ``e^{Aτ} = (e^X)^{2^s}`` by ``s`` interval squarings.  All operations are ``+ − × /``
    rounded outwards, so the enclosure is rigorous under IEEE round-to-nearest.
    """
    A = np.asarray(A, dtype=np.float64)
    taus = np.asarray(taus, dtype=np.float64).reshape(-1)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise UsageError(f"expm_enclosure needs a square matrix, got shape {A.shape}")
    if np.any(~np.isfinite(A)) or np.any(~np.isfinite(taus)) or np.any(taus < 0):
        raise UsageError("expm_enclosure needs a finite matrix and finite times τ ≥ 0")
    n = A.shape[0]
    N = taus.shape[0]
    X = imul(_as_interval(np.broadcast_to(A, (N, n, n)).copy()),
             _as_interval(np.broadcast_to(taus[:, None, None], (N, n, n)).copy()))
    nu = np.max(_sum_up(_magnitude(X.lo, X.hi), -1), axis=-1)            # ≥ ‖X‖_∞, (N,)
    with np.errstate(divide="ignore"):
        s = np.where(nu > 0.5, np.ceil(np.log2(np.where(nu > 0, nu, 1.0) / 0.5)), 0.0).astype(int)
    # dividing by 2^s is exact unless it underflows; round outwards anyway
    X = Interval(_dn(np.ldexp(X.lo, -s[:, None, None])), _up(np.ldexp(X.hi, -s[:, None, None])))
    nu = _up(np.ldexp(nu, -s))
    while np.any(nu > 0.5):                      # log2 rounding may leave a hair above 1/2
        bump = nu > 0.5
        s = s + bump
        X = Interval(_dn(np.where(bump[:, None, None], X.lo / 2, X.lo)),
                     _up(np.where(bump[:, None, None], X.hi / 2, X.hi)))
        nu = _up(np.where(bump, nu / 2, nu))
    eye = np.broadcast_to(np.eye(n), (N, n, n))
    T = _as_interval(eye.copy())
    for m in range(order, 0, -1):                # T ← I + X·T/m
        P = imatmul(X, T)
        T = Interval(_dn(eye + _dn(P.lo / m)), _up(eye + _up(P.hi / m)))
    # tail: ν^{K+1}/(K+1)! / (1 − ν/(K+2)), rounded up
    tail = np.ones(N)
    for m in range(1, order + 2):
        tail = _up(_up(tail * nu) / m)
    tail = _up(tail / _dn(1.0 - _up(nu / (order + 2))))
    E = Interval(_dn(T.lo - tail[:, None, None]), _up(T.hi + tail[:, None, None]))
    for j in range(int(s.max()) if N else 0):
        sel = s > j
        if not np.any(sel):
            break
        sq = imatmul(Interval(E.lo[sel], E.hi[sel]), Interval(E.lo[sel], E.hi[sel]))
        lo, hi = E.lo.copy(), E.hi.copy()
        lo[sel], hi[sel] = sq.lo, sq.hi
        E = Interval(lo, hi)
    return E
