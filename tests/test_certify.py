"""Certified bounds on systems whose exact rejectable radius is known by hand.

Each case: certified ≤ exact (soundness), and, where the theory is tight, exact ≤ certified +
tolerance.  Plus the paper's own arithmetic, and the soundness check of a certified δ against
Monte Carlo (with the adversarial family) and the falsifier.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from stlc.certify import CertifyOptions, Delta1Options, certify_task
from stlc.certify.delta0 import Delta0Options
from stlc.model.schema import model_from_text
from stlc.task import load_task

DECAY_2D = """
name: decay2
description: x' = -x in the plane
states:
  - {name: x1, min: -2.0, max: 2.0}
  - {name: x2, min: -2.0, max: 2.0}
dynamics:
  x1: -x1
  x2: -x2
"""

STATIC_1D = """
name: static
description: x' = 0
states:
  - {name: x, min: -1.0, max: 1.0}
dynamics:
  x: 0
"""


def task_of(model_yaml: str, spec: str):
    return load_task(spec, model_from_text(model_yaml, source="test.yaml"))


def by_formula(res, text):
    return next(c for c in res.conjuncts if c.formula == text)


def test_paper_arithmetic_with_assumed_lipschitz():
    """Theorem 2 as the paper computes it: Δ_d = 0.2, L_ρ = 1, b = 2, L_f = 1 → 0.2/(2e²)."""
    t = task_of(STATIC_1D, "predicate p = 0.2 - abs(x) >= 0\ninitial x in [0, 0]\n"
                           "assume lipschitz 1.0\nspec = F[0,2] p\n")
    res = certify_task(t)
    (c,) = res.conjuncts
    assert c.Delta == pytest.approx(0.2)
    assert c.L_rho == pytest.approx(1.0)
    assert c.b == 2.0 and c.L_f == 1.0
    assert c.paper == pytest.approx(0.2 / (2 * math.e ** 2), rel=1e-12)
    assert c.paper == pytest.approx(0.01353, abs=1e-5)
    lip = [a for a in c.assumptions if a.name == "lipschitz"]
    assert lip and lip[0].status == "assumed"


@pytest.mark.slow  # a whole certification whose rates refute the assumption (~1 s idle)
def test_false_lipschitz_assumption_is_violated_and_not_certified():
    t = task_of(DECAY_2D.replace("-x1", "-5*x1"), "predicate p = 0.5 - norm(x1, x2) >= 0\n"
                "initial x1 in [-0.1, 0.1]\ninitial x2 in [-0.1, 0.1]\n"
                "assume lipschitz 1.0\nspec = G[1,2] p\n")
    res = certify_task(t)
    (c,) = res.conjuncts
    lip = [a for a in c.assumptions if a.name == "lipschitz"]
    assert lip[0].status == "violated" and "is false" in lip[0].detail
    assert c.certified is None and not res.certified
    assert c.paper is not None  # the paper's number is still reported, at face value


def test_decay_eventually_lognorm_is_exact():
    """ẋ = −x, F[0,2] (0.5 − ‖x‖ ≥ 0) from [−1,1]²: exact radius (0.5 − √2e⁻²)/(1 − e⁻²).

    Worst case: start at a corner and push radially outwards; the log-norm is −1, so
    D(t) = 1 − e^{−t} is exact.  The certified value must be within 1 % below it.
    """
    exact = (0.5 - math.sqrt(2) * math.exp(-2)) / (1 - math.exp(-2))
    t = task_of(DECAY_2D, "predicate p = 0.5 - norm(x1, x2) >= 0\n"
                          "initial x1 in [-1, 1]\ninitial x2 in [-1, 1]\nspec = F[0,2] p\n")
    opts = CertifyOptions(delta1=Delta1Options(cells=24, dt=0.002))
    res = certify_task(t, opts)
    (c,) = res.conjuncts
    assert c.certified is not None, c.reason
    assert c.certified <= exact
    assert c.certified >= 0.99 * exact, (c.certified, exact, c.method)
    assert c.bounds["lognorm_tr"] is not None and c.bounds["lognorm_tr"] <= exact
    # the paper's Lemma-3 form is looser than the exact Gronwall form, which is looser than lognorm
    if c.bounds["paper"] is not None and c.bounds["gronwall"] is not None:
        assert c.bounds["paper"] <= c.bounds["gronwall"] + 1e-12
    assert res.delta == c.certified


@pytest.mark.slow  # the δ⁰ sweep at resolution 41 (~2.5 s idle)
def test_decay_invariance_delta0_is_exact():
    """ẋ = −x, G[0,2] (1 − x₁² − x₂² ≥ 0): on the unit circle d/dt‖x‖ = −1 + x̂·d, so the
    exact radius is 1.  With α = γh, γ ≥ 2, δ⁰ = min over the disk of
    (2r² + γ(1 − r²))/(2r) = 1 at r = 1; the disk lies strictly inside X = [−2, 2]²."""
    t = task_of(DECAY_2D, "predicate p = 1 - x1^2 - x2^2 >= 0\n"
                          "initial x1 in [-0.5, 0.5]\ninitial x2 in [-0.5, 0.5]\nspec = G[0,2] p\n")
    res = certify_task(t, CertifyOptions(delta0=Delta0Options(resolution=41)))
    (c,) = res.conjuncts
    assert c.fragment == "delta0"
    assert c.certified is not None, c.reason
    assert c.certified <= 1.0 + 1e-12
    assert c.certified >= 0.98
    inv = [a for a in c.assumptions if a.name == "invariance"]
    assert inv and all(a.status == "verified" for a in inv)
    assert c.paper == pytest.approx(1.0, abs=1e-3)
    assert c.argmin is not None and math.hypot(c.argmin["x1"], c.argmin["x2"]) == pytest.approx(1.0, abs=0.05)


def test_unbounded_when_the_task_holds_at_time_zero():
    """F[0,2] μ with μ true on all of X₀: D(0) = 0, so every δ is rejected."""
    t = task_of(DECAY_2D, "predicate p = 0.5 - norm(x1, x2) >= 0\n"
                          "initial x1 in [-0.1, 0.1]\ninitial x2 in [-0.1, 0.1]\nspec = F[0,2] p\n")
    res = certify_task(t)
    (c,) = res.conjuncts
    assert c.unbounded and c.certified is None
    assert res.certified and res.unbounded and res.delta is None


def test_a_nested_conjunct_the_paper_cannot_certify_is_certified_by_a_tube():
    """`G[0,2] F[0,1] p` has no theorem in the paper (the fragment says monitor-only), but a
    proven state tube bounds its robustness like any formula's."""
    t = task_of(DECAY_2D, "predicate p = 0.5 - norm(x1, x2) >= 0\n"
                          "initial x1 in [-0.1, 0.1]\ninitial x2 in [-0.1, 0.1]\n"
                          "spec = G[0,2] F[0,1] p & F[0,2] p\n")
    res = certify_task(t)
    nested = res.conjuncts[0]
    assert nested.fragment == "monitor-only" and nested.paper is None
    assert nested.certified is not None and nested.certified > 0 and nested.method in ("linearised", "paved")
    assert res.certified and res.delta is not None


