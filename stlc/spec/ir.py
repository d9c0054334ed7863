"""The frozen, normalised formula and expression IR.

Expressions (arithmetic over resolved names)::

    Num(value)                 a float constant (``pi`` is Num(math.pi))
    Var(name)                  a state, input, parameter, trace column, or ``h`` in an alpha line
    Neg(arg)                   unary minus; Neg(Num(c)) normalises to Num(-c)
    BinOp(op, left, right)     op in + - * / ^
    Call(fn, args)             fn in FUNCTIONS, arity checked on construction by the lowering

Formulas::

    TrueF(), FalseF()
    Pred(expr, strict, name)   the predicate ``expr >= 0`` (``expr > 0`` when strict); ``lhs OP rhs``
                               normalises to ``lhs - rhs >= 0`` for >=, > and ``rhs - lhs >= 0`` for <=, <.
                               ``name`` is the spec's predicate name, or None for an inline comparison.
    Not(arg)
    And(args), Or(args)        n-ary, flattened, constants absorbed; ``a -> b`` is Or(Not(a), b)
    Always(a, b, arg)          G[a,b]            (G without an interval: a = 0, b = ∞)
    Eventually(a, b, arg)      F[a,b]            (F: a = 0, b = ∞)
    Until(a, b, left, right)   left U[a,b] right (U: a = 0, b = ∞)
    Once(a, b, arg)            O[a,b], past      (O: a = 0, b = ∞, from the trace start)
    Historically(a, b, arg)    H[a,b], past
    Since(a, b, left, right)   left S[a,b] right, past
    Next(arg), Prev(arg)       X φ, prev φ: one sample ahead / back
    Rise(arg), Fall(arg)       rise(φ) = φ ∧ prev ¬φ, fall(φ) = ¬φ ∧ prev φ
    Iff(left, right)           left <-> right
    Xor(left, right)           left xor right

An interval without bounds is stored as ``[0, ∞]`` (``math.inf``): "to the end of the trace" for
future operators, "from its start" for past ones; :func:`unbounded` finds such operators.
``l == r`` and ``l != r`` are predicates: ``-abs(l - r) >= 0`` and ``abs(l - r) > 0``
(:func:`comparison_kind` recognises them).

Normalisation happens in the smart constructors :func:`mk_not`, :func:`mk_and`, :func:`mk_or`,
:func:`mk_neg`, :func:`mk_implies`; every IR built through them is in normal form, so the
canonical printer and the parser agree (``parse(print(ir)) == ir``).

Spans are carried for diagnostics but never take part in equality.  Deep formulas are walked
with an explicit stack (:func:`postorder`), never by recursion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterator, Union

from ..errors import Span

#: function name -> (min arity, max arity or None for variadic)
FUNCTIONS: dict[str, tuple[int, int | None]] = {
    "norm": (1, None),
    "abs": (1, 1),
    "sqrt": (1, 1),
    "exp": (1, 1),
    "log": (1, 1),
    "sin": (1, 1),
    "cos": (1, 1),
    "tan": (1, 1),
    "tanh": (1, 1),
    "atan2": (2, 2),
    "min": (1, None),
    "max": (1, None),
}

CONSTANTS: dict[str, float] = {"pi": math.pi}

BINOPS = ("+", "-", "*", "/", "^")


def _span() -> Span | None:
    return field(default=None, compare=False, repr=False)  # type: ignore[return-value]


# --------------------------------------------------------------------------- expressions


@dataclass(frozen=True, slots=True)
class Num:
    value: float
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Var:
    name: str
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Neg:
    arg: "Expr"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class BinOp:
    op: str
    left: "Expr"
    right: "Expr"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Call:
    fn: str
    args: tuple["Expr", ...]
    span: Span | None = _span()


Expr = Union[Num, Var, Neg, BinOp, Call]
EXPR_TYPES = (Num, Var, Neg, BinOp, Call)


def mk_neg(arg: Expr, span: Span | None = None) -> Expr:
    """-arg, with Neg(Num(c)) folded to Num(-c) so that printed negative numbers parse back."""
    if isinstance(arg, Num):
        return Num(-arg.value, span or arg.span)
    return Neg(arg, span)


def expr_children(e: Expr) -> tuple[Expr, ...]:
    if isinstance(e, Neg):
        return (e.arg,)
    if isinstance(e, BinOp):
        return (e.left, e.right)
    if isinstance(e, Call):
        return e.args
    return ()


def fold_expr(e: Expr, fn):
    """Post-order fold: ``fn(node, [results of its children])`` for every node, with an explicit
    stack (expressions may be thousands deep); shared subtrees are folded once."""
    out: dict[int, object] = {}
    stack: list[tuple[Expr, bool]] = [(e, False)]
    while stack:
        n, done = stack.pop()
        if id(n) in out:
            continue
        kids = expr_children(n)
        if not done and kids:
            stack.append((n, True))
            stack.extend((c, False) for c in reversed(kids))
            continue
        out[id(n)] = fn(n, [out[id(c)] for c in kids])
    return out[id(e)]


def rebuild(n: Expr, kids: list) -> Expr:
    """``n`` with its children replaced (for use inside :func:`fold_expr`)."""
    if isinstance(n, Neg):
        return Neg(kids[0], n.span)
    if isinstance(n, BinOp):
        return BinOp(n.op, kids[0], kids[1], n.span)
    if isinstance(n, Call):
        return Call(n.fn, tuple(kids), n.span)
    return n


def free_names(e: Expr) -> tuple[str, ...]:
    """Names used by an expression, in first-use order (explicit stack, no recursion)."""
    seen: dict[str, None] = {}
    stack = [e]
    while stack:
        node = stack.pop()
        if isinstance(node, Var):
            seen.setdefault(node.name, None)
        else:
            stack.extend(reversed(expr_children(node)))
    return tuple(seen)


# --------------------------------------------------------------------------- formulas


@dataclass(frozen=True, slots=True)
class TrueF:
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class FalseF:
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Pred:
    """``expr >= 0`` (or ``expr > 0`` when ``strict``); robustness is ``expr`` either way."""

    expr: Expr
    strict: bool = False
    name: str | None = None
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Not:
    arg: "Formula"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class And:
    args: tuple["Formula", ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Or:
    args: tuple["Formula", ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Always:
    a: float
    b: float
    arg: "Formula"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Eventually:
    a: float
    b: float
    arg: "Formula"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Until:
    a: float
    b: float
    left: "Formula"
    right: "Formula"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Once:
    """O[a,b] φ: φ held at some time in [t − b, t − a] (past)."""

    a: float
    b: float
    arg: "Formula"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Historically:
    """H[a,b] φ: φ held at every time in [t − b, t − a] (past)."""

    a: float
    b: float
    arg: "Formula"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Since:
    """left S[a,b] right: right held at some t' ∈ [t − b, t − a] and left on all of [t', t]."""

    a: float
    b: float
    left: "Formula"
    right: "Formula"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Next:
    """X φ: φ at the next sample."""

    arg: "Formula"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Prev:
    """prev φ: φ at the previous sample."""

    arg: "Formula"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Rise:
    """rise(φ) = φ ∧ prev ¬φ: φ holds now and did not at the previous sample."""

    arg: "Formula"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Fall:
    """fall(φ) = ¬φ ∧ prev φ."""

    arg: "Formula"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Iff:
    """left ↔ right."""

    left: "Formula"
    right: "Formula"
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Xor:
    """left ⊕ right = ¬(left ↔ right)."""

    left: "Formula"
    right: "Formula"
    span: Span | None = _span()


Formula = Union[TrueF, FalseF, Pred, Not, And, Or, Always, Eventually, Until, Once, Historically,
                Since, Next, Prev, Rise, Fall, Iff, Xor]
FORMULA_TYPES = (TrueF, FalseF, Pred, Not, And, Or, Always, Eventually, Until, Once, Historically,
                 Since, Next, Prev, Rise, Fall, Iff, Xor)
#: the future operators with an interval (bounded or not)
TEMPORAL_TYPES = (Always, Eventually, Until)
#: the past operators with an interval
PAST_TYPES = (Once, Historically, Since)
#: every operator with an interval ``a``, ``b``
INTERVAL_TYPES = TEMPORAL_TYPES + PAST_TYPES
#: the operators defined on samples rather than on time
SAMPLE_TYPES = (Next, Prev, Rise, Fall)
#: the binary Boolean operators beyond ∧ and ∨
BOOLEAN_TYPES = (Iff, Xor)


def mk_not(arg: Formula, span: Span | None = None) -> Formula:
    """¬arg with ¬¬φ = φ, ¬true = false, ¬false = true."""
    if isinstance(arg, Not):
        return arg.arg
    if isinstance(arg, TrueF):
        return FalseF(span or arg.span)
    if isinstance(arg, FalseF):
        return TrueF(span or arg.span)
    return Not(arg, span)


def _mk_nary(cls, unit, absorb, args, span):
    flat: list[Formula] = []
    for a in args:
        if isinstance(a, cls):
            flat.extend(a.args)
        else:
            flat.append(a)
    if any(isinstance(a, absorb) for a in flat):
        return absorb(span)
    # a ∧ a = a and a ∨ a = a: an operand repeated (the same node, or a node of the same kind
    # over the same child objects, e.g. `F[0,1] p & F[0,1] p`) is kept once, in first order.
    # The key is shallow, so this never walks (or recursively hashes) a deep operand.
    seen: set = set()
    kept = []
    for a in flat:
        if isinstance(a, unit):
            continue
        k = _shallow_key(a)
        if k not in seen:
            seen.add(k)
            kept.append(a)
    flat = kept
    if not flat:
        return unit(span)
    if len(flat) == 1:
        return flat[0]
    return cls(tuple(flat), span)


def _shallow_key(f: Formula) -> tuple:
    """A node's kind, its own fields and the identities of its children (spans ignored)."""
    if isinstance(f, Pred):
        return (Pred, id(f.expr), f.strict, f.name)
    if isinstance(f, (Always, Eventually)):
        return (type(f), f.a, f.b, id(f.arg))
    if isinstance(f, Until):
        return (Until, f.a, f.b, id(f.left), id(f.right))
    if isinstance(f, Not):
        return (Not, id(f.arg))
    if isinstance(f, (And, Or)):
        return (type(f),) + tuple(id(a) for a in f.args)
    return (type(f), id(f))


