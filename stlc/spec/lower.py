"""AST → IR: name resolution against a signature, interval checks, statement checks.

A :class:`Signature` says which free names an expression may use and what they are (a model's
states, inputs and parameters, or a trace's columns).  ``Signature.free()`` accepts any name;
``signature=None`` accepts none, so every free name is an error that lists what is known.

Resolution order for a name in an expression: ``let`` names (inlined, so the IR never contains
them), then the signature, then the constant ``pi``.  In formula position a name must be a
``predicate``.  All walks over expressions and formulas use explicit stacks.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Iterable, Mapping

from ..errors import Span, SpecError, did_you_mean
from . import ir
from .ast import File, Node, Stmt
from .parse import number_value

ARITH_KINDS = {"number", "name", "call", "neg", "pos", "add", "sub", "mul", "div", "pow"}
CMP_KINDS = {"ge", "gt", "le", "lt", "eq", "ne"}
FORMULA_KINDS = {"true", "false", "not_", "and_", "or_", "implies", "always", "eventually",
                 "until", "once", "historically", "since", "next_", "prev", "rise", "fall", "iff",
                 "xor"} | CMP_KINDS
_INTERVAL_OPS = {"always": (ir.Always, "G"), "eventually": (ir.Eventually, "F"),
                 "once": (ir.Once, "O"), "historically": (ir.Historically, "H")}
_INTERVAL_BINARY = {"until": (ir.Until, "U"), "since": (ir.Since, "S")}
_SAMPLE_OPS = {"next_": ir.Next, "prev": ir.Prev, "rise": ir.Rise, "fall": ir.Fall}
REGIONS = ("auto", "inside", "faces", "lyapunov")
_FN_USAGE = {"atan2": "write atan2(y, x)", "norm": "write norm(a, b, ...) with at least one argument",
             "min": "write min(a, b, ...)", "max": "write max(a, b, ...)"}
_BINOP = {"add": "+", "sub": "-", "mul": "*", "div": "/", "pow": "^"}

#: the largest expression, in nodes once every `let` is inlined (a `let` used twice in the next
#: one doubles the size: 25 such lines would make 33 million nodes)
MAX_EXPR_NODES = 50_000
#: the largest sum of the expanded sizes of every expression of one spec
MAX_TOTAL_NODES = 500_000


@dataclass(frozen=True)
class Signature:
    """The names an expression may use, each with its kind (``state``, ``input``,
    ``parameter``, ``column``, ...).  ``free=True`` accepts any name (kind ``free``)."""

    names: Mapping[str, str] = field(default_factory=dict)
    free_names: bool = False

    @classmethod
    def free(cls) -> "Signature":
        return cls({}, True)

    @classmethod
    def of(cls, kind: str, names: Iterable[str]) -> "Signature":
        return cls({n: kind for n in names})

    def kind(self, name: str) -> str | None:
        if name in self.names:
            return self.names[name]
        return "free" if self.free_names else None

    def states(self) -> tuple[str, ...]:
        return tuple(n for n, k in self.names.items() if k == "state")


def _strip_paren(node: Node) -> Node:
    while node.kind == "paren":
        node = node.children[0]
    return node


class _Lowerer:
    def __init__(self, signature: Signature | None, source: str, text: str):
        self.sig = signature if signature is not None else Signature()
        self.source = source
        self.text = text
        self.lets: dict[str, ir.Expr] = {}
        self._infos: dict[int, tuple[ir.Expr, int, float | None]] = {}
        self._total_nodes = 0
        self.preds: dict[str, ir.Pred] = {}
        self.pred_spans: dict[str, Span | None] = {}

    # ------------------------------------------------------------------ helpers
    def err(self, message: str, span: Span | None, hint: str | None = None) -> SpecError:
        return SpecError(message, span=span, hint=hint)

    def known_value_names(self) -> list[str]:
        return list(self.lets) + list(self.sig.names) + list(ir.CONSTANTS)

    # ------------------------------------------------------------------ expressions
    def expr(self, node: Node, *, extra: Mapping[str, str] | None = None, what: str = "expression") -> ir.Expr:
        """Lower an arithmetic AST node (explicit stack)."""
        out: dict[int, ir.Expr] = {}
        stack: list[tuple[Node, bool]] = [(node, False)]
        while stack:
            n, done = stack.pop()
            if n.kind == "paren":
                inner = n.children[0]
                if done:
                    out[id(n)] = out.pop(id(inner))
                else:
                    stack.append((n, True))
                    stack.append((inner, False))
                continue
            if n.kind not in ARITH_KINDS:
                raise self.err(f"expected an arithmetic {what} here, found a formula", n.span,
                               "comparisons and logical operators (>=, ==, &, |, !, G, F, U, ...) give truth "
                               "values; they cannot be used inside arithmetic")
            if not done and n.children:
                stack.append((n, True))
                for ch in reversed(n.children):
                    stack.append((ch, False))
                continue
            kids = [out.pop(id(ch)) for ch in n.children]
            r = self._expr_node(n, kids, extra)
            self._check_expr(r, kids, n)
            out[id(n)] = r
        return out[id(node)]

    def _account(self, e: ir.Expr, span: Span | None) -> None:
        """Add an expression's expanded size to the spec's total, which is bounded."""
        self._total_nodes += self._info(e)[0]
        if self._total_nodes > MAX_TOTAL_NODES:
            raise self.err(f"the spec's expressions have more than {MAX_TOTAL_NODES:,} nodes in all once "
                           "their `let`s are inlined", span, "split the task into smaller specs")

    def _info(self, e: ir.Expr) -> tuple[int, float | None]:
        """(expanded size, constant value or None) of an IR node made by this lowering."""
        rec = self._infos.get(id(e))
        if rec is not None and rec[0] is e:
            return rec[1], rec[2]
        if isinstance(e, ir.Num):
            return 1, e.value
        if isinstance(e, ir.Var):
            return 1, None
        # a node not made here (should not happen): count it the slow way, once
        size = sum(1 for _ in _walk(e))
        return size, None

    def _check_expr(self, r: ir.Expr, kids: list[ir.Expr], n: Node) -> None:
        """Bound the expanded size and check every constant sub-expression is a finite real
        number, at the span of the node that first breaks either rule."""
        if id(r) in self._infos and self._infos[id(r)][0] is r:
            return          # a `let`, already checked where it was defined
        infos = [self._info(c) for c in kids]
        size = 1 + sum(i[0] for i in infos)
        if size > MAX_EXPR_NODES:
            raise self.err(f"this expression has more than {MAX_EXPR_NODES:,} nodes once its `let`s "
                           "are inlined", n.span,
                           "a `let` that uses another `let` twice doubles its size; write the "
                           "expression more directly")
        const = None
        if isinstance(r, ir.Num):
            const = r.value
        elif kids and all(i[1] is not None for i in infos) and not isinstance(r, ir.Var):
            try:
                const = _eval_node(r, [i[1] for i in infos])
            except (ArithmeticError, ValueError) as exc:
                const = math.nan
                why = ("overflow" if isinstance(exc, OverflowError) else
                       "float division by zero" if isinstance(exc, ZeroDivisionError) else
                       str(exc) or type(exc).__name__)
            else:
                why = "complex" if isinstance(const, complex) else "overflow"
            if isinstance(const, complex) or not math.isfinite(const):
                raise self.err(f"this constant is not a finite real number ({_why(why)})", n.span,
                               "check divisions by zero, overflowing powers and products, and "
                               "sqrt, log or fractional powers of negative numbers")
        self._infos[id(r)] = (r, size, const)

    def _expr_node(self, n: Node, kids: list[ir.Expr], extra: Mapping[str, str] | None) -> ir.Expr:
        k = n.kind
        if k == "number":
            return ir.Num(number_value(n.value or "", n.span), n.span)
        if k == "name":
            name = n.value or ""
            if extra is not None:
                if name in extra:
                    return ir.Var(name, n.span)
                raise self.err(f"unknown name '{name}'", n.span, did_you_mean(name, extra))
            if name in self.lets:
                return self.lets[name]
            if name in self.sig.names:
                return ir.Var(name, n.span)
            if name in ir.CONSTANTS:
                return ir.Num(ir.CONSTANTS[name], n.span)
            if self.sig.free_names:
                return ir.Var(name, n.span)
            if name in self.preds:
                raise self.err(f"'{name}' is a predicate, not a value", n.span,
                               "predicates are truth values; use its expression in a `let` to "
                               "compute with it")
            raise self.err(f"unknown name '{name}'", n.span, did_you_mean(name, self.known_value_names()))
        if k == "neg":
            return ir.mk_neg(kids[0], n.span)
        if k == "pos":
            return kids[0]
        if k in _BINOP:
            return ir.BinOp(_BINOP[k], kids[0], kids[1], n.span)
        if k == "call":
            fn = n.value or ""
            if fn not in ir.FUNCTIONS:
                raise self.err(f"unknown function '{fn}'", n.span, did_you_mean(fn, ir.FUNCTIONS, what="functions"))
            lo, hi = ir.FUNCTIONS[fn]
            if len(kids) < lo or (hi is not None and len(kids) > hi):
                want = f"{lo}" if lo == hi else (f"at least {lo}" if hi is None else f"{lo} to {hi}")
                raise self.err(f"{fn}() takes {want} argument{'s' if want != '1' else ''}, got {len(kids)}",
                               n.span, _FN_USAGE.get(fn, f"write {fn}(x)"))
            return ir.Call(fn, tuple(kids), n.span)
        raise self.err(f"unsupported expression '{k}'", n.span)

    def constant(self, node: Node, what: str) -> float:
        """A constant arithmetic expression (no names), evaluated to a finite float."""
        e = self.expr(node, extra={}, what=what)
        try:
            value = _eval_const(e)
        except (ArithmeticError, ValueError):
            value = math.nan
        if not math.isfinite(value):
            raise self.err(f"{what} is not a finite number", node.span)
        return value

    def comparison(self, node: Node, what: str) -> tuple[ir.Expr, bool]:
        """``lhs OP rhs`` → (h, strict) with ``h >= 0`` (``> 0``) equivalent to the comparison.

        ``l == r`` is ``-abs(l - r) >= 0`` (robustness −|l − r|) and ``l != r`` is
        ``abs(l - r) > 0`` (robustness |l − r|, strict: at l = r it does not hold).
        """
        node = _strip_paren(node)
        if node.kind not in CMP_KINDS:
            raise self.err(f"{what} must be a comparison such as `x >= 0`", node.span,
                           "write `lhs >= rhs`, `lhs > rhs`, `lhs <= rhs`, `lhs < rhs`, "
                           "`lhs == rhs` or `lhs != rhs`")
        lhs = self.expr(node.children[0])
        rhs = self.expr(node.children[1])
        if node.kind in ("eq", "ne"):
            d = lhs if _is_zero(rhs) else ir.BinOp("-", lhs, rhs, node.span)
            if d is not lhs:
                self._check_expr(d, [d.left, d.right], node)
            h: ir.Expr = ir.Call("abs", (d,), node.span)
            self._check_expr(h, [d], node)
            if node.kind == "eq":
                a = h
                h = ir.Neg(a, node.span)
                self._check_expr(h, [a], node)
            return h, node.kind == "ne"
        if node.kind in ("ge", "gt"):
            h = lhs if _is_zero(rhs) else ir.BinOp("-", lhs, rhs, node.span)
        else:
            h = rhs if _is_zero(lhs) else ir.BinOp("-", rhs, lhs, node.span)
        if h is not lhs and h is not rhs:
            self._check_expr(h, [h.left, h.right], node)
        return h, node.kind in ("gt", "lt")

    # ------------------------------------------------------------------ formulas
    def interval(self, node: Node, op: str) -> tuple[float, float]:
        a = self.constant(node.children[0], "interval bound")
        b = self.constant(node.children[1], "interval bound")
        if a < 0:
            raise self.err(f"{op} interval starts before 0: [{_fmt(a)}, {_fmt(b)}]", node.span,
                           "interval bounds are times in seconds with 0 <= a <= b")
        if b < a:
            raise self.err(f"{op} interval is empty: [{_fmt(a)}, {_fmt(b)}] has b < a", node.span,
                           "write [a, b] with a <= b")
        return a, b

    def formula(self, node: Node) -> ir.Formula:
        out: dict[int, ir.Formula] = {}
        chains: dict[int, list[Node]] = {}
        stack: list[tuple[Node, bool]] = [(node, False)]
        while stack:
            n, done = stack.pop()
            k = n.kind
            if k == "paren":
                inner = n.children[0]
                if done:
                    out[id(n)] = out.pop(id(inner))
                else:
                    stack.append((n, True))
                    stack.append((inner, False))
                continue
            if k in CMP_KINDS:
                h, strict = self.comparison(n, "predicate")
                out[id(n)] = ir.Pred(h, strict, None, n.span)
                continue
            if k == "name":
                out[id(n)] = self.pred_ref(n)
                continue
            if k in ARITH_KINDS:
                raise self.err("expected a formula here, found an arithmetic expression", n.span,
                               "compare it with a threshold, e.g. `... >= 0`, or name a predicate")
            if k in ("and_", "or_"):
                # a chain a & b & c ... parses left-nested; lower it as one n-ary node, since
                # building it pairwise would copy the flattened operands at every step
                if not done:
                    ops = []
                    cur = n
                    while cur.kind == k:
                        ops.append(cur.children[1])
                        cur = cur.children[0]
                    ops.append(cur)
                    ops.reverse()
                    chains[id(n)] = ops
                    stack.append((n, True))
                    for ch in reversed(ops):
                        stack.append((ch, False))
                else:
                    kids = [out.pop(id(ch)) for ch in chains.pop(id(n))]
                    out[id(n)] = (ir.mk_and if k == "and_" else ir.mk_or)(kids, n.span)
                continue
            sub = [ch for ch in n.children if ch.kind != "range"]
            if not done and sub:
                stack.append((n, True))
                for ch in reversed(sub):
                    stack.append((ch, False))
                continue
            kids = [out.pop(id(ch)) for ch in sub]
            out[id(n)] = self._formula_node(n, kids)
        return out[id(node)]

    def pred_ref(self, n: Node) -> ir.Formula:
        name = n.value or ""
        if name in self.preds:
            return self.preds[name]
        kind = self.sig.kind(name)
        if name in self.lets or (kind is not None and kind != "free"):
            what = "a let" if name in self.lets else f"a {kind}"
            raise self.err(f"'{name}' is {what}, not a predicate", n.span,
                           f"a formula needs a truth value: compare it, e.g. `{name} >= 0`, or "
                           f"define `predicate p = {name} >= 0`")
        raise self.err(f"unknown predicate '{name}'", n.span,
                       did_you_mean(name, self.preds, what="predicates"))

    def _formula_node(self, n: Node, kids: list[ir.Formula]) -> ir.Formula:
        k = n.kind
        if k == "true":
            return ir.TrueF(n.span)
        if k == "false":
            return ir.FalseF(n.span)
        if k == "not_":
            return ir.mk_not(kids[0], n.span)
        if k == "and_":
            return ir.mk_and(kids, n.span)
        if k == "or_":
            return ir.mk_or(kids, n.span)
        if k == "implies":
            return ir.mk_implies(kids[0], kids[1], n.span)
        if k == "iff":
            return ir.Iff(kids[0], kids[1], n.span)
        if k == "xor":
            return ir.Xor(kids[0], kids[1], n.span)
        if k in _SAMPLE_OPS:
            return _SAMPLE_OPS[k](kids[0], n.span)
        rngs = [ch for ch in n.children if ch.kind == "range"]
        if k in _INTERVAL_OPS:
            cls, op = _INTERVAL_OPS[k]
            a, b = self.interval(rngs[0], op) if rngs else (0.0, math.inf)
            return cls(a, b, kids[0], n.span)
        if k in _INTERVAL_BINARY:
            cls, op = _INTERVAL_BINARY[k]
            a, b = self.interval(rngs[0], op) if rngs else (0.0, math.inf)
            return cls(a, b, kids[0], kids[1], n.span)
        raise self.err(f"unsupported formula '{k}'", n.span)

    # ------------------------------------------------------------------ initial safe
    def _is_initial_safe(self, st: Stmt) -> bool:
        """``initial safe``: the line ``initial NAME`` where NAME is ``safe`` and names nothing
        else (a predicate or a state called ``safe`` keeps its meaning)."""
        body = _strip_paren(st.body[0])
        return (body.kind == "name" and body.value == "safe" and "safe" not in self.preds
                and "safe" not in self.lets and self.sig.kind("safe") is None)

    def _safe_constraints(self, formula: ir.Formula, st: Stmt) -> list[ir.Constraint]:
        """X₀ = C_ω ∩ X for ``initial safe``: the constraints of every conjunct ``G[0,b] ω``
        (one per literal of ω; a Boolean ω as one min/max robustness expression)."""
        out: list[ir.Constraint] = []
        found = False
        for conj in (formula.args if isinstance(formula, ir.And) else (formula,)):
            if not (isinstance(conj, ir.Always) and conj.a == 0):
                continue
            found = True
            stack: list[ir.Formula] = [conj.arg]
            while stack:
                w = stack.pop()
                if isinstance(w, ir.And):
                    stack.extend(reversed(w.args))
                elif isinstance(w, ir.TrueF):
                    continue
                else:
                    h, strict = self._robustness_expr(w, st)
                    self._account(h, st.span)
                    out.append(ir.Constraint(h, strict, st.span))
        if not found:
            raise self.err("`initial safe` needs a conjunct G[0,b] ω: X₀ = C_ω ∩ X is the safe set of one",
                           st.span, "write the initial set with `initial x in [lo, hi]` lines instead")
        return out

    def _robustness_expr(self, w: ir.Formula, st: Stmt) -> tuple[ir.Expr, bool]:
        """A state formula ω as (h, strict) with ω ⇔ h ≥ 0 (h > 0 when strict); ¬, ∧, ∨ by
        −, min, max (strict when any literal is: the set's interior there, a subset)."""
        if isinstance(w, ir.Pred):
            return w.expr, w.strict
        if isinstance(w, ir.Not):
            h, strict = self._robustness_expr(w.arg, st)
            return ir.Neg(h, st.span), not strict
        if isinstance(w, (ir.And, ir.Or)) and w.args:
            parts = [self._robustness_expr(a, st) for a in w.args]
            h = parts[0][0]
            for e, _ in parts[1:]:
                h = ir.Call("min" if isinstance(w, ir.And) else "max", (h, e), st.span)
            return h, any(sv for _, sv in parts)
        raise self.err("`initial safe` needs ω, the formula under G[0,b], to be a Boolean combination of "
                       f"predicates; it has {type(w).__name__.lower()}", st.span,
                       "write the initial set with `initial` lines instead")

    # ------------------------------------------------------------------ statements
    def file(self, f: File) -> ir.Spec:
        fields: dict[str, object] = {}
        seen: dict[str, Span | None] = {}
        alphas: list[tuple[Stmt, str]] = []
        domain: dict[str, tuple[float, float]] = {}
        initial_box: dict[str, tuple[float, float]] = {}
        constraints: list[ir.Constraint] = []
        spec_formula: ir.Formula | None = None
        states_hint = self.sig.states()
        safe_stmt: Stmt | None = None
        line_spans: list[tuple[tuple[str, str], Span]] = []

        def once(key: str, st: Stmt, hint: str) -> None:
            if key in seen:
                prev = seen[key]
                at = f" (first at line {prev.line})" if prev else ""
                raise self.err(f"duplicate `{key}` statement{at}", st.span, hint)
            seen[key] = st.span

        def fresh(name: str, st: Stmt) -> None:
            if name in self.lets or name in self.preds:
                raise self.err(f"'{name}' is already defined", st.name_span, "choose another name")
            kind = self.sig.kind(name)
            if kind not in (None, "free"):
                raise self.err(f"'{name}' is already a {kind} of the model", st.name_span,
                               "choose a name that is not a state, input, parameter or column")
            if name in ir.CONSTANTS or name in ir.FUNCTIONS:
                raise self.err(f"'{name}' is a built-in name", st.name_span, "choose another name")

        def box_line(st: Stmt, target: dict, what: str) -> None:
            name = st.name or ""
            if states_hint and name not in states_hint:
                raise self.err(f"{what} names '{name}', which is not a state", st.name_span,
                               did_you_mean(name, states_hint, what="states"))
            if not states_hint and self.sig.kind(name) is None:
                raise self.err(f"{what} names '{name}', which is not a known state", st.name_span,
                               did_you_mean(name, self.sig.names, what="names"))
            if name in target:
                raise self.err(f"duplicate {what} line for '{name}'", st.span, "one line per state")
            rng = st.body[0]
            lo = self.constant(rng.children[0], f"{what} bound")
            hi = self.constant(rng.children[1], f"{what} bound")
            if lo > hi:
                raise self.err(f"{what} for '{name}' is empty: [{_fmt(lo)}, {_fmt(hi)}] has min > max",
                               rng.span, "write [lo, hi] with lo <= hi")
            target[name] = (lo, hi)
            if st.span is not None:
                line_spans.append(((what, name), st.span))

        for st in f.statements:
            k = st.kind
            if k == "model_stmt":
                once("model", st, "one model per spec; the CLI --model overrides it")
                check_model_ref(st.name or "", st.name_span)
                fields["model"] = st.name
            elif k == "let_stmt":
                fresh(st.name or "", st)
                self.lets[st.name or ""] = self.expr(st.body[0], what="`let` value")
            elif k == "predicate_stmt":
                fresh(st.name or "", st)
                h, strict = self.comparison(st.body[0], f"predicate '{st.name}'")
                self._account(h, st.span)
                self.preds[st.name or ""] = ir.Pred(h, strict, st.name, st.span)
                self.pred_spans[st.name or ""] = st.name_span
            elif k == "alpha_stmt":
                alphas.append((st, st.name or ""))
            elif k == "domain_stmt":
                box_line(st, domain, "domain")
            elif k == "initial_box":
                box_line(st, initial_box, "initial")
            elif k == "initial_constraint" and self._is_initial_safe(st):
                once("initial safe", st, "state it once")
                safe_stmt = st
            elif k == "initial_constraint":
                h, strict = self.comparison(st.body[0], "an `initial` constraint")
                self._account(h, st.span)
                constraints.append(ir.Constraint(h, strict, st.span))
            elif k == "assume_lipschitz":
                once("assume lipschitz", st, "state the constant once")
                lip = self.constant(st.body[0], "Lipschitz constant")
                if lip <= 0:
                    raise self.err(f"a Lipschitz constant must be positive, got {_fmt(lip)}",
                                   st.body[0].span, "write e.g. `assume lipschitz 1.0`")
                fields["lipschitz"] = lip
            elif k == "assume_invariant":
                once("assume invariant", st, "state it once")
                fields["invariant"] = True
            elif k == "require_stmt":
                once("require", st, "one requirement per spec; --require overrides it")
                req = self.constant(st.body[0], "required delta")
                if req < 0:
                    raise self.err(f"a required delta must be >= 0, got {_fmt(req)}",
                                   st.body[0].span, "write e.g. `require delta >= 0.01`")
                fields["require"] = req
            elif k == "region_stmt":
                once("region", st, "choose one invariance region")
                if st.name not in REGIONS:
                    raise self.err(f"unknown region '{st.name}'", st.name_span,
                                   did_you_mean(st.name or "", REGIONS, what="regions"))
                fields["region"] = st.name
            elif k == "spec_stmt":
                once("spec", st, "exactly one spec line per file; join tasks with &")
                spec_formula = self.formula(st.body[0])
            else:  # pragma: no cover - grammar and lowering out of sync
                raise self.err(f"unsupported statement '{k}'", st.span)

        if spec_formula is None:
            lines = f.text.splitlines() or [""]
            span = Span(len(lines), 1, None, None, self.source, self.text)
            raise self.err("the file has no `spec = ...` line", span,
                           "add exactly one line such as `spec = G[0,2] mu1`")

        if safe_stmt is not None:
            constraints.extend(self._safe_constraints(spec_formula, safe_stmt))

        alpha_items: list[tuple[str, ir.Expr | str]] = []
        seen_alpha: set[str] = set()
        for st, name in alphas:
            if name not in self.preds:
                raise self.err(f"alpha names '{name}', which is not a predicate", st.name_span,
                               did_you_mean(name, self.preds, what="predicates"))
            if name in seen_alpha:
                raise self.err(f"duplicate alpha line for '{name}'", st.span, "one alpha per predicate")
            seen_alpha.add(name)
            body = _strip_paren(st.body[0])
            if body.kind == "name" and body.value == "auto":
                alpha_items.append((name, "auto"))
            else:
                alpha_items.append((name, self.expr(body, extra={"h": "alpha"}, what="alpha")))

        return ir.Spec(
            formula=spec_formula,
            predicates=tuple(self.preds.items()),
            alphas=tuple(alpha_items),
            domain=tuple(domain.items()),
            initial_box=tuple(initial_box.items()),
            initial_constraints=tuple(constraints),
            lipschitz=fields.get("lipschitz"),  # type: ignore[arg-type]
            invariant=bool(fields.get("invariant", False)),
            require=fields.get("require"),  # type: ignore[arg-type]
            region=fields.get("region"),  # type: ignore[arg-type]
            model=fields.get("model"),  # type: ignore[arg-type]
            source=self.source,
            line_spans=tuple(line_spans),
        )


_CONST_FN = {
    "abs": abs, "sqrt": math.sqrt, "exp": math.exp, "log": math.log, "sin": math.sin,
    "cos": math.cos, "tan": math.tan, "tanh": math.tanh, "atan2": math.atan2,
    "min": lambda *a: min(a), "max": lambda *a: max(a), "norm": lambda *a: math.sqrt(sum(v * v for v in a)),
}


def _eval_node(n: ir.Expr, vals: list[float]) -> float | complex:
    """One step of constant evaluation: ``n`` applied to its children's values."""
    if isinstance(n, ir.Num):
        return n.value
    if isinstance(n, ir.Neg):
        return -vals[0]
    if isinstance(n, ir.BinOp):
        a, b = vals
        if n.op == "+":
            return a + b
        if n.op == "-":
            return a - b
        if n.op == "*":
            return a * b
        if n.op == "/":
            return a / b
        return float(a) ** b
    if isinstance(n, ir.Call):
        return float(_CONST_FN[n.fn](*vals))
    raise ValueError(f"name in a constant: {n}")


def _why(why: str) -> str:
    return {"float division by zero": "division by zero", "math domain error": "outside the domain of "
            "a function", "complex": "a complex value", "overflow": "it overflows"}.get(why, why)


def _walk(e: ir.Expr):
    stack = [e]
    while stack:
        node = stack.pop()
        yield node
        stack.extend(ir.expr_children(node))


def _eval_const(e: ir.Expr) -> float:
    """Evaluate a name-free expression on floats."""
    def one(n, vals):
        r = _eval_node(n, vals)
        if isinstance(r, complex):
            raise ValueError("complex result")
        return r

    return float(ir.fold_expr(e, one))


def _is_zero(e: ir.Expr) -> bool:
    return isinstance(e, ir.Num) and e.value == 0.0


def _fmt(x: float) -> str:
    return f"{x:g}"


_MODEL_NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_YAML_SUFFIXES = (".yaml", ".yml")


def model_ref_kind(ref: str) -> str:
    """What a spec's ``model`` line names: ``"name"`` (a built-in model or an ``stlc.models``
    entry point), ``"path"`` (a YAML file, relative to the spec's folder), ``"python"`` (Python
    code: refused in a spec) or ``"invalid"``."""
    low = ref.lower()
    if low.endswith(_YAML_SUFFIXES):
        return "path"
    if low.endswith(".py") or ".py:" in low or ":" in ref:
        return "python"
    if _MODEL_NAME_RE.match(ref):
        return "name"
    return "invalid"


def check_model_ref(ref: str, span: Span | None) -> str:
    """The kind of a ``model`` line's argument (:func:`model_ref_kind`); a SpecError for Python
    code or for text that is neither a model name nor a YAML path.

    A spec is data: naming a Python model in it would run that file's code whenever the spec is
    read (by ``stlc parse``, by ``pytest --stlc`` ...).  Only the command line's ``--model`` may
    name one, by the user's explicit choice.
    """
    kind = model_ref_kind(ref)
    if kind == "python":
        raise SpecError(f"a spec cannot name a Python model ('{ref}'): a spec is data, and loading a "
                        "Python model runs its code", span=span,
                        hint=f"pass it on the command line instead, e.g. `stlc check SPEC --model {ref}`"
                             " (that runs the file, by your choice), or write the model as YAML and "
                             "name the .yaml file here")
    if kind == "invalid":
        raise SpecError(f"'{ref}' is neither a model name nor a path to a YAML model file", span=span,
                        hint="write `model segway` (a built-in or installed model) or `model ./my_model.yaml` "
                             "(a .yaml/.yml file, relative to this spec's folder)")
    return kind


def lower_file(f: File, signature: Signature | None) -> ir.Spec:
    return _Lowerer(signature, f.source, f.text).file(f)


def lower_expression(node: Node, names: Iterable[str] | None, source: str = "<string>") -> ir.Expr:
    sig = Signature.free() if names is None else Signature.of("name", names)
    return _Lowerer(sig, source, "").expr(node)
