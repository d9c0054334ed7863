"""The linearised reach tube (stlc.certify.linearised) and the rigorous matrix exponential.

* ``expm_enclosure`` contains the matrix exponential computed by mpmath at 50 digits;
* on ``ẋ = −x`` (g ≡ 0) the tube is the exact solution of the linear bound, so the certified
  radius is below the true one (soundness) and within 2 % of it (tightness);
* on the Segway, every simulated trajectory under several disturbance families at the
  certified δ stays in the proved tube, and the certified δ is below the falsifier's;
* failures are reported, not hidden: a task the tube cannot prove gives ``None`` and a reason.
"""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest

from stlc.certify.linearised import LinearisedOptions, _Context, certify_linearised
from stlc.model.schema import model_from_text
from stlc.numerics.disturbances import make_family
from stlc.numerics.interval import expm_enclosure
from stlc.numerics.simulate import simulate
from stlc.spec.fragments import classify
from stlc.task import load_task

DECAY_1D = """
name: decay1
description: x' = -x
states:
  - {name: x, min: -2.0, max: 2.0}
dynamics:
  x: -x
"""

DRIFT_1D = """
name: drift
description: x' = 1 (no equilibrium)
states:
  - {name: x, min: -2.0, max: 2.0}
dynamics:
  x: 1
"""


def _mp_expm(A: np.ndarray, t: float) -> np.ndarray:
    with mpmath.workdps(50):
        M = mpmath.matrix(A.tolist()) * mpmath.mpf(t)
        E = mpmath.expm(M)
        return E


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_expm_enclosure_contains_the_exponential(seed):
    rng = np.random.default_rng(seed)
    n = 3 + seed % 2
    A = rng.normal(size=(n, n)) * (3.0 + 10 * seed)
    taus = np.array([0.0, 1e-3, 0.37, 1.0, 2.0])
    E = expm_enclosure(A, taus)
    assert E.lo.shape == (taus.size, n, n)
    for k, t in enumerate(taus):
        ref = _mp_expm(A, float(t))
        for i in range(n):
            for j in range(n):
                assert mpmath.mpf(E.lo[k, i, j]) <= ref[i, j] <= mpmath.mpf(E.hi[k, i, j]), (k, i, j)
    # and it is narrow: relative width far below anything the bounds care about
    scale = np.maximum(1.0, np.abs(E.hi))
    assert np.max((E.hi - E.lo) / scale) < 1e-9


def test_expm_enclosure_at_zero_is_identity_and_rejects_bad_input():
    E = expm_enclosure(np.array([[1.0, 2.0], [3.0, 4.0]]), np.array([0.0]))
    assert np.all(E.lo[0] <= np.eye(2)) and np.all(np.eye(2) <= E.hi[0])
    from stlc.errors import UsageError
    with pytest.raises(UsageError):
        expm_enclosure(np.ones((2, 3)), np.array([1.0]))
    with pytest.raises(UsageError):
        expm_enclosure(np.eye(2), np.array([-1.0]))


def _run(task, opts=None):
    out = {}
    for c in classify(task.spec.formula):
        out[c.text] = certify_linearised(task, c.formula, opts)
    return out


def test_linear_decay_is_sound_and_tight():
    """ẋ = −x + d, x₀ ∈ [−1, 1], F[0,2] (0.5 − |x| ≥ 0): |x(2)| ≤ e⁻² + δ(1 − e⁻²), so the true
    radius is δ* = (0.5 − e⁻²)/(1 − e⁻²); the componentwise tube is exact up to the step."""
    task = load_task("predicate p = 0.5 - abs(x) >= 0\ninitial x in [-1, 1]\nspec = F[0,2] p\n",
                     model_from_text(DECAY_1D, source="decay1.yaml"))
    (r,) = _run(task, LinearisedOptions(h=0.005)).values()
    exact = (0.5 - math.exp(-2)) / (1 - math.exp(-2))
    assert r.delta is not None
    assert r.delta <= exact
    assert r.delta >= 0.98 * exact


def test_tube_contains_the_exact_linear_solution():
    """For ẋ = −x + δ from x₀ = 1 the solution e⁻ᵗ + δ(1 − e⁻ᵗ) must lie in every step's box."""
    task = load_task("predicate p = 0.5 - abs(x) >= 0\ninitial x in [-1, 1]\nspec = F[0,2] p\n",
                     model_from_text(DECAY_1D, source="decay1.yaml"))
    ctx = _Context(task, 0.0, 2.0, LinearisedOptions(h=0.01))
    delta = 0.3
    tb = ctx.tube(delta)
    assert tb.ok
    t = np.linspace(0, 2, 2001)
    x = np.exp(-t) + delta * (1 - np.exp(-t))
    k = np.minimum((t / ctx.h).astype(int), ctx.N)
    assert np.all(x <= tb.beta[k, 0])
    # and the tube is not absurdly wide: within 2 % of the solution at the end
    assert tb.beta[-1, 0] <= 1.02 * x[-1] + 1e-12


