"""stlc.OnlineMonitor against the offline monitor: final values, bounds, the end of the stream,
memory; and `stlc monitor --follow`."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import stlc
from stlc.errors import SpecError, TraceError, UsageError
from stlc.monitor import monitor
from stlc.numerics.robustness import robustness, robustness_bounds
from stlc.online import OnlineMonitor
from stlc.spec import ir

from strategies import atomic_preds, formulas, pred_signals, sample_times

INF = math.inf
P = atomic_preds(3)
SETTINGS = settings(deadline=None, max_examples=80, suppress_health_check=[HealthCheck.too_slow])


def _spec(f: ir.Formula) -> ir.Spec:
    return ir.Spec(formula=f, predicates=tuple((p.name, p) for p in P))


def _offline(f, times, sig):
    return robustness(f, times, {P[i]: sig[i, 0] for i in range(len(P))}).signal[0]


def _feed(m: OnlineMonitor, times, sig, k):
    return m.update(times[k], **{P[i].name: float(sig[i, 0, k]) for i in range(len(P))})


#: interval bounds on a grid: a window boundary then never falls within 10⁻⁶ steps of a sample
#: (the time tolerance of the online monitor is known only from the steps seen so far)
GRID = st.tuples(st.integers(0, 12), st.integers(0, 12)).map(lambda ab: (min(ab) * 0.25, max(ab) * 0.25))


@st.composite
def streams(draw, max_T=14):
    # bounded future operators only (the online monitor refuses unbounded G, F, U); finite
    # predicate values (a stream holds numbers)
    f = draw(formulas(P, max_leaves=5, unbounded=False, interval=GRID).filter(
        lambda g: not any(isinstance(n, ir.INTERVAL_TYPES) and math.isinf(n.b) for n in ir.postorder(g))))
    # the wrappers put operators that lag (a future F) under U and S, whose windows may be empty
    # on a sparse trace while their operands are not final yet
    f = draw(st.one_of(st.just(f), st.just(ir.mk_and([f, ir.Historically(0, INF, P[0])])),
                       st.just(ir.mk_or([f, ir.Since(0, INF, P[1], P[2])])),
                       st.just(ir.Until(0.25, 0.5, f, ir.Eventually(0, 2, P[1]))),
                       st.just(ir.Since(0.25, 0.5, ir.Eventually(0, 1, P[2]), f))))
    times = draw(sample_times(1, max_T))
    sig = draw(pred_signals(len(P), len(times), infinities=False))
    return f, times, sig


@SETTINGS
@given(streams())
def test_online_equals_offline_on_every_prefix(case):
    """Every final value equals the offline value on the whole trace and on the prefix; every
    pending interval holds the offline value on the prefix and on the whole trace; after
    finish() all values equal the offline monitor's."""
    f, times, sig = case
    T = len(times)
    full = _offline(f, times, sig)
    m = OnlineMonitor(_spec(f))
    got: dict[int, float] = {}
    for k in range(T):
        v = _feed(m, times, sig, k)
        prefix = _offline(f, times[:k + 1], sig[:, :, :k + 1])
        for tk, r in v.decided:
            j = int(np.searchsorted(times, tk))
            assert j not in got
            got[j] = r
            assert r == full[j] and r == prefix[j]
        pt, lo, hi = m.pending()
        idx = np.searchsorted(times, pt)
        assert list(idx) == list(range(len(got), k + 1))        # final values come in time order
        assert np.all(lo <= prefix[idx]) and np.all(prefix[idx] <= hi)
        assert np.all(lo <= full[idx]) and np.all(full[idx] <= hi)
        assert v.lower <= full[0] <= v.upper
        if not v.final:     # the bounds of ρ(φ, t₀) are the interval robustness of the prefix
            blo, bhi = robustness_bounds(f, times[:k + 1], {P[i]: sig[i, 0, :k + 1] for i in range(len(P))},
                                         {P[i]: sig[i, 0, :k + 1] for i in range(len(P))}, open_end=True)
            assert (v.lower, v.upper) == (blo[0, 0], bhi[0, 0])
        if v.final:
            assert v.robustness == full[0]
        if v.satisfied is not None:
            assert v.satisfied == (full[0] > 0) or full[0] == 0
    v = m.finish()
    for tk, r in v.decided:
        got[int(np.searchsorted(times, tk))] = r
    np.testing.assert_array_equal([got[j] for j in range(T)], full)
    assert v.final and v.robustness == full[0]
    assert m.pending()[0].size == 0


