"""stlc.numerics.robustness against the naive reference, STL identities, and golden cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlc.errors import UsageError
from stlc.numerics.robustness import (
    robustness,
    robustness_at_start,
    robustness_bounds,
    sliding_max,
    sliding_min,
    time_tolerance,
    until_signal,
    window_bounds,
)
from stlc.spec import ir

from reference import robustness_ref as ref
from strategies import atomic_preds, formulas, pred_signals, sample_times

INF = math.inf
P = atomic_preds(3)
P0, P1, P2 = P
STRICT = [ir.Pred(ir.Var(f"q{i}"), True, f"q{i}") for i in range(2)]
SETTINGS = settings(deadline=None, max_examples=150, suppress_health_check=[HealthCheck.too_slow])
PROPS = settings(deadline=None, max_examples=60, suppress_health_check=[HealthCheck.too_slow])


def fast(f, times, sig, **kw):
    """sig: (n_preds, B, T) for the predicates P (and STRICT after them)."""
    pool = P + STRICT
    return robustness(f, times, {pool[i]: sig[i] for i in range(sig.shape[0])}, **kw)


def slow(f, times, sig, b):
    pool = P + STRICT
    return np.array(ref.signal(f, list(times), lambda p, j: sig[pool.index(p), b, j]))


def slow_sat(f, times, sig, b):
    pool = P + STRICT
    return np.array([ref.sat(f, k, list(times), lambda p, j: sig[pool.index(p), b, j])
                     for k in range(len(times))])


@st.composite
def cases(draw, *, negation=True, atoms=None, max_T=16, batch=2, max_leaves=6):
    f = draw(formulas(atoms or P, negation=negation, max_leaves=max_leaves))
    times = draw(sample_times(1, max_T))
    n = len(P) + len(STRICT)
    sig = draw(pred_signals(n, len(times), batch=batch))
    return f, times, sig


# --------------------------------------------------------------------------- reference equivalence


@SETTINGS
@given(cases())
def test_matches_reference(case):
    f, times, sig = case
    r = fast(f, times, sig)
    assert r.signal.shape == (sig.shape[1], len(times))
    for b in range(sig.shape[1]):
        np.testing.assert_allclose(r.signal[b], slow(f, times, sig, b), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(r.value, r.signal[:, 0])


@PROPS
@given(cases(atoms=P + STRICT, batch=1))
def test_matches_the_fully_naive_rho_at_t0(case):
    """The un-memoised recursive definition, at t = 0."""
    f, times, sig = case
    pool = P + STRICT
    want = ref.rho(f, 0, list(times), lambda p, j: sig[pool.index(p), 0, j])
    got = fast(f, times, sig).value[0]
    assert got == pytest.approx(want, abs=1e-12) or got == want


# slow: 150 Hypothesis cases against the naive recursive ρ (~2 s idle); test_matches_reference stays fast
@pytest.mark.slow
@SETTINGS
@given(cases(atoms=P + STRICT, batch=3))
def test_value_at_start_matches_the_reference(case):
    """The Monte Carlo path (root region at t₀ only) against the naive recursive ρ at t = 0."""
    f, times, sig = case
    pool = P + STRICT
    got = robustness_at_start(f, times, {pool[i]: sig[i] for i in range(sig.shape[0])})
    assert got.shape == (sig.shape[1],)
    for b in range(sig.shape[1]):
        want = ref.rho(f, 0, list(times), lambda p, j: sig[pool.index(p), b, j])
        assert got[b] == pytest.approx(want, abs=1e-12) or got[b] == want


def test_value_at_start_broadcasts_constants_to_the_batch():
    t = np.array([0.0, 1.0, 2.0])
    got = robustness_at_start(ir.TrueF(), t, {}, batch=4)
    assert got.shape == (4,) and np.all(got == np.inf)
    g = ir.Always(0.0, 1.0, P0)
    sig = {P0: np.array([[1.0, -2.0, 3.0], [0.5, 0.25, -9.0]])}
    np.testing.assert_array_equal(robustness_at_start(g, t, sig), [-2.0, 0.25])


@pytest.mark.slow
@settings(deadline=None, max_examples=3000, suppress_health_check=[HealthCheck.too_slow])
@given(cases(max_T=40, batch=3, max_leaves=10))
def test_matches_reference_long(case):
    f, times, sig = case
    r = fast(f, times, sig)
    for b in range(sig.shape[1]):
        np.testing.assert_allclose(r.signal[b], slow(f, times, sig, b), rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- identities and properties


@pytest.mark.slow
@PROPS
@given(cases(), st.sampled_from([(0.0, 1.0), (0.5, 0.5), (0.25, 2.0), (0.0, 0.0), (1.3, 2.9)]))
def test_always_is_not_eventually_not(case, ab):
    f, times, sig = case
    a, b = ab
    g = fast(ir.Always(a, b, f), times, sig).signal
    nfn = fast(ir.Not(ir.Eventually(a, b, ir.Not(f))), times, sig).signal
    np.testing.assert_array_equal(g, nfn)


@pytest.mark.slow
@PROPS
@given(cases(), st.sampled_from([(0.0, 1.0), (0.5, 0.5), (0.25, 2.0), (0.0, 0.0), (1.3, 2.9)]))
def test_eventually_is_true_until(case, ab):
    f, times, sig = case
    a, b = ab
    ev = fast(ir.Eventually(a, b, f), times, sig).signal
    tu = fast(ir.Until(a, b, ir.TrueF(), f), times, sig).signal
    np.testing.assert_array_equal(ev, tu)


@pytest.mark.slow
@PROPS
@given(cases(negation=False), st.integers(0, 2), st.data())
def test_monotone_in_each_predicate_without_negation(case, which, data):
    f, times, sig = case
    bump = data.draw(pred_signals(1, len(times), batch=sig.shape[1], infinities=False))[0]
    raised = sig.copy()
    raised[which] = raised[which] + np.abs(bump)
    lo = fast(f, times, sig).signal
    hi = fast(f, times, raised).signal
    assert np.all(hi >= lo)


@PROPS
@given(cases(atoms=P + STRICT))
def test_sign_agrees_with_boolean_semantics(case):
    f, times, sig = case
    r = fast(f, times, sig)
    for b in range(sig.shape[1]):
        truth = slow_sat(f, times, sig, b)
        rho = r.signal[b]
        assert np.all(truth[rho > 0])
        assert not np.any(truth[rho < 0])


@PROPS
@given(cases(atoms=P + STRICT))
def test_binding_sample_carries_the_value(case):
    f, times, sig = case
    r = fast(f, times, sig, binding=True)
    pool = P + STRICT
    for b in range(sig.shape[1]):
        p, k = r.binding_predicate[b], int(r.binding_index[b])
        if math.isfinite(r.value[b]):
            assert p is not None and 0 <= k < len(times)
        if p is not None:
            h = sig[pool.index(p), b, k]
            assert r.value[b] in (h, -h)
            assert r.binding_time[b] == times[k]


def test_pure_and_deterministic():
    rng = np.random.default_rng(7)
    times = np.cumsum(rng.uniform(0.1, 0.6, 40))
    sig = rng.standard_normal((3, 4, 40))
    before = sig.copy()
    f = ir.Always(0, 2, ir.mk_or([ir.Until(0.2, 1.5, P0, P1), ir.Eventually(0, 1, ir.mk_not(P2))]))
    r1 = fast(f, times, sig)
    r2 = fast(f, times, sig)
    np.testing.assert_array_equal(r1.signal, r2.signal)
    np.testing.assert_array_equal(sig, before)
    assert not r1.signal.flags.writeable and not r1.value.flags.writeable


def test_batch_broadcast_of_a_single_trace_signal():
    times = np.arange(6) * 0.5
    p = np.array([1.0, -2.0, 3.0, 0.5, -1.0, 2.0])
    q = np.array([[0.0, 1, 2, 3, 4, 5], [5.0, 4, 3, 2, 1, 0]])
    f = ir.mk_and([ir.Always(0, 1, P0), ir.Eventually(0, 0.5, P1)])
    r = robustness(f, times, {P0: p, P1: q})
    assert r.signal.shape == (2, 6)
    for b in range(2):
        want = ref.signal(f, list(times), lambda pr, j: (p[j] if pr is P0 else q[b, j]))
        np.testing.assert_array_equal(r.signal[b], want)


# --------------------------------------------------------------------------- golden cases

T4 = np.array([0.0, 1.0, 2.0, 3.0])
PV = np.array([3.0, -1.0, 2.0, 5.0])
QV = np.array([-2.0, -3.0, 4.0, -1.0])


def _sig(f, times=T4, p=PV, q=QV):
    return robustness(f, times, {P0: p, P1: q}).signal[0]


def test_golden_always_at_the_boundaries():
    np.testing.assert_array_equal(_sig(ir.Always(0, 1, P0)), [-1, -1, 2, 5])   # last window cut
    np.testing.assert_array_equal(_sig(ir.Always(1, 2, P0)), [-1, 2, 5, INF])  # empty at the end
    np.testing.assert_array_equal(_sig(ir.Always(0, 0, P0)), PV)


def test_golden_eventually_at_the_boundaries():
    np.testing.assert_array_equal(_sig(ir.Eventually(1, 2, P0)), [2, 5, 5, -INF])
    np.testing.assert_array_equal(_sig(ir.Eventually(0, 10, P0)), [5, 5, 5, 5])
    np.testing.assert_array_equal(_sig(ir.Eventually(4, 10, P0)), [-INF] * 4)


def test_golden_until_at_the_boundaries():
    np.testing.assert_array_equal(_sig(ir.Until(0, 2, P0, P1)), [-1, -1, 2, -1])
    np.testing.assert_array_equal(_sig(ir.Until(1, 2, P0, P1)), [-1, -1, -1, -INF])


def test_golden_until_is_closed_at_the_right_end():
    # φ fails exactly at t' where ψ holds: [t, t'] (ours) gives -1, [t, t') would give 1
    times = np.array([0.0, 1.0, 2.0])
    r = _sig(ir.Until(2, 2, P0, P1), times, np.array([1.0, 1.0, -5.0]), np.array([-1.0, -1.0, 3.0]))
    assert r[0] == -5.0
    r = _sig(ir.Until(0, 2, P0, P1), times, np.array([1.0, 1.0, -5.0]), np.array([-1.0, -1.0, 3.0]))
    assert r[0] == -1.0


def test_golden_logic_and_constants():
    np.testing.assert_array_equal(_sig(ir.Not(P0)), -PV)
    np.testing.assert_array_equal(_sig(ir.And((P0, P1))), np.minimum(PV, QV))
    np.testing.assert_array_equal(_sig(ir.Or((P0, P1))), np.maximum(PV, QV))
    np.testing.assert_array_equal(_sig(ir.mk_implies(P0, P1)), np.maximum(-PV, QV))
    np.testing.assert_array_equal(_sig(ir.TrueF()), [INF] * 4)
    np.testing.assert_array_equal(_sig(ir.FalseF()), [-INF] * 4)


def test_golden_non_uniform_sampling():
    times = np.array([0.0, 0.1, 1.5, 1.6, 4.0])
    p = np.array([1.0, 2.0, -3.0, 4.0, 0.5])
    np.testing.assert_array_equal(_sig(ir.Eventually(1, 2, P0), times, p), [4, 4, -INF, -INF, -INF])
    np.testing.assert_array_equal(_sig(ir.Always(1, 2, P0), times, p), [-3, -3, INF, INF, INF])
    np.testing.assert_array_equal(_sig(ir.Always(0, 1.5, P0), times, p), [-3, -3, -3, 4, 0.5])
    q = np.array([-1.0, -2.0, 6.0, -1.0, 0.0])
    # window of t=0.1 is {1.5, 1.6}; φ on [0.1, 1.5] has min -3
    np.testing.assert_array_equal(_sig(ir.Until(1, 2, P0, P1), times, p, q), [-3, -3, -INF, -INF, -INF])


def test_golden_nested_g_f_g():
    times = np.arange(6.0)
    p = np.array([1.0, -1.0, 2.0, 3.0, -2.0, 4.0])
    f = ir.Always(0, 2, ir.Eventually(0, 1, ir.Always(0, 1, P0)))
    np.testing.assert_array_equal(_sig(f, times, p), [-1, -2, -2, -2, 4, 4])


def test_window_boundaries_survive_float_rounding():
    times = np.arange(101) * 0.1  # 0.1·k is not exact; t_k + 0.3 may miss t_{k+3} by an ulp
    lo, hi = window_bounds(times, 0.3, 0.7)
    k = np.arange(101)
    np.testing.assert_array_equal(lo, np.minimum(k + 3, 101))
    np.testing.assert_array_equal(hi, np.minimum(k + 7, 100))
    assert 0 < time_tolerance(times) < 1e-6


# --------------------------------------------------------------------------- the window kernels


@settings(deadline=None, max_examples=100)
@given(sample_times(1, 40), st.floats(0, 5), st.floats(0, 5), st.integers(1, 3), st.data())
def test_sliding_and_until_kernels_match_naive_windows(times, a, w, batch, data):
    a, b = a, a + w
    T = len(times)
    x = data.draw(pred_signals(2, T, batch=batch))
    lo, hi = window_bounds(times, a, b)
    mn = sliding_min(x[0], lo, hi)
    mx = sliding_max(x[0], lo, hi)
    un = until_signal(x[0], x[1], lo, hi)
    for k in range(T):
        seg = x[0][:, lo[k]: hi[k] + 1]
        if seg.shape[1] == 0:
            assert np.all(mn[:, k] == INF) and np.all(mx[:, k] == -INF) and np.all(un[:, k] == -INF)
            continue
        np.testing.assert_array_equal(mn[:, k], seg.min(axis=1))
        np.testing.assert_array_equal(mx[:, k], seg.max(axis=1))
        for bb in range(batch):
            best = max(min(x[1][bb, j], x[0][bb, k: j + 1].min()) for j in range(lo[k], hi[k] + 1))
            assert un[bb, k] == best


def test_long_windows_and_many_length_classes():
    rng = np.random.default_rng(3)
    times = np.cumsum(rng.choice([0.001, 0.01, 0.1, 1.0], size=600))
    x = rng.standard_normal((2, 600))
    lo, hi = window_bounds(times, 0.05, 7.0)
    got = sliding_max(x, lo, hi)
    want = np.array([[x[b, lo[k]: hi[k] + 1].max() if lo[k] <= hi[k] else -INF for k in range(600)]
                     for b in range(2)])
    np.testing.assert_array_equal(got, want)


# --------------------------------------------------------------------------- deep formulas and errors


def test_5000_deep_formula():
    T = 40
    times = np.arange(T) * 0.1
    p = np.sin(np.arange(T) * 1.3)
    f: ir.Formula = P0
    for i in range(5000):
        f = ir.Eventually(0, 0.1, f) if i % 2 else ir.Until(0, 0.1, ir.TrueF(), f)
    r = robustness(f, times, {P0: p}, binding=True)
    want = np.maximum.accumulate(p[::-1])[::-1]  # F over everything ahead
    np.testing.assert_array_equal(r.signal[0], want)
    assert r.binding_predicate[0] is P0 and p[r.binding_index[0]] == r.value[0]
    g: ir.Formula = P0
    for _ in range(5000):
        g = ir.Not(ir.Or((g, P1)))
    robustness(g, times, {P0: p, P1: -p})


def test_input_errors():
    times = np.arange(4.0)
    with pytest.raises(UsageError, match="strictly increasing"):
        robustness(P0, np.array([0.0, 1.0, 1.0]), {P0: np.zeros(3)})
    with pytest.raises(UsageError, match="NaN at sample 2"):
        robustness(P0, times, {P0: np.array([0, 1, np.nan, 2])})
    with pytest.raises(UsageError, match="shape"):
        robustness(P0, times, {P0: np.zeros(5)})
    with pytest.raises(UsageError, match="no signal"):
        robustness(ir.mk_and([P0, P1]), times, {P0: np.zeros(4)})
    with pytest.raises(UsageError, match="batch"):
        robustness(ir.mk_and([P0, P1]), times, {P0: np.zeros((2, 4)), P1: np.zeros((3, 4))})
    with pytest.raises(UsageError, match="interval"):
        robustness(ir.Always(2, 1, P0), times, {P0: np.zeros(4)})


def test_callable_signal_source_and_single_sample():
    r = robustness(ir.mk_and([ir.Always(0, 5, P0), ir.Eventually(1, 2, P1)]), np.array([0.0]),
                   lambda pred: np.array([2.0]) if pred is P0 else np.array([-1.0]))
    assert r.value[0] == -INF  # F[1,2] sees no sample of a one-sample trace
    r = robustness(ir.Always(0, 5, P0), np.array([0.0]), lambda pred: np.array([2.0]))
    assert r.value[0] == 2.0


# --------------------------------------------------------------------------- issue 18: the new operators


@pytest.mark.slow
@PROPS
@given(cases(), st.sampled_from([(0.0, 1.0), (0.5, 0.5), (0.25, 2.0), (0.0, 0.0), (1.3, 2.9), (0.0, INF)]))
def test_once_is_not_historically_not(case, ab):
    """O φ ≡ ¬H¬φ, exactly (the empty-window identities included)."""
    f, times, sig = case
    a, b = ab
    o = fast(ir.Once(a, b, f), times, sig).signal
    nhn = fast(ir.Not(ir.Historically(a, b, ir.Not(f))), times, sig).signal
    np.testing.assert_array_equal(o, nhn)


@PROPS
@given(cases())
def test_rise_is_phi_and_prev_not_phi(case):
    """rise(φ) ≡ φ ∧ prev ¬φ and fall(φ) ≡ ¬φ ∧ prev φ, sample by sample."""
    f, times, sig = case
    rise = fast(ir.Rise(f), times, sig).signal
    np.testing.assert_array_equal(rise, fast(ir.And((f, ir.Prev(ir.Not(f)))), times, sig).signal)
    fall = fast(ir.Fall(f), times, sig).signal
    np.testing.assert_array_equal(fall, fast(ir.And((ir.Not(f), ir.Prev(f))), times, sig).signal)


@PROPS
@given(cases(), st.sampled_from([(0.0, 1.0), (0.5, 0.5), (0.25, 2.0), (0.0, INF)]))
def test_once_is_true_since_and_iff_is_its_definition(case, ab):
    f, times, sig = case
    a, b = ab
    np.testing.assert_array_equal(fast(ir.Once(a, b, f), times, sig).signal,
                                  fast(ir.Since(a, b, ir.TrueF(), f), times, sig).signal)
    g = ir.Eventually(0, 1, f)
    iff = fast(ir.Iff(f, g), times, sig).signal
    definition = ir.mk_or([ir.mk_and([f, g]), ir.mk_and([ir.Not(f), ir.Not(g)])])
    np.testing.assert_array_equal(iff, fast(definition, times, sig).signal)
    np.testing.assert_array_equal(fast(ir.Xor(f, g), times, sig).signal, -iff)


@pytest.mark.slow
@PROPS
@given(cases())
def test_next_and_prev_shift_by_one_sample(case):
    f, times, sig = case
    x = fast(f, times, sig).signal
    nx = fast(ir.Next(f), times, sig).signal
    pv = fast(ir.Prev(f), times, sig).signal
    np.testing.assert_array_equal(nx[:, :-1], x[:, 1:])
    np.testing.assert_array_equal(pv[:, 1:], x[:, :-1])
    assert np.all(nx[:, -1] == INF) and np.all(pv[:, 0] == INF)   # weak at the trace ends


def test_golden_past_operators_at_the_boundaries():
    np.testing.assert_array_equal(_sig(ir.Once(1, 2, P0)), [-INF, 3, 3, 2])       # empty at the start
    np.testing.assert_array_equal(_sig(ir.Historically(0, 1, P0)), [3, -1, -1, 2])
    np.testing.assert_array_equal(_sig(ir.Historically(0, INF, P0)), [3, -1, -1, -1])
    np.testing.assert_array_equal(_sig(ir.Once(0, INF, P0)), [3, 3, 3, 5])
    # ψ at j, φ on the closed [j, k]:
    # k=3: j=2 gives min(4, min φ[2..3]=2) = 2; j=3 gives min(-1, 5) = -1
    np.testing.assert_array_equal(_sig(ir.Since(0, 1, P0, P1)), [-2, -2, 2, 2])


def test_golden_unbounded_future_runs_to_the_end():
    np.testing.assert_array_equal(_sig(ir.Always(0, INF, P0)), [-1, -1, 2, 5])
    np.testing.assert_array_equal(_sig(ir.Eventually(0, INF, P1)), [4, 4, 4, -1])
    np.testing.assert_array_equal(_sig(ir.Until(0, INF, P0, P1)), [-1, -1, 2, -1])


def test_golden_non_uniform_past_windows():
    times = np.array([0.0, 0.1, 1.5, 1.6, 4.0])
    p = np.array([1.0, 2.0, -3.0, 4.0, 0.5])
    # window of t=1.6 over [0.6, 1.1] holds no sample; of t=1.5 over [0.5, 1.0] neither
    np.testing.assert_array_equal(_sig(ir.Once(0.5, 1, P0), times, p), [-INF, -INF, -INF, -INF, -INF])
    np.testing.assert_array_equal(_sig(ir.Once(1, 2, P0), times, p), [-INF, -INF, 2, 2, -INF])
    np.testing.assert_array_equal(_sig(ir.Historically(0, 1.5, P0), times, p), [1, 1, -3, -3, 0.5])


def test_binding_through_the_new_operators():
    times = np.arange(5.0)
    p = np.array([100.0, -1, -2, 5, -1])
    q = np.array([20.0, -2, 10, 4, -1])
    cases_ = [
        (ir.Once(1, 2, P0), 1, 0),                 # at t = 0 the window is empty
        (ir.Historically(0, 4, P0), 0, 0),
        (ir.Next(P0), 0, 1),
        (ir.Prev(ir.Next(P0)), 0, None),           # prev at k = 0 is the weak +inf
        (ir.Rise(P0), 0, 0),
        (ir.Fall(P0), 0, 0),
        (ir.Iff(P0, P1), 0, 0),
        (ir.Xor(P0, P1), 0, 0),
        (ir.Always(0, 4, ir.Since(0, 1, P0, P1)), 0, 1),     # p1 = -2 at t = 1, through k = 2
    ]
    for f, k_at, want in cases_:
        r = robustness(ir.Always(0, 0, f) if k_at == 0 else ir.Eventually(k_at, k_at, f), times,
                       {P0: p, P1: q}, binding=True)
        if want is None:
            assert r.binding_index[0] == -1 and r.value[0] == INF
            continue
        pred = r.binding_predicate[0]
        k = int(r.binding_index[0])
        h = (p if pred is P0 else q)[k]
        assert r.value[0] in (h, -h), (f, r.value[0], pred, k)
        if k_at == 0:
            assert k == want, (f, k)


# --------------------------------------------------------------------------- interval robustness


@PROPS
@given(cases(atoms=P, batch=1), st.data())
def test_bounds_contain_the_robustness_of_every_signal_between_them(case, data):
    """robustness_bounds is sound: for predicate values anywhere between lower and upper, the
    reference robustness lies between the bounds; with lower = upper they are the robustness."""
    f, times, sig = case
    sig = np.nan_to_num(sig, posinf=7.0, neginf=-7.0)
    T = len(times)
    wide = data.draw(pred_signals(len(P), T, infinities=False))
    lo = {P[i]: np.minimum(sig[i, 0], sig[i, 0] - np.abs(wide[i, 0])) for i in range(len(P))}
    hi = {P[i]: np.maximum(sig[i, 0], sig[i, 0] + np.abs(wide[i, 0])) for i in range(len(P))}
    blo, bhi = robustness_bounds(f, times, lo, hi)
    exact = {P[i]: sig[i, 0] for i in range(len(P))}
    elo, ehi = robustness_bounds(f, times, exact, exact)
    np.testing.assert_array_equal(elo, ehi)
    np.testing.assert_array_equal(elo, fast(f, times, sig[:len(P)]).signal)
    inner = data.draw(st.floats(0, 1))
    # clipped: lo + 1.0·(hi − lo) can round one ulp above hi
    mixed = {p: np.clip(lo[p] + inner * (hi[p] - lo[p]), lo[p], hi[p]) for p in P}
    want = np.array(ref.signal(f, list(times), lambda p, j: mixed[p][j]))
    assert np.all(blo[0] <= want) and np.all(want <= bhi[0])


#: interval bounds on a grid of 0.25: no window boundary within 10⁻⁶ steps of a sample, where
#: the time tolerance, which a continuation's smaller steps shrink, would decide membership
GRID = st.tuples(st.integers(0, 12), st.integers(0, 12)).map(lambda ab: (min(ab) * 0.25, max(ab) * 0.25))


# slow: a Hypothesis property over open-ended traces (~1 s idle);
# test_bounds_contain_the_robustness_of_every_signal_between_them stays fast
@pytest.mark.slow
@PROPS
@given(st.data(), st.integers(1, 6))
def test_open_end_bounds_contain_every_continuation(data, extra):
    """With open_end the bounds on a prefix hold the robustness of any continuation."""
    f = data.draw(formulas(P, max_leaves=6, interval=GRID))
    times = data.draw(sample_times(1, 16))
    sig = data.draw(pred_signals(len(P), len(times), batch=1))
    sig = np.nan_to_num(sig, posinf=7.0, neginf=-7.0)
    T = len(times)
    step = st.sampled_from([0.1, 0.25, 0.5, 1.0])
    more = np.cumsum([data.draw(step) for _ in range(extra)]) + times[-1]
    longer = np.concatenate([times, more])
    cont = data.draw(pred_signals(len(P), extra, infinities=False))
    full = np.concatenate([sig[:len(P)], cont], axis=2)
    pre = {P[i]: sig[i, 0] for i in range(len(P))}
    blo, bhi = robustness_bounds(f, times, pre, pre, open_end=True)
    want = np.array(ref.signal(f, list(longer), lambda p, j: full[P.index(p), 0, j]))[:T]
    assert np.all(blo[0] <= want) and np.all(want <= bhi[0]), (blo, want, bhi)
