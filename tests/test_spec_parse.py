"""Parser, lowering and printer: precedence, round-trip, fuzzing, deep and long inputs."""

from __future__ import annotations

import math
import string
import sys
import time

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from stlc.errors import SpecError
from strategies import constants_finite, formula_constants_finite
from stlc.spec import Signature, classify, ir, parse_expression, parse_spec, print_formula, print_spec

FREE = Signature.free()


def formula_of(text: str, preds: str = "abc") -> ir.Formula:
    head = "".join(f"predicate {p} = {p}_v >= 0\n" for p in preds)
    return parse_spec(head + f"spec = {text}\n", FREE).formula


def P(name: str) -> ir.Pred:
    return ir.Pred(ir.Var(f"{name}_v"), False, name)


a, b, c = P("a"), P("b"), P("c")


# ----------------------------------------------------------------------------- precedence
@pytest.mark.parametrize("text, expected", [
    ("a & b | c", ir.Or((ir.And((a, b)), c))),
    ("a | b & c", ir.Or((a, ir.And((b, c))))),
    ("F[0,1] a U[0,2] b", ir.Until(0, 2, ir.Eventually(0, 1, a), b)),
    ("a U[0,1] b U[0,2] c", ir.Until(0, 1, a, ir.Until(0, 2, b, c))),
    ("!a U[0,1] b", ir.Until(0, 1, ir.Not(a), b)),
    ("a U[0,1] b & c", ir.And((ir.Until(0, 1, a, b), c))),
    ("G[0,1] a & b", ir.And((ir.Always(0, 1, a), b))),
    ("G[0,1] (a & b)", ir.Always(0, 1, ir.And((a, b)))),
    ("!a & b", ir.And((ir.Not(a), b))),
    ("!(a & b)", ir.Not(ir.And((a, b)))),
    ("a -> b -> c", ir.Or((ir.Not(a), ir.Not(b), c))),
    ("(a -> b) -> c", ir.Or((ir.Not(ir.Or((ir.Not(a), b))), c))),
    ("a | b -> c", ir.Or((ir.Not(ir.Or((a, b))), c))),
    ("a & (b & c)", ir.And((a, b, c))),
    ("!!a", a),
    ("a & true", a),
    ("a | true", ir.TrueF()),
    ("a and b or not c", ir.Or((ir.And((a, b)), ir.Not(c)))),
    ("always[0,1] eventually[0, 2] a", ir.Always(0, 1, ir.Eventually(0, 2, a))),
    ("a implies b", ir.Or((ir.Not(a), b))),
    # the operators of issue 18
    ("G a", ir.Always(0, math.inf, a)),
    ("always (a & b)", ir.Always(0, math.inf, ir.And((a, b)))),
    ("F a | b", ir.Or((ir.Eventually(0, math.inf, a), b))),
    ("a U b", ir.Until(0, math.inf, a, b)),
    ("a until b until[0,1] c", ir.Until(0, math.inf, a, ir.Until(0, 1, b, c))),
    ("O[0,1] a & H b", ir.And((ir.Once(0, 1, a), ir.Historically(0, math.inf, b)))),
    ("once[1,2] historically[0,1] a", ir.Once(1, 2, ir.Historically(0, 1, a))),
    ("a S[0,1] b S c", ir.Since(0, 1, a, ir.Since(0, math.inf, b, c))),
    ("a since[0,1] b U[0,2] c", ir.Since(0, 1, a, ir.Until(0, 2, b, c))),
    ("F[0,1] a S b", ir.Since(0, math.inf, ir.Eventually(0, 1, a), b)),
    ("X a & prev b", ir.And((ir.Next(a), ir.Prev(b)))),
    ("next !a", ir.Next(ir.Not(a))),
    ("!X a", ir.Not(ir.Next(a))),
    ("prev prev a", ir.Prev(ir.Prev(a))),
    ("rise(a) | fall(a & b)", ir.Or((ir.Rise(a), ir.Fall(ir.And((a, b)))))),
    ("G[0,1] rise(a)", ir.Always(0, 1, ir.Rise(a))),
    ("a <-> b", ir.Iff(a, b)),
    ("a iff b -> c", ir.Iff(a, ir.Or((ir.Not(b), c)))),
    ("a -> b <-> c", ir.Iff(ir.Or((ir.Not(a), b)), c)),
    ("a <-> b <-> c", ir.Iff(ir.Iff(a, b), c)),
    ("a <-> (b <-> c)", ir.Iff(a, ir.Iff(b, c))),
    ("a | b xor c", ir.Or((a, ir.Xor(b, c)))),
    ("a xor b & c", ir.Xor(a, ir.And((b, c)))),
    ("a xor b xor c", ir.Xor(ir.Xor(a, b), c)),
    ("a & b xor c | a", ir.Or((ir.Xor(ir.And((a, b)), c), a))),
])
def test_formula_precedence(text, expected):
    assert formula_of(text) == expected


