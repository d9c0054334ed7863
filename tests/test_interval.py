"""Interval arithmetic (stlc.numerics.interval) against mpmath.iv and high-precision points.

The references here are slow and obviously correct: mpmath interval arithmetic (tight per
operation, 120-bit) and mpmath point evaluation, each walking the IR with an explicit stack.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mpmath import iv, mp

from stlc.errors import UsageError
from stlc.numerics import interval as I
from stlc.spec import ir

PREC = 120
SLACK = 2.0**-90  # relative: far below one float64 ulp (2^-52), above mpmath's own rounding


def V(n):
    return ir.Var(n)


def N(c):
    return ir.Num(float(c))


def B(op, a, b):
    return ir.BinOp(op, a, b)


def C(fn, *args):
    return ir.Call(fn, tuple(args))


def box(lo, hi):
    return (np.atleast_1d(np.asarray(lo, float)), np.atleast_1d(np.asarray(hi, float)))


# --------------------------------------------------------------------------- references


def _iv_min(args):
    return iv.mpf([min(a.a for a in args), min(a.b for a in args)])


def _iv_max(args):
    return iv.mpf([max(a.a for a in args), max(a.b for a in args)])


def _iv_tanh(a):
    with mp.workprec(PREC + 20):
        lo, hi = mp.tanh(a.a), mp.tanh(a.b)
    return iv.mpf([lo - abs(lo) * 2.0**-110, hi + abs(hi) * 2.0**-110])


def _iv_tan(a):
    """tan over [a]: mpmath's iv.tan is not tight, so use monotonicity between poles."""
    with mp.workprec(PREC + 20):
        lo, hi = mp.mpf(a.a), mp.mpf(a.b)
        if mp.isinf(lo) or mp.isinf(hi) or mp.floor((lo - mp.pi / 2) / mp.pi) != mp.floor((hi - mp.pi / 2) / mp.pi):
            return iv.mpf([-mp.inf, mp.inf])
        tl, th = mp.tan(lo), mp.tan(hi)
    return iv.mpf([tl - abs(tl) * 2.0**-110, th + abs(th) * 2.0**-110])


def iv_eval(expr, env):
    """mpmath.iv enclosure with an explicit stack; x*x of one subexpression is its square (the
    engine under test does the same, and a square is the exact range of x·x)."""
    old = iv.prec
    iv.prec = PREC
    try:
        return _iv_eval(expr, env)
    finally:
        iv.prec = old


def _iv_eval(expr, env):
    if True:
        vals: dict[int, object] = {}
        stack = [(expr, False)]
        while stack:
            node, done = stack.pop()
            if not done:
                stack.append((node, True))
                stack.extend((c, False) for c in ir.expr_children(node))
                continue
            k = [vals[id(c)] for c in ir.expr_children(node)]
            if isinstance(node, ir.Num):
                r = iv.mpf(node.value)
            elif isinstance(node, ir.Var):
                lo, hi = env[node.name]
                r = iv.mpf([lo, hi])
            elif isinstance(node, ir.Neg):
                r = -k[0]
            elif isinstance(node, ir.BinOp):
                a, b = k
                if node.op == "+":
                    r = a + b
                elif node.op == "-":
                    r = a - b
                elif node.op == "*":
                    r = a**2 if node.left == node.right else a * b
                elif node.op == "/":
                    r = a / b
                else:
                    e = node.right.value if isinstance(node.right, ir.Num) else None
                    if e is not None and float(e).is_integer():
                        r = a ** int(e)
                    else:
                        if a.a < 0:
                            raise ValueError("negative base")
                        r = a**b
            else:
                fn = node.fn
                if fn == "norm":
                    r = abs(k[0]) if len(k) == 1 else iv.sqrt(sum((x**2 for x in k), iv.mpf(0)))
                elif fn == "abs":
                    r = abs(k[0])
                elif fn == "tanh":
                    r = _iv_tanh(k[0])
                elif fn == "tan":
                    r = _iv_tan(k[0])
                elif fn == "atan2":
                    r = iv.atan2(k[0], k[1])
                elif fn == "min":
                    r = _iv_min(k)
                elif fn == "max":
                    r = _iv_max(k)
                else:
                    r = getattr(iv, fn)(k[0])
            vals[id(node)] = r
        return vals[id(expr)]


