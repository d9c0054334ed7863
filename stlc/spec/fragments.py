"""Fragment classification (the paper's eq. ``probspec``).

The certifiable fragment is::

    ω ::= true | μ | ¬μ | ω₁ ∧ ω₂                         (state formulas)
    ψ ::= G[a,b] ω | F[a,b] ω | ω₁ U[a,b] ω₂ | ψ₁ ∧ ψ₂

The formula is first put in negation normal form (¬ pushed onto predicates with ¬(a∧b) = ¬a∨¬b,
¬(a∨b) = ¬a∧¬b, ¬G[a,b]φ = F[a,b]¬φ, ¬F[a,b]φ = G[a,b]¬φ), so that e.g. ``!F[0,2] !p`` is the
certifiable ``G[0,2] p``.  Then the top-level conjuncts are labelled:

* ``delta0`` — ``G[0,b] ω``  (Theorem 1, the CBF-style min-max bound);
* ``delta1`` — ``G[a,b] ω`` with a > 0, ``F[a,b] ω``, ``ω₁ U[a,b] ω₂``  (Theorem 2);
* ``monitor-only`` — anything else, with a reason that names the smallest offending subformula
  and says what would make it certifiable.

A negated predicate ``¬(h ≥ 0)`` becomes the literal ``-h ≥ 0`` (:attr:`Literal.h`); for a strict
predicate ``¬(h > 0)`` is ``-h ≥ 0`` too, and the robustness of both is ``-h``.

**Operators beyond the paper.** A conjunct that contains one of them is ``monitor-only``, with a
reason that names the first one (pre-order) — the paper has no theorem for it:

* an operator without an interval (``G p``, ``F p``, ``p U q``, ``O p`` ...): a certificate needs
  a finite horizon (:func:`stlc.spec.ir.unbounded`);
* a past operator (``O``, ``H``, ``S``): evaluated from t₀ it looks back before t₀, where no
  trajectory is simulated and the theorems assume nothing; inside ``G[0,b]`` its window at t is
  partly the simulated history and partly before t₀.  Past operators are therefore monitor-only;
  they are monitored on recorded traces, where the window is cut at the trace start;
* ``X``, ``prev``, ``rise``, ``fall``: defined on samples, so a continuous-time certificate
  cannot speak about them (:func:`stlc.spec.ir.sample_based`);
* ``<->`` and ``xor``: a disjunction in disguise (φ ↔ ψ = (φ ∧ ψ) ∨ (¬φ ∧ ¬ψ));
* ``l == r`` and ``l != r``: the predicates ``−|l − r| ≥ 0`` and ``|l − r| > 0``, at whose
  boundary 0 is not a regular value, which Theorems 1 and 2 need.

Negation normal form keeps them: ¬O[a,b]φ = H[a,b]¬φ, ¬H = O¬, ¬(φ ↔ ψ) = φ xor ψ and
¬(φ xor ψ) = φ ↔ ψ exactly; any other new operator under ¬ stays negated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import Span
from . import ir
from .printer import print_formula, print_pred

DELTA0, DELTA1, MONITOR_ONLY = "delta0", "delta1", "monitor-only"
_STATE_HINT = ("the certified fragment allows only state formulas (predicates, their negations, "
               "conjunctions) under one temporal operator")


@dataclass(frozen=True, slots=True)
class Literal:
    """A predicate or its negation inside a state formula ω."""

    pred: ir.Pred
    negated: bool = False

    @property
    def h(self) -> ir.Expr:
        """The function whose non-negativity the literal asserts: h, or -h when negated."""
        return ir.mk_neg(self.pred.expr) if self.negated else self.pred.expr

    @property
    def label(self) -> str:
        name = self.pred.name or print_formula(self.pred)
        return f"!{name}" if self.negated else name


@dataclass(frozen=True, slots=True)
class Conjunct:
    """One top-level conjunct with its fragment.

    For certifiable conjuncts, ``operator`` is ``G``, ``F`` or ``U``, ``a``/``b`` the interval,
    ``omega`` the literals of ω (for U, of the right operand ω₂) and ``omega_left`` those of ω₁.
    ``false_state`` is True when ω contains ``false`` (unsatisfiable).
    """

    formula: ir.Formula
    fragment: str
    reason: str | None
    text: str
    span: Span | None = None
    offending: ir.Formula | None = None
    operator: str | None = None
    a: float = 0.0
    b: float = 0.0
    omega: tuple[Literal, ...] = ()
    omega_left: tuple[Literal, ...] = ()

    def to_json(self) -> dict:
        return {"formula": self.text, "fragment": self.fragment, "reason": self.reason}


def nnf(f: ir.Formula) -> ir.Formula:
    """Negation normal form (explicit stack).  ¬ is left only on predicates and on Until."""
    out: dict[tuple[int, bool], ir.Formula] = {}
    stack: list[tuple[ir.Formula, bool, bool]] = [(f, False, False)]  # node, negate, done
    while stack:
        n, neg, done = stack.pop()
        key = (id(n), neg)
        if isinstance(n, ir.Not):
            if done:
                out[key] = out[(id(n.arg), not neg)]
            else:
                stack.append((n, neg, True))
                stack.append((n.arg, not neg, False))
            continue
        kids = ir.formula_children(n)
        if neg and isinstance(n, _NO_DUAL):
            # ¬(φ U ψ), ¬(φ S ψ), ¬X φ ... have no dual among the operators; keep them negated
            if done:
                out[key] = ir.Not(ir.rebuild_formula(n, [out[(id(c), False)] for c in kids]), n.span)
            else:
                stack.append((n, neg, True))
                for c in reversed(kids):
                    stack.append((c, False, False))
            continue
        if isinstance(n, (ir.Iff, ir.Xor)):
            # ¬(φ ↔ ψ) = φ xor ψ exactly; the operands stay as they are
            if done:
                cls = (ir.Xor if isinstance(n, ir.Iff) else ir.Iff) if neg else type(n)
                out[key] = cls(out[(id(n.left), False)], out[(id(n.right), False)], n.span)
            else:
                stack.append((n, neg, True))
                stack.append((n.right, False, False))
                stack.append((n.left, False, False))
            continue
        if not done and kids:
            stack.append((n, neg, True))
            for c in reversed(kids):
                stack.append((c, neg, False))
            continue
        sub = [out[(id(c), neg)] for c in kids]
        if isinstance(n, ir.TrueF):
            out[key] = ir.FalseF(n.span) if neg else n
        elif isinstance(n, ir.FalseF):
            out[key] = ir.TrueF(n.span) if neg else n
        elif isinstance(n, ir.Pred):
            out[key] = ir.Not(n, n.span) if neg else n
        elif isinstance(n, ir.And):
            out[key] = (ir.mk_or if neg else ir.mk_and)(sub, n.span)
        elif isinstance(n, ir.Or):
            out[key] = (ir.mk_and if neg else ir.mk_or)(sub, n.span)
        elif isinstance(n, ir.Always):
            out[key] = (ir.Eventually if neg else ir.Always)(n.a, n.b, sub[0], n.span)
        elif isinstance(n, ir.Eventually):
            out[key] = (ir.Always if neg else ir.Eventually)(n.a, n.b, sub[0], n.span)
        elif isinstance(n, ir.Once):
            out[key] = (ir.Historically if neg else ir.Once)(n.a, n.b, sub[0], n.span)
        elif isinstance(n, ir.Historically):
            out[key] = (ir.Once if neg else ir.Historically)(n.a, n.b, sub[0], n.span)
        elif isinstance(n, _NO_DUAL):
            out[key] = ir.rebuild_formula(n, sub)
        else:  # pragma: no cover
            raise TypeError(n)
    return out[(id(f), False)]


_NO_DUAL = (ir.Until, ir.Since, ir.Next, ir.Prev, ir.Rise, ir.Fall)

_WORD = {ir.Always: "always", ir.Eventually: "eventually", ir.Until: "until", ir.Once: "once",
         ir.Historically: "historically", ir.Since: "since", ir.Next: "next", ir.Prev: "prev",
         ir.Rise: "rise", ir.Fall: "fall", ir.Iff: "iff", ir.Xor: "xor"}


_BEYOND = ir.PAST_TYPES + ir.SAMPLE_TYPES + ir.BOOLEAN_TYPES


def _offends(n: ir.Formula) -> bool:
    if isinstance(n, _BEYOND):
        return True
    if isinstance(n, ir.TEMPORAL_TYPES):
        return math.isinf(n.b)
    return isinstance(n, ir.Pred) and ir.comparison_kind(n) is not None

_LETTER = {ir.Always: "G", ir.Eventually: "F", ir.Until: "U", ir.Once: "O", ir.Historically: "H",
           ir.Since: "S"}


def beyond_paper(f: ir.Formula) -> tuple[ir.Formula, str] | None:
    """The first node (pre-order) of ``f`` that the paper has no theorem for, with why; None if
    every node is one of the paper's (see the module docstring)."""
    stack = [f]
    while stack:
        n = stack.pop()
        if not _offends(n):
            stack.extend(reversed(ir.formula_children(n)))
            continue
        text = _short(n)     # printed only for the offender: printing every node is quadratic
        if isinstance(n, ir.INTERVAL_TYPES) and math.isinf(n.b):
            return n, (f"`{text}` ({_WORD[type(n)]}) has no interval: on a recorded trace it runs to "
                       f"the {'start' if isinstance(n, ir.PAST_TYPES) else 'end'} of the trace, but a "
                       "certificate needs a finite horizon; give it one, e.g. "
                       f"`{_LETTER[type(n)]}[0, T]`")
        if isinstance(n, ir.PAST_TYPES):
            return n, (f"`{text}` is a past-time operator ({_WORD[type(n)]}): evaluated from t₀ it "
                       "looks back before t₀, where no trajectory is simulated and the paper's "
                       "theorems assume nothing; it is monitored on recorded traces only")
        if isinstance(n, ir.SAMPLE_TYPES):
            return n, (f"`{text}` ({_WORD[type(n)]}) is defined on samples, not on time, so a "
                       "continuous-time certificate cannot speak about it")
        if isinstance(n, ir.BOOLEAN_TYPES):
            return n, (f"`{text}` ({_WORD[type(n)]}) is a disjunction in disguise "
                       "((a & b) | (!a & !b) for iff), outside the certified fragment")
        if isinstance(n, ir.Pred):
            kind = ir.comparison_kind(n)
            if kind is not None:
                if n.name is not None:
                    text = f"{n.name}` = `{print_pred(n)}"
                what = "an equality" if kind == "==" else "a disequality"
                return n, (f"`{text}` is {what} (`{kind}`): at the boundary of its set, 0 is not a "
                           "regular value of its function ±|l − r|, which Theorems 1 and 2 need")
        stack.extend(reversed(ir.formula_children(n)))
    return None


