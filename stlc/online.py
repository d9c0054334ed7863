"""The online monitor: ``stlc.OnlineMonitor(spec).update(t, **values)``, one sample at a time.

Semantics are those of the offline monitor (:mod:`stlc.numerics.robustness`), evaluated as the
samples arrive:

* **Final values.**  ρ(φ, t_k) is *final* once nothing that arrives later can change it: every
  future window it depends on is closed (a sample later than ``t_k + b + ε`` has arrived, or the
  stream ended) and the values in it are final.  A final value equals the offline monitor's value
  on the whole trace, and on every prefix that contains the sample that made it final.
* **Bounds before that (RoSI).**  For a time point whose horizon has not passed yet, the interval
  ``[lo, hi]`` of every value ρ(φ, t_k) can still take, whatever the stream brings: the interval
  robustness of :func:`stlc.numerics.robustness.robustness_bounds` with an open end.  The
  offline value on the prefix (windows cut at the last sample) lies in it, and so does the
  offline value on every continuation.
* **End of the stream.**  :meth:`OnlineMonitor.finish` closes every window (the offline rule:
  windows are cut at the trace end), so after it the values of all time points equal the
  offline monitor's on the whole trace.
* **Memory** is bounded by the formula's reach, not by the trace: each operator keeps the values
  of its operands over its own window (a monotone deque for G, F, O, H; a two-stack sliding
  aggregation of clip maps for U and S), and the trace keeps the samples of the last
  ``hrz⁺(φ) + hrz⁻(φ)`` seconds (:func:`stlc.spec.ir.horizon`, :func:`stlc.spec.ir.history`).
  Unbounded past operators (``O p``, ``H p``, ``p S q``) keep one running value.  Unbounded future
  operators (``G p``, ``F p``, ``p U q``) are final only at the end of the stream, so the online
  monitor refuses them.

Each update costs O(1) amortised per operator (the deques and the two-stack aggregation); the
bounds of the time points not yet final are computed when asked for (:meth:`pending`), and the
bounds of ρ(φ, t₀) at each update only while ρ(φ, t₀) is not final: then each operator's
pending tail (as long as its own look-ahead) is bounded from its final values, and the root at
t₀ alone, so the cost of an update does not grow with the samples seen.
"""

from __future__ import annotations

import bisect
import math
import os
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping, Union

import numpy as np
from numpy.typing import NDArray

from .errors import SpecError, TraceError, UsageError
from .numerics.robustness import TIME_RTOL, bounds_step, window_bounds
from .spec import ir

__all__ = ["OnlineMonitor", "Verdict"]

INF = math.inf
#: samples between two trims of the buffers
_TRIM_EVERY = 256
SpecLike = Union[str, "os.PathLike[str]", ir.Spec]


@dataclass(frozen=True)
class Verdict:
    """What is known after a sample.

    ``lower``/``upper`` bound ρ(φ, t₀), the robustness of the whole trace; they are equal once it
    is ``final``, and ``robustness`` is then that value (else None).  ``satisfied`` is True or
    False as soon as the bounds decide it (lower > 0 or upper < 0; at exactly 0 the Boolean
    semantics), else None.  ``decided`` holds the ``(t_k, ρ(φ, t_k))`` that became final with
    this sample, in time order.
    """

    time: float
    lower: float
    upper: float
    satisfied: bool | None
    decided: tuple[tuple[float, float], ...]

    @property
    def final(self) -> bool:
        return self.lower == self.upper

    @property
    def robustness(self) -> float | None:
        return self.lower if self.lower == self.upper else None


# --------------------------------------------------------------------------- streaming operators


class _Clock:
    """The sample times seen so far, kept from index ``base`` on."""

    def __init__(self) -> None:
        self.t: list[float] = []
        self.base = 0
        self.n = 0
        self.ended = False
        self.min_step = INF
        self.eps = 0.0           # TIME_RTOL · the smallest step so far

    def at(self, k: int) -> float:
        return self.t[k - self.base]

    def tol(self) -> float:
        return self.eps

    def last(self) -> float:
        return self.t[-1]

    def trim(self, keep_from: int) -> None:
        drop = keep_from - self.base
        if drop > 64 and drop * 2 > len(self.t):
            del self.t[:drop]
            self.base = keep_from


class _Node:
    """A streaming operator: ``vals[k - base]`` is its final value at sample k, for k < n."""

    __slots__ = ("f", "kids", "vals", "base", "n")

    def __init__(self, f: ir.Formula, kids: list["_Node"]) -> None:
        self.f = f
        self.kids = kids
        self.vals: list[float] = []
        self.base = 0
        self.n = 0

    def get(self, k: int) -> float:
        return self.vals[k - self.base]

    def emit(self, v: float) -> None:
        self.vals.append(v)
        self.n += 1

    def advance(self, clock: _Clock) -> None:  # pragma: no cover - every subclass has one
        raise NotImplementedError

    def need(self) -> list[int]:
        """For each child, the smallest index of its values this node will still read."""
        return [self.n for _ in self.kids]

    def time_need(self) -> int:
        return self.n

    def trim(self, keep_from: int) -> None:
        drop = keep_from - self.base
        if drop > 64 and drop * 2 > len(self.vals):
            del self.vals[:drop]
            self.base = keep_from