def mp_eval(expr, env):
    """The value at a point, 120-bit mpmath; ValueError/ZeroDivisionError where undefined."""
    with mp.workprec(PREC):
        vals: dict[int, object] = {}
        stack = [(expr, False)]
        while stack:
            node, done = stack.pop()
            if not done:
                stack.append((node, True))
                stack.extend((c, False) for c in ir.expr_children(node))
                continue
            k = [vals[id(c)] for c in ir.expr_children(node)]
            if isinstance(node, ir.Num):
                r = mp.mpf(node.value)
            elif isinstance(node, ir.Var):
                r = mp.mpf(env[node.name])
            elif isinstance(node, ir.Neg):
                r = -k[0]
            elif isinstance(node, ir.BinOp):
                a, b = k
                if node.op == "/" and b == 0:
                    raise ZeroDivisionError
                if node.op == "^":
                    if a == 0 and b <= 0:
                        raise ZeroDivisionError
                    if a < 0 and not b == int(b):
                        raise ValueError
                r = {"+": lambda: a + b, "-": lambda: a - b, "*": lambda: a * b,
                     "/": lambda: a / b, "^": lambda: mp.power(a, b)}[node.op]()
            else:
                fn = node.fn
                if fn in ("sqrt",) and k[0] < 0 or fn == "log" and k[0] <= 0:
                    raise ValueError
                if fn == "atan2" and k[0] == 0 and k[1] == 0:
                    raise ValueError
                r = {"norm": lambda: mp.sqrt(sum(x**2 for x in k)), "abs": lambda: abs(k[0]),
                     "min": lambda: min(k), "max": lambda: max(k),
                     "atan2": lambda: mp.atan2(k[0], k[1])}.get(fn, lambda: getattr(mp, fn)(k[0]))()
            if not isinstance(r, mp.mpf) or not mp.isfinite(r):
                raise ValueError
            vals[id(node)] = r
        return vals[id(expr)]


def _below(a, b):
    """a ≤ b up to SLACK relative (a, b floats or mpf)."""
    with mp.workprec(PREC + 10):
        a = mp.mpf(float(a)) if isinstance(a, (float, np.floating)) else mp.mpf(a)
        b = mp.mpf(float(b)) if isinstance(b, (float, np.floating)) else mp.mpf(b)
        if mp.isinf(a) or mp.isinf(b):
            return a <= b
        return a <= b + SLACK * max(1, abs(a), abs(b))


# --------------------------------------------------------------------------- random expressions

_leaves = st.one_of(
    st.sampled_from([V("x"), V("y"), V("x"), V("y")]),
    st.floats(-3, 3, allow_nan=False, width=64).map(N),
    st.just(N(math.pi)),
)


def _extend(kids):
    return st.one_of(
        st.tuples(st.sampled_from("+-*/"), kids, kids).map(lambda t: B(*t)),
        kids.map(lambda k: B("*", k, k)),
        st.tuples(kids, st.integers(-3, 5)).map(lambda t: B("^", t[0], N(t[1]))),
        st.tuples(kids, st.sampled_from([0.5, 1.5, -0.5, 2.5])).map(lambda t: B("^", t[0], N(t[1]))),
        kids.map(ir.Neg),
        st.tuples(st.sampled_from(["abs", "sqrt", "exp", "log", "sin", "cos", "tan", "tanh"]),
                  kids).map(lambda t: C(t[0], t[1])),
        st.tuples(kids, kids).map(lambda t: C("atan2", *t)),
        st.tuples(st.sampled_from(["min", "max", "norm"]),
                  st.lists(kids, min_size=1, max_size=3)).map(lambda t: C(t[0], *t[1])),
    )


expressions = st.recursive(_leaves, _extend, max_leaves=8)


def _random_boxes(seed, m=12):
    rng = np.random.default_rng(seed)
    out = {}
    for n in ("x", "y"):
        scale = rng.choice([0.1, 1.0, 4.0], size=m)
        a = rng.uniform(-1, 1, m) * scale
        b = rng.uniform(-1, 1, m) * scale
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        hi = np.where(rng.random(m) < 0.15, lo, hi)  # some degenerate boxes
        out[n] = (lo, hi)
    return out


