"""Test cases translated from the published test suites of other STL monitors (issue 18).

Each case names its peer and the file it comes from, with the peer's expected value.  Where
stlc's documented convention differs, the test asserts *both* values: the peer's, obtained
through the documented translation, and stlc's own (see stlc/numerics/robustness.py):

- until and since are closed in stlc (φ on [t, t'] / [t', t]); RTAMT's are half-open, and
  stlc's closed ``φ U ψ`` equals RTAMT's ``φ U (φ ∧ ψ)`` (the same for S);
- iff / xor: RTAMT scores −|ρ₁ − ρ₂| / |ρ₁ − ρ₂|; stlc scores the definition
  (φ ∧ ψ) ∨ (¬φ ∧ ¬ψ), whose sign is the Boolean truth.

RTAMT, when installed (``pip install rtamt``), also serves as an oracle on random formulas; it is
never a dependency of stlc.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlc.monitor import monitor
from stlc.numerics.robustness import robustness
from stlc.spec import Signature, parse_spec

INF = math.inf

# RTAMT tests/python/semantics/test_stl_discrete_time_offline_evaluation.py: the two signals of
# every operator test, sampled at t = 0, 1, 2, 3, 4
RTAMT_TIME = [0, 1, 2, 3, 4]
RTAMT_LEFT = [100, -1, -2, 5, -1]
RTAMT_RIGHT = [20, -2, 10, 4, -1]
RTAMT_FILE = "RTAMT tests/python/semantics/test_stl_discrete_time_offline_evaluation.py"


def signal_of(formula_text: str, columns: dict, times) -> list[float]:
    """stlc's robustness signal of a formula over columns a, b (each predicate is one column)."""
    head = "".join(f"predicate {n}_ = {n} >= 0\n" for n in columns)
    spec = parse_spec(head + f"spec = {formula_text}\n", Signature({n: "column" for n in columns}))
    r = monitor(spec, {"time": np.asarray(times, dtype=float), **columns})
    return [float(v) for v in r.signal]


def rtamt_case(text: str) -> list[float]:
    return signal_of(text, {"a": np.array(RTAMT_LEFT, float), "b": np.array(RTAMT_RIGHT, float)},
                     RTAMT_TIME)


# (RTAMT test name, stlc formula, RTAMT's expected signal) for operators whose conventions agree
RTAMT_AGREE = [
    ("test_previous", "prev a_", [INF, 100, -1, -2, 5]),
    ("test_next", "X a_", [-1, -2, 5, -1, INF]),
    ("test_always", "G a_", [-2, -2, -2, -1, -1]),
    ("test_eventually", "F a_", [100, 5, 5, 5, -1]),
    ("test_historically", "H a_", [100, -1, -2, -2, -2]),
    ("test_once", "O a_", [100, 100, 100, 100, 100]),
    ("test_once_0_1", "O[0,1] a_", [100, 100, -1, 5, 5]),
    ("test_once_1_2", "O[1,2] a_", [-INF, 100, 100, -1, 5]),
    ("test_historically_0_1", "H[0,1] a_", [100, -1, -2, -2, -1]),
    ("test_historically_1_2", "H[1,2] a_", [INF, 100, -1, -2, -2]),
    ("test_rise", "rise(a_)", [100, -100, -2, 2, -5]),
    ("test_fall", "fall(a_)", [-100, 1, -1, -5, 1]),
    ("test_predicate_eq", "a == b", [-80, -1, -12, -1, 0]),
    ("test_predicate_neq", "a != b", [80, 1, 12, 1, 0]),
    ("test_always_0_1", "G[0,1] a_", [-1, -2, -2, -1, -1]),
    ("test_eventually_0_1", "F[0,1] a_", [100, -1, 5, 5, -1]),
]