class _Pred(_Node):
    __slots__ = ("fresh",)

    def __init__(self, f, kids):
        super().__init__(f, kids)
        self.fresh: list[float] = []

    def advance(self, clock):
        for v in self.fresh:
            self.emit(v)
        self.fresh.clear()


class _Const(_Node):
    __slots__ = ()

    def advance(self, clock):
        v = INF if isinstance(self.f, ir.TrueF) else -INF
        while self.n < clock.n:
            self.emit(v)


class _Pointwise(_Node):
    __slots__ = ()

    def advance(self, clock):
        f = self.f
        kids = self.kids
        upto = min(c.n for c in kids)
        if upto > self.n and len(kids) == 2 and isinstance(f, (ir.And, ir.Or)):
            (x, y) = kids
            op = min if isinstance(f, ir.And) else max
            xv, xb, yv, yb = x.vals, x.base, y.vals, y.base
            for k in range(self.n, upto):
                self.vals.append(op(xv[k - xb], yv[k - yb]))
            self.n = upto
            return
        for k in range(self.n, upto):
            xs = [c.get(k) for c in kids]
            if isinstance(f, ir.Not):
                v = -xs[0]
            elif isinstance(f, ir.And):
                v = min(xs)
            elif isinstance(f, ir.Or):
                v = max(xs)
            else:  # Iff / Xor
                x, y = xs
                v = max(min(x, y), min(-x, -y))
                if isinstance(f, ir.Xor):
                    v = -v
            self.emit(v)


class _Next(_Node):
    __slots__ = ()

    def advance(self, clock):
        c = self.kids[0]
        while self.n + 1 < c.n:
            self.emit(c.get(self.n + 1))
        if clock.ended and self.n == clock.n - 1 and c.n == clock.n:
            self.emit(INF)          # weak next at the last sample

    def need(self):
        return [self.n + 1]


class _Back(_Node):
    """prev, rise, fall: the operand now and one sample back (weak: +∞ before t₀)."""

    __slots__ = ()

    def advance(self, clock):
        f = self.f
        c = self.kids[0]
        while self.n < c.n:
            k = self.n
            now = c.get(k)
            before = c.get(k - 1) if k > 0 else None
            if isinstance(f, ir.Prev):
                v = INF if before is None else before
            elif isinstance(f, ir.Rise):
                v = min(now, INF if before is None else -before)
            else:
                v = min(-now, INF if before is None else before)
            self.emit(v)

    def need(self):
        return [max(self.n - 1, 0)]


class _Deque:
    """Sliding min or max over indices pushed in increasing order (a monotone deque)."""

    __slots__ = ("q", "is_min")

    def __init__(self, is_min: bool) -> None:
        self.q: deque[tuple[int, float]] = deque()
        self.is_min = is_min

    def push(self, j: int, v: float) -> None:
        q = self.q
        if self.is_min:
            while q and q[-1][1] >= v:
                q.pop()
        else:
            while q and q[-1][1] <= v:
                q.pop()
        q.append((j, v))

    def drop_before(self, j: int) -> None:
        q = self.q
        while q and q[0][0] < j:
            q.popleft()

    def value(self) -> float:
        if self.q:
            return self.q[0][1]
        return INF if self.is_min else -INF


class _Window:
    """Index pointers of one sliding window ``[lo_k, hi_k]`` (future or past)."""

    __slots__ = ("a", "b", "past", "lo", "hi")

    def __init__(self, a: float, b: float, past: bool) -> None:
        self.a, self.b, self.past = a, b, past
        self.lo = 0
        self.hi = -1

    def known(self, k: int, clock: _Clock) -> bool:
        """Is the window of sample k closed (no later sample can enter it)?"""
        if self.past or clock.ended:
            return True
        t = clock.t
        return t[-1] > t[k - clock.base] + self.b + clock.eps

    def move(self, k: int, clock: _Clock) -> None:
        t = clock.t
        base = clock.base
        tk = t[k - base]
        tol = clock.eps
        if self.past:
            lo_t, hi_t = tk - self.b - tol, tk - self.a + tol
        else:
            lo_t, hi_t = tk + self.a - tol, tk + self.b + tol
        end = clock.n - base
        hi = self.hi - base
        while hi + 1 < end and t[hi + 1] <= hi_t:
            hi += 1
        self.hi = hi + base
        lo = max(self.lo - base, 0)
        while lo < end and t[lo] < lo_t:
            lo += 1
        self.lo = lo + base