@settings(deadline=None, max_examples=120, suppress_health_check=[HealthCheck.too_slow])
@given(expressions, st.integers(0, 2**32 - 1))
def test_enclosure_contains_mpmath_iv_and_points(expr, seed):
    boxes = _random_boxes(seed)
    res = I.eval_interval_checked(expr, boxes)
    m = res.lo.shape[0]
    assert res.lo.shape == res.hi.shape == res.ok.shape == (m,)
    assert not np.isnan(res.lo).any() and not np.isnan(res.hi).any()
    assert (res.lo <= res.hi).all()
    rng = np.random.default_rng(seed + 1)
    for j in range(m):
        env = {n: (boxes[n][0][j], boxes[n][1][j]) for n in boxes}
        if res.ok[j]:
            r = iv_eval(expr, env)
            assert _below(res.lo[j], r.a), (expr, env, res.lo[j], r)
            assert _below(r.b, res.hi[j]), (expr, env, res.hi[j], r)
        pts = [{n: lo for n, (lo, hi) in env.items()}, {n: hi for n, (lo, hi) in env.items()}]
        pts += [{n: float(rng.uniform(lo, hi)) for n, (lo, hi) in env.items()} for _ in range(6)]
        for p in pts:
            try:
                v = mp_eval(expr, p)
            except (ValueError, ZeroDivisionError, OverflowError):
                continue
            assert _below(res.lo[j], v) and _below(v, res.hi[j]), (expr, p, res.lo[j], res.hi[j], v)


# --------------------------------------------------------------------------- exact rounding


def _frac_range(op, a, b):
    """The exact range of a∘b over two boxes, as Fractions (∘ monotone per argument)."""
    vals = [op(Fraction(x), Fraction(y)) for x in a for y in b]
    return min(vals), max(vals)


@pytest.mark.parametrize("op", ["+", "-", "*", "/", "sqr", "scale", "sqrt", "cube"])
def test_correctly_rounded_ops_round_outward(op):
    """Each op alone at the root (no later rounding can hide a missing one), exact rationals."""
    rng = np.random.default_rng(sum(map(ord, op)))
    m = 400
    a = np.sort(rng.uniform(-3, 3, (m, 2)), axis=1)
    b = np.sort(rng.uniform(0.5, 3, (m, 2)), axis=1) * rng.choice([-1, 1], (m, 1))
    b = np.sort(b, axis=1)
    x, y = I.Interval(a[:, 0], a[:, 1]), I.Interval(b[:, 0], b[:, 1])
    if op in "+-*/":
        r = {"+": I.iadd, "-": I.isub, "*": I.imul, "/": I.idiv}[op](x, y)
        f = {"+": lambda p, q: p + q, "-": lambda p, q: p - q, "*": lambda p, q: p * q,
             "/": lambda p, q: p / q}[op]
        ranges = [_frac_range(f, a[j], b[j]) for j in range(m)]
    elif op == "sqr":
        r = I.isqr(x)
        ranges = [(Fraction(0) if a[j, 0] < 0 < a[j, 1] else min(Fraction(v) ** 2 for v in a[j]),
                   max(Fraction(v) ** 2 for v in a[j])) for j in range(m)]
    elif op == "cube":
        r = I.ipow_int(x, 3)
        ranges = [(Fraction(a[j, 0]) ** 3, Fraction(a[j, 1]) ** 3) for j in range(m)]
    elif op == "scale":
        r = I._scale(x, 0.1)
        ranges = [tuple(sorted(Fraction(v) * Fraction(0.1) for v in a[j])) for j in range(m)]
    else:
        ap = np.abs(a)
        ap.sort(axis=1)
        r = I.isqrt(I.Interval(ap[:, 0], ap[:, 1]))
        for j in range(m):  # lo² ≤ x.lo and hi² ≥ x.hi exactly
            assert Fraction(r.lo[j]) ** 2 <= Fraction(ap[j, 0]) and Fraction(r.hi[j]) ** 2 >= Fraction(ap[j, 1])
        return
    for j, (lo, hi) in enumerate(ranges):
        assert Fraction(r.lo[j]) <= lo and hi <= Fraction(r.hi[j]), (op, a[j], b[j])
        assert r.hi[j] - r.lo[j] <= float(hi - lo) * (1 + 1e-12) + 1e-14  # and not loose


# --------------------------------------------------------------------------- libm accuracy