X, Y = ir.Var("x"), ir.Var("y")


@pytest.mark.parametrize("text, expected", [
    ("x + y * 2", ir.BinOp("+", X, ir.BinOp("*", Y, ir.Num(2)))),
    ("x - y - 1", ir.BinOp("-", ir.BinOp("-", X, Y), ir.Num(1))),
    ("x / y / 2", ir.BinOp("/", ir.BinOp("/", X, Y), ir.Num(2))),
    ("-x^2", ir.Neg(ir.BinOp("^", X, ir.Num(2)))),
    ("x^2^3", ir.BinOp("^", X, ir.BinOp("^", ir.Num(2), ir.Num(3)))),
    ("x**-1", ir.BinOp("^", X, ir.Num(-1))),
    ("-1", ir.Num(-1)),
    ("--x", ir.Neg(ir.Neg(X))),
    ("+x", X),
    ("2*-x", ir.BinOp("*", ir.Num(2), ir.Neg(X))),
    ("1.5e-3", ir.Num(1.5e-3)),
    (".5", ir.Num(0.5)),
    ("3.", ir.Num(3.0)),
    ("pi", ir.Num(math.pi)),
    ("norm(x, y)", ir.Call("norm", (X, Y))),
    ("max(x, y, 1)", ir.Call("max", (X, Y, ir.Num(1)))),
    ("atan2(y, x)", ir.Call("atan2", (Y, X))),
])
def test_expression_precedence(text, expected):
    assert parse_expression(text, names=None) == expected


def test_comparison_normalises_to_h_ge_0():
    f = formula_of("x <= 0.3", "")
    assert f == ir.Pred(ir.BinOp("-", ir.Num(0.3), X), False, None)
    f = formula_of("x > y", "")
    assert f == ir.Pred(ir.BinOp("-", X, Y), True, None)
    assert formula_of("0 < x", "") == ir.Pred(X, True, None)


def test_equality_and_disequality_are_predicates():
    """`l == r` is −|l − r| ≥ 0 and `l != r` is |l − r| > 0 (strict: false at l = r)."""
    eq = formula_of("x == y", "")
    assert eq == ir.Pred(ir.Neg(ir.Call("abs", (ir.BinOp("-", X, Y),))), False, None)
    ne = formula_of("x != 1", "")
    assert ne == ir.Pred(ir.Call("abs", (ir.BinOp("-", X, ir.Num(1)),)), True, None)
    assert formula_of("x == 0", "") == ir.Pred(ir.Neg(ir.Call("abs", (X,))), False, None)
    assert ir.comparison_kind(eq) == "==" and ir.comparison_kind(ne) == "!="
    assert ir.comparison_kind(formula_of("x >= 0", "")) is None
    # the printer writes them back as comparisons, and they parse to the same IR
    for text in ("x == y", "x != 1", "x == 0", "x - 1 == y + 2", "!(x == -1)", "G[0, 1] norm(x, y) != 0"):
        f = formula_of(text, "")
        assert print_formula(f) == text
        assert formula_of(print_formula(f), "") == f


def test_equality_constants_are_checked_finite():
    with pytest.raises(SpecError, match="not a finite real number"):
        formula_of("x == 1/0", "")