class _MinMax(_Node):
    """G, F (future) and H, O (past) over a bounded window; O, H without an interval fold a
    running value instead."""

    __slots__ = ("w", "dq", "nxt", "is_min", "running")

    def __init__(self, f, kids):
        super().__init__(f, kids)
        past = isinstance(f, (ir.Once, ir.Historically))
        self.is_min = isinstance(f, (ir.Always, ir.Historically))
        self.w = _Window(f.a, f.b, past)
        self.dq = _Deque(self.is_min)
        self.nxt = 0
        self.running = math.isinf(f.b)        # only past operators get here unbounded
        if self.running and f.a != 0:
            raise UsageError("the online monitor needs a == 0 for an unbounded past operator")

    def advance(self, clock):
        c = self.kids[0]
        w = self.w
        if self.running:
            self._advance_running(clock, c)
            return
        q = self.dq.q
        is_min = self.is_min
        ident = INF if is_min else -INF
        vals = self.vals
        t = clock.t
        wait = not (w.past or clock.ended)
        b_eps = w.b + clock.eps
        while self.n < clock.n:
            k = self.n
            if wait and t[-1] <= t[k - clock.base] + b_eps:
                return          # the window of t_k may still receive samples
            w.move(k, clock)
            lo, hi = w.lo, w.hi
            if hi >= c.n:
                return
            cvals, cbase = c.vals, c.base
            j = self.nxt
            while j <= hi:          # the monotone deque, inlined
                v = cvals[j - cbase]
                if is_min:
                    while q and q[-1][1] >= v:
                        q.pop()
                else:
                    while q and q[-1][1] <= v:
                        q.pop()
                q.append((j, v))
                j += 1
            self.nxt = j
            while q and q[0][0] < lo:
                q.popleft()
            vals.append(q[0][1] if (lo <= hi and q) else ident)
            self.n += 1

    def _advance_running(self, clock, c):
        op = min if self.is_min else max
        while self.n < clock.n:
            k = self.n
            self.w.move(k, clock)
            hi = self.w.hi
            if hi >= c.n:
                return
            acc = self.dq.value()
            while self.nxt <= hi:
                acc = op(acc, c.get(self.nxt))
                self.nxt += 1
            self.dq.q = deque([(self.nxt - 1, acc)]) if self.nxt else deque()
            self.emit(acc if hi >= 0 else (INF if self.is_min else -INF))

    def need(self):
        return [self.nxt]

    def time_need(self):
        if self.running:        # the window's start is t₀, held by the running value
            return min(self.n, self.w.hi + 1)
        return min(self.n, self.w.lo, self.w.hi + 1)


def _compose(f1: tuple[float, float], f2: tuple[float, float]) -> tuple[float, float]:
    """f1 ∘ f2 for clip maps f(x) = min(α, max(β, x)) (stlc.numerics.robustness)."""
    a1, b1 = f1
    a2, b2 = f2
    return (min(a1, max(b1, a2)), max(b1, b2))


class _TwoStack:
    """Sliding-window aggregation over a monoid without inverse: push at the back, pop at the
    front, O(1) amortised.  ``comb(older, newer)`` aggregates two consecutive pieces."""

    __slots__ = ("comb", "front", "back", "back_agg", "first", "count")

    def __init__(self, comb: Callable) -> None:
        self.comb = comb
        self.front: list = []        # suffix aggregates, oldest last
        self.back: list = []
        self.back_agg = None
        self.first = 0               # index of the oldest element held
        self.count = 0

    def push(self, x) -> None:
        self.back.append(x)
        self.back_agg = x if self.back_agg is None else self.comb(self.back_agg, x)
        self.count += 1

    def pop(self) -> None:
        if not self.front:
            acc = None
            for x in reversed(self.back):
                acc = x if acc is None else self.comb(x, acc)
                self.front.append(acc)
            self.back.clear()
            self.back_agg = None
        self.front.pop()
        self.first += 1
        self.count -= 1

    def drop_before(self, j: int) -> None:
        while self.count and self.first < j:
            self.pop()
        if not self.count:
            self.first = max(self.first, j)

    def query(self):
        if self.front and self.back_agg is not None:
            return self.comb(self.front[-1], self.back_agg)
        if self.front:
            return self.front[-1]
        return self.back_agg


