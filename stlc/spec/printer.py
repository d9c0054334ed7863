"""IR → canonical text that parses back to the same IR: ``parse(print(ir)) == ir``.

Canonical choices: ASCII operators (``& | ! G F U``), one space around binary operators,
intervals as ``[a, b]``, integral floats without a decimal point, other floats as Python's
shortest round-tripping ``repr``, ``pi`` for math.pi, predicates as ``h >= 0`` / ``h > 0``,
parentheses only where precedence needs them.  Implications never appear (the IR holds them as
``!a | b``).  Walks use explicit stacks.
"""

from __future__ import annotations

import math

from . import ir

# expression precedence: higher binds tighter
_P_ADD, _P_MUL, _P_NEG, _P_POW, _P_ATOM = 1, 2, 3, 4, 5
_EXPR_PREC = {"+": _P_ADD, "-": _P_ADD, "*": _P_MUL, "/": _P_MUL, "^": _P_POW}
# formula precedence (the grammar's levels; `->` never appears in the IR)
_F_IFF, _F_OR, _F_XOR, _F_AND, _F_UNTIL, _F_UNARY, _F_ATOM = 1, 2, 3, 4, 5, 6, 7
_UNARY_WORD = {ir.Always: "G", ir.Eventually: "F", ir.Once: "O", ir.Historically: "H"}
_BINARY_WORD = {ir.Until: "U", ir.Since: "S"}


def format_number(v: float) -> str:
    v = float(v)
    if v == math.pi:
        return "pi"
    if v == -math.pi:
        return "-pi"
    if v.is_integer() and abs(v) < 1e16:
        s = str(int(v))
        return "-0" if (v == 0 and math.copysign(1.0, v) < 0) else s
    return repr(v)


def _expr_prec(e: ir.Expr) -> int:
    if isinstance(e, ir.BinOp):
        return _EXPR_PREC[e.op]
    if isinstance(e, ir.Neg):
        return _P_NEG
    if isinstance(e, ir.Num) and (e.value < 0 or math.copysign(1.0, e.value) < 0):
        return _P_NEG
    return _P_ATOM


def print_expr(e: ir.Expr) -> str:
    out: dict[int, str] = {}
    stack: list[tuple[ir.Expr, bool]] = [(e, False)]
    while stack:
        n, done = stack.pop()
        kids = ir.expr_children(n)
        if not done and kids:
            stack.append((n, True))
            stack.extend((c, False) for c in reversed(kids))
            continue
        texts = [out[id(c)] for c in kids]
        if isinstance(n, ir.Num):
            out[id(n)] = format_number(n.value)
        elif isinstance(n, ir.Var):
            out[id(n)] = n.name
        elif isinstance(n, ir.Neg):
            t = texts[0]
            if _expr_prec(n.arg) < _P_NEG:
                t = f"({t})"
            elif t.startswith("-"):
                t = f"({t})"
            out[id(n)] = f"-{t}"
        elif isinstance(n, ir.BinOp):
            p = _EXPR_PREC[n.op]
            lt, rt = texts
            lp, rp = _expr_prec(n.left), _expr_prec(n.right)
            if n.op == "^":
                if lp <= p:
                    lt = f"({lt})"
                if rp < _P_NEG:
                    rt = f"({rt})"
            else:
                if lp < p:
                    lt = f"({lt})"
                if rp <= p:
                    rt = f"({rt})"
            out[id(n)] = f"{lt} {n.op} {rt}"
        elif isinstance(n, ir.Call):
            out[id(n)] = f"{n.fn}({', '.join(texts)})"
        else:  # pragma: no cover
            raise TypeError(f"not an expression: {n!r}")
    return out[id(e)]


def pred_label(p: ir.Pred) -> str:
    """How messages name a predicate: its spec name, else its comparison's text."""
    return p.name if p.name else print_pred(p)


def print_pred(p: ir.Pred) -> str:
    """``h >= 0`` / ``h > 0``; the lowered forms of ``l == r`` and ``l != r`` print as such."""
    kind = ir.comparison_kind(p)
    if kind is not None:
        d = p.expr.arg.args[0] if kind == "==" else p.expr.args[0]
        if isinstance(d, ir.BinOp) and d.op == "-" and not (isinstance(d.right, ir.Num) and d.right.value == 0):
            return f"{print_expr(d.left)} {kind} {print_expr(d.right)}"
        if not (isinstance(d, ir.BinOp) and d.op == "-"):
            return f"{print_expr(d)} {kind} 0"
    return f"{print_expr(p.expr)} {'>' if p.strict else '>='} 0"


def _formula_prec(f: ir.Formula) -> int:
    if isinstance(f, ir.Iff):
        return _F_IFF
    if isinstance(f, ir.Or):
        return _F_OR
    if isinstance(f, ir.Xor):
        return _F_XOR
    if isinstance(f, ir.And):
        return _F_AND
    if isinstance(f, (ir.Until, ir.Since)):
        return _F_UNTIL
    if isinstance(f, (ir.Not, ir.Always, ir.Eventually, ir.Once, ir.Historically, ir.Next, ir.Prev)):
        return _F_UNARY
    return _F_ATOM