@pytest.mark.parametrize("name", ["sin", "cos", "tan", "tanh", "exp", "log", "arctan2", "power"])
def test_libm_error_is_within_half_the_widening(name):
    """The widening by LIBM_ULPS assumes ≤ LIBM_ULPS/2 ulp error; measure it on this machine."""
    rng = np.random.default_rng(7)
    k = 600
    if name in ("sin", "cos", "tan", "tanh"):
        x = np.concatenate([rng.uniform(-10, 10, k), np.exp(rng.uniform(-20, 30, k)) * rng.choice([-1, 1], k),
                            np.arange(-40, 40) * (np.pi / 2)])
        args = [(v,) for v in x]
        got = getattr(np, name)(x)
        ref = getattr(mp, name)
    elif name == "exp":
        x = rng.uniform(-700, 700, k)
        args, got, ref = [(v,) for v in x], np.exp(x), mp.exp
    elif name == "log":
        x = np.concatenate([np.exp(rng.uniform(-700, 700, k)), 1 + rng.uniform(-1e-3, 1e-3, 100)])
        args, got, ref = [(v,) for v in x], np.log(x), mp.log
    elif name == "arctan2":
        y = rng.normal(size=k) * np.exp(rng.uniform(-5, 5, k))
        x = rng.normal(size=k) * np.exp(rng.uniform(-5, 5, k))
        args, got, ref = list(zip(y, x)), np.arctan2(y, x), mp.atan2
    else:
        b = np.exp(rng.uniform(-5, 5, k))
        r = rng.uniform(-10, 10, k)
        args, got, ref = list(zip(b, r)), np.power(b, r), mp.power
    worst = 0.0
    with mp.workprec(200):
        for a, g in zip(args, got):
            t = ref(*(mp.mpf(float(v)) for v in a))
            tf = float(t)
            if tf == 0:
                continue
            worst = max(worst, float(abs(mp.mpf(float(g)) - t) / np.spacing(abs(tf))))
    assert worst <= I.LIBM_ULPS / 2, f"{name}: {worst} ulp"


# --------------------------------------------------------------------------- special cases


def ev(expr, **boxes):
    return I.eval_interval_checked(expr, {k: box(*v) if isinstance(v, tuple) else v
                                          for k, v in boxes.items()})


def test_square_over_a_straddling_interval_is_not_the_product():
    for e in (B("^", V("x"), N(2)), B("*", V("x"), V("x"))):
        r = ev(e, x=(-1.0, 2.0))
        assert r.lo[0] == 0.0 and 4.0 <= r.hi[0] <= math.nextafter(4.0, 5) and r.ok[0]
    r = ev(B("*", V("x"), V("y")), x=(-1.0, 2.0), y=(-1.0, 2.0))
    assert r.lo[0] <= -2.0 and r.hi[0] >= 4.0


def test_integer_powers():
    r = ev(B("^", V("x"), N(3)), x=(-2.0, 1.0))
    assert -8.0 - 1e-14 <= r.lo[0] <= -8.0 and 1.0 <= r.hi[0] <= 1.0 + 1e-15
    r = ev(B("^", V("x"), N(4)), x=(-2.0, 1.0))
    assert r.lo[0] == 0.0 and 16.0 <= r.hi[0] <= 16.0 + 1e-13
    r = ev(B("^", V("x"), N(-2)), x=(1.0, 2.0))
    assert 0.25 - 1e-15 <= r.lo[0] <= 0.25 and 1.0 <= r.hi[0] <= 1.0 + 1e-15 and r.ok[0]
    r = ev(B("^", V("x"), N(-1)), x=(0.0, 2.0))
    assert r.lo[0] <= 0.5 and r.hi[0] == np.inf and not r.ok[0]
    r = ev(B("^", V("x"), N(0)), x=(-3.0, 2.0))
    assert r.lo[0] == r.hi[0] == 1.0


def test_real_power_and_domain():
    r = ev(B("^", V("x"), N(1.5)), x=(1.0, 4.0))
    assert r.lo[0] <= 1.0 and 8.0 <= r.hi[0] <= 8.0 + 1e-13 and r.ok[0]
    r = ev(B("^", V("x"), N(1.5)), x=(-1.0, 4.0))
    assert r.lo[0] == 0.0 and r.hi[0] >= 8.0 and not r.ok[0]
    r = ev(B("^", V("x"), B("/", N(1), N(2))), x=(0.0, 4.0))  # constant exponent folded
    assert r.lo[0] == 0.0 and 2.0 <= r.hi[0] < 2.0 + 1e-12 and r.ok[0]
    r = ev(B("^", V("x"), V("y")), x=(0.5, 2.0), y=(-1.0, 2.0))
    assert r.lo[0] <= 0.25 and r.hi[0] >= 4.0 and r.ok[0]