class _UntilSince(_Node):
    """φ U[a,b] ψ = min(A_k, U(lo_k, hi_k)) with A_k = min φ[k..lo_k]; φ S[a,b] ψ =
    min(A'_k, V(lo_k, hi_k)) with A'_k = min φ[hi_k..k] (stlc.numerics.robustness)."""

    __slots__ = ("w", "agg", "amin", "nxt", "anxt", "until", "running", "state")

    def __init__(self, f, kids):
        super().__init__(f, kids)
        self.until = isinstance(f, ir.Until)
        self.w = _Window(f.a, f.b, not self.until)
        # until: f_s ∘ ... ∘ f_e (older applied last); since: f_e ∘ ... ∘ f_s
        self.agg = _TwoStack(_compose if self.until else (lambda older, newer: _compose(newer, older)))
        self.amin = _Deque(True)
        self.nxt = 0      # next index pushed into the aggregation
        self.anxt = 0     # next index pushed into the A deque
        self.running = math.isinf(f.b)
        if self.running and (self.until or f.a != 0):
            raise UsageError("the online monitor needs a == 0 for an unbounded since")
        self.state = -INF

    def advance(self, clock):
        phi, psi = self.kids
        while self.n < clock.n:
            k = self.n
            if not self.w.known(k, clock):
                return
            self.w.move(k, clock)
            lo, hi = self.w.lo, self.w.hi
            if self.running:       # V_k = min(φ_k, max(ψ_k, V_{k−1}))
                if k >= phi.n or k >= psi.n:
                    return
                self.state = min(phi.get(k), max(psi.get(k), self.state))
                self.emit(self.state)
                continue
            # φ and ψ enter the aggregation up to hi even when the window is empty
            if max(hi, k) >= phi.n or hi >= psi.n:
                return
            while self.nxt <= hi:
                j = self.nxt
                p = phi.get(j)
                self.agg.push((p, min(p, psi.get(j))))
                self.nxt += 1
            self.agg.drop_before(lo)
            if lo > hi:
                self.emit(-INF)
                continue
            if self.until:         # A_k = min φ[k .. lo]
                while self.anxt <= lo:
                    self.amin.push(self.anxt, phi.get(self.anxt))
                    self.anxt += 1
                self.amin.drop_before(k)
            else:                  # A'_k = min φ[hi .. k]
                while self.anxt <= k:
                    self.amin.push(self.anxt, phi.get(self.anxt))
                    self.anxt += 1
                self.amin.drop_before(hi)
            a, b = self.agg.query()
            self.emit(min(self.amin.value(), min(a, b)))

    def need(self):
        if self.running:
            return [self.n, self.n]
        return [min(self.nxt, self.anxt, self.n), self.nxt]

    def time_need(self):
        if self.running:
            return self.n
        return min(self.n, self.w.lo, self.w.hi + 1)


def _make(f: ir.Formula, kids: list[_Node]) -> _Node:
    if isinstance(f, ir.Pred):
        return _Pred(f, kids)
    if isinstance(f, (ir.TrueF, ir.FalseF)):
        return _Const(f, kids)
    if isinstance(f, (ir.Not, ir.And, ir.Or, ir.Iff, ir.Xor)):
        return _Pointwise(f, kids)
    if isinstance(f, ir.Next):
        return _Next(f, kids)
    if isinstance(f, (ir.Prev, ir.Rise, ir.Fall)):
        return _Back(f, kids)
    if isinstance(f, (ir.Always, ir.Eventually, ir.Once, ir.Historically)):
        return _MinMax(f, kids)
    if isinstance(f, (ir.Until, ir.Since)):
        return _UntilSince(f, kids)
    raise UsageError(f"not a formula: {type(f).__name__}")


# --------------------------------------------------------------------------- predicates


_SIMPLE_FN = {"abs": abs, "min": min, "max": max}


def _compile_pred(e: ir.Expr) -> Callable[[Mapping[str, float]], float] | None:
    """A float closure for expressions whose IEEE result numpy and Python agree on bit for bit
    (+ − × /, negation, abs, min, max, sqrt, norm); None for anything else, which is then
    evaluated with numpy exactly as the offline monitor does."""
    def one(n, kids):
        if kids and any(k is None for k in kids):
            return None
        if isinstance(n, ir.Num):
            c = float(n.value)
            return lambda env: c
        if isinstance(n, ir.Var):
            name = n.name
            return lambda env: env[name]
        if isinstance(n, ir.Neg):
            (g,) = kids
            return lambda env: -g(env)
        if isinstance(n, ir.BinOp):
            l, r = kids
            if n.op == "+":
                return lambda env: l(env) + r(env)
            if n.op == "-":
                return lambda env: l(env) - r(env)
            if n.op == "*":
                return lambda env: l(env) * r(env)
            if n.op == "/":
                return lambda env: l(env) / r(env)
            return None
        if isinstance(n, ir.Call):
            if n.fn in _SIMPLE_FN and (n.fn == "abs" or len(kids) >= 1):
                fn = _SIMPLE_FN[n.fn]
                if n.fn == "abs":
                    (g,) = kids
                    return lambda env: abs(g(env))
                gs = list(kids)
                return lambda env: fn([g(env) for g in gs])
            if n.fn == "sqrt":
                (g,) = kids
                return lambda env: math.sqrt(g(env))
            if n.fn == "norm":
                gs = list(kids)

                def norm(env):
                    total = 0.0
                    first = True
                    for g in gs:
                        v = g(env)
                        total = v * v if first else total + v * v
                        first = False
                    return math.sqrt(total)
                return norm
        return None

    return ir.fold_expr(e, one)


# --------------------------------------------------------------------------- the monitor