def test_ir_helpers_find_sample_based_and_unbounded_operators():
    f = formula_of("G[0,2] (a | F[0,1] (b & X c)) & G a & rise(b)")
    assert ir.sample_based(f) == ir.Next(c)
    assert ir.unbounded(f) == ir.Always(0, math.inf, a)
    g = formula_of("G[0,2] (a U[0,1] b) & O[0,1] prev c")
    assert ir.sample_based(g) == ir.Prev(c) and ir.unbounded(g) is None
    assert ir.sample_based(formula_of("F[0,1] a")) is None
    assert ir.unbounded(formula_of("a S b")) == ir.Since(0, math.inf, a, b)
    assert ir.unbounded(formula_of("H[0,3] a")) is None
    # spans survive, so the certifier can point at the operator
    node = ir.sample_based(formula_of("F[0,1] a & fall(b)"))
    assert isinstance(node, ir.Fall) and node.span is not None and node.span.column == 19


@pytest.mark.parametrize("text, future, past", [
    ("G[0,2] F[1,3] a", 5.0, 0.0),
    ("G[0,2] O[1,3] a", 2.0, 3.0),
    ("O[0,2] G[0,3] a", 3.0, 2.0),
    ("a S[0,1] F[0,4] b", 4.0, 1.0),
    ("H[0,1] (a S[0,2] b)", 0.0, 3.0),
    ("X a & prev b & rise(c)", 0.0, 0.0),
    ("G a", math.inf, 0.0),
    ("a U[0,1] F b", math.inf, 0.0),
    ("O a", 0.0, math.inf),
])
def test_horizon_and_history(text, future, past):
    """Past operators look back, not ahead: they add to the history, not to the horizon."""
    f = formula_of(text)
    assert ir.horizon(f) == future and ir.history(f) == past


def test_inline_comparison_binds_tighter_than_temporal_and_logic():
    f = formula_of("G[0,2] abs(theta) <= 0.3 & x >= 0", "")
    assert isinstance(f, ir.And) and isinstance(f.args[0], ir.Always)
    assert isinstance(f.args[0].arg, ir.Pred) and isinstance(f.args[1], ir.Pred)


def test_segway_fragments():
    spec = parse_spec("model segway\npredicate mu1 = 0.25 - norm(x, v) >= 0\n"
                      "predicate mu2 = 10*(0.3^2 - theta^2) - 2*theta*dtheta >= 0\n"
                      "spec = F[0,2] mu1 & G[0,2] mu2\n", FREE)
    cs = classify(spec.formula)
    assert [(c.text, c.fragment) for c in cs] == [("F[0, 2] mu1", "delta1"), ("G[0, 2] mu2", "delta0")]
    assert cs[1].operator == "G" and cs[1].b == 2 and cs[1].omega[0].pred.name == "mu2"


def test_negated_predicate_becomes_minus_h():
    spec = parse_spec("predicate p = x - 1 >= 0\nspec = G[0,1] !p\n", FREE)
    (c,) = classify(spec.formula)
    assert c.fragment == "delta0"
    assert c.omega[0].negated and c.omega[0].h == ir.Neg(ir.BinOp("-", X, ir.Num(1)))


def test_monitor_only_reason_names_smallest_offender():
    spec = parse_spec("predicate p = x >= 0\npredicate q = y >= 0\n"
                      "spec = G[0,2] (p & (q | F[0,1] p))\n", FREE)
    (c,) = classify(spec.formula)
    assert c.fragment == "monitor-only"
    assert "`F[0, 1] p`" in c.reason and "nests a temporal operator inside `G`" in c.reason
    assert c.offending is not None and c.offending.span is not None
    assert c.offending.span.column == 25  # the span of `F[0,1] p` on the spec line


def test_example_from_issue_reason():
    spec = parse_spec("predicate p = x >= 0\nspec = G[0,2] F[0,1] p\n", FREE)
    (c,) = classify(spec.formula)
    assert c.reason.startswith("`G[0, 2] F[0, 1] p` nests a temporal operator inside `G`")
    assert "predicates, their negations, conjunctions" in c.reason