def _short(f: ir.Formula) -> str:
    text = print_formula(f)
    return text if len(text) <= 60 else text[:57] + "..."


def conjuncts_of(f: ir.Formula) -> tuple[ir.Formula, ...]:
    return f.args if isinstance(f, ir.And) else (f,)


def _state_literals(f: ir.Formula) -> tuple[tuple[Literal, ...] | None, ir.Formula | None, str | None]:
    """(literals, None, None) if ``f`` (in NNF) is a state formula ω; else (None, offender, why)."""
    lits: list[Literal] = []
    for node in ir.postorder(f):
        if isinstance(node, ir.TEMPORAL_TYPES):
            return None, node, "nests a temporal operator"
        if isinstance(node, ir.Or):
            return None, node, "contains a disjunction"
        if isinstance(node, ir.FalseF):
            return None, node, "contains `false`, which never holds"
        if isinstance(node, ir.Not) and not isinstance(node.arg, ir.Pred):
            return None, node, "negates a temporal formula"
    stack = [f]
    while stack:
        node = stack.pop()
        if isinstance(node, ir.Pred):
            lits.append(Literal(node, False))
        elif isinstance(node, ir.Not):
            lits.append(Literal(node.arg, True))  # type: ignore[arg-type]
        elif isinstance(node, ir.And):
            stack.extend(reversed(node.args))
    return tuple(lits), None, None