class OnlineMonitor:
    """Monitor a stream of samples against a spec (see the module docstring).

    ``spec``: spec text, a path to a ``.stl`` file, or a parsed :class:`~stlc.spec.ir.Spec`.
    Names resolve as in :func:`stlc.monitor`, against the columns, which the first
    :meth:`update` fixes (or ``columns=`` up front).  ``bounds=False`` skips the bounds of
    ρ(φ, t₀) while it is not final (a few numpy calls per operator at each update of the first
    horizon); the verdict is then [−∞, +∞] until final, and :meth:`pending` still gives every
    bound.

    >>> m = OnlineMonitor("predicate p = x >= 0\\nspec = G[0, 1] p\\n")
    >>> m.update(0.0, x=1.0).upper, m.update(0.5, x=0.5).upper, m.update(1.0, x=2.0).final
    (1.0, 0.5, False)
    >>> m.update(1.5, x=3.0).robustness
    0.5
    """

    def __init__(self, spec: SpecLike, *, columns: Iterable[str] | None = None, source: str = "<stream>",
                 bounds: bool = True):
        from .spec import Signature, parse_spec, read_spec_text

        if isinstance(spec, ir.Spec):
            resolved = spec
        else:
            text, src = read_spec_text(spec)
            if columns is None:
                resolved = parse_spec(text, Signature.free(), source=src)
            else:
                cols = list(columns)
                try:
                    resolved = parse_spec(text, Signature({c: "column" for c in cols}), source=src)
                except SpecError as first:
                    # a `domain`/`initial` line about a state the stream does not carry is
                    # irrelevant to monitoring, as for stlc.monitor; a missing column is not
                    try:
                        resolved = parse_spec(text, Signature.free(), source=src)
                    except SpecError:
                        raise first from None
                    for pred in ir.predicates(resolved.formula):
                        if any(n not in cols for n in ir.free_names(pred.expr)):
                            raise first from None
        self.spec = resolved
        self.formula = resolved.formula
        self.source = source
        self._want_bounds = bounds
        bad = _unbounded_future(self.formula)
        if bad is not None:
            from .spec.printer import print_formula

            raise SpecError(f"`{print_formula(bad)}` has no interval: the online monitor needs bounded "
                            "future operators (an unbounded G, F or U is final only at the end of the "
                            "stream)", span=bad.span,
                            hint="give it an interval, e.g. G[0, 10], or score the whole trace with "
                                 "`stlc monitor`")
        self.horizon = ir.horizon(self.formula)
        self._clock = _Clock()
        self._nodes: list[_Node] = []
        by_id: dict[int, _Node] = {}
        stack: list[tuple[ir.Formula, bool]] = [(self.formula, False)]
        while stack:                      # distinct nodes, children first, explicit stack
            f, done = stack.pop()
            if id(f) in by_id:
                continue
            kids = ir.formula_children(f)
            if not done:
                stack.append((f, True))
                stack.extend((c, False) for c in reversed(kids) if id(c) not in by_id)
                continue
            node = _make(f, [by_id[id(c)] for c in kids])
            by_id[id(f)] = node
            self._nodes.append(node)
        self._root = by_id[id(self.formula)]
        self._preds = [n for n in self._nodes if isinstance(n, _Pred)]
        self._names = sorted({v for n in self._preds for v in ir.free_names(n.f.expr)})
        self._columns = None if columns is None else tuple(columns)
        self._fast = [_compile_pred(n.f.expr) for n in self._preds]
        self._start: tuple[float, float] | None = None     # (lo, hi) of ρ(φ, t₀) once final
        self._first_value: float | None = None
        self._bool0: bool | None = None
        self._raw: list[list[float]] = [[] for _ in self._preds]    # predicate values, from the clock's base
        self._trimmed_at = 0
        self._reach = {id(n): (_reach_back(n.f), _sample_lookback(n.f)) for n in self._nodes}
        self._region = _root_region(self._root, self._nodes)

    # ------------------------------------------------------------------ input
    def _values(self, t: float, values: Mapping[str, Any]) -> list[float]:
        missing = [n for n in self._names if n not in values]
        if missing:
            from .errors import did_you_mean

            raise TraceError(f"the sample at t = {t:g} has no value for '{missing[0]}'", where=self.source,
                             hint=did_you_mean(missing[0], list(values), what="columns"))
        env: dict[str, float] = {}
        for n in self._names:
            try:
                env[n] = float(values[n])
            except (TypeError, ValueError):
                raise TraceError(f"'{n}' at t = {t:g} is not a number: {values[n]!r}", where=self.source) from None
            if not math.isfinite(env[n]):
                raise TraceError(f"'{n}' at t = {t:g} is {env[n]}", where=self.source,
                                 hint="a trace must hold finite numbers only")
        out = []
        for node, fast in zip(self._preds, self._fast):
            v = None
            if fast is not None:
                try:
                    v = float(fast(env))
                except (ArithmeticError, ValueError):
                    v = None
            if v is None:      # numpy, exactly as the offline monitor evaluates it
                from .numerics.evaluate import evaluate_expr

                arr = evaluate_expr(node.f.expr, {k: np.array([x]) for k, x in env.items()})
                v = float(np.asarray(arr).ravel()[0])
            if not math.isfinite(v):
                from .spec.printer import pred_label as _pred_label

                what = "undefined (NaN)" if v != v else f"infinite ({v:+g})"
                raise TraceError(f"the predicate '{_pred_label(node.f)}' is {what} at t = {t:g}",
                                 span=node.f.span, where=self.source,
                                 hint="a function is used outside its domain there: a division by "
                                      "zero, sqrt or log of a negative value, or an overflow")
            out.append(v)
        return out

    def update(self, t: float, **values: float) -> Verdict:
        """Add the sample at time ``t`` (strictly after the previous one) with one value per
        column; returns the verdict so far and the time points that became final."""
        t = float(t)
        clock = self._clock
        if not math.isfinite(t):
            raise TraceError(f"time {t} is not finite", where=self.source)
        if clock.ended:
            raise UsageError("the stream has ended (finish() was called)")
        if clock.n and not t > clock.last():
            raise TraceError(f"time does not strictly increase: {t:g} after {clock.last():g}",
                             where=self.source, hint="samples must be in time order, without repeats")
        vals = self._values(t, values)
        if clock.n and t - clock.last() < clock.min_step:
            clock.min_step = t - clock.last()
            clock.eps = TIME_RTOL * clock.min_step
        clock.t.append(t)
        clock.n += 1
        for node, v, raw in zip(self._preds, vals, self._raw):
            node.fresh.append(v)
            raw.append(v)
        return self._step(t)

    def finish(self) -> Verdict:
        """End the stream: every window is closed (cut at the last sample, as offline)."""
        clock = self._clock
        if not clock.n:
            raise UsageError("no sample was given")
        if clock.ended:
            raise UsageError("finish() was already called")
        clock.ended = True
        return self._step(clock.last())

    # ------------------------------------------------------------------ evaluation
    def _step(self, t: float) -> Verdict:
        root = self._root
        before = root.n
        for node in self._nodes:
            node.advance(self._clock)
        decided = tuple((self._clock.at(k), root.get(k)) for k in range(before, root.n))
        if before == 0 and root.n > 0:
            v = root.get(0)
            self._start = (v, v)
            if v == 0:          # decide by the Boolean semantics before any sample is dropped
                self._bool0 = self._boolean_at_start()
        self._trim()
        if self._start is not None:
            lo, hi = self._start
        elif self._want_bounds:
            lo, hi = self._bounds_at_start()
        else:
            lo, hi = -INF, INF
        return Verdict(t, lo, hi, self._decide(lo, hi), decided)

    def _decide(self, lo: float, hi: float) -> bool | None:
        if lo > 0:
            return True
        if hi < 0:
            return False
        if lo == hi == 0:
            if self._bool0 is None:
                self._bool0 = self._boolean_at_start()
            return self._bool0
        return None

    def _boolean_at_start(self) -> bool:
        """ρ(φ, t₀) = 0 exactly: the Boolean semantics on the samples kept (all of them, since
        t₀ became final within the first horizon)."""
        from .numerics.robustness import robustness

        times = np.array(self._clock.t)
        sig = {}
        for node, raw in zip(self._preds, self._raw):
            h = np.array(raw)
            sig[id(node.f)] = np.where(h > 0 if node.f.strict else h >= 0, 1.0, -1.0)
        return bool(robustness(self.formula, times, lambda p: sig[id(p)]).value[0] > 0)

    def _trim(self) -> None:
        """Drop what no operator will read again (memory bounded by the formula's reach); runs
        every few hundred samples, so its cost is amortised."""
        clock = self._clock
        if self._start is None or clock.n - self._trimmed_at < _TRIM_EVERY:
            return                      # ρ(φ, t₀) not final yet: keep everything since t₀
        self._trimmed_at = clock.n
        need: dict[int, int] = {}
        for node in self._nodes:
            for kid, k in zip(node.kids, node.need()):
                need[id(kid)] = min(need.get(id(kid), k), k)
        keep_t = clock.n
        for node in self._nodes:
            keep = node.n if node is self._root else min(need.get(id(node), node.n), node.n)
            node.trim(keep)
            keep_t = min(keep_t, node.base, node.time_need(), self._reach_from(node))
        drop = keep_t - clock.base
        if drop > 0:
            for raw in self._raw:
                del raw[:drop]
            del clock.t[:drop]
            clock.base = keep_t

    def _reach_from(self, node: _Node) -> int:
        """The first sample the bounds of ``node``'s pending time points read: back by its
        reach in seconds and by its sample look-back (prev, rise, fall)."""
        clock = self._clock
        k = min(node.n, clock.n - 1)
        back, samples = self._reach[id(node)]
        j = bisect.bisect_left(clock.t, clock.at(k) - back - 2 * clock.tol()) + clock.base
        return max(clock.base, j - samples)

    # ------------------------------------------------------------------ bounds
    def _bounds_arrays(self) -> tuple[NDArray, NDArray, NDArray, int]:
        """Interval robustness of every operator over the samples kept (open end unless the
        stream ended): (times, lo, hi, index of the first sample kept)."""
        clock = self._clock
        times = np.array(clock.t)
        tol = clock.tol()
        base = clock.base
        T = times.size
        vals: dict[int, tuple[NDArray, NDArray]] = {}
        raw = {id(n): np.array(r)[None, :] for n, r in zip(self._preds, self._raw)}
        for node in self._nodes:
            f = node.f
            if isinstance(node, _Pred):
                x = raw[id(node)]
                vals[id(f)] = (x, x)
                continue
            kids = [vals[id(c.f)] for c in node.kids]
            if getattr(node, "running", False):
                lo, hi = self._running_bounds(node, kids, T)
            else:
                lo, hi = bounds_step(f, kids, times, tol, open_end=not clock.ended)
            vals[id(f)] = (np.broadcast_to(lo, (1, T)), np.broadcast_to(hi, (1, T)))
        lo, hi = vals[id(self.formula)]
        return times, np.array(lo[0]), np.array(hi[0]), base

    def _running_bounds(self, node: _Node, kids, T: int) -> tuple[NDArray, NDArray]:
        """Bounds of an unbounded past operator: its final values, then its running value
        continued over the pending samples."""
        base = self._clock.base
        lo = np.full((1, T), np.nan)
        hi = np.full((1, T), np.nan)
        s = node.base - base
        done = np.array(node.vals, dtype=np.float64)
        lo[0, s: s + done.size] = done
        hi[0, s: s + done.size] = done
        i0 = node.n - base
        if isinstance(node, _MinMax):
            (cl, ch), = kids
            op = np.minimum if node.is_min else np.maximum
            acc = node.dq.value()
            lo[0, i0:] = op(acc, op.accumulate(np.broadcast_to(cl, (1, T))[0, i0:]))
            hi[0, i0:] = op(acc, op.accumulate(np.broadcast_to(ch, (1, T))[0, i0:]))
        else:
            (pl, ph), (ql, qh) = [(np.broadcast_to(a, (1, T))[0], np.broadcast_to(b, (1, T))[0]) for a, b in kids]
            vl = vh = node.state
            for i in range(i0, T):
                vl = min(pl[i], max(ql[i], vl))
                vh = min(ph[i], max(qh[i], vh))
                lo[0, i] = vl
                hi[0, i] = vh
        return lo, hi

    def _bounds_at_start(self) -> tuple[float, float]:
        """The bounds of ρ(φ, t₀) while it is not final (the first horizon: nothing is trimmed
        yet).  Equal to ``_bounds_arrays()`` at index 0, at a cost that grows with the operators'
        lags rather than with the samples so far: an operator's values that are final are its
        streaming values, so only its pending tail is computed (from a segment that covers its
        own window), and the root region (the root and what it reaches through ¬ ∧ ∨ ↔ xor, down
        to the first G, F or U) is evaluated at t₀ alone."""
        clock = self._clock
        if not clock.n:
            return -INF, INF
        if clock.base != 0 or self._region is None:
            _, lo, hi, _ = self._bounds_arrays()
            return float(lo[0]), float(hi[0])
        times = np.array(clock.t)
        n = times.size
        tol = clock.eps
        open_end = not clock.ended
        arr: dict[int, tuple[NDArray, NDArray]] = {}       # (1, n) arrays over all samples
        at0: dict[int, tuple[float, float]] = {}
        for node, raw in zip(self._preds, self._raw):
            x = np.array(raw)[None, :]
            arr[id(node)] = (x, x)
            at0[id(node)] = (float(x[0, 0]), float(x[0, 0]))
        pointwise, temporal, needs = self._region
        for node in self._nodes:
            if isinstance(node, _Pred):
                continue
            f = node.f
            key = id(node)
            if key in needs:
                if getattr(node, "running", False):
                    lo, hi = self._running_bounds(node, [arr[id(c)] for c in node.kids], n)
                else:
                    lo, hi = self._tail_bounds(node, arr, times, tol, open_end)
                arr[key] = (lo, hi)
                at0[key] = (float(lo[0, 0]), float(hi[0, 0]))
            elif key in temporal:
                at0[key] = _bounds_at_zero(f, [arr[id(c)] for c in node.kids], times, tol, open_end)
            elif key in pointwise:
                kids = [(np.array([[at0[id(c)][0]]]), np.array([[at0[id(c)][1]]])) for c in node.kids]
                lo, hi = bounds_step(f, kids, times[:1], 0.0, open_end=False)
                at0[key] = (float(np.asarray(lo).ravel()[0]), float(np.asarray(hi).ravel()[0]))
        return at0[id(self._root)]

    def _tail_bounds(self, node: _Node, arr, times: NDArray, tol: float, open_end: bool):
        """Bounds of ``node`` at every sample: its final values, then bounds_step on the pending
        tail, computed on a segment that reaches back over the node's own window."""
        n = times.size
        lo = np.empty((1, n))
        hi = np.empty((1, n))
        m = min(node.n, n)
        done = np.array(node.vals[:m], dtype=np.float64)
        lo[0, :m] = done
        hi[0, :m] = done
        if m == n:
            return lo, hi
        f = node.f
        back = f.b if isinstance(f, ir.PAST_TYPES) else 0.0
        s = int(np.searchsorted(times, times[m] - back - 2 * tol, side="left"))
        s = max(0, s - 1)                    # one sample more for prev / rise / fall
        kids = [(a[:, s:], b[:, s:]) for a, b in (arr[id(c)] for c in node.kids)]
        tlo, thi = bounds_step(f, kids, times[s:], tol, open_end=open_end)
        lo[0, m:] = np.broadcast_to(tlo, (1, n - s))[0, m - s:]
        hi[0, m:] = np.broadcast_to(thi, (1, n - s))[0, m - s:]
        return lo, hi

    def pending(self) -> tuple[NDArray, NDArray, NDArray]:
        """``(times, lower, upper)`` of the time points that are not final yet: the interval of
        values ρ(φ, t_k) can still take, whatever the stream brings."""
        if not self._clock.n:
            return np.empty(0), np.empty(0), np.empty(0)
        if isinstance(self.formula, ir.Pred):
            return np.empty(0), np.empty(0), np.empty(0)
        times, lo, hi, base = self._bounds_arrays()
        s = self._root.n - base
        return times[s:], lo[s:], hi[s:]

    @property
    def final_count(self) -> int:
        """How many time points have a final value."""
        return self._root.n

    def memory(self) -> int:
        """The number of values held (samples, operator buffers): bounded by the formula's
        reach, not by the trace length."""
        total = len(self._clock.t) + sum(len(r) for r in self._raw)
        for node in self._nodes:
            total += len(node.vals)
            if isinstance(node, _MinMax):
                total += len(node.dq.q)
            if isinstance(node, _UntilSince):
                total += len(node.amin.q) + len(node.agg.front) + len(node.agg.back)
        return total


