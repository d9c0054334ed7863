"""Intervals and their elementwise operations, vectorised over many boxes.

An :class:`Interval` is a pair ``(lo, hi)`` of float64 arrays of one (broadcast) shape ``(M,)``;
box ``m`` is ``[lo[m], hi[m]]``.  Each operation ``op`` returns an enclosure of the exact image,

    {op(x, y) : x ∈ [a], y ∈ [b]} ⊆ op([a], [b]),

computed from the endpoints (monotone pieces, critical points, the four corner products) with
every correctly rounded operation followed by one outward step of :mod:`.rounding`, and every
libm result (exp, log, sin, cos, tan, tanh, atan2, non-integer power) widened by
:data:`~.rounding.LIBM_ULPS` ulps and clamped to the function's true range (the package
docstring states exactly what is rigorous).  Negation, ``abs``, ``min``, ``max`` and
comparisons are exact.

Operations with a restricted domain (``/``, ``sqrt``, ``log``, ``tan``, ``atan2``, real ``^``)
take an optional ``dom`` accumulator (:class:`_Dom`) and flag the boxes on which they may leave
their domain; the enclosure is then of the part inside the domain (``[-inf, inf]`` where none
is).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ...errors import UsageError
from .rounding import round_down, round_down_ulps, round_up, round_up_ulps

__all__ = [
    "Interval", "IntervalResult", "IntervalDomainError",
    "iadd", "isub", "ineg", "imul", "idiv", "isqr", "ipow_int", "ipow", "isqrt", "iexp",
    "ilog", "isin", "icos", "itan", "itanh", "iatan2", "iabs", "imin", "imax", "inorm",
]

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
    return Interval(round_down(a.lo + b.lo), round_up(a.hi + b.hi))


def isub(a: Interval, b: Interval) -> Interval:
    """[a] − [b] = [a.lo − b.hi, a.hi − b.lo], rounded outwards."""
    return Interval(round_down(a.lo - b.hi), round_up(a.hi - b.lo))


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
    return Interval(round_down(lo), round_up(hi))


def _scale(a: Interval, c: float) -> Interval:
    """c·[a] for a float c (one product per end)."""
    with np.errstate(invalid="ignore", over="ignore"):
        if c >= 0:
            lo, hi = a.lo * c, a.hi * c
        else:
            lo, hi = a.hi * c, a.lo * c
    if c == 0:
        return Interval(np.zeros_like(lo), np.zeros_like(hi))
    return Interval(round_down(lo), round_up(hi))


def isqr(a: Interval) -> Interval:
    """[a]² = [0, max(a.lo², a.hi²)] when 0 ∈ [a], else the squares of the ends, ordered."""
    with np.errstate(over="ignore"):
        l2 = a.lo * a.lo
        h2 = a.hi * a.hi
    lo = np.where(a.lo > 0, l2, np.where(a.hi < 0, h2, 0.0))
    hi = np.fmax(l2, h2)
    return Interval(np.maximum(round_down(lo), 0.0), round_up(hi))


def _recip_onesided(b: Interval) -> Interval:
    """1/[b] over the nonzero part of a [b] with one end exactly 0 (the other end nonzero)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        pos = b.lo == 0  # [0, h]: 1/[b] = [1/h, ∞)
        lo = np.where(pos, round_down(1.0 / b.hi), -_INF)
        hi = np.where(pos, _INF, round_up(1.0 / b.lo))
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
        lo = round_down(np.fmin(np.fmin(q1, q2), np.fmin(q3, q4)))
        hi = round_up(np.fmax(np.fmax(q1, q2), np.fmax(q3, q4)))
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
    rnd = round_up if up else round_down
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
        lo = np.maximum(round_down(np.sqrt(np.maximum(a.lo, 0.0))), 0.0)
        hi = round_up(np.sqrt(a.hi))
    out = a.hi < 0
    return Interval(np.where(out, -_INF, lo), np.where(out, _INF, hi))


def iexp(a: Interval) -> Interval:
    """exp[a] = [exp a.lo, exp a.hi] widened by LIBM_ULPS, lo ≥ 0."""
    with np.errstate(over="ignore"):
        lo = np.maximum(round_down_ulps(np.exp(a.lo)), 0.0)
        hi = round_up_ulps(np.exp(a.hi))
    return Interval(lo, hi)


def ilog(a: Interval, dom: _Dom | None = None) -> Interval:
    """log[a] on [a] ∩ (0, ∞): lo = −∞ when a.lo ≤ 0 (flagged); ``[-inf, inf]`` when a.hi ≤ 0."""
    nonpos = a.lo <= 0
    _flag(dom, "log", nonpos)
    with np.errstate(divide="ignore", invalid="ignore"):
        lo = np.where(nonpos, -_INF, round_down_ulps(np.log(np.where(nonpos, 1.0, a.lo))))
        hi = round_up_ulps(np.log(a.hi))
    out = a.hi <= 0
    return Interval(np.where(out, -_INF, lo), np.where(out, _INF, hi))


def _over_pi(a: Interval, shift: float) -> Interval:
    """An outward enclosure of {x/π − shift : x ∈ [a]} (π ∈ [fl(π), fl(π)⁺])."""
    with np.errstate(invalid="ignore", over="ignore"):
        tlo = round_down(np.where(a.lo >= 0, a.lo / _PI_HI, a.lo / _PI_LO))
        thi = round_up(np.where(a.hi >= 0, a.hi / _PI_LO, a.hi / _PI_HI))
        if shift:
            tlo = round_down(tlo - shift)
            thi = round_up(thi - shift)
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
    lo = round_down_ulps(np.fmin(v1, v2))
    hi = round_up_ulps(np.fmax(v1, v2))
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
        lo = round_down_ulps(np.tan(a.lo))
        hi = round_up_ulps(np.tan(a.hi))
    return Interval(np.where(pole, -_INF, lo), np.where(pole, _INF, hi))


def itanh(a: Interval) -> Interval:
    """tanh[a] (increasing), widened, within [-1, 1]."""
    lo = np.maximum(round_down_ulps(np.tanh(a.lo)), -1.0)
    hi = np.minimum(round_up_ulps(np.tanh(a.hi)), 1.0)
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
    lo = round_down_ulps(np.fmin(np.fmin(c1, c2), np.fmin(c3, c4)))
    hi = round_up_ulps(np.fmax(np.fmax(c1, c2), np.fmax(c3, c4)))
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
    lo = np.maximum(round_down_ulps(np.fmin(np.fmin(c1, c2), np.fmin(c3, c4))), 0.0)
    hi = round_up_ulps(np.fmax(np.fmax(c1, c2), np.fmax(c3, c4)))
    lo = np.where(np.isnan(lo), 0.0, lo)
    hi = np.where(np.isnan(hi), _INF, hi)
    return Interval(np.where(out, -_INF, lo), np.where(out, _INF, hi))
