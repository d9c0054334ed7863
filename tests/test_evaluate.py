"""stlc.numerics.evaluate against a per-element scalar interpreter written with :mod:`math`."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from stlc.errors import UsageError
from stlc.numerics.evaluate import evaluate_expr, evaluate_pred
from stlc.spec import ir

from strategies import NAMES, exprs

SET = settings(deadline=None, max_examples=150, suppress_health_check=[HealthCheck.too_slow])


def scalar(e: ir.Expr, env: dict[str, float]) -> float:
    """The IR's meaning on Python floats, straight from the definitions (recursive)."""
    if isinstance(e, ir.Num):
        return e.value
    if isinstance(e, ir.Var):
        return env[e.name]
    if isinstance(e, ir.Neg):
        return -scalar(e.arg, env)
    if isinstance(e, ir.BinOp):
        x, y = scalar(e.left, env), scalar(e.right, env)
        return {"+": lambda: x + y, "-": lambda: x - y, "*": lambda: x * y,
                "/": lambda: x / y, "^": lambda: _pow(x, y)}[e.op]()
    args = [scalar(a, env) for a in e.args]
    fn = e.fn
    if fn == "norm":
        return math.sqrt(sum(a * a for a in args))
    if fn == "min":
        return min(args)
    if fn == "max":
        return max(args)
    if fn == "atan2":
        if args[0] == 0 and args[1] == 0:
            # the angle of the origin is undefined, and ±0 (min(0, -0)) picks 0 or π
            raise _Origin
        return math.atan2(args[0], args[1])
    return {"abs": abs, "sqrt": math.sqrt, "exp": math.exp, "log": math.log, "sin": math.sin,
            "cos": math.cos, "tan": math.tan, "tanh": math.tanh}[fn](args[0])


class _Origin(Exception):
    """atan2 at (0, 0): no value to compare."""


def _pow(x: float, y: float) -> float:
    if x < 0 and y != int(y):
        return math.nan  # a real power of a negative base is undefined (numpy gives NaN)
    return x ** y


def safe_scalar(e, env):
    try:
        v = scalar(e, env)
    except (ValueError, ZeroDivisionError, OverflowError, TypeError, _Origin):
        return math.nan
    return v if isinstance(v, float) and not isinstance(v, complex) else math.nan


values = st.floats(-3, 3, allow_nan=False, width=64)


@SET
@given(exprs(max_leaves=10), st.lists(st.tuples(values, values, values, values), min_size=1, max_size=6))
def test_total_expressions_match_scalar_reference(e, rows):
    env = {n: np.array([r[i] for r in rows]) for i, n in enumerate(NAMES)}
    got = evaluate_expr(e, env)
    try:
        want = np.array([scalar(e, {n: r[i] for i, n in enumerate(NAMES)}) for r in rows])
    except _Origin:
        assume(False)
    got = np.broadcast_to(got, want.shape)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


@SET
@given(exprs(max_leaves=8, total=False), st.lists(st.tuples(values, values, values, values), min_size=1, max_size=4))
def test_partial_functions_agree_where_defined_and_never_warn(e, rows):
    env = {n: np.array([r[i] for r in rows]) for i, n in enumerate(NAMES)}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = np.broadcast_to(evaluate_expr(e, env), (len(rows),))
    for k, r in enumerate(rows):
        want = safe_scalar(e, {n: r[i] for i, n in enumerate(NAMES)})
        if math.isfinite(want) and math.isfinite(got[k]) and abs(want) < 1e12:
            assert got[k] == pytest.approx(want, rel=1e-9, abs=1e-9)


def test_operators_and_functions():
    x = np.array([0.5, 2.0, -1.0])
    y = np.array([1.5, -0.5, 3.0])
    env = {"x": x, "y": y}
    X, Y = ir.Var("x"), ir.Var("y")
    np.testing.assert_array_equal(evaluate_expr(ir.BinOp("^", X, ir.Num(2.0)), env), x ** 2)
    np.testing.assert_array_equal(evaluate_expr(ir.BinOp("/", X, Y), env), x / y)
    np.testing.assert_allclose(evaluate_expr(ir.Call("norm", (X, Y, ir.Num(2.0))), env),
                               np.sqrt(x ** 2 + y ** 2 + 4))
    np.testing.assert_array_equal(evaluate_expr(ir.Call("min", (X, Y, ir.Num(0.0))), env),
                                  np.minimum(np.minimum(x, y), 0))
    np.testing.assert_array_equal(evaluate_expr(ir.Call("max", (X,)), env), x)
    np.testing.assert_array_equal(evaluate_expr(ir.Call("atan2", (Y, X)), env), np.arctan2(y, x))
    assert evaluate_expr(ir.Call("atan2", (ir.Num(1.0), ir.Num(0.0))), {}) == pytest.approx(math.pi / 2)
    np.testing.assert_array_equal(evaluate_expr(ir.mk_neg(X), env), -x)
    assert float(evaluate_expr(ir.Num(math.pi), {})) == math.pi


def test_broadcasting():
    env = {"x": np.arange(3.0)[:, None], "y": np.arange(4.0)[None, :]}
    out = evaluate_expr(ir.BinOp("+", ir.Var("x"), ir.Var("y")), env)
    assert out.shape == (3, 4)
    np.testing.assert_array_equal(out, env["x"] + env["y"])
    assert evaluate_expr(ir.BinOp("*", ir.Num(2.0), ir.Num(3.0)), {}).shape == ()


def test_ieee_results_without_warnings():
    env = {"x": np.array([-1.0, 0.0])}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s = evaluate_expr(ir.Call("sqrt", (ir.Var("x"),)), env)
        d = evaluate_expr(ir.BinOp("/", ir.Num(1.0), ir.Var("x")), env)
    assert math.isnan(s[0]) and s[1] == 0.0
    assert d[0] == -1.0 and d[1] == math.inf


def test_5000_deep_expression():
    e: ir.Expr = ir.Var("x")
    for i in range(5000):
        e = ir.BinOp("+", e, ir.Num(1.0)) if i % 2 else ir.Call("max", (ir.Neg(e), ir.Num(-1e9)))
    x = np.array([0.25, -3.0])
    got = evaluate_expr(e, {"x": x})
    want = x.copy()
    for i in range(5000):
        want = want + 1.0 if i % 2 else np.maximum(-want, -1e9)
    np.testing.assert_array_equal(got, want)


def test_shared_subexpressions_and_names_read_once():
    reads = []

    class Env(dict):
        def __getitem__(self, k):
            reads.append(k)
            return super().__getitem__(k)

    sub = ir.BinOp("*", ir.Var("x"), ir.Var("x"))
    e = ir.BinOp("+", sub, ir.Call("sin", (sub,)))
    got = evaluate_expr(e, Env(x=np.array([2.0])))
    assert got[0] == pytest.approx(4 + math.sin(4))
    assert reads == ["x"]


def test_unknown_name_gets_a_hint():
    with pytest.raises(UsageError) as err:
        evaluate_expr(ir.Var("thta"), {"theta": np.zeros(2), "x": np.zeros(2)})
    assert "did you mean 'theta'" in err.value.render()


def test_evaluate_pred_is_the_expression():
    pred = ir.Pred(ir.BinOp("-", ir.Var("x"), ir.Num(1.0)), True, "mu")
    np.testing.assert_array_equal(evaluate_pred(pred, {"x": np.array([0.0, 3.0])}), [-1.0, 2.0])
    with pytest.raises(UsageError):
        evaluate_pred(ir.TrueF(), {})  # type: ignore[arg-type]
