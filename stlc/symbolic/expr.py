"""IR expressions ⇄ sympy.

:func:`to_sympy` maps an :mod:`stlc.spec.ir` expression to a sympy expression over real symbols;
:func:`from_sympy` maps a sympy expression (for instance a derivative) back to the IR, so that the
numerics and interval layers never need sympy.  Both walk with an explicit stack (no recursion).

Translation table (IR ↔ sympy)::

    Num(c)              Integer(c) when c is integral, else Float(c)   (exact double kept)
    Var(n)              the Symbol in ``symbols[n]``, or a number in ``values[n]`` (parameters)
    Neg(a)              -a
    a + b, a - b        Add
    a * b, a / b        Mul, Mul(a, Pow(b, -1))
    a ^ b               Pow(a, b)
    norm(a1..ak)        sqrt(a1² + ... + ak²)        (Euclidean norm)
    abs, sqrt, exp, log, sin, cos, tan, tanh, atan2, min, max
                        Abs, sqrt, exp, log (natural), sin, cos, tan, tanh, atan2, Min, Max

No user text ever reaches sympy: strings are parsed by our grammar into IR first, and sympy only
ever sees objects built here (never ``sympify``/``parse_expr``).
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

from ._sympy import sympy

from ..errors import InternalError
from ..spec import ir


class NotRepresentable(Exception):
    """A sympy expression uses a function the IR has no word for (e.g. Heaviside, sign)."""


def make_symbols(names: Sequence[str]) -> dict[str, sympy.Symbol]:
    """One real sympy Symbol per name (real, so that d|x|/dx = sign(x) and √(x²) = |x|)."""
    return {n: sympy.Symbol(n, real=True) for n in names}


def number(value: float) -> sympy.Expr:
    """A float as a sympy number: Integer when integral (so x^2 stays a polynomial), else Float."""
    v = float(value)
    if not math.isfinite(v):
        raise InternalError(f"non-finite constant {v!r} in an expression")
    if v.is_integer() and abs(v) < 2**53:
        return sympy.Integer(int(v))
    return sympy.Float(v)


def _norm(args):
    return sympy.sqrt(sympy.Add(*[a**2 for a in args]))


_FUNCS = {
    "abs": lambda a: sympy.Abs(a[0]),
    "sqrt": lambda a: sympy.sqrt(a[0]),
    "exp": lambda a: sympy.exp(a[0]),
    "log": lambda a: sympy.log(a[0]),
    "sin": lambda a: sympy.sin(a[0]),
    "cos": lambda a: sympy.cos(a[0]),
    "tan": lambda a: sympy.tan(a[0]),
    "tanh": lambda a: sympy.tanh(a[0]),
    "atan2": lambda a: sympy.atan2(a[0], a[1]),
    "min": lambda a: sympy.Min(*a),
    "max": lambda a: sympy.Max(*a),
    "norm": _norm,
}


def to_sympy(
    e: ir.Expr,
    symbols: Mapping[str, sympy.Symbol],
    values: Mapping[str, float] | None = None,
) -> sympy.Expr:
    """The sympy form of an IR expression.

    ``symbols`` maps a name to its Symbol; ``values`` maps a name (a parameter) to a number that
    is substituted.  An unknown name is an :class:`InternalError`: names are resolved by the
    grammar and the model schema before this point.
    """
    values = values or {}
    done: dict[int, sympy.Expr] = {}
    stack: list[tuple[ir.Expr, bool]] = [(e, False)]
    while stack:
        node, expanded = stack.pop()
        if id(node) in done:
            continue
        kids = ir.expr_children(node)
        if not expanded and kids:
            stack.append((node, True))
            stack.extend((k, False) for k in reversed(kids))
            continue
        if isinstance(node, ir.Num):
            out = number(node.value)
        elif isinstance(node, ir.Var):
            if node.name in values:
                out = number(values[node.name])
            elif node.name in symbols:
                out = symbols[node.name]
            else:
                raise InternalError(f"unresolved name '{node.name}' reached the symbolic layer")
        elif isinstance(node, ir.Neg):
            out = -done[id(node.arg)]
        elif isinstance(node, ir.BinOp):
            a, b = done[id(node.left)], done[id(node.right)]
            if node.op == "+":
                out = a + b
            elif node.op == "-":
                out = a - b
            elif node.op == "*":
                out = a * b
            elif node.op == "/":
                out = a / b
            elif node.op == "^":
                out = a**b
            else:
                raise InternalError(f"unknown operator {node.op!r}")
        elif isinstance(node, ir.Call):
            fn = _FUNCS.get(node.fn)
            if fn is None:
                raise InternalError(f"unknown function {node.fn!r}")
            out = fn([done[id(a)] for a in node.args])
        else:
            raise InternalError(f"not an expression: {node!r}")
        done[id(node)] = out
    return done[id(e)]


# --------------------------------------------------------------------------- sympy -> IR

_FROM_NAMES = (("sin", "sin"), ("cos", "cos"), ("tan", "tan"), ("tanh", "tanh"), ("exp", "exp"), ("log", "log"),
               ("Abs", "abs"), ("atan2", "atan2"), ("Min", "min"), ("Max", "max"))
_FROM: dict | None = None


def _from_funcs() -> dict:
    """sympy function class → IR function name (built on first use: sympy loads lazily)."""
    global _FROM
    if _FROM is None:
        _FROM = {getattr(sympy, cls): fn for cls, fn in _FROM_NAMES}
    return _FROM


def _num(x) -> ir.Expr:
    v = float(x)
    return ir.Num(v)


def _pow(base: ir.Expr, exp) -> ir.Expr:
    """base^exp for a positive sympy number exp: 1 → base, 1/2 → sqrt(base)."""
    if exp == 1:
        return base
    if exp == sympy.Rational(1, 2):
        return ir.Call("sqrt", (base,))
    return ir.BinOp("^", base, _num(exp))


def _is_negative_number(e) -> bool:
    return e.is_Number and bool(e < 0)


def from_sympy(s: sympy.Expr, names: Mapping[sympy.Symbol, str] | None = None) -> ir.Expr:
    """The IR form of a sympy expression (explicit stack).

    ``names`` maps a Symbol to its IR name (default: the symbol's own name).  Sums become
    left-folded ``+``/``-`` chains, ``x^-1`` becomes ``1 / x``, ``x^(1/2)`` becomes ``sqrt(x)``.
    Raises :class:`NotRepresentable` for functions outside the IR (Heaviside, sign, Piecewise...).
    """
    names = names or {}
    done: dict[sympy.Basic, ir.Expr] = {}
    stack: list[tuple[sympy.Basic, bool]] = [(s, False)]
    while stack:
        node, expanded = stack.pop()
        if node in done:
            continue
        if not expanded and node.args and not node.is_Number:
            stack.append((node, True))
            stack.extend((a, False) for a in reversed(node.args))
            continue
        done[node] = _from_node(node, done, names)
    return done[s]


def _from_node(node, done, names) -> ir.Expr:
    if node.is_Number:
        if not node.is_real or not node.is_finite:
            raise NotRepresentable(f"non-real or infinite number {node}")
        return _num(node)
    if node is sympy.pi:
        return ir.Num(math.pi)
    if node is sympy.E:
        return ir.Num(math.e)
    if node.is_Symbol:
        return ir.Var(names.get(node, node.name))
    if node.is_Add:
        terms = list(node.args)
        # a positive term first, so the chain reads a - b rather than -b + a
        terms.sort(key=lambda t: 1 if t.could_extract_minus_sign() else 0)
        out = done[terms[0]]
        for t in terms[1:]:
            term = done[t]
            if isinstance(term, ir.Neg):
                out = ir.BinOp("-", out, term.arg)
            elif isinstance(term, ir.Num) and term.value < 0:
                out = ir.BinOp("-", out, ir.Num(-term.value))
            else:
                out = ir.BinOp("+", out, term)
        return out
    if node.is_Mul:
        num: list[ir.Expr] = []
        den: list[ir.Expr] = []
        sign = 1.0
        for f in node.args:
            if f.is_Number:
                if f == -1:
                    sign = -sign
                    continue
                if _is_negative_number(f):
                    sign = -sign
                    f = -f
                if f.is_Rational and not f.is_Integer:
                    p, q = f.as_numer_denom()
                    if p != 1:
                        num.append(_num(p))
                    den.append(_num(q))
                    continue
                num.append(_num(f))
            elif f.is_Pow and f.exp.is_Number and bool(f.exp < 0):
                den.append(_pow(done[f.base], -f.exp))
            else:
                num.append(done[f])
        out = num[0] if num else ir.Num(1.0)
        for f in num[1:]:
            out = ir.BinOp("*", out, f)
        if den:
            d = den[0]
            for f in den[1:]:
                d = ir.BinOp("*", d, f)
            out = ir.BinOp("/", out, d)
        return ir.mk_neg(out) if sign < 0 else out
    if node.is_Pow:
        base, exp = node.args
        if base is sympy.E:
            return ir.Call("exp", (done[exp],))
        if exp.is_Number and bool(exp < 0):
            return ir.BinOp("/", ir.Num(1.0), _pow(done[base], -exp))
        if exp.is_Number:
            return _pow(done[base], exp)
        return ir.BinOp("^", done[base], done[exp])
    if isinstance(node, sympy.atan):
        # sympy rewrites atan2(y, c) with a positive constant c as atan(y/c): atan(z) = atan2(z, 1)
        return ir.Call("atan2", (done[node.args[0]], ir.Num(1.0)))
    for cls, fn in _from_funcs().items():
        if isinstance(node, cls):
            return ir.Call(fn, tuple(done[a] for a in node.args))
    raise NotRepresentable(f"'{type(node).__name__}' has no IR form")


# --------------------------------------------------------------------------- linearisation


def jacobian_at(
    exprs: Sequence[ir.Expr],
    wrt: Sequence[str],
    at: Mapping[str, float],
    values: Mapping[str, float] | None = None,
):
    """∂e_i/∂w_j evaluated at the point ``at`` (every free name must be in ``at`` or ``values``).

    Returns a float numpy array of shape (len(exprs), len(wrt)); a non-finite entry (e.g. a
    derivative of |x| at a kink under sympy's conventions) is returned as is for the caller to
    reject.
    """
    import numpy as np

    names = sorted(set(at) | set(wrt))
    syms = make_symbols(names)
    subs = {syms[n]: number(v) for n, v in at.items()}
    out = np.zeros((len(exprs), len(wrt)))
    for i, e in enumerate(exprs):
        se = to_sympy(e, syms, values)
        for j, w in enumerate(wrt):
            d = sympy.diff(se, syms[w]).subs(subs)
            try:
                out[i, j] = float(d.evalf())
            except (TypeError, ValueError):
                out[i, j] = float("nan")
    return out


def evaluate_at(
    exprs: Sequence[ir.Expr], at: Mapping[str, float], values: Mapping[str, float] | None = None
):
    """The numbers e_i(at), evaluated through sympy (a slow, exact-ish reference)."""
    import numpy as np

    syms = make_symbols(list(at))
    subs = {syms[n]: number(v) for n, v in at.items()}
    out = np.zeros(len(exprs))
    for i, e in enumerate(exprs):
        try:
            out[i] = float(to_sympy(e, syms, values).subs(subs).evalf())
        except (TypeError, ValueError):
            out[i] = float("nan")
    return out


def gradient_ir(e: ir.Expr, names: Sequence[str]) -> tuple[ir.Expr, ...] | None:
    """∂e/∂x_i for each name, as IR (None when a derivative needs a function the IR lacks,
    e.g. the Heaviside step of a saturation or abs)."""
    syms = make_symbols(list(dict.fromkeys([*names, *ir.free_names(e)])))
    s = to_sympy(e, syms)
    back = {sym: n for n, sym in syms.items()}
    try:
        return tuple(from_sympy(sympy.diff(s, syms[n]), back) for n in names)
    except NotRepresentable:
        return None