@pytest.mark.parametrize("name, text, expected", RTAMT_AGREE, ids=[c[0] for c in RTAMT_AGREE])
def test_rtamt_discrete_time_operators(name, text, expected):
    """RTAMT's expected values, unchanged (RTAMT_FILE)."""
    assert rtamt_case(text) == expected


# (RTAMT test name, RTAMT's expected signal, stlc's formula, stlc's value): the documented
# difference of the half-open and the closed until / since
RTAMT_DIFFER = [
    ("test_since", [20, -1, 10, 5, -1], "a_ S b_", [20, -1, -2, 4, -1]),
    ("test_since_0_1", [20, -1, 10, 5, -1], "a_ S[0,1] b_", [20, -1, -2, 4, -1]),
    ("test_until", [20, -1, 10, 4, -1], "a_ U b_", [20, -2, -2, 4, -1]),
    ("test_until_0_1", [20, -1, 10, 4, -1], "a_ U[0,1] b_", [20, -2, -2, 4, -1]),
]


@pytest.mark.parametrize("name, rtamt_value, text, ours", RTAMT_DIFFER, ids=[c[0] for c in RTAMT_DIFFER])
def test_rtamt_half_open_until_and_since_differ_where_psi_holds_without_phi(name, rtamt_value, text, ours):
    """RTAMT's φ S ψ and φ U ψ are half-open (ψ at t' is enough, φ need not hold there); stlc's
    are closed.  On RTAMT's signals they differ exactly where ψ holds and φ fails: at t = 2
    (b = 10, a = −2) RTAMT takes b, stlc takes a; since carries it to t = 3, until back to t = 1."""
    got = rtamt_case(text)
    assert got == ours
    differ = [k for k in range(5) if got[k] != rtamt_value[k]]
    assert differ == ([2, 3] if "since" in name else [1, 2])
    assert rtamt_value[2] == RTAMT_RIGHT[2] and got[2] == RTAMT_LEFT[2]


@pytest.mark.parametrize("name, rtamt_value, text, ours", RTAMT_DIFFER, ids=[c[0] for c in RTAMT_DIFFER])
def test_rtamt_on_phi_and_psi_gives_our_closed_operator(name, rtamt_value, text, ours):
    """With RTAMT installed: its half-open operator on (φ, φ ∧ ψ) is our closed one on (φ, ψ)."""
    rtamt = pytest.importorskip("rtamt")
    spec = rtamt.StlDiscreteTimeSpecification()
    spec.declare_var("a", "float")
    spec.declare_var("b", "float")
    op = "since" if " S" in text else "until"
    interval = "[0,1]" if "[0,1]" in text else ""
    spec.spec = f"a {op}{interval} (a and b)"
    spec.parse()
    out = spec.evaluate({"time": RTAMT_TIME, "a": RTAMT_LEFT, "b": RTAMT_RIGHT})
    assert [v for _, v in out] == ours
    spec2 = rtamt.StlDiscreteTimeSpecification()
    spec2.declare_var("a", "float")
    spec2.declare_var("b", "float")
    spec2.spec = f"a {op}{interval} b"
    spec2.parse()
    assert [v for _, v in spec2.evaluate({"time": RTAMT_TIME, "a": RTAMT_LEFT, "b": RTAMT_RIGHT})] == rtamt_value


def test_rtamt_iff_and_xor_differ_by_design():
    """RTAMT test_iff / test_xor expect −|a − b| and |a − b|; stlc scores the definition of ↔."""
    rtamt_iff = [-80, -1, -12, -1, 0]
    rtamt_xor = [80, 1, 12, 1, 0]
    assert [abs(l - r) for l, r in zip(RTAMT_LEFT, RTAMT_RIGHT)] == rtamt_xor
    assert [-abs(l - r) for l, r in zip(RTAMT_LEFT, RTAMT_RIGHT)] == rtamt_iff   # their formula
    ours = rtamt_case("a_ <-> b_")
    assert ours == [20, 1, -2, 4, 1]
    assert rtamt_case("a_ xor b_") == [-v for v in ours]
    # the sign of ours is the Boolean truth of a ↔ b; RTAMT's is never positive
    truth = [(l >= 0) == (r >= 0) for l, r in zip(RTAMT_LEFT, RTAMT_RIGHT)]
    assert [v > 0 for v in ours] == truth == [True, True, False, True, True]
    assert not any(v > 0 for v in rtamt_iff)
    # and RTAMT's value is exactly the `==` comparison of the two signals
    assert rtamt_case("a == b") == rtamt_iff