def test_cos_sin_periodicity():
    r = ev(C("cos", V("x")), x=(0.0, 2 * math.pi))
    assert (r.lo[0], r.hi[0]) == (-1.0, 1.0)
    r = ev(C("cos", V("x")), x=(0.1, 3.0))
    assert r.lo[0] <= math.cos(3.0) and r.hi[0] >= math.cos(0.1) and r.hi[0] < 1.0 and r.lo[0] > -1.0
    r = ev(C("sin", V("x")), x=(0.0, math.pi))
    assert r.hi[0] == 1.0 and -1e-15 <= r.lo[0] <= 0.0
    r = ev(C("sin", V("x")), x=(2.0, 4.0))
    assert r.lo[0] <= math.sin(4.0) and r.hi[0] >= math.sin(2.0) and r.hi[0] < 1.0
    r = ev(C("sin", V("x")), x=(1e300, 1e300))
    assert (r.lo[0], r.hi[0]) == (-1.0, 1.0)
    r = ev(C("cos", V("x")), x=(-0.5, 1e-3))  # max at 0 inside
    assert r.hi[0] == 1.0


def test_tan_pole_sqrt_log_division():
    r = ev(C("tan", V("x")), x=(1.0, 2.0))
    assert r.lo[0] == -np.inf and r.hi[0] == np.inf and not r.ok[0]
    r = ev(C("tan", V("x")), x=(-1.0, 1.0))
    assert r.lo[0] <= math.tan(-1.0) and r.hi[0] >= math.tan(1.0) and r.ok[0]
    r = ev(C("sqrt", V("x")), x=(0.0, 4.0))
    assert r.lo[0] == 0.0 and 2.0 <= r.hi[0] <= math.nextafter(2.0, 3) and r.ok[0]
    r = ev(C("sqrt", V("x")), x=(-1.0, 4.0))
    assert r.lo[0] == 0.0 and r.hi[0] >= 2.0 and not r.ok[0]
    r = ev(C("sqrt", V("x")), x=(-2.0, -1.0))
    assert not r.ok[0] and r.lo[0] == -np.inf and r.hi[0] == np.inf
    r = ev(C("log", V("x")), x=(0.0, 1.0))
    assert r.lo[0] == -np.inf and r.hi[0] >= 0.0 and not r.ok[0]
    r = ev(B("/", N(1), V("x")), x=(-1.0, 1.0))
    assert r.lo[0] == -np.inf and r.hi[0] == np.inf and not r.ok[0]
    r = ev(B("/", N(1), V("x")), x=(2.0, 4.0))
    assert r.lo[0] <= 0.25 <= 0.5 <= r.hi[0] and r.ok[0]
    with pytest.raises(I.IntervalDomainError):
        I.eval_interval(C("sqrt", V("x")), {"x": box(-1.0, 1.0)}, strict=True)


def test_atan2_cut_and_corners():
    r = ev(C("atan2", V("y"), V("x")), y=(-1.0, 1.0), x=(-2.0, -1.0))
    assert r.lo[0] <= -math.pi and r.hi[0] >= math.pi and r.ok[0]
    r = ev(C("atan2", V("y"), V("x")), y=(1.0, 2.0), x=(1.0, 2.0))
    assert r.lo[0] <= math.atan2(1, 2) and r.hi[0] >= math.atan2(2, 1) and r.hi[0] < 1.11
    r = ev(C("atan2", V("y"), V("x")), y=(-1.0, 1.0), x=(-1.0, 1.0))
    assert not r.ok[0]


def test_norm_abs_min_max_exp_tanh():
    r = ev(C("norm", V("x"), V("y")), x=(-1.0, 1.0), y=(-1.0, 1.0))
    assert r.lo[0] == 0.0 and math.sqrt(2) <= r.hi[0] <= math.sqrt(2) + 1e-15 and r.ok[0]
    r = ev(C("norm", V("x")), x=(-3.0, 1.0))
    assert (r.lo[0], r.hi[0]) == (0.0, 3.0)
    r = ev(C("abs", V("x")), x=(-3.0, -1.0))
    assert (r.lo[0], r.hi[0]) == (1.0, 3.0)
    r = ev(C("min", V("x"), V("y")), x=(0.0, 3.0), y=(1.0, 2.0))
    assert (r.lo[0], r.hi[0]) == (0.0, 2.0)
    r = ev(C("max", V("x"), V("y")), x=(0.0, 3.0), y=(1.0, 2.0))
    assert (r.lo[0], r.hi[0]) == (1.0, 3.0)
    r = ev(C("exp", V("x")), x=(-1000.0, 1000.0))
    assert r.lo[0] == 0.0 and r.hi[0] == np.inf
    r = ev(C("tanh", V("x")), x=(-50.0, 50.0))
    assert (r.lo[0], r.hi[0]) == (-1.0, 1.0)


