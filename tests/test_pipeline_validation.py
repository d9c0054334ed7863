"""The Monte Carlo, falsification and verdict stages of ``stlc check`` (stlc.pipeline)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import stlc
from stlc.model.schema import model_from_text
from stlc.validate import sample_set

DECAY = "name: decay\nstates:\n  - {name: x, min: -5, max: 5}\ndynamics:\n  x: -x\n"


@pytest.fixture(scope="module")
def decay():
    return model_from_text(DECAY)


def test_nothing_certified_runs_monte_carlo_at_zero_as_a_diagnostic(decay):
    """G[0,1] (x ≤ 0.3) from x₀ ∈ [0, 0.5] fails at t = 0 from every x₀ > 0.3: nothing is
    certified, so Monte Carlo runs at δ = 0 (never at the paper's δ) and says from how much of
    X₀ the task fails without disturbance."""
    spec = "predicate low = 0.3 - x >= 0\ninitial x in [0, 0.5]\nspec = G[0,1] low\n"
    cert = stlc.check(spec, decay, trials=50, falsify_evaluations=500, cells=8, resolution=11)
    v = cert.validation
    assert cert.delta is None and cert.verdict == "not_certified"
    assert v["delta"] == 0.0 and v["radius_source"] == "δ = 0 (diagnostic: nothing certified)"
    bad = int(np.sum(sample_set((np.array([0.0]), np.array([0.5])), 50, seed=0)[:, 0] > 0.3))
    assert v["in_domain_violations"] == bad and 10 < bad < 40
    assert v["diagnostic"].startswith(f"the task fails without disturbance from {100 * bad / 50:.3g} % of X₀")
    assert cert.falsification["delta_upper"] == 0.0
    # with --delta the radius is the user's, and it is labelled so
    cert = stlc.check(spec, decay, trials=20, delta=0.1, falsify=False, cells=8, resolution=11)
    assert cert.validation["delta"] == 0.1 and cert.validation["radius_source"] == "--delta"
    assert "diagnostic" not in cert.validation


def _claiming(monkeypatch, delta: float) -> None:
    """Make the bounds stage claim a certified δ (to exercise the verdict on a wrong claim)."""
    import stlc.certify as certify

    real = certify.certify_task

    def fake(task, opts=None, progress=None):
        res = real(task, opts, progress=progress)
        return replace(res, delta=delta, certified=True, reason=None)

    monkeypatch.setattr(certify, "certify_task", fake)


def test_in_domain_violation_at_the_claimed_radius_is_unsound(monkeypatch, decay):
    """ẋ = −x + d from [0, 0.5] breaks G[0,1] (x ≤ 1) at δ ≈ 1.291: a claim of δ = 2 is
    contradicted by Monte Carlo trials that stay in the domain |x| ≤ 5."""
    _claiming(monkeypatch, 2.0)
    spec = "predicate mu = 1 - x >= 0\ninitial x in [0, 0.5]\nspec = G[0,1] mu\n"
    cert = stlc.check(spec, decay, trials=40, falsify=False, cells=8, resolution=11)
    assert cert.validation["in_domain_violations"] > 0 and cert.validation["left_domain_count"] == 0
    assert cert.verdict == "unsound" and "stayed in the domain" in cert.reason


def test_violations_outside_the_domain_do_not_refute_a_claim(monkeypatch):
    """On the domain |x| ≤ 1 a trial breaks G[0,1] (x ≤ 1) only by leaving X, where the model is
    not trusted: at a claimed δ = 2 nothing is contradicted, and those trials are not
    satisfied either."""
    _claiming(monkeypatch, 2.0)
    model = model_from_text(DECAY.replace("min: -5, max: 5", "min: -1, max: 1"))
    spec = "predicate mu = 1 - x >= 0\ninitial x in [0, 0.5]\nspec = G[0,1] mu\n"
    cert = stlc.check(spec, model, trials=40, falsify=False, cells=8, resolution=11, family="adversarial")
    v = cert.validation
    assert v["in_domain_violations"] == 0 and v["left_domain_count"] > 0
    assert v["satisfied"] == 40 - v["left_domain_count"]
    assert cert.verdict == "certified"


def test_falsifier_budgets_are_the_defaults_and_recorded(decay):
    from stlc.validate.falsify import DEFAULT_EVALUATIONS, DEFAULT_TIME_CAP

    spec = "predicate mu = 1 - x >= 0\ninitial x in [0, 0.5]\nspec = G[0,1] mu\n"
    cert = stlc.check(spec, decay, trials=0, cells=8, resolution=11)
    f = cert.falsification
    assert f["evaluations_budget"] == DEFAULT_EVALUATIONS and f["budget_s"] == DEFAULT_TIME_CAP
    assert cert.settings["falsify_evaluations"] == DEFAULT_EVALUATIONS
    assert cert.settings["falsify_budget_s"] == DEFAULT_TIME_CAP
    assert f["stopped"] == "converged" and f["counterexample"]["binding"]["predicate"] == "mu"