# py-metric-temporal-logic mtl/test_boolean_eval.py, test_eval_smoke_tests: Boolean signals held
# piecewise-constant (traces.TimeSeries), evaluated at t = 0.  True is +1, False is −1.
MTL_TIMES = [0.0, 0.1, 0.2, 0.3, 0.5]
MTL = {
    "ap1": [1, 1, -1, -1, -1],     # (0, True), (0.1, True), (0.2, False)
    "ap2": [-1, -1, 1, 1, -1],     # (0, False), (0.2, True), (0.5, False)
    "ap4": [-1, -1, -1, -1, -1],   # always False
    "ap5": [-1, -1, -1, 1, 1],     # (0, False), (0.1, False), (0.3, True)
}


@pytest.mark.parametrize("text, mtl_says", [
    ("!ap4_", True),
    ("G !ap4_", True),
    ("F ap5_", True),
    ("ap2_ U ap2_", False),
])
def test_mtl_boolean_smoke_tests(text, mtl_says):
    cols = {k: np.array(v, float) for k, v in MTL.items()}
    assert (signal_of(text, cols, MTL_TIMES)[0] > 0) == mtl_says


def test_mtl_until_is_not_closed():
    """mtl asserts `ap1 U ap2` at t = 0; with stlc's closed until ap1 must also hold where ap2
    first holds (t = 0.2), where it does not, so stlc says no, and yes for ap1 U[...] given
    ap1 | ap2 on the left (mtl's reading: ap1 until just before ap2)."""
    cols = {k: np.array(v, float) for k, v in MTL.items()}
    assert signal_of("ap1_ U ap2_", cols, MTL_TIMES)[0] < 0
    assert signal_of("(ap1_ | ap2_) U ap2_", cols, MTL_TIMES)[0] > 0


# --------------------------------------------------------------------------- RTAMT as an oracle


def _rtamt_text(f) -> str:
    """An stlc IR formula in RTAMT's syntax, with the documented translations."""
    from stlc.spec import ir

    def walk(g) -> str:
        if isinstance(g, ir.Pred):
            return g.name
        if isinstance(g, ir.Not):
            return f"not({walk(g.arg)})"
        if isinstance(g, (ir.And, ir.Or)):
            op = " and " if isinstance(g, ir.And) else " or "
            return "(" + op.join(f"({walk(c)})" for c in g.args) + ")"

        def iv(h):
            return "" if math.isinf(h.b) else f"[{int(h.a)},{int(h.b)}]"

        if isinstance(g, (ir.Always, ir.Eventually, ir.Once, ir.Historically)):
            word = {ir.Always: "always", ir.Eventually: "eventually", ir.Once: "once",
                    ir.Historically: "historically"}[type(g)]
            return f"{word}{iv(g)}({walk(g.arg)})"
        if isinstance(g, (ir.Until, ir.Since)):
            word = "until" if isinstance(g, ir.Until) else "since"
            left = walk(g.left)
            return f"(({left}) {word}{iv(g)} (({left}) and ({walk(g.right)})))"
        if isinstance(g, ir.Prev):
            return f"prev({walk(g.arg)})"
        if isinstance(g, ir.Next):
            return f"next({walk(g.arg)})"
        if isinstance(g, (ir.Rise, ir.Fall)):
            return f"{'rise' if isinstance(g, ir.Rise) else 'fall'}({walk(g.arg)})"
        if isinstance(g, (ir.Iff, ir.Xor)):   # our iff is its definition, not RTAMT's iff
            x, y = walk(g.left), walk(g.right)
            both = f"((({x}) and ({y})) or ((not({x})) and (not({y}))))"
            return both if isinstance(g, ir.Iff) else f"not({both})"
        raise TypeError(type(g).__name__)

    return walk(f)