def test_constants_pi_is_enclosed_and_floats_are_points():
    r = I.eval_interval_checked(N(math.pi), {})
    with mp.workprec(200):
        assert mp.mpf(float(r.lo)) <= mp.pi <= mp.mpf(float(r.hi))
    assert r.lo <= math.pi <= r.hi
    r = I.eval_interval_checked(N(0.1), {})
    assert r.lo == r.hi == 0.1


def test_mixed_intervals_and_points_broadcast():
    e = B("+", B("*", V("x"), V("y")), V("p"))
    xs = np.linspace(-1, 1, 5)
    r = I.eval_interval_checked(e, {"x": (xs - 0.1, xs + 0.1), "y": np.full(5, 2.0), "p": 0.5})
    assert r.lo.shape == (5,)
    assert np.all(r.lo <= 2 * (xs - 0.1) + 0.5) and np.all(r.hi >= 2 * (xs + 0.1) + 0.5)
    assert np.all(r.hi - r.lo <= 0.4 + 1e-12)
    with pytest.raises(UsageError):
        I.eval_interval(e, {"x": box(0, 1), "y": box(0, 1)})
    with pytest.raises(UsageError):
        I.eval_interval(V("x"), {"x": box(1.0, 0.0)})


def test_deep_expression_no_recursion():
    e = V("x")
    for i in range(6000):
        e = B("+", e, N(1e-3)) if i % 2 else B("*", e, N(0.999))
    r = I.eval_interval_checked(e, {"x": box(0.0, 1.0)})
    assert np.isfinite(r.lo[0]) and r.lo[0] <= r.hi[0]


def test_against_numpy_reference_on_many_boxes():
    """The vectorised evaluator agrees with the slow reference numpy evaluator at points."""
    from stlc.numerics.evaluate import evaluate_expr

    e = B("+", C("sin", B("*", V("x"), V("y"))), B("/", C("exp", V("y")), B("+", N(2), C("cos", V("x")))))
    rng = np.random.default_rng(3)
    lo = rng.uniform(-3, 3, (1000, 2))
    hi = lo + rng.uniform(0, 0.5, (1000, 2))
    r = I.eval_interval_checked(e, {"x": (lo[:, 0], hi[:, 0]), "y": (lo[:, 1], hi[:, 1])})
    assert r.ok.all()
    for _ in range(5):
        t = rng.random((1000, 2))
        p = lo + t * (hi - lo)
        v = evaluate_expr(e, {"x": p[:, 0], "y": p[:, 1]})
        assert np.all(r.lo <= v + 1e-12) and np.all(v <= r.hi + 1e-12)


# --------------------------------------------------------------------------- branch and bound


def test_bound_max_sin_cos_known_max():
    e = B("*", C("sin", V("x")), C("cos", V("y")))
    tol = 1e-6
    r = I.bound_max(e, {"x": (-2.0, 2.0), "y": (-1.0, 3.0)}, tol=tol, max_boxes=200_000)
    assert r.converged and r.domain_ok
    assert r.upper >= 1.0 and r.upper - 1.0 <= tol
    assert abs(r.argmax["x"] - math.pi / 2) < 1e-2 and abs(r.argmax["y"]) < 1e-2
    m = I.bound_min(e, {"x": (-2.0, 2.0), "y": (-1.0, 3.0)}, tol=tol, max_boxes=200_000)
    # min of sin(x)cos(y) on the box: -1 at x = -π/2, y = 0
    assert m.converged and m.lower <= -1.0 and -1.0 - m.lower <= tol


def test_bound_max_with_fixed_parameter_and_budget():
    e = B("-", V("a"), B("+", B("^", B("-", V("x"), N(0.3)), N(2)), B("^", V("y"), N(2))))
    r = I.bound_max(e, {"x": (-1.0, 1.0), "y": (-1.0, 1.0)}, tol=1e-8, max_boxes=100_000,
                    fixed={"a": 2.0})
    assert r.upper >= 2.0 and r.upper - 2.0 <= 1e-8
    small = I.bound_max(C("sin", B("*", N(40), V("x"))), {"x": (0.0, 1.0)}, tol=1e-12, max_boxes=9)
    assert small.boxes_used <= 9 and small.upper >= 1.0 - 1e-12


