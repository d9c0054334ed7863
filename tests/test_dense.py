"""The continuous time models (stlc.numerics.dense, `--interpolation hold|linear`) against the
naive sampled interpreter on refined traces, and golden values at crossings and window ends."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlc.errors import UsageError
from stlc.monitor import monitor
from stlc.numerics.dense import dense_robustness, value_at
from stlc.numerics.robustness import robustness
from stlc.spec import ir

from reference import robustness_ref as ref
from strategies import atomic_preds, formulas

INF = math.inf
P = atomic_preds(2)
SETTINGS = settings(deadline=None, max_examples=60, suppress_health_check=[HealthCheck.too_slow])
#: bounds on a grid of 0.5 s over coarse samples 1 s apart: a 4x refinement (step 0.125) holds
#: every shifted breakpoint, so the sampled semantics on it is the continuous one
GRID = st.tuples(st.integers(0, 6), st.integers(0, 6)).map(lambda ab: (min(ab) * 0.5, max(ab) * 0.5))
FINE = 4


@st.composite
def coarse(draw, max_T=7):
    f = draw(formulas(P, max_leaves=5, samples=False, interval=GRID))
    T = draw(st.integers(2, max_T))
    vals = np.array(draw(st.lists(st.lists(st.integers(-4, 4), min_size=T, max_size=T), min_size=2,
                                  max_size=2)), dtype=float)
    return f, np.arange(T, dtype=float), vals


def _dense(f, t, vals, mode):
    sig = dense_robustness(f, t, lambda p: vals[P.index(p)], mode)
    return value_at(sig, t, mode == "linear")


def _refined(t, vals, mode):
    tf = np.linspace(t[0], t[-1], (len(t) - 1) * FINE + 1)
    if mode == "hold":
        idx = np.minimum(np.floor(tf + 1e-9).astype(int), len(t) - 1)
        return tf, vals[:, idx]
    return tf, np.array([np.interp(tf, t, v) for v in vals])


@SETTINGS
@given(coarse())
def test_hold_equals_the_reference_on_the_refined_trace(case):
    """hold on the coarse trace = the naive sampled interpreter on the held 4x-refined trace,
    exactly, at every coarse sample."""
    f, t, vals = case
    tf, vf = _refined(t, vals, "hold")
    want = np.array(ref.signal(f, list(tf), lambda p, j: vf[P.index(p), j]))[::FINE]
    np.testing.assert_array_equal(_dense(f, t, vals, "hold"), want)


@SETTINGS
@given(coarse(max_T=4), st.sampled_from([8, 16]))
def test_linear_converges_to_the_reference_on_refined_traces(case, n):
    """linear on the coarse trace vs the sampled semantics on the linearly interpolated trace
    refined n times: every robustness signal is Lipschitz with the predicates' largest slope,
    and a sampled window misses at most one fine step of it, so the two differ by at most
    slope × step per operator."""
    f, t, vals = case
    tf = np.linspace(t[0], t[-1], (len(t) - 1) * n + 1)
    vf = np.array([np.interp(tf, t, v) for v in vals])
    fine = np.array(ref.signal(f, list(tf), lambda p, j: vf[P.index(p), j]))[::n]
    got = _dense(f, t, vals, "linear")
    slope = float(np.max(np.abs(np.diff(vals, axis=1)))) if len(t) > 1 else 0.0
    nodes = sum(1 for _ in ir.postorder(f))
    tol = slope * (1.0 / n) * nodes + 1e-9
    both_inf = np.isinf(got) & (got == fine)
    with np.errstate(invalid="ignore"):
        close = np.abs(got - fine) <= tol
    assert np.all(both_inf | close), (got, fine, tol)


@SETTINGS
@given(coarse(max_T=5))
def test_hold_and_linear_agree_with_samples_on_a_trace_refined_enough(case):
    """A piecewise-constant (linear) signal sampled finely enough is its own hold (linear)
    interpolation: samples on the fine trace = hold (linear) on the fine trace."""
    f, t, vals = case
    for mode in ("hold", "linear"):
        tf, vf = _refined(t, vals, mode)
        samples = robustness(f, tf, {P[i]: vf[i] for i in range(2)}).signal[0]
        dense_fine = _dense(f, tf, vf, mode)
        if mode == "hold":
            np.testing.assert_array_equal(dense_fine[::FINE], samples[::FINE])
        coarse_dense = _dense(f, t, vals, mode)
        np.testing.assert_allclose(dense_fine[::FINE], coarse_dense, rtol=0, atol=1e-9)


def test_linear_is_exact_at_crossings_and_window_ends():
    t = np.array([0.0, 1.0])
    cols = {"time": t, "x": np.array([0.0, 2.0])}
    spec = "predicate p = x >= 0\npredicate q = 1 - x >= 0\nspec = F[0, 1] (p & q)\n"
    # min(2t, 1 − 2t) peaks at the crossing t = 0.25 with 0.5; the samples see 0
    assert monitor(spec, cols).robustness == 0.0
    assert monitor(spec, cols, interpolation="linear").robustness == pytest.approx(0.5)
    assert monitor(spec, cols, interpolation="hold").robustness == 0.0
    # the window end t = 0.5 is not a sample: F[0.25, 0.5] (x >= 0) = x(0.5) = 1
    ends = monitor("predicate p = x >= 0\nspec = F[0.25, 0.5] p\n", cols, interpolation="linear")
    assert ends.robustness == pytest.approx(1.0)
    assert monitor("predicate p = x >= 0\nspec = G[0.25, 0.5] p\n", cols, interpolation="linear").robustness \
        == pytest.approx(0.5)


def test_linear_until_with_a_crossing():
    # φ = 1 − x falls, ψ = x − 0.5 rises: φ U ψ is best where ψ = φ at x = 0.75, value 0.25
    t = np.array([0.0, 1.0])
    cols = {"time": t, "x": np.array([0.0, 1.0])}
    r = monitor("predicate a = 1 - x >= 0\npredicate b = x - 0.5 >= 0\nspec = a U[0, 1] b\n", cols,
                interpolation="linear")
    assert r.robustness == pytest.approx(0.25)
    assert monitor("predicate a = 1 - x >= 0\npredicate b = x - 0.5 >= 0\nspec = a U[0, 1] b\n", cols).robustness == 0.0


def test_hold_is_rtamt_dense_time():
    """With RTAMT installed: its dense-time offline monitor (piecewise-constant signals) agrees
    with hold on a formula without until (RTAMT's until is half-open)."""
    rtamt = pytest.importorskip("rtamt")
    rng = np.random.default_rng(4)
    t = np.cumsum(rng.uniform(0.2, 1.0, 12))
    t -= t[0]
    x = rng.integers(-3, 4, 12).astype(float)
    y = rng.integers(-3, 4, 12).astype(float)
    spec = rtamt.StlDenseTimeSpecification()
    spec.declare_var("x", "float")
    spec.declare_var("y", "float")
    spec.spec = "always[0,1.5]((eventually[0.5,1](x>=0)) or (historically[0,1](y>=0)))"
    spec.parse()
    out = spec.evaluate(["x", [[float(a), float(b)] for a, b in zip(t, x)]],
                        ["y", [[float(a), float(b)] for a, b in zip(t, y)]])
    at, val = np.array([a for a, _ in out]), np.array([b for _, b in out])
    ours = monitor("predicate p = x >= 0\npredicate q = y >= 0\n"
                   "spec = G[0, 1.5] (F[0.5, 1] p | H[0, 1] q)\n", {"time": t, "x": x, "y": y},
                   interpolation="hold")
    # RTAMT's output is piecewise constant on its own breakpoints; read it at our sample times
    # where the whole horizon (2.5 s) lies inside the trace
    inside = t + 2.5 <= t[-1]
    theirs = val[np.searchsorted(at, t[inside], side="right") - 1]
    np.testing.assert_array_equal(ours.signal[inside], theirs)
    assert inside.sum() >= 4


def test_sample_operators_are_refused_in_continuous_time():
    cols = {"time": [0.0, 1.0], "x": [1.0, 2.0]}
    with pytest.raises(UsageError, match="defined on samples"):
        monitor("predicate p = x >= 0\nspec = X p\n", cols, interpolation="linear")
    with pytest.raises(UsageError, match="unknown interpolation"):
        monitor("predicate p = x >= 0\nspec = p\n", cols, interpolation="cubic")


def test_boolean_verdict_at_zero_in_continuous_time():
    cols = {"time": [0.0, 1.0, 2.0], "x": [1.0, 0.0, 1.0]}
    assert monitor("predicate p = x >= 0\nspec = G[0, 2] p\n", cols, interpolation="linear").satisfied
    assert not monitor("predicate p = x > 0\nspec = G[0, 2] p\n", cols, interpolation="linear").satisfied
    assert not monitor("predicate p = x > 0\nspec = G[0, 2] p\n", cols, interpolation="hold").satisfied
    # a zero crossing between samples decides a strict predicate
    cross = {"time": [0.0, 1.0], "x": [1.0, -1.0], "y": [0.0, 0.0]}
    r = monitor("predicate p = x > 0\npredicate q = y >= 0\nspec = F[0, 1] (!p & q)\n", cross, interpolation="linear")
    assert r.robustness == pytest.approx(0.0) and r.satisfied