def _classify_one(c: ir.Formula) -> Conjunct:
    text = print_formula(c)
    beyond = beyond_paper(c)
    if beyond is not None:
        bad, why = beyond
        return Conjunct(c, MONITOR_ONLY, why, text, c.span, bad)
    if isinstance(c, (ir.Always, ir.Eventually)):
        op = "G" if isinstance(c, ir.Always) else "F"
        lits, bad, why = _state_literals(c.arg)
        if lits is None:
            return Conjunct(c, MONITOR_ONLY,
                            f"`{text}` {why} inside `{op}`: `{print_formula(bad)}`; {_STATE_HINT}",
                            text, c.span, bad)
        frag = DELTA0 if (op == "G" and c.a == 0) else DELTA1
        return Conjunct(c, frag, None, text, c.span, None, op, c.a, c.b, lits)
    if isinstance(c, ir.Until):
        left, bad_l, why_l = _state_literals(c.left)
        right, bad_r, why_r = _state_literals(c.right)
        if left is None or right is None:
            bad, why = (bad_l, why_l) if left is None else (bad_r, why_r)
            return Conjunct(c, MONITOR_ONLY,
                            f"`{text}` {why} inside `U`: `{print_formula(bad)}`; {_STATE_HINT}",
                            text, c.span, bad)
        return Conjunct(c, DELTA1, None, text, c.span, None, "U", c.a, c.b, right, left)
    if isinstance(c, ir.Or):
        return Conjunct(c, MONITOR_ONLY,
                        f"`{text}` is a disjunction at the top level; the certified fragment "
                        "combines tasks only with `&`: certify each alternative separately, or "
                        "move the choice inside one temporal operator as a conjunction", text,
                        c.span, c)
    if isinstance(c, ir.Not):
        return Conjunct(c, MONITOR_ONLY,
                        f"`{text}` negates an until, which has no dual in the fragment; "
                        "state the task positively with G, F or U over state formulas", text,
                        c.span, c)
    if isinstance(c, ir.TrueF):
        return Conjunct(c, MONITOR_ONLY, "`true` is trivially satisfied and needs no certificate",
                        text, c.span, c)
    if isinstance(c, ir.FalseF):
        return Conjunct(c, MONITOR_ONLY, "`false` can never be satisfied", text, c.span, c)
    return Conjunct(c, MONITOR_ONLY,
                    f"`{text}` is a state formula at the top level, so it constrains only t = 0; "
                    f"wrap it in a temporal operator, e.g. `G[0, 0] {text}` or `G[0, T] {text}`",
                    text, c.span, c)


def classify(f: ir.Formula) -> tuple[Conjunct, ...]:
    """Split the NNF of ``f`` into top-level conjuncts and label each one."""
    return tuple(_classify_one(c) for c in conjuncts_of(nnf(f)))


def certifiable(conjuncts: tuple[Conjunct, ...]) -> bool:
    return all(c.fragment != MONITOR_ONLY for c in conjuncts)