_POINTWISE = (ir.Not, ir.And, ir.Or, ir.Iff, ir.Xor)


def _root_region(root: _Node, nodes: list[_Node]):
    """(pointwise, temporal, needs): the ids of the root region's pointwise nodes, of its first
    G, F and U nodes (both evaluated at t₀ only), and of every other node, whose whole signal is
    computed.  A node shared between the region and a whole-signal operand is computed whole."""
    pointwise: set[int] = set()
    temporal: set[int] = set()
    stack = [root]
    while stack:
        node = stack.pop()
        if id(node) in pointwise or id(node) in temporal:
            continue
        if isinstance(node.f, _POINTWISE):
            pointwise.add(id(node))
            stack.extend(node.kids)
        elif isinstance(node.f, (ir.Always, ir.Eventually, ir.Until)):
            temporal.add(id(node))
    by_id = {id(n): n for n in nodes}
    changed = True
    while changed:
        changed = False
        needs = {k for k in by_id if k not in pointwise and k not in temporal}
        for k in needs | temporal:
            for c in by_id[k].kids:
                if id(c) in pointwise or id(c) in temporal:
                    pointwise.discard(id(c))
                    temporal.discard(id(c))
                    changed = True
    needs = {k for k in by_id if k not in pointwise and k not in temporal}
    return pointwise, temporal, needs


