"""Compiling expressions of :mod:`stlc.spec.ir` into interval evaluators.

:func:`compile_interval` turns one or more expressions into an :class:`IntervalProgram`: an
explicit instruction list (postorder, no recursion), with structurally equal subexpressions in
one slot (so ``e*e`` is the square of ``e``, which is tight), constant subtrees folded at
compile time with the same interval operations, and slots released after their last use.
Evaluating it on boxes gives, for each expression ``f`` and box ``B``,

    f(x) ∈ [lo, hi]   for every x ∈ B at which f is defined,

and ``ok`` (every operation defined on the whole box; see the package docstring).
:func:`eval_interval` and :func:`eval_interval_checked` compile and evaluate one expression.

A :class:`~stlc.spec.ir.Num` is the point interval of its float, except ``±π``, which is widened
to ``[fl(π), fl(π)⁺]`` so that it contains the real π.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence, Union

import numpy as np
from numpy.typing import NDArray

from ...errors import UsageError, did_you_mean
from ...spec import ir
from .arith import (
    _INF, _MAX_INT_POW, _PI_HI, _PI_LO, Interval, IntervalDomainError, IntervalResult,
    _as_interval, _Dom, _scale, iabs, iadd, iatan2, icos, idiv, iexp, ilog, imax, imin, imul,
    ineg, inorm, ipow, ipow_int, isin, isqr, isqrt, isub, itan, itanh,
)

__all__ = ["IntervalProgram", "BoxValue", "compile_interval", "eval_interval",
           "eval_interval_checked"]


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