def test_memory_is_bounded_by_the_horizon():
    p0, p1 = P[0], P[1]
    f = ir.mk_and([ir.Always(0, 2, ir.mk_or([ir.Eventually(0, 0.5, p0), ir.Until(0, 1, p1, p0)])),
                   ir.Once(0, 1, ir.Prev(p1)), ir.Historically(0, INF, ir.Not(ir.Rise(p0)))])
    rng = np.random.default_rng(5)
    m = OnlineMonitor(_spec(f))
    mem = []
    for k in range(6000):
        m.update(k * 0.01, p0=float(rng.normal()), p1=float(rng.normal()), p2=0.0)
        if k % 1000 == 999:
            mem.append(m.memory())
    # 3.5 s of reach at 100 samples/s in a dozen buffers (trimmed every 256 samples): bounded,
    # the same after 6000 samples as after 3000, far below what a full trace would hold
    assert max(mem) < 12 * 600, mem
    assert max(mem[3:]) <= max(mem[:3]), mem
    assert m.final_count > 5000


def test_verdict_bounds_narrow_then_decide():
    m = OnlineMonitor("predicate p = x >= 0\nspec = G[0, 1] p & F[0, 1] (x >= 2)\n")
    v = m.update(0.0, x=1.0)
    assert (v.lower, v.upper, v.satisfied, v.final) == (-INF, 1.0, None, False)
    v = m.update(0.5, x=0.5)
    assert (v.lower, v.upper) == (-INF, 0.5)
    v = m.update(1.0, x=2.5)          # F's x >= 2 is met: lower is now min(G's lower, 0.5) = -inf
    assert v.upper == 0.5 and v.decided == ()
    v = m.update(1.5, x=3.0)          # the window [0, 1] of t0 is closed
    assert v.final and v.robustness == 0.5 and v.satisfied is True
    assert v.decided == ((0.0, 0.5),)
    v = m.finish()
    assert [t for t, _ in v.decided] == [0.5, 1.0, 1.5]


def test_violation_is_decided_before_the_horizon():
    m = OnlineMonitor("predicate p = x >= 0\nspec = G[0, 10] p\n")
    m.update(0.0, x=1.0)
    v = m.update(0.1, x=-2.0)
    assert v.satisfied is False and v.upper == -2.0 and not v.final


def test_online_api_is_exported_and_checks_its_input():
    assert stlc.OnlineMonitor is OnlineMonitor
    with pytest.raises(SpecError, match="online monitor needs bounded future"):
        OnlineMonitor("predicate p = x >= 0\nspec = G p\n")
    OnlineMonitor("predicate p = x >= 0\nspec = H p & O[0,1] p\n")     # unbounded past is fine
    m = OnlineMonitor("predicate p = x >= 0\nspec = F[0, 1] p\n")
    m.update(0.0, x=1.0)
    with pytest.raises(TraceError, match="strictly increase"):
        m.update(0.0, x=1.0)
    with pytest.raises(TraceError, match="no value for 'x'"):
        m.update(1.0, y=1.0)
    with pytest.raises(TraceError, match="not a number"):
        m.update(1.0, x="abc")
    m2 = OnlineMonitor("predicate p = sqrt(x) >= 0\nspec = F[0, 1] p\n")
    with pytest.raises(TraceError, match="NaN"):
        m2.update(0.0, x=-1.0)
    m.finish()
    with pytest.raises(UsageError):
        m.update(2.0, x=1.0)


