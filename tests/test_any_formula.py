"""Any formula through a proven tube: exact radii the paper's fragments cannot reach.

Every system here is ẋ = −x + d with |d(t)| ≤ δ (a scalar state, so ‖d‖₂ = |d|).  For a scalar
linear system the extreme trajectories are those of the constant disturbances d = ±δ (each
maximises, resp. minimises, x(t) at every t at once), with x(t) = x₀e^{−t} ± δ(1 − e^{−t}).
"""

from __future__ import annotations

import math

import pytest

from stlc.certify import CertifyOptions, certify_task
from stlc.model import model_from_text
from stlc.task import load_task

DECAY = "name: decay\nstates:\n  - {name: x, min: -3, max: 3}\ndynamics:\n  x: -x\n"


def certify(text: str):
    task = load_task(text, model_from_text(DECAY, source="decay.yaml"))
    return certify_task(task, CertifyOptions(methods=("constant", "linearised")))


def test_a_disjunction_of_two_G_conjuncts():
    """``G[0,3] (x <= 0.5) | G[0,3] (x <= 1)`` from x₀ ∈ [0, 0.2].  The first disjunct implies
    the second, so the task is G[0,3] (x ≤ 1).  Its worst case is d = +δ from x₀ = 0.2, whose
    x(t) = 0.2e^{−t} + δ(1 − e^{−t}) is largest at t = 3: the exact radius is
    δ* = (1 − 0.2e^{−3})/(1 − e^{−3}).  The paper has no theorem for a disjunction."""
    res = certify("initial x in [0, 0.2]\nspec = G[0,3] (x <= 0.5) | G[0,3] (x <= 1)\n")
    (c,) = res.conjuncts
    exact = (1 - 0.2 * math.exp(-3)) / (1 - math.exp(-3))
    assert c.fragment == "monitor-only" and c.method == "linearised"
    assert c.certified is not None and 0.9 * exact <= c.certified <= exact


def test_always_eventually_on_a_stable_linear_system():
    """``G[0,3] F[0,1] (0.5 − |x| ≥ 0)`` from x₀ ∈ [−1, 1]: in every window of one second x
    visits [−0.5, 0.5].  With d = +δ from x₀ = 1 (the other side is symmetric) x decreases
    towards δ, so the window that binds is the first one and its best time its end:
    e^{−1} + δ(1 − e^{−1}) ≤ 0.5, i.e. δ* = (0.5 − e^{−1})/(1 − e^{−1}) (and δ* < 0.5, so the
    later windows, where x is closer to δ, hold too)."""
    res = certify("predicate p = 0.5 - abs(x) >= 0\ninitial x in [-1, 1]\nspec = G[0,3] F[0,1] p\n")
    (c,) = res.conjuncts
    exact = (0.5 - math.exp(-1)) / (1 - math.exp(-1))
    assert c.fragment == "monitor-only"
    assert c.certified is not None and 0.9 * exact <= c.certified <= exact


def test_an_implication():
    """``(x >= 0.5) -> G[0,3] (x >= -0.5)`` from x₀ ∈ [0.9, 1]: the antecedent holds for every
    x₀, so the task is G[0,3] (x ≥ −0.5); its worst case is d = −δ from x₀ = 0.9, with x(3)
    lowest: 0.9e^{−3} − δ(1 − e^{−3}) ≥ −0.5, i.e. δ* = (0.5 + 0.9e^{−3})/(1 − e^{−3})."""
    res = certify("initial x in [0.9, 1]\nspec = (x >= 0.5) -> G[0,3] (x >= -0.5)\n")
    (c,) = res.conjuncts
    exact = (0.5 + 0.9 * math.exp(-3)) / (1 - math.exp(-3))
    assert c.certified is not None and 0.9 * exact <= c.certified <= exact


def test_a_negated_until_and_a_past_operator():
    """Two shapes the paper's fragments refuse, certified soundly (below the exact radius of the
    part that binds).  ``!((x >= 1) U[0,2] (x >= 2))`` from x₀ ∈ [0, 0.5]: the closed until needs
    x ≥ 1 from t = 0 on, and x₀ < 1, so the until fails and its negation holds for every δ; what
    binds is the domain X = [−3, 3], where the model is trusted: the tube must stay in it, and
    0.5e^{−t} + δ(1 − e^{−t}) ≤ 3 on [0, 2] gives δ ≤ (3 − 0.5e^{−2})/(1 − e^{−2}).
    ``G[1,2] O[0,1] (x <= 1)``: from 1 s on, x was ≤ 1 at some time in the last second; it is at
    t = 0 (x₀ ≤ 0.5), and later while 0.5e^{−t} + δ(1 − e^{−t}) ≤ 1 at t = 1 at least:
    δ ≤ (1 − 0.5e^{−1})/(1 − e^{−1})."""
    res = certify("initial x in [0, 0.5]\nspec = !((x >= 1) U[0,2] (x >= 2))\n")
    (c,) = res.conjuncts
    bound = (3 - 0.5 * math.exp(-2)) / (1 - math.exp(-2))
    assert c.certified is not None and 0.85 * bound <= c.certified <= bound
    assert "domain" in c.details["linearised"]["fails_because"]
    res = certify("initial x in [0, 0.5]\nspec = G[1,2] O[0,1] (x <= 1)\n")
    (c,) = res.conjuncts
    bound = (1 - 0.5 * math.exp(-1)) / (1 - math.exp(-1))
    assert c.certified is not None and 0.85 * bound <= c.certified <= bound


