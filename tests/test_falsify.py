"""Falsification (stlc.validate.falsify) against a task with a known rejectable radius."""

from __future__ import annotations

import importlib
import json
import math

import numpy as np
import pytest

from stlc.cli import main
from stlc.model.schema import model_from_text
from stlc.numerics.simulate import simulate
from stlc.spec import ir
from stlc.task import load_task
from stlc.validate import falsify

F = importlib.import_module("stlc.validate.falsify")

SCALAR = "name: scalar\nstates:\n  - {name: x, min: -5, max: 5}\ndynamics:\n  x: -x\n"
SPEC = "predicate mu = 1 - x >= 0\ninitial x in [0, 0.5]\nspec = G[0,{T}] mu\n"


def exact_radius(T: float) -> float:
    """ẋ = −x + d, worst case x₀ = 0.5, d ≡ δ: x(T) = δ + (0.5 − δ)e^{−T} = 1."""
    return (1 - 0.5 * math.exp(-T)) / (1 - math.exp(-T))


@pytest.fixture(scope="module")
def scalar():
    return load_task(SPEC.format(T=1), model_from_text(SCALAR))


@pytest.fixture(scope="module")
def result(scalar):
    return falsify(scalar, seed=0, budget_s=8.0, certified=1.2 * exact_radius(1.0))


def test_lands_on_the_exact_radius(result):
    star = exact_radius(1.0)
    assert result["delta_upper"] == pytest.approx(star, rel=0.05)
    # never below the true radius (up to the RK4 error of the sampled run)
    assert result["delta_upper"] >= star * (1 - 1e-6)
    assert result["methods"]["optimal_control"] == pytest.approx(star, rel=0.05)
    assert result["stopped"] in ("converged", "budget") and result["evaluations"] > 0
    assert result["elapsed_s"] < 8.0 + 5.0
    json.dumps(result, allow_nan=False)


def test_broken_certificate_is_contradicted(result, scalar):
    assert result["contradicts_certificate"] is True
    ok = falsify(scalar, seed=0, budget_s=4.0, certified=0.8 * exact_radius(1.0))
    assert ok["contradicts_certificate"] is False


def test_counterexample_replays_independently(result):
    """Replay the reported held table with a plain callable and score by hand."""
    c = result["counterexample"]
    D = np.array(c["disturbance"])
    assert np.all(np.sqrt(np.sum(D * D, axis=1)) <= c["delta"])
    dt = result["dt"]
    assert D.shape == (len(c["times"]) - 1, 1)

    def d(t, X):
        return D[int(round(t / dt))][None, :]

    res = simulate(lambda X: -X, np.array([[c["x0"]["x"]]]), result["horizon"], dt, disturbance=d)
    rho = float(np.min(1.0 - res.states[0, :, 0]))
    assert rho < 0 and rho == pytest.approx(c["robustness"], abs=1e-12)
    np.testing.assert_allclose(res.states[0], np.array(c["states"]), rtol=0, atol=1e-12)
    assert c["robustness_reference"] == pytest.approx(rho, abs=1e-6)
    assert c["x0"]["x"] == pytest.approx(0.5)


def test_optimal_control_finds_the_bang_bang_solution(scalar):
    """The costate of ẋ = −x is λ(t) = −e^{t−T′}: d* = +δ and x₀ = the upper vertex."""
    P = F._Problem(scalar, 0.01, None, math.inf, 0)
    c = F._optimal_control(P, 1.4, np.array([[0.0], [0.25]]), None)
    assert c.rho < 0 and c.x0[0] == 0.5
    assert np.allclose(c.D, 1.4 * (1 - 1e-14), rtol=1e-12)


def test_objectives_of_a_formula():
    seg = load_task("examples/segway.stl")
    preds = ir.predicates(seg.spec.formula)
    objs = F.objectives(seg.spec.formula, preds, 2.0)
    kinds = {(o.pred, o.kind) for o in objs}
    assert kinds == {(0, "softmax"), (1, "point")}
    assert sorted(o.t for o in objs if o.kind == "point") == pytest.approx(np.linspace(0, 2, 10))
    neg = ir.mk_not(ir.Eventually(0.0, 1.0, preds[1]))  # ¬F p ≡ G ¬p: point objectives, sign −1
    objs = F.objectives(neg, (preds[1],), 1.0)
    assert all(o.kind == "point" and o.sign == -1.0 for o in objs)


def test_nothing_up_to_the_cap(scalar):
    task = load_task("predicate mu = 10 - x >= 0\ninitial x in [0, 0.5]\nspec = G[0,1] mu\n",
                     model_from_text(SCALAR))
    r = falsify(task, seed=0, budget_s=3.0, cap=1.0)
    assert r["delta_upper"] is None and r["counterexample"] is None and r["cap"] == 1.0


def test_nominal_violation_is_delta_zero():
    task = load_task("predicate mu = 0.2 - x >= 0\ninitial x in [0, 0.5]\nspec = G[0,1] mu\n",
                     model_from_text(SCALAR))
    r = falsify(task, seed=0, budget_s=3.0)
    assert r["delta_upper"] == 0.0 and r["counterexample"]["method"] == "nominal"
    assert r["counterexample"]["x0"]["x"] > 0.2


def test_budget_is_respected(scalar):
    r = falsify(load_task(SPEC.format(T=2), model_from_text(SCALAR)), seed=1, budget_s=0.3)
    assert r["elapsed_s"] < 0.3 + 2.0
    if r["delta_upper"] is not None:
        assert r["delta_upper"] >= exact_radius(2.0) * (1 - 1e-6)


def test_cli_falsify(tmp_path, capsys):
    (tmp_path / "m.yaml").write_text(SCALAR)
    (tmp_path / "s.stl").write_text(SPEC.format(T=1))
    spec, model, out = str(tmp_path / "s.stl"), str(tmp_path / "m.yaml"), str(tmp_path / "f.json")
    assert main(["falsify", spec, "--model", model, "--falsify-budget", "3", "--json", out]) == 0
    doc = json.loads((tmp_path / "f.json").read_text())["falsification"]
    assert doc["delta_upper"] == pytest.approx(exact_radius(1.0), rel=0.05)
    assert "δ_upper" in capsys.readouterr().out
    assert main(["falsify", spec, "--model", model, "--falsify-budget", "3", "--certified", "2"]) == 1


@pytest.mark.slow
def test_segway_optimal_control_beats_greedy():
    r = falsify(load_task("examples/segway.stl"), seed=0, budget_s=30.0)
    m = r["methods"]
    assert r["delta_upper"] is not None and 0.1 < r["delta_upper"] < 0.89
    assert m["optimal_control"] is not None and m["greedy"] is not None
    assert m["optimal_control"] < 0.7 * m["greedy"]