def test_predicates_with_functions_match_the_offline_evaluation():
    text = ("predicate p = norm(x, y) - 1 >= 0\npredicate q = sin(x) * exp(-y) + x^2 / 3 > 0.1\n"
            "spec = G[0, 0.5] (p | q) & O[0, 0.3] (x == y) | X (x != 0)\n")
    rng = np.random.default_rng(2)
    t = np.cumsum(rng.uniform(0.05, 0.2, 40))
    x, y = rng.normal(size=40), rng.normal(size=40)
    x[7] = y[7]
    full = monitor(text, {"time": t, "x": x, "y": y}).signal
    m = OnlineMonitor(text)
    got = []
    for k in range(40):
        got += [r for _, r in m.update(t[k], x=x[k], y=y[k]).decided]
    got += [r for _, r in m.finish().decided]
    np.testing.assert_array_equal(got, full)


def test_rtamt_online_monitor_as_an_oracle():
    """With RTAMT installed: its pastified online monitor, one update per sample, gives at update
    k the value at sample k − (horizon in samples); ours gives the same values as they become
    final (RTAMT's until is half-open, hence φ U (φ ∧ ψ) on its side)."""
    rtamt = pytest.importorskip("rtamt")
    spec = rtamt.StlDiscreteTimeSpecification()
    spec.declare_var("p0", "float")
    spec.declare_var("p1", "float")
    spec.set_sampling_period(100, "ms", 0.1)
    spec.spec = "always[0,2]((eventually[0,0.5](p0)) or (p1 until[0,1] (p1 and p0))) and once[0,0.5](p1)"
    spec.parse()
    spec.pastify()
    m = OnlineMonitor("predicate p0 = p0 >= 0\npredicate p1 = p1 >= 0\n"
                      "spec = G[0,2] (F[0,0.5] p0 | p1 U[0,1] p0) & O[0,0.5] p1\n")
    rng = np.random.default_rng(11)
    n = 200
    a, b = rng.normal(size=n), rng.normal(size=n)
    ours, theirs = [], []
    for k in range(n):
        ours += [v for _, v in m.update(k * 0.1, p0=a[k], p1=b[k]).decided]
        theirs.append(spec.update(k, [("p0", float(a[k])), ("p1", float(b[k]))]))
    delay = 30       # the horizon, 3 s, in samples
    # ours is final one sample later: without a fixed sampling period, a sample could still
    # arrive exactly at t_k + 3 until the one after it has
    assert len(ours) == n - delay - 1
    np.testing.assert_array_equal(ours, theirs[delay: delay + len(ours)])


def test_zero_robustness_is_decided_by_the_boolean_semantics_after_a_long_first_horizon():
    """ρ(φ, t₀) = 0 exactly: the verdict is the Boolean one (strict or not), computed on the
    samples before the monitor drops any (here after 400 samples, past the trimming period)."""
    for strict, want in ((False, True), (True, False)):
        m = OnlineMonitor(f"predicate p = x {'>' if strict else '>='} 0\nspec = G[0, 4] p\n")
        for k in range(600):
            v = m.update(k * 0.01, x=0.0 if k == 10 else 1.0)
        assert v.final and v.robustness == 0.0 and v.satisfied is want
        assert m.finish().satisfied is want


@pytest.mark.parametrize("op", ["U", "S"])
def test_empty_until_and_since_windows_wait_for_their_operands(op):
    """Regression: on samples 1 s apart the window [t + 0.25, t + 0.5] of U (and the mirrored
    one of S) is empty, while ψ = F[0, 3] q is final only 3 s later; the operator must wait."""
    text = f"predicate p = x >= 0\npredicate q = y >= 0\nspec = p {op}[0.25, 0.5] F[0, 3] q\n"
    t = np.arange(10.0)
    x = np.array([1, 2, -1, 3, 1, 2, -2, 1, 1, 1.0])
    y = np.array([-1, -2, 1, -3, 1, 2, -2, 1, -1, 1.0])
    m = OnlineMonitor(text)
    got = []
    for k in range(10):
        got += [r for _, r in m.update(t[k], x=x[k], y=y[k]).decided]
    got += [r for _, r in m.finish().decided]
    assert got == list(monitor(text, {"time": t, "x": x, "y": y}).signal)