@pytest.fixture(scope="module")
def segway():
    """The Segway task, the linearised result of G[0,2] mu2 and its tube context."""
    task = load_task("examples/segway.stl")
    c = next(c for c in classify(task.spec.formula) if c.text == "G[0, 2] mu2")
    res = {c.text: certify_linearised(task, c.formula)}
    return task, res, _Context(task, c.a, c.b, LinearisedOptions())


def test_segway_mu2_is_certified_above_the_issue_reference(segway):
    task, res, _ = segway
    r = res["G[0, 2] mu2"]
    assert r.delta is not None and r.delta > 0.1
    assert r.detail["tube_iterations"] >= 1
    # the falsifier found counterexamples at 0.3632 (session note); the certificate must lie below
    assert r.delta < 0.3632


@pytest.mark.parametrize("family", ["constant", "piecewise", "smooth", "adversarial"])
def test_segway_simulations_stay_in_the_tube(segway, family):
    """At the certified δ of mu2, trajectories from the corners of X₀ stay in the proved tube
    and satisfy mu2; a test that fails if any enclosure or the first-exit argument were wrong."""
    task, res, ctx = segway
    r = res["G[0, 2] mu2"]
    c = next(c for c in classify(task.spec.formula) if c.text == "G[0, 2] mu2")
    tb = ctx.tube(r.delta)
    assert tb.ok
    import itertools
    box = task.initial.box
    X0 = np.array(list(itertools.product(*zip(box.lo, box.hi))), float)
    X0 = np.concatenate([X0, np.zeros((1, X0.shape[1]))])
    K = task.kernels
    if family == "adversarial":
        pk = K.for_pred(c.omega[0].pred)
        fam = make_family("adversarial", r.delta, predicates=[(pk.h, pk.grad_h)])
    else:
        fam = make_family(family, r.delta, seed=7)
    sim = simulate(K.f_cl, X0, c.b, ctx.h / 4, disturbance=fam, record="full")
    k = np.minimum((sim.times / ctx.h + 1e-9).astype(int), ctx.N)
    dev = sim.states - ctx.xs                            # (trials, T+1, n)
    assert np.all(dev <= tb.hi[k][None, :, :]) and np.all(dev >= tb.lo[k][None, :, :])
    h = K.for_pred(c.omega[0].pred).h(sim.states.reshape(-1, X0.shape[1]))
    assert np.all(h >= 0)


def test_no_equilibrium_is_reported_not_hidden():
    task = load_task("predicate p = 1.5 - abs(x) >= 0\ninitial x in [-0.1, 0.1]\nspec = G[0,1] p\n",
                     model_from_text(DRIFT_1D, source="drift.yaml"))
    (r,) = _run(task).values()
    # x(1) ≈ 1.1 ± 0.1 without disturbance: provable for small δ through the constant term
    # |f(x*)| = 1, or not at all; never a δ that a simulation refutes
    if r.delta is not None:
        sim = simulate(task.kernels.f_cl, np.array([[0.1]]), 1.0, 0.001,
                       disturbance=make_family("constant", r.delta, seed=1), record="full")
        assert np.all(np.abs(sim.states) <= 1.5)
    else:
        assert r.note


def test_tube_leaving_the_domain_bounds_delta():
    """G[0,2] (2.5 − |x| ≥ 0) holds on all of X = [−2, 2]; only the domain limits δ: the tube
    |x(t)| ≤ e⁻ᵗ + δ(1 − e⁻ᵗ) must stay in X, so δ < (2 − e⁻²)/(1 − e⁻²) and the result says why."""
    task = load_task("predicate p = 2.5 - abs(x) >= 0\ninitial x in [-1, 1]\nspec = G[0,2] p\n",
                     model_from_text(DECAY_1D, source="decay1.yaml"))
    (r,) = _run(task).values()
    limit = (2 - math.exp(-2)) / (1 - math.exp(-2))
    assert r.delta is not None and 0.95 * limit <= r.delta <= limit
    assert "domain" in r.detail["fails_because"]


def test_robustness_negative_at_zero_is_not_certified():
    task = load_task("predicate p = 0.1 - abs(x) >= 0\ninitial x in [-1.9, 1.9]\nspec = G[0,2] p\n",
                     model_from_text(DECAY_1D, source="decay1.yaml"))
    (r,) = _run(task).values()
    assert r.delta is None
    assert "robustness at δ = 0" in r.note