def test_a_sample_based_conjunct_is_not_certifiable_and_says_why():
    t = task_of(DECAY_2D, "predicate p = 0.5 - norm(x1, x2) >= 0\n"
                          "initial x1 in [-0.1, 0.1]\ninitial x2 in [-0.1, 0.1]\n"
                          "spec = G[0,2] rise(p) & F[0,2] p\n")
    res = certify_task(t)
    assert not res.certified and res.delta is None
    c = res.conjuncts[0]
    assert c.fragment == "monitor-only" and c.certified is None
    assert "defined on samples" in c.reason


@pytest.mark.slow  # a whole certification with every method (~1.5 s idle)
def test_initial_set_outside_safe_set_is_not_certified():
    t = task_of(DECAY_2D, "predicate p = 1 - x1^2 - x2^2 >= 0\nspec = G[0,2] p\n")  # X₀ = X
    res = certify_task(t, CertifyOptions(delta0=Delta0Options(resolution=21)))
    (c,) = res.conjuncts
    assert c.certified is None
    assert any(a.status == "violated" for a in c.assumptions)


@pytest.mark.slow  # a certificate, 400 Monte Carlo trials and a 5 s falsifier budget per spec (~2 s idle)
@pytest.mark.parametrize("spec", [
    "predicate p = 0.5 - norm(x1, x2) >= 0\ninitial x1 in [-1, 1]\ninitial x2 in [-1, 1]\nspec = F[0,2] p\n",
    pytest.param("predicate p = 1 - x1^2 - x2^2 >= 0\ninitial x1 in [-0.5, 0.5]\ninitial x2 in [-0.5, 0.5]\n"
                 "spec = G[0,2] p\n", marks=pytest.mark.slow),
])
def test_certified_delta_survives_monte_carlo_and_falsifier(spec):
    from stlc.validate import falsify, validate

    t = task_of(DECAY_2D, spec)
    res = certify_task(t, CertifyOptions(delta0=Delta0Options(resolution=21),
                                         delta1=Delta1Options(cells=32, dt=0.002)))
    assert res.certified and res.delta is not None and res.delta > 0
    mc = validate(t, delta=res.delta, trials=200, seed=1, family="adversarial")
    assert mc["satisfied"] == mc["trials"]
    mc = validate(t, delta=res.delta, trials=200, seed=2, family="mixed")
    assert mc["satisfied"] == mc["trials"]
    fz = falsify(t, seed=0, budget_s=5.0, certified=res.delta)
    assert fz["delta_upper"] is None or fz["delta_upper"] > res.delta
    assert fz["contradicts_certificate"] is not True