def test_bound_max_fn_matrix_norm():
    """‖J(x, y)‖₂ for J = [[cos x, y], [−y, 2 sin x]] via a callable built from interval entries."""

    def fn(b):
        x, y = b["x"], b["y"]
        j11, j12 = I.icos(x), y
        two = np.float64(2.0)
        j21, j22 = I.ineg(y), I.imul(I.Interval(two, two), I.isin(x))
        lo = np.stack([np.stack([j11.lo, j12.lo], -1), np.stack([j21.lo, j22.lo], -1)], -2)
        hi = np.stack([np.stack([j11.hi, j12.hi], -1), np.stack([j21.hi, j22.hi], -1)], -2)
        return np.full(lo.shape[0], -np.inf), I.norm2_upper(lo, hi)

    def J(x, y):
        return np.stack([np.stack([np.cos(x), y], -1), np.stack([-y, 2 * np.sin(x)], -1)], -2)

    def sample(p):
        return np.linalg.norm(J(p["x"], p["y"]), 2, axis=(-2, -1))

    bx = {"x": (-1.0, 2.0), "y": (-0.5, 0.7)}
    r = I.bound_max_fn(fn, bx, tol=1e-4, max_boxes=50_000, sample_fn=sample)
    gx, gy = np.meshgrid(np.linspace(-1, 2, 301), np.linspace(-0.5, 0.7, 121))
    grid_max = sample({"x": gx.ravel(), "y": gy.ravel()}).max()
    assert r.upper >= grid_max
    assert r.converged and r.upper - r.lower_sampled <= 1e-4
    assert r.lower_sampled >= grid_max - 1e-3


def test_bound_reports_domain_problem():
    r = I.bound_max(C("sqrt", V("x")), {"x": (-1.0, 1.0)}, tol=1e-3, max_boxes=200)
    assert not r.domain_ok and not r.converged


# --------------------------------------------------------------------------- interval matrices


def _random_interval_matrices(rng, m, n, width):
    c = rng.normal(size=(m, n, n))
    r = width * rng.random((m, n, n))
    return c - r, c + r


def _samples_inside(rng, lo, hi, k):
    t = rng.random((k,) + lo.shape)
    t[0] = 0.0
    t[1] = 1.0
    return np.clip(lo + t * (hi - lo), lo, hi)     # lo + 1.0·(hi − lo) can round above hi


@pytest.mark.parametrize("n", [2, 3, 4])
def test_norm2_upper_dominates_sampled_norms(n):
    rng = np.random.default_rng(n)
    lo, hi = _random_interval_matrices(rng, 200, n, 0.05)
    ub = {m: I.norm2_upper(lo, hi, method=m) for m in ("auto", "frobenius", "perron", "centre")}
    S = _samples_inside(rng, lo, hi, 40)
    sampled = np.linalg.norm(S, 2, axis=(-2, -1)).max(axis=0)
    for m, u in ub.items():
        assert np.all(u >= sampled), m
    assert np.all(ub["auto"] <= ub["frobenius"])
    # the centre form is tight on point matrices
    pt = I.norm2_upper(lo, lo)
    exact = np.linalg.norm(lo, 2, axis=(-2, -1))
    assert np.all(pt >= exact) and np.all(pt - exact <= 1e-12 * (1 + exact))


@pytest.mark.parametrize("n", [2, 3, 4])
def test_lognorm_upper_dominates_sampled_lognorms(n):
    rng = np.random.default_rng(10 + n)
    lo, hi = _random_interval_matrices(rng, 200, n, 0.05)
    T = np.eye(n) + 0.4 * rng.normal(size=(n, n))
    Ti = np.linalg.inv(T)
    S = _samples_inside(rng, lo, hi, 40)
    for metric in (None, T):
        b = I.lognorm_upper(lo, hi, metric)
        X = S if metric is None else T @ S @ Ti
        mu = np.linalg.eigvalsh(0.5 * (X + np.swapaxes(X, -1, -2)))[..., -1].max(axis=0)
        assert np.all(b.eig >= mu) and np.all(b.gershgorin >= mu)
        assert np.all(b.upper == np.minimum(b.eig, b.gershgorin))
        p = I.lognorm_upper(lo, lo, metric)
        X0 = lo if metric is None else T @ lo @ Ti
        exact = np.linalg.eigvalsh(0.5 * (X0 + np.swapaxes(X0, -1, -2)))[..., -1]
        assert np.all(p.upper >= exact) and np.all(p.upper - exact <= 1e-11 * (1 + np.abs(exact)))