@pytest.mark.parametrize("text,holds", [("spec = G[0,1] true\n", True), ("spec = F[0,1] false\n", False),
                                        ("predicate p = 1 >= 0\nspec = G[0,1] p\n", True),
                                        ("predicate p = -1 >= 0\nspec = F[0,1] p\n", False),
                                        ("predicate p = 0 > 0\nspec = G[0,1] p\n", False),
                                        ("predicate p = 0 >= 0\nspec = G[0,1] p\n", True)])
def test_constant_formulas_are_every_delta_or_none(text, holds):
    res = certify("initial x in [0, 0.5]\n" + text)
    (c,) = res.conjuncts
    assert c.unbounded is holds and c.certified is None
    assert res.certified is holds
    if not holds:
        assert "fails for every δ" in c.reason


def test_strict_literals_need_a_positive_margin():
    """``G[0,1] (x > 0)`` from x₀ ∈ [0, 1]: x₀ = 0 violates the strict inequality at t = 0 for
    every δ, where the non-strict ``x >= 0`` holds at δ = 0 and then only for d ≥ 0."""
    res = certify("initial x in [0, 1]\nspec = G[0,1] (x > 0)\n")
    assert res.conjuncts[0].certified is None and not res.conjuncts[0].unbounded


DECAY2 = ("name: decay2\nstates:\n  - {name: x, min: -1, max: 1}\n  - {name: y, min: -1, max: 1}\n"
          "dynamics:\n  x: -x + 0.5*y\n  y: -y\n")


def _region_value(text: str) -> float | None:
    task = load_task(text, model_from_text(DECAY2, source="decay2.yaml"))
    res = certify_task(task, CertifyOptions(resolution=21, methods=("delta0_paper", "delta0_region")))
    (c,) = res.conjuncts
    (m,) = [m for m in c.methods if m["method"] == "delta0_region"]
    return m["value"]


@pytest.mark.slow  # two δ⁰ certifications, one per half-space (~2.5 s idle)
def test_abs_in_a_predicate_certifies_the_same_delta0_as_its_half_spaces():
    """``0.8 − |x| ≥ 0`` is the set of the two half-spaces ``x ≤ 0.8`` and ``x ≥ −0.8``: Theorem 1
    made sound splits the kinked minimum into those half-spaces, so the two specs get the same
    sound δ⁰ (before, the abs disabled the sound bound with a wrong reason)."""
    init = "initial x in [-0.2, 0.2]\ninitial y in [-0.2, 0.2]\n"
    with_abs = _region_value(init + "predicate p = 0.8 - abs(x) >= 0\nspec = G[0,2] p\n")
    halves = _region_value(init + "spec = G[0,2] (x <= 0.8 & x >= -0.8)\n")
    assert with_abs is not None and halves is not None and with_abs > 0
    assert with_abs == pytest.approx(halves, rel=1e-9, abs=1e-12)


LINEAR_LOOP = ("name: di_linear\nstates:\n  - {name: p, min: -1, max: 1}\n  - {name: v, min: -1, max: 1}\n"
               "inputs:\n  - {name: u}\ndynamics:\n  p: v\n  v: u\ncontroller:\n  type: linear\n  K: [[1, 1.7320508]]\n")


@pytest.mark.slow  # two certifications through a saturated control law (~3 s each idle)
@pytest.mark.parametrize("model", ["double_integrator", "linear"])
def test_an_input_limit_is_certified_through_the_control_law(model):
    """``G[0,6] (0.8 − |u| ≥ 0)``, "the actuator stays within its limits under disturbance": the
    input is replaced by its (saturated) control law, so it is a predicate on the state.  On the
    saturated double integrator (|u| ≤ 1 by the clip) and on the same loop without saturation,
    the certified δ is positive and Monte Carlo at it finds no violation."""
    from stlc.model.registry import load_model
    from stlc.validate import validate

    m = load_model("double_integrator") if model != "linear" else model_from_text(LINEAR_LOOP, source="l.yaml")
    task = load_task("initial p in [-0.2, 0.2]\ninitial v in [-0.2, 0.2]\nspec = G[0,6] (0.8 - abs(u) >= 0)\n", m)
    res = certify_task(task, CertifyOptions(resolution=15))
    assert res.certified and res.delta is not None and res.delta > 0.02
    mc = validate(task, delta=res.delta, trials=200, seed=3)
    assert mc["in_domain_violations"] == 0


def test_an_unknown_input_name_is_located_and_no_internal_name_leaks(tmp_path, capsys):
    from stlc.cli import main

    spec = tmp_path / "u.stl"
    spec.write_text("model double_integrator\nspec = G[0,6] (0.8 - abs(uu) >= 0)\n")
    assert main(["certify", str(spec)]) == 2
    err = capsys.readouterr().err
    assert f"{spec}:2:" in err and "'uu'" in err and "dsat" not in err and "did you mean 'u'" in err