@pytest.mark.slow  # the δ⁰ sweep at resolution 41 (~2 s idle)
def test_user_alpha_line_is_used_and_checked_class_k():
    """α(h) = 3h from the spec (γ = 3 ≥ 2): δ⁰ = 1 on the unit disk, as with the sweep; the
    alpha is checked class-K (α(0) = 0, increasing on the range of h), so it is verified."""
    t = task_of(DECAY_2D, "predicate p = 1 - x1^2 - x2^2 >= 0\nalpha p = 3*h\n"
                          "initial x1 in [-0.5, 0.5]\ninitial x2 in [-0.5, 0.5]\nspec = G[0,2] p\n")
    res = certify_task(t, CertifyOptions(delta0=Delta0Options(resolution=41)))
    (c,) = res.conjuncts
    assert c.alpha == "3 * h"
    assert c.paper == pytest.approx(1.0, abs=1e-3)
    assert c.certified is not None and 0.98 <= c.certified <= 1.0 + 1e-12
    assert any(a.name == "class-K alpha" and a.status == "verified" and "α(0) = 0" in a.detail
               for a in c.assumptions) or c.method.startswith("theorem 2")


SAT_1D = """
name: sat1
description: x' = sat(-2x) with |u| <= 1
states:
  - {{name: x, min: -{w}, max: {w}}}
inputs:
  - {{name: u, min: -1.0, max: 1.0}}
parameters: {{k: 2.0}}
dynamics:
  x: u
controller:
  type: expression
  u: "{law}"
"""


@pytest.mark.parametrize("law", ["-2*x", "-k*x"])
@pytest.mark.parametrize("w, expect_max", [(0.4, -2.0), (1.0, 0.0)])
def test_saturation_slope_is_resolved_per_box(w, expect_max, law):
    """Df_cl = −2·s with the slope s = sat'(−2x): on |x| ≤ 0.4 the law stays inside ±1, so s = 1
    on every box and μ₂ = −2 is proved (a static s ∈ [0, 1] could only prove 0); on |x| ≤ 1 the
    loop saturates (Df = 0 for |x| > 0.5) and the bound must cover 0.  A law through a model
    parameter (k = 2) is resolved the same way."""
    from stlc.certify.delta1 import compute_rates

    t = task_of(SAT_1D.format(w=w, law=law), "predicate p = 1 - abs(x) >= 0\ninitial x in [-0.1, 0.1]\n"
                                    "spec = G[0,1] p\n")
    mu = compute_rates(t, Delta1Options(), None)["X"].mu2
    assert mu.value >= expect_max - 1e-9                   # sound: the true maximum is expect_max
    assert mu.value <= expect_max + 0.05                   # and sharp