def mk_and(args, span: Span | None = None) -> Formula:
    """n-ary ∧: flattened, ``true`` dropped, ``false`` absorbing, repeated operands kept once,
    one argument returned as is."""
    return _mk_nary(And, TrueF, FalseF, args, span)


def mk_or(args, span: Span | None = None) -> Formula:
    """n-ary ∨: flattened, ``false`` dropped, ``true`` absorbing."""
    return _mk_nary(Or, FalseF, TrueF, args, span)


def mk_implies(left: Formula, right: Formula, span: Span | None = None) -> Formula:
    """a → b is ¬a ∨ b."""
    return mk_or([mk_not(left), right], span)


_UNARY = (Not, Always, Eventually, Once, Historically, Next, Prev, Rise, Fall)
_BINARY = (Until, Since, Iff, Xor)


def formula_children(f: Formula) -> tuple[Formula, ...]:
    if isinstance(f, _UNARY):
        return (f.arg,)
    if isinstance(f, (And, Or)):
        return f.args
    if isinstance(f, _BINARY):
        return (f.left, f.right)
    return ()


def rebuild_formula(f: Formula, kids) -> Formula:
    """``f`` with its children replaced by ``kids`` (same order as :func:`formula_children`),
    built through the smart constructors for ¬, ∧ and ∨."""
    if isinstance(f, Not):
        return mk_not(kids[0], f.span)
    if isinstance(f, And):
        return mk_and(kids, f.span)
    if isinstance(f, Or):
        return mk_or(kids, f.span)
    if isinstance(f, (Always, Eventually, Once, Historically)):
        return type(f)(f.a, f.b, kids[0], f.span)
    if isinstance(f, (Until, Since)):
        return type(f)(f.a, f.b, kids[0], kids[1], f.span)
    if isinstance(f, (Next, Prev, Rise, Fall)):
        return type(f)(kids[0], f.span)
    if isinstance(f, (Iff, Xor)):
        return type(f)(kids[0], kids[1], f.span)
    return f