# ----------------------------------------------------------------------------- round trip
NAMES = ["x", "y", "theta", "v_1"]
_leaf_expr = st.one_of(
    st.sampled_from(NAMES).map(ir.Var),
    st.floats(allow_nan=False, allow_infinity=False, width=64).map(ir.Num),
    st.sampled_from([0.0, 1.0, 2.0, 0.5, math.pi, -1.0]).map(ir.Num),
)


def _extend_expr(children):
    return st.one_of(
        children.map(ir.mk_neg),
        st.tuples(st.sampled_from(ir.BINOPS), children, children).map(lambda t: ir.BinOp(*t)),
        st.tuples(st.sampled_from(["abs", "sqrt", "exp", "log", "sin", "cos", "tan", "tanh"]),
                  children).map(lambda t: ir.Call(t[0], (t[1],))),
        st.tuples(st.sampled_from(["norm", "min", "max"]),
                  st.lists(children, min_size=1, max_size=3)).map(lambda t: ir.Call(t[0], tuple(t[1]))),
        st.tuples(children, children).map(lambda t: ir.Call("atan2", t)),
    )


exprs = st.recursive(_leaf_expr, _extend_expr, max_leaves=12)
times = st.sampled_from([0.0, 0.5, 1.0, 2.0, 0.1, 3.25])
bounded_intervals = st.tuples(times, times).map(sorted)
intervals = st.one_of(bounded_intervals, st.just((0.0, math.inf)))
named_preds = {n: ir.Pred(ir.BinOp("-", ir.Var("x"), ir.Num(float(i))), i % 2 == 1, n)
               for i, n in enumerate(["p", "q", "mu1"])}
_leaf_formula = st.one_of(
    st.sampled_from(list(named_preds.values())),
    st.tuples(exprs, st.booleans()).map(lambda t: ir.Pred(t[0], t[1], None)),
    st.just(ir.TrueF()), st.just(ir.FalseF()),
)


def _extend_formula(children):
    return st.one_of(
        children.map(ir.mk_not),
        st.lists(children, min_size=2, max_size=3).map(ir.mk_and),
        st.lists(children, min_size=2, max_size=3).map(ir.mk_or),
        st.tuples(children, children).map(lambda t: ir.mk_implies(*t)),
        st.tuples(intervals, children).map(lambda t: ir.Always(t[0][0], t[0][1], t[1])),
        st.tuples(intervals, children).map(lambda t: ir.Eventually(t[0][0], t[0][1], t[1])),
        st.tuples(intervals, children, children).map(lambda t: ir.Until(t[0][0], t[0][1], t[1], t[2])),
        st.tuples(intervals, children).map(lambda t: ir.Once(t[0][0], t[0][1], t[1])),
        st.tuples(intervals, children).map(lambda t: ir.Historically(t[0][0], t[0][1], t[1])),
        st.tuples(intervals, children, children).map(lambda t: ir.Since(t[0][0], t[0][1], t[1], t[2])),
        st.tuples(st.sampled_from([ir.Next, ir.Prev, ir.Rise, ir.Fall]), children).map(lambda t: t[0](t[1])),
        st.tuples(st.sampled_from([ir.Iff, ir.Xor]), children, children).map(lambda t: t[0](t[1], t[2])),
        st.tuples(st.sampled_from([ir.Iff, ir.Xor]), children, children).map(lambda t: t[0](t[1], t[2])),
    )


formulas = st.recursive(_leaf_formula, _extend_formula, max_leaves=10)


def _spec_of(f: ir.Formula) -> ir.Spec:
    return ir.Spec(formula=f, predicates=tuple(named_preds.items()))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(formulas)
def test_roundtrip_formula(f):
    assume(formula_constants_finite(f))
    spec = _spec_of(f)
    text = print_spec(spec)
    assert parse_spec(text, FREE) == spec, text


