"""Numpy evaluation of the expression IR: the slow-but-clear evaluator.

:func:`evaluate_expr` gives the value of an :mod:`stlc.spec.ir` expression over arrays of any
(broadcast-compatible) shape.  It is the reference the generated kernels of
:mod:`stlc.symbolic` are tested against, so it follows the IR definitions literally:

=====================  =================================================================
``Num(c)``             the constant ``c`` (a 0-d array)
``Var(n)``             ``env[n]`` as a float64 array
``Neg(e)``             ``-e``
``BinOp(op, l, r)``    ``l + r``, ``l - r``, ``l * r``, ``l / r``; ``l ^ r`` is the power ``l**r``
``norm(e1..en)``       the 2-norm ``sqrt(e1² + ... + en²)``
``min/max(e1..en)``    elementwise min / max over the arguments
``atan2(y, x)``        the angle of the point (x, y), ``numpy.arctan2(y, x)``
``abs sqrt exp log``   elementwise, numpy semantics (``log`` is the natural logarithm)
``sin cos tan tanh``
=====================  =================================================================

Arguments broadcast against each other by numpy's rules.  Floating-point exceptions follow IEEE
754 without warnings (``sqrt(-1)`` is NaN, ``1/0`` is inf); callers that need finite values check
the result (the monitor does, and names the predicate and the row).

Expressions are walked with an explicit stack, so a 5000-deep expression is fine.
"""

from __future__ import annotations

from typing import Callable, Mapping

import numpy as np
from numpy.typing import NDArray

from ..errors import UsageError, did_you_mean
from ..spec import ir

__all__ = ["evaluate_expr", "evaluate_pred", "UNARY", "BINARY"]

#: one-argument functions of the IR, elementwise
UNARY: dict[str, Callable[[NDArray], NDArray]] = {
    "abs": np.abs,
    "sqrt": np.sqrt,
    "exp": np.exp,
    "log": np.log,
    "sin": np.sin,
    "cos": np.cos,
    "tan": np.tan,
    "tanh": np.tanh,
}

#: binary operators of the IR; ``^`` is the power
BINARY: dict[str, Callable[[NDArray, NDArray], NDArray]] = {
    "+": np.add,
    "-": np.subtract,
    "*": np.multiply,
    "/": np.divide,
    "^": np.power,
}


def _call(fn: str, args: list[NDArray]) -> NDArray:
    if fn in UNARY:
        if len(args) != 1:
            raise UsageError(f"{fn}() takes 1 argument, got {len(args)}")
        return UNARY[fn](args[0])
    if fn == "atan2":
        if len(args) != 2:
            raise UsageError(f"atan2() takes 2 arguments (y, x), got {len(args)}")
        return np.arctan2(args[0], args[1])
    if not args:
        raise UsageError(f"{fn}() needs at least one argument")
    if fn == "norm":
        total = np.square(args[0])
        for a in args[1:]:
            total = total + np.square(a)
        return np.sqrt(total)
    if fn in ("min", "max"):
        op = np.minimum if fn == "min" else np.maximum
        out = np.asarray(args[0], dtype=np.float64)
        for a in args[1:]:
            out = op(out, a)
        return out
    raise UsageError(f"unknown function '{fn}'", hint=did_you_mean(fn, ir.FUNCTIONS, what="functions"))


def evaluate_expr(expr: ir.Expr, env: Mapping[str, NDArray]) -> NDArray:
    """The value of ``expr`` with each ``Var(n)`` bound to ``env[n]`` (float64, broadcast).

    Returns an ndarray of the broadcast shape of the names used (0-d for a constant
    expression).  A name missing from ``env`` is a :class:`~stlc.errors.UsageError` with a
    "did you mean" hint.
    """
    values: dict[int, NDArray] = {}
    cache: dict[str, NDArray] = {}
    stack: list[tuple[ir.Expr, bool]] = [(expr, False)]
    with np.errstate(all="ignore"):
        while stack:
            node, expanded = stack.pop()
            key = id(node)
            if key in values and not expanded:
                continue  # a shared subexpression already evaluated
            if isinstance(node, ir.Num):
                values[key] = np.asarray(node.value, dtype=np.float64)
                continue
            if isinstance(node, ir.Var):
                name = node.name
                if name not in cache:
                    if name not in env:
                        raise UsageError(f"no value for the name '{name}'",
                                         span=node.span, hint=did_you_mean(name, env))
                    cache[name] = np.asarray(env[name], dtype=np.float64)
                values[key] = cache[name]
                continue
            if not isinstance(node, ir.EXPR_TYPES):
                raise UsageError(f"not an expression: {type(node).__name__}")
            kids = ir.expr_children(node)
            if not expanded:
                stack.append((node, True))
                for ch in reversed(kids):
                    if id(ch) not in values:
                        stack.append((ch, False))
                continue
            args = [values[id(ch)] for ch in kids]
            if isinstance(node, ir.Neg):
                values[key] = np.negative(args[0])
            elif isinstance(node, ir.BinOp):
                if node.op not in BINARY:
                    raise UsageError(f"unknown operator '{node.op}'")
                values[key] = BINARY[node.op](args[0], args[1])
            else:
                values[key] = np.asarray(_call(node.fn, args), dtype=np.float64)
    return np.asarray(values[id(expr)], dtype=np.float64)


def evaluate_pred(pred: ir.Pred, env: Mapping[str, NDArray]) -> NDArray:
    """The robustness signal of the predicate ``expr >= 0`` (or ``> 0``): ρ(h ≥ 0, t) = h(t).

    Strictness does not change the value; it only matters for the Boolean verdict at exactly 0.
    """
    if not isinstance(pred, ir.Pred):
        raise UsageError(f"not a predicate: {type(pred).__name__}")
    return evaluate_expr(pred.expr, env)
