"""Sound interval arithmetic over the expression IR, vectorised over many boxes.

Every "max over a region" that feeds a certificate (issue 6, "Sound maxima by interval
arithmetic": L_f, μ, ‖∇h‖, the δ⁰ objective) must be a true upper bound.  This package gives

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
  bounds on ``max_{J ∈ [J]} ‖J‖₂`` and ``max_{J ∈ [J]} μ_P(J)``;
* :func:`round_up`, :func:`round_down`, :func:`round_up_ulps`, :func:`round_down_ulps`,
  :func:`sum_up` — the outward rounding steps everything above is built from, for callers that
  round their own float computations outwards.

One submodule per concern, all re-exported here (``from stlc.numerics import interval as iv``):
:mod:`.rounding` (outward steps), :mod:`.arith` (:class:`Interval` and the elementwise
operations), :mod:`.program` (compiling and evaluating IR expressions), :mod:`.branch_bound`
(bounds on a max or min over a box), :mod:`.matrix` (interval matrices, ``e^{Aτ}``).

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
(:func:`round_up` / :func:`round_down`: at least one ulp, computed with arithmetic instead of
``numpy.nextafter``, which is seven times slower).  Negation, ``abs``, ``min``, ``max`` and
comparisons are exact.  Integer powers use repeated squaring with outward rounding at each
product (rigorous).  Constants: a :class:`~stlc.spec.ir.Num` is the point interval of its float (the value the point
evaluator uses), except ``Num(math.pi)``, which is widened to ``[fl(π), fl(π)⁺]`` so that it
contains the real π; constant subtrees are folded at compile time with the same operations.

``exp log sin cos tan tanh atan2`` and non-integer ``^`` (numpy ``power``) are not correctly
rounded.  NumPy's own accuracy tests (``numpy/_core/tests/data/umath-validation-set-*.csv``)
demand ≤ 1 ulp against the correctly rounded value for float64 ``exp log sin cos tan`` and
≤ 2 ulp for ``tanh``; the GNU C Library manual ("Known Maximum Errors in Math Functions") lists
≤ 1–2 ulp for these on x86_64.  We widen their results by :data:`LIBM_ULPS` ``= 4`` ulps each
way (:func:`round_up_ulps` / :func:`round_down_ulps`): twice the worst documented error, which
also covers the factor 2 of an ulp measured at the computed instead of the true value near a
power of two.  The results are then clamped to
the function's true range (``[-1, 1]`` for sin, cos, tanh, ``[0, ∞)`` for exp, ``[-π, π]`` for
atan2).  ``tests/test_interval.py`` measures the error of these functions on this machine
against mpmath and fails if it exceeds 2 ulp, so a less accurate libm is caught.  The critical
points of sin/cos/tan (multiples of π/2) are located with an outward enclosure of ``x/π`` (π
itself enclosed by ``[fl(π), fl(π)⁺]``), so a critical point is never missed; arguments with
``|x/π| ≥ 2⁵²`` get the full range.  Everything else in this package, including the matrix
bounds, uses only correctly rounded operations with outward rounding; so the bounds are
rigorous given (a) IEEE round-to-nearest (numpy's default; no flush-to-zero) and (b) the
≤ 4 ulp accuracy of the seven libm functions above.

The matrix bounds are documented on :func:`norm2_upper` and :func:`lognorm_upper`.
"""

from __future__ import annotations

from ...spec import ir  # noqa: F401  (benchmarks/bench_interval.py walks expressions as iv.ir)
from .arith import (  # _scale: tests/test_interval.py checks it directly
    Interval, IntervalDomainError, IntervalResult, _scale, iabs, iadd, iatan2, icos, idiv, iexp,
    ilog, imax, imin, imul, ineg, inorm, ipow, ipow_int, isin, isqr, isqrt, isub, itan, itanh,
)
from .branch_bound import (
    BoundResult, IntervalFn, MinBoundResult, SampleFn, bound_max, bound_max_fn, bound_min,
    bound_min_fn,
)
from .matrix import (
    LogNormBound, expm_enclosure, frobenius_upper, imatmul, interval_matrix, lognorm_upper,
    norm2_lower, norm2_upper,
)
from .program import (
    BoxValue, IntervalProgram, compile_interval, eval_interval, eval_interval_checked,
)
from .rounding import (
    LIBM_ULPS, round_down, round_down_ulps, round_up, round_up_ulps, sum_up,
)

__all__ = [
    "LIBM_ULPS", "round_up", "round_down", "round_up_ulps", "round_down_ulps", "sum_up",
    "Interval", "IntervalResult", "IntervalDomainError", "IntervalProgram", "BoxValue",
    "compile_interval", "eval_interval", "eval_interval_checked",
    "iadd", "isub", "ineg", "imul", "idiv", "isqr", "ipow_int", "ipow", "isqrt", "iexp",
    "ilog", "isin", "icos", "itan", "itanh", "iatan2", "iabs", "imin", "imax", "inorm",
    "BoundResult", "MinBoundResult", "IntervalFn", "SampleFn",
    "bound_max", "bound_min", "bound_max_fn", "bound_min_fn",
    "imatmul", "frobenius_upper", "norm2_upper", "norm2_lower", "LogNormBound", "lognorm_upper",
    "interval_matrix", "expm_enclosure",
]

# The private names of the single-module days, kept as aliases until their callers in
# stlc/certify/ use the public ones (issue 13).  New code uses round_up, round_down, sum_up, ...
_up = round_up
_dn = round_down
_up_k = round_up_ulps
_dn_k = round_down_ulps
_sum_up = sum_up
