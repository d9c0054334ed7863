"""The optimised contraction metric (stlc.certify.metric): the ellipsoid's guarantees (P > 0,
X₀ ⊆ E ⊆ X), determinism, never worse than its start, the fast λ_max against eigvalsh, and the
vectorised surrogate against a slow bisection written out loop by loop."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from stlc.certify import metric
from stlc.certify.delta0 import lyapunov_matrices
from stlc.model.schema import model_from_text
from stlc.task import load_task

# ẋ = A x with A = [[-1, 4], [0, -2]] (non-normal: μ₂(A) > 0 although A is Hurwitz), written as
# a plant with one input and the linear law u = -K x, K = [0, 1]
LINEAR_2D = """
name: lin2
description: a non-normal stable linear system
states:
  - {name: x1, min: -2.0, max: 2.0}
  - {name: x2, min: -2.0, max: 2.0}
inputs:
  - {name: u}
dynamics:
  x1: -x1 + 4*x2
  x2: -x2 + u
controller:
  type: linear
  K: [[0, 1]]
"""
A_CL = np.array([[-1.0, 4.0], [0.0, -2.0]])

SPEC = ("predicate ball = 1 - norm(x1, x2) >= 0\n"
        "predicate near = 0.5 - abs(x1) >= 0\n"
        "initial x1 in [-0.1, 0.1]\ninitial x2 in [-0.1, 0.1]\n"
        "spec = G[0,2] ball & F[1,2] near\n")
# over a long horizon the rate dominates the bound: e^{μb} decides
SPEC_LONG = ("predicate ball = 1 - norm(x1, x2) >= 0\n"
             "initial x1 in [-0.1, 0.1]\ninitial x2 in [-0.1, 0.1]\n"
             "spec = G[0,10] ball\n")

FAST = dict(samples=800, iters=60)


@pytest.fixture(scope="module")
def task():
    return load_task(SPEC, model_from_text(LINEAR_2D, source="lin2.yaml"))


@pytest.fixture(scope="module")
def result(task):
    return metric.optimise_ellipsoid(task, seed=3, **FAST)


def mu_exact(P: np.ndarray, A: np.ndarray) -> float:
    """μ_P(A) = λ_max(sym(M A M⁻¹)), P = MᵀM: the constant log-norm of a linear system."""
    M = np.linalg.cholesky(P).T
    S = M @ A @ np.linalg.inv(M)
    return float(np.linalg.eigvalsh(0.5 * (S + S.T))[-1])


def test_linear_model_has_the_intended_closed_loop(task):
    assert np.allclose(np.asarray(task.model.controller.A_cl, float), A_CL)
    assert np.allclose(task.kernels.jac_f_cl(np.zeros((3, 2))), A_CL)


def test_max_lam_max_sym_matches_eigvalsh():
    rng = np.random.default_rng(0)
    for n in range(1, 8):
        for trial in range(6):
            S = rng.normal(size=(500, n, n)) * 10.0 ** rng.integers(-3, 3)
            S = S + np.swapaxes(S, 1, 2)
            if trial % 2 and n > 1:
                # repeated eigenvalues: a rank-deficient perturbation of a multiple of I
                v = rng.normal(size=(500, n, 1))
                S = 3.0 * np.eye(n) + v @ np.swapaxes(v, 1, 2) * (trial - 2)
            ref = float(np.max(np.linalg.eigvalsh(S)[:, -1]))
            got = metric.max_lam_max_sym(S)
            assert got == pytest.approx(ref, rel=1e-9, abs=1e-9 * max(1.0, np.abs(S).max()))


def test_ellipsoid_is_positive_definite_inside_domain_and_contains_initial_set(task, result):
    ell, note, detail = result
    assert ell is not None, note
    P = ell.P
    assert np.array_equal(P, P.T)
    assert float(np.linalg.eigvalsh(P)[0]) > 0
    lo, hi = ell.bounding_box()
    assert np.all(lo >= task.domain.lo) and np.all(hi <= task.domain.hi)
    box = task.initial.box
    V = np.array(list(itertools.product(*zip(box.lo, box.hi))))
    assert np.all(ell.value(V) <= ell.c)
    assert detail["c"] == ell.c and math.isfinite(detail["objective"])


def test_same_seed_same_metric(task, result):
    ell, _, detail = result
    again, _, detail2 = metric.optimise_ellipsoid(task, seed=3, **FAST)
    assert np.array_equal(ell.P, again.P) and ell.c == again.c
    assert detail["objective"] == detail2["objective"]


def test_never_below_its_starts(result):
    _, _, detail = result
    assert any(rec.get("start_objective") is not None for rec in detail["starts"])
    for rec in detail["starts"]:
        if rec.get("start_objective") is not None:
            assert detail["objective"] >= rec["start_objective"]


def test_linear_optimised_mu_no_worse_than_the_lyapunov_start():
    """On a long horizon the surrogate's optimum lowers the (exact, constant) μ_P of ẋ = Ax
    below that of the Lyapunov metric it starts from (on a short one it may trade μ for a
    smaller dual Lipschitz constant: only the score is guaranteed not to drop)."""
    t = load_task(SPEC_LONG, model_from_text(LINEAR_2D, source="lin2.yaml"))
    ell, note, detail = metric.optimise_ellipsoid(t, seed=0, **FAST)
    assert ell is not None, note
    P0 = dict(lyapunov_matrices(t))["Lyapunov, Q = I"]
    mu0, mu1 = mu_exact(P0, A_CL), mu_exact(ell.P, A_CL)
    assert mu1 <= mu0 + 1e-9
    # for a linear system the sampled μ_P is the exact one
    assert detail["mu_sampled"] == pytest.approx(mu1, abs=1e-9)


def test_surrogate_is_finite_at_the_returned_point(task, result):
    ell, _, detail = result
    score, d = metric.surrogate(task, ell.P, ell.c, seed=3, samples=FAST["samples"])
    assert math.isfinite(score)
    assert score == pytest.approx(detail["objective"], rel=1e-12)
    # the score is invariant under (P, c) -> (sP, sc)
    score2, _ = metric.surrogate(task, 7.0 * ell.P, 7.0 * ell.c, seed=3, samples=FAST["samples"])
    assert score2 == pytest.approx(score, rel=1e-9)


def _slow_conjunct_delta(op, a, b, t, mu, r0, sqrt_c, reach_of_t):
    """Largest δ for which the equilibrium tube R(t) = e^{μt} r₀ + δ(e^{μt} − 1)/μ satisfies the
    conjunct, by bisection over δ with every time sample checked in a plain loop.
    ``reach_of_t(k)`` is the radius the literals allow at sample k (ℓ(x*)/L̂, min over ω)."""

    def R(k, d):
        phi = t[k] if abs(mu) < 1e-12 else math.expm1(mu * t[k]) / mu
        return math.exp(mu * t[k]) * r0 + d * phi

    def holds(d):
        inside_so_far = True
        found = False
        for k in range(len(t)):
            if t[k] > b + 1e-9:
                break
            inside_so_far = inside_so_far and R(k, d) <= sqrt_c
            in_window = t[k] >= a - 1e-9
            pred = R(k, d) <= reach_of_t(k)
            if op == "G":
                if not inside_so_far or (in_window and not pred):
                    return False
            elif in_window and inside_so_far and pred:
                found = True
        return True if op == "G" else found

    if not holds(0.0):
        return -1.0
    lo, hi = 0.0, 1.0
    while holds(hi):
        lo, hi = hi, 2 * hi
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if holds(mid) else (lo, mid)
    return lo


def test_equilibrium_surrogate_matches_a_slow_bisection(task):
    P = metric.normalise(dict(lyapunov_matrices(task))["Lyapunov, Q = I"])
    prob = metric._problem(task, seed=1, samples=600, tube="equilibrium")
    c0, cmax = metric._c_range(prob, P)
    for c in (c0 + 0.3 * (cmax - c0), c0 + 0.9 * (cmax - c0)):
        score, d = metric._evaluate(prob, P, c)
        reach = [h0 / L for h0, L in zip(prob.signals[:, 0, 0], d["L_dual_sampled"])]
        for cond in prob.conds:
            lits = cond.right
            ref = _slow_conjunct_delta(cond.operator, cond.a, cond.b, prob.t, d["mu_sampled"], d["r0"],
                                       d["sqrt_c"], lambda k: min(reach[i] for i in lits))
            got = d["delta_by_conjunct"][cond.text]
            if ref < 0:
                assert got < 0
            else:
                assert got == pytest.approx(ref, rel=1e-7, abs=1e-12)
        assert score == min(d["delta_by_conjunct"].values())


def test_no_ellipsoid_when_the_initial_set_touches_the_domain(task):
    t = load_task("predicate p = 0.5 - norm(x1, x2) >= 0\ninitial x1 in [-2, 0.1]\n"
                  "initial x2 in [-0.1, 0.1]\nspec = G[0,1] p\n",
                  model_from_text(LINEAR_2D, source="lin2.yaml"))
    ell, note, detail = metric.optimise_ellipsoid(t, **FAST)
    assert ell is None and "contains X₀" in note
    assert detail["starts"]


@pytest.mark.slow
def test_segway_beats_todays_choice():
    from stlc.certify.delta1 import choose_ellipsoid

    t = load_task("examples/segway.stl")
    ell, _, detail = metric.optimise_ellipsoid(t)
    old, _ = choose_ellipsoid(t)
    s_old, _ = metric.surrogate(t, old.P, old.c)
    assert detail["objective"] >= s_old
    assert detail["time_s"] < 30


@pytest.mark.slow
def test_certify_task_uses_the_optimised_metric_when_asked():
    """`metric="optimised"` reaches the contraction variant: the ellipsoid it proves μ_P on is
    the optimiser's (X₀ ⊆ E ⊆ X), μ_P is proved on it, and an unknown metric is a UsageError."""
    from test_certify import DECAY_2D, task_of

    from stlc.certify import CertifyOptions, certify_task
    from stlc.errors import UsageError

    task = task_of(DECAY_2D, "predicate p = 1.5 - norm(x1, x2) >= 0\ninitial x1 in [-0.5, 0.5]\n"
                             "initial x2 in [-0.5, 0.5]\nspec = G[0,2] p\n")
    res = certify_task(task, CertifyOptions(metric="optimised"))
    (c,) = res.conjuncts
    rates = c.details["theorem2"]["details"]["rates"]["E"]
    assert rates["mu_P"]["bound"] <= -0.99            # ẋ = −x contracts at rate 1 in every metric
    assert c.certified is not None
    with pytest.raises(UsageError):
        certify_task(task, CertifyOptions(metric="bogus"))