@settings(max_examples=300, deadline=None)
@given(exprs)
def test_roundtrip_expression(e):
    from stlc.spec import print_expr
    assume(constants_finite(e))
    assert parse_expression(print_expr(e), names=None) == e


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["x", "y"]), bounded_intervals), max_size=2, unique_by=lambda t: t[0]),
       st.one_of(st.none(), st.floats(0.01, 100)), st.booleans(),
       st.one_of(st.none(), st.floats(0, 10)), st.sampled_from([None, "auto", "lyapunov", "faces"]))
def test_roundtrip_statements(boxes, lip, inv, req, region):
    spec = ir.Spec(
        formula=ir.Always(0, 1, named_preds["p"]), predicates=tuple(named_preds.items()),
        alphas=(("p", ir.BinOp("*", ir.Num(10), ir.Var("h"))), ("q", "auto")),
        domain=tuple((n, (float(lo), float(hi))) for n, (lo, hi) in boxes),
        initial_box=tuple((n, (float(-hi), float(lo))) for n, (lo, hi) in boxes),
        initial_constraints=(ir.Constraint(ir.BinOp("-", ir.Num(0.1), ir.Call("norm", (X, Y)))),),
        lipschitz=lip, invariant=inv, require=req, region=region, model="segway")
    assert parse_spec(print_spec(spec), FREE) == spec


# ----------------------------------------------------------------------------- fuzzing
_ALPHABET = string.ascii_letters[:12] + string.digits + " ()[],.+-*/^<>=!&|#\n\t_GFUOHSX" + "é$"
SEEDS = [
    "model segway\npredicate mu1 = 0.25 - norm(x, v) >= 0\nspec = F[0,2] mu1 & G[0,2] (x < 1)\n",
    "let r = x^2 + y^2\npredicate p = r <= 1\nalpha p = 10*h\ninitial x in [-1, 1]\nspec = p U[0,1] !p\n",
    "predicate p = x == 1\nspec = O[0,1] p S q <-> X rise(p) xor H !(y != 2)\n",
    "assume lipschitz 1.0\nrequire delta >= 0.01\nregion lyapunov\nspec = always[0,1] (x > 0 -> y > 0)\n",
]


def _parse_only_project_errors(text: str) -> None:
    try:
        parse_spec(text, FREE)
    except SpecError as err:
        rendered = err.render()
        assert "error:" in rendered
    # any other exception type propagates and fails the test


@pytest.mark.slow
@settings(max_examples=400, deadline=None)
@given(st.text(alphabet=_ALPHABET, max_size=80))
def test_fuzz_random_text(text):
    _parse_only_project_errors(text)


# slow: 400 Hypothesis mutations through the parser (~1.5 s idle); the fuzz harness's corpus stays fast
@pytest.mark.slow
@settings(max_examples=400, deadline=None)
@given(st.sampled_from(SEEDS), st.lists(st.tuples(st.integers(0, 200), st.sampled_from(["del", "ins", "rep"]),
                                                   st.sampled_from(list(_ALPHABET))), min_size=1, max_size=4))
def test_fuzz_mutated_specs(seed, edits):
    text = seed
    for pos, op, ch in edits:
        pos = pos % (len(text) + 1)
        if op == "del":
            text = text[:pos] + text[pos + 1:]
        elif op == "ins":
            text = text[:pos] + ch + text[pos:]
        else:
            text = text[:pos] + ch + text[pos + 1:]
    _parse_only_project_errors(text)


# ----------------------------------------------------------------------------- deep and long
DEPTH = 5000