def test_convolution_matches_a_plain_double_loop():
    """The Toeplitz-product convolution of the tube (a fast path) against the definition
    Σ_{m ≤ k} h U_m ĝ_{k−m}, ĝ_j = max(g_j, g_{j−1}, g_{j−2}), in plain Python; it may only be larger."""
    task = load_task("predicate p = 1.5 - abs(x) >= 0\ninitial x in [-1, 1]\nspec = G[0,0.3] p\n",
                     model_from_text(DECAY_1D, source="decay1.yaml"))
    ctx = _Context(task, 0.0, 0.3, LinearisedOptions(h=0.01))
    rng = np.random.default_rng(5)
    g = rng.random((ctx.N + 1, ctx.n))
    fast = ctx.convolve(g)
    N1, n = g.shape
    slow = np.zeros((N1, n))
    for k in range(N1):
        for i in range(n):
            acc = 0.0
            for m in range(k + 1):
                for j in range(n):
                    gh = max(g[k - m, j], g[k - m - 1, j] if k - m >= 1 else 0.0,
                             g[k - m - 2, j] if k - m >= 2 else 0.0)
                    acc += ctx.Uh[m, i, j] * gh
            slow[k, i] = acc
    assert np.all(fast >= slow)
    np.testing.assert_allclose(fast, slow, rtol=1e-12)


def test_fft_convolution_is_an_upper_bound_of_the_exact_sums_and_tight():
    """The FFT path (long horizons) against the exact sums in rational arithmetic: never below,
    and within 1e-9 relative plus its stated absolute error."""
    from fractions import Fraction

    from stlc.certify.linearised import _FFTConvolution

    rng = np.random.default_rng(11)
    N1, n = 300, 2
    decay = np.exp(-np.linspace(0, 6, N1))
    cols = rng.random((N1, n, n)) * decay[:, None, None] * 1e-2
    g = rng.random((N1, n)) * 1e-3
    g[:40] = 0.0                                 # zeros and tiny values as in a tube
    g[40:45] = 1e-300
    conv = _FFTConvolution(cols)
    fast = conv(g)
    exact = np.zeros((N1, n))
    C = [[[Fraction(float(cols[m, i, j])) for j in range(n)] for i in range(n)] for m in range(N1)]
    G = [[Fraction(float(g[m, j])) for j in range(n)] for m in range(N1)]
    for k in range(N1):
        for i in range(n):
            acc = Fraction(0)
            for m in range(k + 1):
                for j in range(n):
                    acc += C[m][i][j] * G[k - m][j]
            exact[k, i] = float(acc)
    assert np.all(fast >= exact)
    bound = conv.rel * np.sum(cols, axis=0) @ np.sqrt(np.sum(g * g, axis=0))
    assert np.all(fast - exact <= 1e-9 * exact + 2 * bound[None, :])


def test_the_long_tube_convolves_by_fft_and_certifies_what_the_direct_one_does(monkeypatch):
    """The same task with the FFT threshold below and above its step count: the same δ to the
    bisection's precision (the FFT path's bound is a hair larger)."""
    import stlc.certify.linearised as L

    task = load_task("predicate p = 1.5 - abs(x) >= 0\ninitial x in [-1, 1]\nspec = G[0,3] p\n",
                     model_from_text(DECAY_1D, source="decay1.yaml"))
    monkeypatch.setattr(L, "FFT_MIN_STEPS", 10 ** 9)
    direct = certify_linearised(task, task.spec.formula, LinearisedOptions(h=0.002))
    monkeypatch.setattr(L, "FFT_MIN_STEPS", 100)
    fft = certify_linearised(task, task.spec.formula, LinearisedOptions(h=0.002))
    assert direct.detail["steps"] == 1500
    assert fft.delta == pytest.approx(direct.delta, rel=2e-4)
    assert fft.delta <= direct.delta * (1 + 2e-4)


def test_offset_initial_set_uses_the_asymmetric_linear_part():
    """ẋ = −x + d from x₀ ∈ [0.9, 1] with G[0,2] (x + 0.5 ≥ 0): the worst case is x₀ = 0.9 and
    d = −δ, x(2) = 0.9e⁻² − δ(1 − e⁻²), so δ* = (0.5 + 0.9e⁻²)/(1 − e⁻²).  A tube symmetric
    about x* = 0 would start at −1 < −0.5 and prove nothing."""
    task = load_task("predicate p = x + 0.5 >= 0\ninitial x in [0.9, 1]\nspec = G[0,2] p\n",
                     model_from_text(DECAY_1D, source="decay1.yaml"))
    (r,) = _run(task, LinearisedOptions(h=0.005)).values()
    exact = (0.5 + 0.9 * math.exp(-2)) / (1 - math.exp(-2))
    assert r.delta is not None
    assert 0.98 * exact <= r.delta <= exact