def test_interval_matrix_and_imatmul():
    rows = [[C("cos", V("x")), V("y")], [ir.Neg(V("y")), B("*", N(2), C("sin", V("x")))]]
    r = I.interval_matrix(rows, {"x": box([0.0, 1.0], [0.5, 1.5]), "y": box([0, 0], [1, 1])})
    assert r.lo.shape == (2, 2, 2) and r.ok.shape == (2,)
    assert r.lo[0, 0, 0] <= math.cos(0.5) and r.hi[0, 0, 0] >= 1.0
    rng = np.random.default_rng(5)
    A = rng.normal(size=(10, 3, 3))
    Bm = rng.normal(size=(10, 3, 3))
    P = I.imatmul(I.Interval(A, A), I.Interval(Bm, Bm))
    for m in range(10):
        for i in range(3):
            for k in range(3):
                exact = sum(Fraction(A[m, i, j]) * Fraction(Bm[m, j, k]) for j in range(3))
                assert Fraction(P.lo[m, i, k]) <= exact <= Fraction(P.hi[m, i, k])
    assert np.all(P.hi - P.lo < 1e-13)


def test_outward_steps_are_at_least_one_ulp():
    """_up/_dn (arithmetic, not nextafter) against numpy.nextafter over all binades and the
    special values: never inside the one-ulp step, at most a few ulps beyond it."""
    from stlc.numerics.interval import _dn, _up

    rng = np.random.default_rng(3)
    big = np.finfo(np.float64).max
    x = np.concatenate([rng.standard_normal(200_000) * 10.0 ** rng.integers(-323, 308, 200_000),
                        [0.0, -0.0, 5e-324, -5e-324, 2.0 ** -1022, -2.0 ** -1022, 1.0, -1.0,
                         2.0, -2.0, big, -big, np.inf, -np.inf]])
    up, dn = _up(x), _dn(x)
    with np.errstate(over="ignore"):
        nu, nd = np.nextafter(x, np.inf), np.nextafter(x, -np.inf)
    assert np.all(up >= nu) and np.all(dn <= nd)
    normal = np.isfinite(x) & (np.abs(x) >= 2.0 ** -1020) & (np.abs(x) < big / 2)
    assert np.all(up[normal] <= np.nextafter(nu[normal], np.inf))
    assert np.all(dn[normal] >= np.nextafter(nd[normal], -np.inf))
    assert _up(-np.inf) == -big and _dn(np.inf) == big
    assert _up(np.inf) == np.inf and _dn(-np.inf) == -np.inf
    assert np.isnan(_up(np.nan)) and np.isnan(_dn(np.nan))


def test_norm2_lower_is_below_every_member():
    from stlc.numerics.interval import norm2_lower

    rng = np.random.default_rng(11)
    c = rng.normal(size=(300, 3, 4))
    r = np.abs(rng.normal(size=(300, 3, 4))) * rng.choice([0.0, 0.1, 2.0], size=(300, 1, 1))
    lo, hi = c - r, c + r
    low = norm2_lower(lo, hi)
    for _ in range(20):
        J = lo + (hi - lo) * rng.random(lo.shape)
        assert np.all(np.linalg.norm(J, 2, axis=(1, 2)) >= low)
    # exact (up to rounding) for point vectors and the identity
    v = rng.normal(size=(50, 5, 1))
    np.testing.assert_allclose(norm2_lower(v, v), np.linalg.norm(v[:, :, 0], axis=1), rtol=1e-14)
    assert norm2_lower(np.eye(4), np.eye(4)) == pytest.approx(1.0, rel=1e-14)


def test_branch_and_bound_stops_early_once_a_point_is_below_the_threshold():
    """stop_below: the search ends as soon as a rigorous point value is below it — the answer a
    caller that needs min ≥ 0 can use — and what it returns is still a sound lower bound."""
    from stlc.numerics.interval import Interval, bound_min_fn

    def f(boxes):                    # (x − 0.3)² − 0.04, min −0.04 at 0.3
        x = boxes["x"]
        lo = np.where((x.lo <= 0.3) & (x.hi >= 0.3), 0.0, np.minimum((x.lo - 0.3) ** 2, (x.hi - 0.3) ** 2))
        hi = np.maximum((x.lo - 0.3) ** 2, (x.hi - 0.3) ** 2)
        return Interval(lo - 0.04, hi - 0.04)

    full = bound_min_fn(f, {"x": (-2.0, 2.0)}, tol=1e-9, max_boxes=10_000)
    early = bound_min_fn(f, {"x": (-2.0, 2.0)}, tol=1e-9, max_boxes=10_000, stop_below=0.0)
    assert full.converged and full.lower <= -0.04 <= full.upper_sampled
    assert not early.converged and early.boxes_used < full.boxes_used
    assert early.lower <= -0.04 and -0.04 <= early.upper_sampled < 0.0