@settings(deadline=None, max_examples=40, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_rtamt_oracle_on_random_formulas(data):
    rtamt = pytest.importorskip("rtamt")
    from strategies import atomic_preds, formulas, intervals

    preds = atomic_preds(2)
    f = data.draw(formulas(preds, constants=False, max_leaves=5,
                           interval=intervals(3.0, grid=1.0).filter(lambda ab: float(ab[0]).is_integer()
                                                                    and float(ab[1]).is_integer())))
    T = data.draw(st.integers(2, 12))   # RTAMT fails on one-sample traces
    rng = np.random.default_rng(data.draw(st.integers(0, 2**31)))
    vals = rng.integers(-5, 6, size=(2, T)).astype(float)
    times = np.arange(T, dtype=float)
    ours = robustness(f, times, {preds[0]: vals[0], preds[1]: vals[1]}).signal[0]
    spec = rtamt.StlDiscreteTimeSpecification()
    spec.declare_var("p0", "float")
    spec.declare_var("p1", "float")
    spec.spec = _rtamt_text(f)
    spec.parse()
    theirs = [v for _, v in spec.evaluate({"time": list(range(T)), "p0": vals[0].tolist(),
                                           "p1": vals[1].tolist()})]
    np.testing.assert_array_equal(ours, np.array(theirs, dtype=float), err_msg=spec.spec)


# --------------------------------------------------------------------------- STLRom, continuous time
# STLRom test/suite/test_temporal.py: hand-worked values on a piecewise-linear trace W and a
# piecewise-constant trace S, at times between samples too.  STLRom's `x[t] > c` is our
# predicate x - c > 0 (robustness x − c); its until and since are closed, like ours.

STLROM_FILE = "STLRom test/suite/test_temporal.py"
W = [(0, 0), (1, 2), (2, -1), (3, 1), (4, 1)]
S = [(0, 1), (1, 3), (2, 0), (3, 2), (4, 2)]
W_LATE = [(t + 1, v) for t, v in W]

STLROM_CASES = [
    # (STLRom formula in stlc's words, t, STLRom's expected value)
    ("F[0,1] x > 0.25", 0, 1.75), ("F[0,1] x > 0.25", 1, 1.75), ("F[0,1] x > 0.25", 1.5, 0.25),
    ("F[0,1] x > 0.25", 2, 0.75), ("F[0.5,1] x > 0.25", 0, 1.75), ("F[0.5,1] x > 0.25", 1, 0.25),
    ("G[0,1] x > 0.25", 0, -0.25), ("G[0,1] x > 0.25", 1, -1.25), ("G[0,1] x > 0.25", 3, 0.75),
    ("G[0.5,1.5] x > 0.25", 0, 0.25),
    ("O[0,1] x > 0.25", 1, 1.75), ("O[0,1] x > 0.25", 2.5, 0.25), ("O[0,1] x > 0.25", 3, 0.75),
    ("O[0.5,1] x > 0.25", 2, 1.75),
    ("H[0,1] x > 0.25", 1, -0.25), ("H[0,1] x > 0.25", 2, -1.25), ("H[0,1] x > 0.25", 4, 0.75),
    ("H[0.5,1] x > 0.25", 3, -1.25),
    ("x > -1 U[0,1] x > 1.5", 0, 0.5), ("x > -0.25 U[0,1] x > 0.5", 2.5, 0.25),
    ("x > 0.25 U[0.5,1] x > 1.5", 0, -0.25), ("x > -1 U[0.5,1] x > 1.5", 0, 0.5),
    ("x > -1 S[0,1] x > 1.5", 1, 0.5), ("x > -1.25 S[0,1] x > 1.5", 2, 0.25),
    ("x > 0.75 S[0,1] x > 0.5", 4, 0.25),
    ("F[0,1] G[0,0.5] x > 0.25", 0, 1.15),              # test_nested_ev_alw
    ("G[0,1] O[0,1] x > 0.25", 1, 1.75),                # test_nested_past_in_future
]
STLROM_JUMPS = [
    ("F[0,0.5] x > 0.5", 0.75, 2.5), ("F[0,0.5] x > 0.5", 0.25, 0.5),
    ("G[0,0.5] x > 0.5", 1.75, -0.5), ("G[0,0.5] x > 0.5", 1.25, 2.5),
    ("O[0,0.5] x > 0.5", 2.25, 2.5), ("O[0,0.5] x > 0.5", 2.75, -0.5),
    ("H[0,0.5] x > 0.5", 2.25, -0.5), ("H[0,0.5] x > 0.5", 3.25, -0.5), ("H[0,0.5] x > 0.5", 3.75, 1.5),
    ("x > 0.5 U[0,1] x > 2.5", 0.5, 0.5), ("x > 0.5 S[0,1] x > 2.5", 1.5, 0.5),
]
STLROM_LATE = [
    ("F[0,1] x > 0.25", 1, 1.75), ("G[0,1] x > 0.25", 2, -1.25), ("O[0,1] x > 0.25", 2, 1.75),
    ("H[0,1] x > 0.25", 3, -1.25), ("x > -1 U[0,1] x > 1.5", 1, 0.5), ("x > -1 S[0,1] x > 1.5", 2, 0.5),
]


def _dense_at(formula_text: str, samples, t: float, mode: str) -> float:
    from stlc.numerics.dense import dense_robustness, value_at
    from stlc.spec import Signature, parse_spec

    spec = parse_spec(f"spec = {formula_text}\n", Signature({"x": "column"}))
    times = np.array([s[0] for s in samples], dtype=float)
    x = np.array([s[1] for s in samples], dtype=float)
    from stlc.numerics.evaluate import evaluate_pred

    sig = dense_robustness(spec.formula, times, lambda p: evaluate_pred(p, {"x": x}), mode)
    return float(value_at(sig, np.array([t], dtype=float), mode == "linear")[0])


@pytest.mark.parametrize("text, t, expected", STLROM_CASES, ids=[f"{c[0]} @ {c[1]}" for c in STLROM_CASES])
def test_stlrom_linear_interpolation(text, t, expected):
    assert _dense_at(text, W, t, "linear") == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize("text, t, expected", STLROM_JUMPS, ids=[f"{c[0]} @ {c[1]}" for c in STLROM_JUMPS])
def test_stlrom_piecewise_constant_signals(text, t, expected):
    assert _dense_at(text, S, t, "hold") == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize("text, t, expected", STLROM_LATE, ids=[f"{c[0]} @ {c[1]}" for c in STLROM_LATE])
def test_stlrom_data_starting_later(text, t, expected):
    assert _dense_at(text, W_LATE, t, "linear") == pytest.approx(expected, abs=1e-9)


def test_stlrom_samples_differ_from_linear_between_samples():
    """The documented difference of the time models: at t = 1 the window [1.5, 2] of
    F[0.5,1] x > 0.25 holds only the sample t = 2 (x = −1) on the samples, while the
    interpolated x is 0.5 at t = 1.5 (STLRom's value)."""
    times = np.array([s[0] for s in W], dtype=float)
    x = np.array([s[1] for s in W], dtype=float)
    sampled = monitor("spec = F[0.5,1] x > 0.25\n", {"time": times, "x": x}).signal
    assert sampled[1] == -1.25
    assert _dense_at("F[0.5,1] x > 0.25", W, 1, "linear") == pytest.approx(0.25)