def _bounds_at_zero(f: ir.Formula, kids, times: NDArray, tol: float, open_end: bool) -> tuple[float, float]:
    """The bounds of G, F or U at the first sample from its operands' bounds at every sample:
    one reduction over the window of t₀ (the interval extension of bounds_step at k = 0)."""
    lo_k, hi_k = window_bounds(times, f.a, f.b, tol, at=times[:1])
    s, e = int(lo_k[0]), int(hi_k[0])
    incomplete = open_end and times[0] + f.b + tol > times[-1]
    if isinstance(f, (ir.Always, ir.Eventually)):
        (xl, xh), = kids
        is_min = isinstance(f, ir.Always)
        if e < s:
            lo = hi = INF if is_min else -INF
        else:
            red = np.min if is_min else np.max
            lo, hi = float(red(xl[0, s:e + 1])), float(red(xh[0, s:e + 1]))
        if incomplete:
            if is_min:
                lo = -INF
            else:
                hi = INF
        return lo, hi
    (pl, ph), (ql, qh) = kids
    out = []
    for p_, q_ in ((pl[0], ql[0]), (ph[0], qh[0])):
        if e < s:
            v = -INF
        else:
            run = np.minimum.accumulate(p_[: e + 1])
            v = float(np.max(np.minimum(q_[s: e + 1], run[s: e + 1])))
        out.append(v)
    lo, hi = out
    if incomplete:
        hi = max(hi, float(np.min(ph[0])))
    return lo, hi