def _interval(a: float, b: float) -> str:
    return f"[{format_number(a)}, {format_number(b)}]"


def _op_interval(a: float, b: float) -> str:
    """``[a, b]``, or nothing for the unbounded [0, ∞] (``G p``, ``O p``)."""
    if a == 0 and math.isinf(b):
        return ""
    return _interval(a, b)


def print_formula(f: ir.Formula) -> str:
    """Canonical formula text; named predicates print as their names."""
    out: dict[int, str] = {}
    stack: list[tuple[ir.Formula, bool]] = [(f, False)]
    while stack:
        n, done = stack.pop()
        kids = ir.formula_children(n)
        if not done and kids:
            stack.append((n, True))
            stack.extend((c, False) for c in reversed(kids))
            continue
        texts = [out[id(c)] for c in kids]
        if isinstance(n, ir.TrueF):
            out[id(n)] = "true"
        elif isinstance(n, ir.FalseF):
            out[id(n)] = "false"
        elif isinstance(n, ir.Pred):
            out[id(n)] = n.name if n.name is not None else print_pred(n)
        elif isinstance(n, (ir.Rise, ir.Fall)):
            out[id(n)] = f"{'rise' if isinstance(n, ir.Rise) else 'fall'}({texts[0]})"
        elif isinstance(n, (ir.Not, ir.Always, ir.Eventually, ir.Once, ir.Historically, ir.Next, ir.Prev)):
            t = texts[0]
            if _formula_prec(n.arg) < _F_UNARY:
                t = f"({t})"
            if isinstance(n, ir.Not):
                # `!x >= 0` would parse as !(x >= 0) anyway, but `!(x >= 0)` reads better
                if isinstance(n.arg, ir.Pred) and n.arg.name is None:
                    t = f"({t})"
                out[id(n)] = f"!{t}"
            elif isinstance(n, ir.Next):
                out[id(n)] = f"X {t}"
            elif isinstance(n, ir.Prev):
                out[id(n)] = f"prev {t}"
            else:
                out[id(n)] = f"{_UNARY_WORD[type(n)]}{_op_interval(n.a, n.b)} {t}"
        elif isinstance(n, (ir.Until, ir.Since)):
            lt, rt = texts
            if _formula_prec(n.left) <= _F_UNTIL:
                lt = f"({lt})"
            if _formula_prec(n.right) < _F_UNTIL:
                rt = f"({rt})"
            iv = _op_interval(n.a, n.b)
            out[id(n)] = f"{lt} {_BINARY_WORD[type(n)]}{iv} {rt}"
        elif isinstance(n, (ir.Iff, ir.Xor)):
            p = _formula_prec(n)
            lt, rt = texts
            if _formula_prec(n.left) < p:
                lt = f"({lt})"
            if _formula_prec(n.right) <= p:
                rt = f"({rt})"
            out[id(n)] = f"{lt} {'<->' if isinstance(n, ir.Iff) else 'xor'} {rt}"
        elif isinstance(n, (ir.And, ir.Or)):
            p = _formula_prec(n)
            sep = " & " if isinstance(n, ir.And) else " | "
            parts = [f"({t})" if _formula_prec(c) <= p else t for c, t in zip(n.args, texts)]
            out[id(n)] = sep.join(parts)
        else:  # pragma: no cover
            raise TypeError(f"not a formula: {n!r}")
    return out[id(f)]


def print_spec(spec: ir.Spec) -> str:
    """The whole task as canonical spec text (lets are already inlined in the IR)."""
    lines: list[str] = []
    if spec.model:
        lines.append(f"model {spec.model}")
    for name, p in spec.predicates:
        lines.append(f"predicate {name} = {print_pred(p)}")
    for name, a in spec.alphas:
        lines.append(f"alpha {name} = {a if isinstance(a, str) else print_expr(a)}")
    for name, (lo, hi) in spec.domain:
        lines.append(f"domain {name} in {_interval(lo, hi)}")
    for name, (lo, hi) in spec.initial_box:
        lines.append(f"initial {name} in {_interval(lo, hi)}")
    for c in spec.initial_constraints:
        lines.append(f"initial {print_expr(c.expr)} {'>' if c.strict else '>='} 0")
    if spec.lipschitz is not None:
        lines.append(f"assume lipschitz {format_number(spec.lipschitz)}")
    if spec.invariant:
        lines.append("assume invariant")
    if spec.require is not None:
        lines.append(f"require delta >= {format_number(spec.require)}")
    if spec.region is not None:
        lines.append(f"region {spec.region}")
    lines.append(f"spec = {print_formula(spec.formula)}")
    return "\n".join(lines) + "\n"