def postorder(f: Formula) -> Iterator[Formula]:
    """Every node of ``f``, children before parents, with an explicit stack (no recursion).

    Shared subtrees are visited once per occurrence.
    """
    stack: list[tuple[Formula, bool]] = [(f, False)]
    while stack:
        node, expanded = stack.pop()
        if expanded:
            yield node
            continue
        stack.append((node, True))
        for child in reversed(formula_children(node)):
            stack.append((child, False))


def predicates(f: Formula) -> tuple[Pred, ...]:
    """The distinct predicates of ``f`` in first-occurrence (left-to-right) order."""
    out: list[Pred] = []
    seen: set[int] = set()
    stack = [f]
    while stack:
        node = stack.pop()
        if isinstance(node, Pred):
            if id(node) not in seen and node not in out:
                out.append(node)
            seen.add(id(node))
        else:
            stack.extend(reversed(formula_children(node)))
    return tuple(out)


def horizon(f: Formula) -> float:
    """How far into the future ``f`` looks from t = 0, in seconds::

        hrz(G[a,b] φ) = hrz(F[a,b] φ) = b + hrz(φ),   hrz(φ U[a,b] ψ) = b + max(hrz φ, hrz ψ),
        hrz(O[a,b] φ) = hrz(H[a,b] φ) = hrz(φ),       hrz(φ S[a,b] ψ) = max(hrz φ, hrz ψ),
        hrz(X φ) = hrz(prev φ) = hrz(rise φ) = hrz(fall φ) = hrz(φ),   otherwise the max of the children.

    An unbounded future operator (``G φ``, ``F φ``, ``φ U ψ``, b = ∞) gives ∞.  Past operators
    look back, not ahead, so they add nothing (how far they look back is :func:`history`).  ``X``
    looks one *sample* ahead, which a horizon in seconds cannot express: it adds 0 s here, and
    :func:`sample_based` finds it.
    """
    memo: dict[int, float] = {}
    for node in postorder(f):
        kids = [memo[id(c)] for c in formula_children(node)]
        if isinstance(node, TEMPORAL_TYPES):
            memo[id(node)] = node.b + (max(kids) if kids else 0.0)
        else:
            memo[id(node)] = max(kids) if kids else 0.0
    return memo[id(f)]