def _unbounded_future(f: ir.Formula) -> ir.Formula | None:
    for node in ir.postorder(f):
        if isinstance(node, ir.TEMPORAL_TYPES) and math.isinf(node.b):
            return node
    return None


def _reach_back(f: ir.Formula) -> float:
    """How far back, in seconds, the bounds of ``f`` at a pending time point read samples: the
    history of ``f`` where an unbounded past operator adds nothing (its running value holds the
    rest)."""
    memo: dict[int, float] = {}
    for node in ir.postorder(f):
        kids = [memo[id(c)] for c in ir.formula_children(node)]
        own = node.b if isinstance(node, ir.PAST_TYPES) and not math.isinf(node.b) else 0.0
        memo[id(node)] = own + (max(kids) if kids else 0.0)
    return memo[id(f)]


def _sample_lookback(f: ir.Formula) -> int:
    """The largest number of prev / rise / fall on a path: how many samples f looks back
    beyond its history in seconds."""
    memo: dict[int, int] = {}
    for node in ir.postorder(f):
        kids = [memo[id(c)] for c in ir.formula_children(node)]
        memo[id(node)] = (max(kids) if kids else 0) + (1 if isinstance(node, (ir.Prev, ir.Rise, ir.Fall)) else 0)
    return memo[id(f)] + 1