@pytest.mark.parametrize("make", [
    lambda n: "!" * n + "p",
    lambda n: "(" * n + "p" + ")" * n,
    pytest.param(lambda n: "G[0,1] " * n + "p", marks=pytest.mark.slow),
    lambda n: " & ".join(["p"] * n),
    pytest.param(lambda n: "p" + " U[0,1] p" * n, marks=pytest.mark.slow),
    # slow: ~1 s each (idle); the cheaper shapes (not, parens, and, neg, rise) stay fast
    pytest.param(lambda n: "(" * n + "x" + " + 1)" * n + " >= 0", marks=pytest.mark.slow),
    lambda n: "-" * n + "x >= 0",
    pytest.param(lambda n: "O[0,1] X " * (n // 2) + "p", marks=pytest.mark.slow),
    pytest.param(lambda n: " <-> ".join(["p"] * n), marks=pytest.mark.slow),
    pytest.param(lambda n: " xor ".join(["p"] * n), marks=pytest.mark.slow),
    pytest.param(lambda n: "p" + " S p" * n, marks=pytest.mark.slow),
    lambda n: "rise(" * n + "p" + ")" * n,
    pytest.param(lambda n: " & ".join(["x == 1"] * n), marks=pytest.mark.slow),
], ids=["not", "parens", "always", "and", "until", "arith", "neg", "once-next", "iff", "xor", "since",
        "rise", "eq"])
def test_deep_formula_parses_without_recursion_error(make):
    limit = sys.getrecursionlimit()
    text = "predicate p = x >= 0\nspec = " + make(DEPTH) + "\n"
    spec = parse_spec(text, FREE)
    printed = print_spec(spec)           # the printer walks with a stack too
    classify(spec.formula)               # so do NNF and the classifier
    ir.horizon(spec.formula)
    reparsed = parse_spec(printed, FREE)
    assert print_spec(reparsed) == printed
    assert sys.getrecursionlimit() == limit


@pytest.mark.slow  # parses and compiles a 10,000-line spec (~1.5 s idle)
def test_ten_thousand_line_spec():
    lines = ["model big", "let s0 = x"]
    lines += [f"let s{i} = s{i - 1} + {i}" for i in range(1, 5000)]
    lines += [f"predicate p{i} = x - {i} >= 0" for i in range(4998)]
    lines += ["spec = " + " & ".join(f"F[0,1] p{i}" for i in range(0, 4996, 7))]
    text = "\n".join(lines) + "\n"
    assert len(lines) >= 10_000
    t0 = time.perf_counter()
    spec = parse_spec(text, FREE)
    assert len(spec.predicates) == 4998
    assert len(classify(spec.formula)) == len(range(0, 4996, 7))
    assert time.perf_counter() - t0 < 60  # a sanity guard against quadratic blow-up, not a benchmark


def test_error_in_long_file_points_at_right_line():
    text = "\n".join([f"predicate p{i} = x >= {i}" for i in range(3000)] + ["spec = G[0,1] q"]) + "\n"
    with pytest.raises(SpecError) as info:
        parse_spec(text, Signature.free())
    assert info.value.span.line == 3001 and info.value.span.column == 15


def test_free_names_rejected_without_signature():
    with pytest.raises(SpecError) as info:
        parse_spec("spec = G[0,1] x >= 0\n")
    assert "unknown name 'x'" in info.value.message
    assert "known names: pi" in info.value.hint


def test_parse_expression_offsets_spans():
    with pytest.raises(SpecError) as info:
        parse_expression("v + thta", names=["v", "theta"], source="m.yaml", line=7, column=11)
    sp = info.value.span
    assert (sp.source, sp.line, sp.column) == ("m.yaml", 7, 15)
    assert "did you mean 'theta'" in info.value.hint


def test_parse_expression_rejects_formulas():
    with pytest.raises(SpecError):
        parse_expression("x >= 0", names=None)


# ----------------------------------------------------------------------------- hint table
def _all_examples():
    from stlc.spec.parse import SYNTAX_EXAMPLES
    return [(label, ex) for label, exs in SYNTAX_EXAMPLES.items() for ex in exs]


@pytest.mark.parametrize("label, example", _all_examples())
def test_syntax_examples_get_their_hint(label, example):
    """The friendly-error table doubles as tests: each bad example fails with its own hint,
    also when earlier statements precede it in the file."""
    for text in (example + "\n", "predicate p0 = x >= 0\nlet r0 = 1\n" + example + "\n"):
        with pytest.raises(SpecError) as info:
            parse_spec(text, FREE)
        assert info.value.hint == label, (text, info.value.render())