def history(f: Formula) -> float:
    """How far into the past ``f`` looks from any time t, in seconds: the mirror of
    :func:`horizon` (hrz⁻(O[a,b] φ) = b + hrz⁻(φ), future operators add nothing); ∞ for an
    unbounded past operator.  ``prev``, ``rise`` and ``fall`` look one sample back and add 0 s."""
    memo: dict[int, float] = {}
    for node in postorder(f):
        kids = [memo[id(c)] for c in formula_children(node)]
        if isinstance(node, PAST_TYPES):
            memo[id(node)] = node.b + (max(kids) if kids else 0.0)
        else:
            memo[id(node)] = max(kids) if kids else 0.0
    return memo[id(f)]


def _preorder(f: Formula) -> Iterator[Formula]:
    stack = [f]
    while stack:
        node = stack.pop()
        yield node
        stack.extend(reversed(formula_children(node)))


def sample_based(f: Formula) -> Formula | None:
    """The first (pre-order, left to right) ``X``, ``prev``, ``rise`` or ``fall`` node of ``f``,
    or None.  These are defined on samples, not on time, so a continuous-time certificate cannot
    speak about them."""
    for node in _preorder(f):
        if isinstance(node, SAMPLE_TYPES):
            return node
    return None


def unbounded(f: Formula) -> Formula | None:
    """The first (pre-order) operator of ``f`` without an interval (``G``, ``F``, ``U``, ``O``,
    ``H``, ``S`` with b = ∞), or None."""
    for node in _preorder(f):
        if isinstance(node, INTERVAL_TYPES) and math.isinf(node.b):
            return node
    return None


def comparison_kind(p: Pred) -> str | None:
    """``"=="`` for a predicate of the form ``-abs(d) >= 0`` (what ``l == r`` lowers to),
    ``"!="`` for ``abs(d) > 0`` (``l != r``), else None."""
    e = p.expr
    if not p.strict and isinstance(e, Neg) and isinstance(e.arg, Call) and e.arg.fn == "abs":
        return "=="
    if p.strict and isinstance(e, Call) and e.fn == "abs":
        return "!="
    return None


# --------------------------------------------------------------------------- the whole spec


@dataclass(frozen=True, slots=True)
class Constraint:
    """An initial-set constraint ``expr >= 0`` (strict or not), e.g. ``norm(x, v) <= 0.1``."""

    expr: Expr
    strict: bool = False
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Spec:
    """One resolved task: the formula plus the statements around it.

    ``predicates`` maps each named predicate (in definition order) to its Pred; ``alphas`` maps
    a predicate name to its class-K expression in the variable ``h``, or the string ``"auto"``.
    ``domain`` and ``initial_box`` map a state name to ``(lo, hi)``.  ``lipschitz`` is a
    user-asserted constant (``assume lipschitz L``), ``invariant`` records ``assume
    invariant``, ``require`` is the bar a pipeline demands of the certified δ, ``region`` is
    the requested invariance region for δ⁰ (``None`` for the default order of checks).
    """

    formula: Formula
    predicates: tuple[tuple[str, Pred], ...] = ()
    alphas: tuple[tuple[str, Union[Expr, str]], ...] = ()
    domain: tuple[tuple[str, tuple[float, float]], ...] = ()
    initial_box: tuple[tuple[str, tuple[float, float]], ...] = ()
    initial_constraints: tuple[Constraint, ...] = ()
    lipschitz: float | None = None
    invariant: bool = False
    require: float | None = None
    region: str | None = None
    model: str | None = None
    source: str = field(default="<string>", compare=False)
    #: where each ``domain``/``initial`` box line is, keyed ("domain" | "initial", state name),
    #: for errors found once the model's box is known
    line_spans: tuple[tuple[tuple[str, str], Span], ...] = field(default=(), compare=False)

    def predicate(self, name: str) -> Pred:
        for n, p in self.predicates:
            if n == name:
                return p
        raise KeyError(name)

    def alpha_for(self, name: str) -> Union[Expr, str, None]:
        for n, a in self.alphas:
            if n == name:
                return a
        return None
