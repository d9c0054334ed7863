"""Falsification (stlc.validate.falsify): exact radii of linear tasks, an independent reference
falsifier on nonlinear ones, reproducibility in evaluations, and the counterexample contract."""

from __future__ import annotations

import importlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

from reference.falsify_ref import falsify_reference, rk4
from reference.linear_radius import radius as linear_radius
from stlc.cli import main
from stlc.model.schema import model_from_text
from stlc.numerics.simulate import simulate
from stlc.spec import ir
from stlc.spec.fragments import nnf
from stlc.task import load_task
from stlc.validate import falsify

F = importlib.import_module("stlc.validate.falsify")
ADV = importlib.import_module("stlc.validate.adversary")
MODELS = Path(__file__).resolve().parent / "data" / "models"

SCALAR = "name: scalar\nstates:\n  - {name: x, min: -5, max: 5}\ndynamics:\n  x: -x\n"
SPEC = "predicate mu = 1 - x >= 0\ninitial x in [0, 0.5]\nspec = G[0,{T}] mu\n"


def exact_radius(T: float) -> float:
    """ẋ = −x + d, worst case x₀ = 0.5, d ≡ δ: x(T) = δ + (0.5 − δ)e^{−T} = 1."""
    return (1 - 0.5 * math.exp(-T)) / (1 - math.exp(-T))


def held_out(name: str, model: str | None = None):
    return load_task(str(MODELS / f"{name}.stl"), str(MODELS / f"{model or name}.yaml"))


@pytest.fixture(scope="module")
def scalar():
    return load_task(SPEC.format(T=1), model_from_text(SCALAR))


@pytest.fixture(scope="module")
def result(scalar):
    return falsify(scalar, seed=0, certified=1.2 * exact_radius(1.0))


def test_lands_on_the_exact_radius(result):
    star = exact_radius(1.0)
    assert result["delta_upper"] == pytest.approx(star, rel=1e-3)
    # never below the true radius (up to the RK4 error of the sampled run)
    assert result["delta_upper"] >= star * (1 - 1e-6)
    assert result["methods"]["optimal_control"] == pytest.approx(star, rel=1e-3)
    assert result["stopped"] == "converged" and 0 < result["evaluations"] <= result["evaluations_budget"]
    assert sum(result["evaluations_by_stage"].values()) == result["evaluations"]
    json.dumps(result, allow_nan=False)


def test_broken_certificate_is_contradicted(result, scalar):
    assert result["contradicts_certificate"] is True
    ok = falsify(scalar, seed=0, certified=0.8 * exact_radius(1.0), evaluations=2000)
    assert ok["contradicts_certificate"] is False


def test_counterexample_replays_independently(result):
    """Replay the reported held table with a plain callable and score by hand; the binding
    sample is the last one (x rises monotonically under d ≡ δ)."""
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
    assert c["binding"] == {"predicate": "mu", "time": 1.0, "value": c["robustness"]}
    assert c["predicates"]["mu"][-1] == c["robustness"]


def test_newton_pontryagin_finds_the_bang_bang_solution(scalar):
    """The costate of ẋ = −x is λ(t) = −e^{t−T′}: d* = +δ, x₀ = the upper vertex, and Newton's
    update of δ lands on the exact root for T′ = 1 in two sweeps (the task is linear)."""
    from stlc.validate.adversary import Budget

    P = F._Problem(scalar, 0.01, None, Budget(10_000, None))
    last = [t for t in P.targets if t.time_index == 100]
    assert len(last) == 1
    rows = F._iterate(P, np.array([[0.0]]), np.array([0.1]), np.zeros((1, 100, 1)), last, None, 100.0,
                      sweeps=3)
    delta, x0, D, _, v = rows[0]
    assert x0[0] == 0.5 and np.all(D > 0) and np.allclose(D, delta, rtol=1e-12)
    # x(1) is affine in δ; the costate is integrated by Heun, so its S matches RK4's sensitivity
    # to O(dt²) and Newton's root to about 1e-5
    assert delta == pytest.approx(exact_radius(1.0), rel=3e-5) and abs(v) < 1e-4


def test_targets_of_a_formula():
    seg = load_task("examples/segway.stl")
    f = nnf(seg.spec.formula)
    g = ADV.FormulaGraph(f, ir.predicates(f), 0.01 * np.arange(201))
    ts = g.targets()
    by_conj = {0: [t for t in ts if t.conjunct == 0], 1: [t for t in ts if t.conjunct == 1]}
    assert len(by_conj[0]) == 1 and by_conj[0][0].window is None          # F: no choice to make
    times = [t.time_index for t in by_conj[1]]                            # G: a grid of its window
    assert times[0] == 0 and times[-1] == 200 and len(times) == ADV.GRID_T
    moved = by_conj[1][3].with_time(57)
    assert moved.time_index == 57 and moved.end[1] == 57 and moved.conjunct == 1


def test_soft_weights_are_the_gradient_and_sharpen_to_the_binding_sample():
    """softmax_τ of a window: its weights are its exact gradient (finite differences), sum to 1;
    with τ → 0 they sit on the binding sample that stlc.numerics.robustness traces back."""
    from stlc.numerics.robustness import robustness

    x = ir.Pred(ir.Var("x"), name="p")
    y = ir.Pred(ir.Var("y"), name="q")
    f = ir.Eventually(0.0, 0.3, ir.Or((x, y)))
    times = 0.1 * np.arange(5)
    rng = np.random.default_rng(3)
    H = rng.normal(size=(2, 2, 5))
    g = ADV.FormulaGraph(f, (x, y), times)
    vals = g.forward(H)
    (target,) = g.targets()
    v, W = g.weights(vals, target)
    np.testing.assert_allclose(W.sum(axis=(1, 2)), 1.0, rtol=1e-12)
    assert np.all(W >= 0) and np.all(W[:, :, 4] == 0)                     # t = 0.4 is outside
    rb = robustness(f, times, {x: H[:, 0], y: H[:, 1]}, binding=True)
    np.testing.assert_array_equal(v, rb.value)
    _, W0 = g.weights(vals, target, soft=1e-12)
    for b in range(2):
        j = (x, y).index(rb.binding_predicate[b])
        assert W0[b, j, rb.binding_index[b]] == pytest.approx(1.0)
    # one level: softmax_τ(h) = τ log Σ exp(h/τ) with τ fixed, its gradient by central differences
    f1 = ir.Eventually(0.0, 0.4, x)
    g1 = ADV.FormulaGraph(f1, (x,), times)
    H1 = rng.normal(size=(1, 1, 5))
    v1, W1 = g1.weights(g1.forward(H1), g1.targets()[0])
    tau = ADV.SOFT * (H1.max() - H1.min())

    def smax(h):
        return tau * np.log(np.sum(np.exp(h / tau)))

    eps = 1e-7
    fd = [(smax(H1[0, 0] + eps * e) - smax(H1[0, 0] - eps * e)) / (2 * eps) for e in np.eye(5)]
    np.testing.assert_allclose(W1[0, 0], fd, rtol=1e-5, atol=1e-8)


# ------------------------------------------------------------------ held-out tasks


# slow: a full falsifier search on a horizon of 6 (~1.5 s idle); test_lands_on_the_exact_radius stays fast
@pytest.mark.slow
def test_lightly_damped_oscillator_within_5_percent_of_the_exact_radius():
    """ẍ + 0.2ẋ + 4x = d₂ (+ d₁ on ẋ) from x₀ ∈ [0.3, 0.4], v₀ ∈ [−0.05, 0.05], G[0,6] |x| ≤ 0.5.
    The exact radius for continuous disturbances observed at the samples
    (tests/reference/linear_radius.py: the support function of the reachable set, Pontryagin's
    bang-bang law) is δ* ≈ 0.08495, at t = 4.8 s, inside the window: the worst time must be found."""
    task = held_out("oscillator")
    A = np.array([[0.0, 1.0], [-4.0, -0.2]])
    times = 0.01 * np.arange(1, 601)
    star = min(linear_radius(A, [0.3, -0.05], [0.4, 0.05], [[s, 0.0]], [0.5], times)[0] for s in (1.0, -1.0))
    assert star == pytest.approx(0.08495, abs=1e-5)
    r = falsify(task, seed=0)
    assert star * (1 - 1e-3) <= r["delta_upper"] <= 1.05 * star, (r["delta_upper"], star)
    assert r["stopped"] == "converged"
    assert r["counterexample"]["binding"]["time"] == pytest.approx(4.8, abs=0.05)


@pytest.mark.slow  # a full falsifier search on each held-out disjunction (~2.5 s idle)
@pytest.mark.parametrize("name, A, literals, horizon", [
    ("disjunction", [[-1.0, 0.0], [0.0, -1.0]], ([[1, 0], [0, -1]], [0.5, 0.5]), 2.0),
    pytest.param("spiral", [[-1.0, 2.0], [-2.0, -1.0]], ([[1, 0], [0, 1]], [0.8, 0.8]), 3.0,
                 marks=pytest.mark.slow),
])
def test_disjunction_inside_G_within_5_percent_of_the_exact_radius(name, A, literals, horizon):
    """G[0,T] (c₁ᵀx ≤ a₁ ∨ c₂ᵀx ≤ a₂) on a linear system: a violation needs both literals to fail
    at once, so pushing either one alone never breaks the task.  Exact radius by the minimax over
    the literals' weights (tests/reference/linear_radius.py): ≈ 0.7960 for the decoupled pair
    pulled apart (x₁ up, x₂ down), ≈ 1.1764 on the spiral."""
    task = held_out(name, "spiral" if name == "spiral" else None)
    star, _ = linear_radius(np.array(A), [0, 0], [0.2, 0.2], *literals, 0.01 * np.arange(1, int(horizon * 100) + 1))
    r = falsify(task, seed=0)
    assert star * (1 - 1e-3) <= r["delta_upper"] <= 1.05 * star, (r["delta_upper"], star)
    c = r["counterexample"]
    # at the violation both disjuncts fail at the binding time
    k = int(round(c["binding"]["time"] / r["dt"]))
    assert all(v[k] < 0 for v in c["predicates"].values())


def _duffing(X):
    x, v = X[:, 0], X[:, 1]
    return np.stack([v, -x - 0.1 * v - x**3 - x - 0.5 * v], axis=1)


def _vdp(X):
    x, v = X[:, 0], X[:, 1]
    return np.stack([v, 2.0 * (1 - x**2) * v - x - x - 2.5 * v], axis=1)


# the tasks' robustness on the 0.01 s grid, written out by hand (sample k is t = 0.01 k)
def _duffing_rho(S):
    """F[3,5] (x² + v² ≤ 0.09) ∧ G[0,5] (x² ≤ 1)."""
    x, v = S[..., 0], S[..., 1]
    return np.minimum((0.09 - x**2 - v**2)[:, 300:501].max(axis=1), (1 - x**2)[:, :501].min(axis=1))


def _swing_rho(S):
    """G[1,6] (x ≤ 0.7 ∧ x ≥ −0.7) ∧ G[0,6] (v² ≤ 1)."""
    x, v = S[..., 0], S[..., 1]
    return np.minimum(np.minimum(0.7 - x, x + 0.7)[:, 100:601].min(axis=1), (1 - v**2)[:, :601].min(axis=1))


def _vdp_rho(S):
    """G[0,6] (x² + v² ≤ 1) ∧ F[3,6] (x² + v² ≤ 0.09)."""
    x, v = S[..., 0], S[..., 1]
    return np.minimum((1 - x**2 - v**2)[:, :601].min(axis=1), (0.09 - x**2 - v**2)[:, 300:601].max(axis=1))


def _vdp_or_rho(S):
    """G[0,5] (x ≤ 0.8 ∨ v ≤ 0.8)."""
    x, v = S[..., 0], S[..., 1]
    return np.maximum(0.8 - x, 0.8 - v)[:, :501].min(axis=1)


NONLINEAR = {  # spec: (model, f, ρ, X₀ lo, hi, horizon)
    "duffing": ("duffing", _duffing, _duffing_rho, [0.4, -0.1], [0.6, 0.1], 5.0),
    "duffing_swing": ("duffing", _duffing, _swing_rho, [0.2, -0.2], [0.4, 0.2], 6.0),
    "vanderpol": ("vanderpol", _vdp, _vdp_rho, [-0.3, -0.3], [0.3, 0.3], 6.0),
    "vanderpol_or": ("vanderpol", _vdp, _vdp_or_rho, [-0.3, -0.3], [0.3, 0.3], 5.0),
}


@pytest.mark.slow  # a full falsifier search plus an independent reference search (~1 s idle)
@pytest.mark.parametrize("name", [pytest.param("duffing_swing", marks=pytest.mark.slow), "vanderpol_or"])
def test_nonlinear_counterexamples_replay_in_an_independent_integrator(name):
    """Duffing and Van der Pol counterexamples, replayed by the reference's own RK4 with the
    task's robustness written out by hand, violate the task; the closed loops agree with the
    models' kernels."""
    model, f, rho, lo, hi, H = NONLINEAR[name]
    task = held_out(name, model)
    X = np.random.default_rng(0).uniform(-1, 1, (7, 2))
    np.testing.assert_allclose(task.kernels.f_cl(X), f(X), rtol=1e-14, atol=1e-14)
    r = falsify(task, seed=0, evaluations=1000)
    c = r["counterexample"]
    assert r["dt"] == 0.01 and c["method"] == "optimal_control"
    x0 = np.array([list(c["x0"].values())])
    assert np.all(x0 >= lo) and np.all(x0 <= hi)
    S = rk4(f, x0, np.array(c["disturbance"])[None], r["dt"])
    assert rho(S)[0] == pytest.approx(c["robustness"], abs=1e-9) and rho(S)[0] < 0


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(NONLINEAR))
def test_nonlinear_tasks_never_far_above_an_independent_falsifier(name):
    """δ_upper ≤ 1.1 × the best violation of tests/reference/falsify_ref.py (constant directions,
    a piecewise-constant evolution on the sphere), which shares no code with stlc."""
    model, f, rho, lo, hi, H = NONLINEAR[name]
    ref = falsify_reference(f, rho, lo, hi, H, 0.01, 4.0)
    r = falsify(held_out(name, model), seed=0)
    assert ref["best"] is not None
    assert r["delta_upper"] <= 1.1 * ref["best"], (r["delta_upper"], ref)


@pytest.mark.slow  # a falsifier run on a refined grid (dt = 0.001, ~2 s idle)
def test_empty_window_is_aligned():
    """G[4.005,4.009] has no sample on t_k = 0.01k; on the aligned grid (dt = 0.001) the
    falsifier finds the exact radius δ* = (0.3 − 0.1e^{−4.009})/(1 − e^{−4.009}) (d ≡ δ, x₀ = 0.1)."""
    task = held_out("window")
    star = (0.3 - 0.1 * math.exp(-4.009)) / (1 - math.exp(-4.009))
    r = falsify(task, seed=0, dt=0.01, evaluations=150)
    assert r["dt"] == pytest.approx(0.001) and r["dt_requested"] == 0.01
    assert r["delta_upper"] == pytest.approx(star, rel=1e-3)
    assert 4.005 - 1e-9 <= r["counterexample"]["binding"]["time"] <= 4.009 + 1e-9


# ------------------------------------------------------------------ budgets and reproducibility


def test_same_seed_same_result_under_any_time_cap(scalar):
    """Deterministic in evaluations: two time caps above what the search needs give the same
    JSON apart from the elapsed time and the cap itself (every stage runs on this task)."""
    a = falsify(scalar, seed=3, budget_s=60.0)
    b = falsify(scalar, seed=3, budget_s=600.0)
    assert set(a["evaluations_by_stage"]) == {"nominal", "optimal_control", "greedy", "piecewise"}
    assert a["stopped"] == b["stopped"] == "converged"
    assert a["delta_upper"] == b["delta_upper"] and a["evaluations"] == b["evaluations"]
    scrub = lambda r: {k: v for k, v in r.items() if k not in ("elapsed_s", "budget_s")}  # noqa: E731
    assert json.dumps(scrub(a), sort_keys=True) == json.dumps(scrub(b), sort_keys=True)


def test_budgets_stop_the_search_and_say_so(scalar):
    r = falsify(scalar, seed=0, evaluations=120)
    assert r["stopped"] == "evaluations" and r["evaluations"] <= 120
    t = falsify(load_task(SPEC.format(T=2), model_from_text(SCALAR)), seed=1, budget_s=0.05)
    assert t["stopped"] == "budget"
    if t["delta_upper"] is not None:
        assert t["delta_upper"] >= exact_radius(2.0) * (1 - 1e-6)
    for bad in (0, -5, 2.5, True):
        with pytest.raises(Exception):
            falsify(scalar, evaluations=bad)


def test_nothing_up_to_the_cap():
    task = load_task("predicate mu = 10 - x >= 0\ninitial x in [0, 0.5]\nspec = G[0,1] mu\n",
                     model_from_text(SCALAR))
    r = falsify(task, seed=0, cap=1.0)
    assert r["delta_upper"] is None and r["counterexample"] is None and r["cap"] == 1.0
    assert r["stopped"] == "converged"


def test_nominal_violation_is_delta_zero():
    task = load_task("predicate mu = 0.2 - x >= 0\ninitial x in [0, 0.5]\nspec = G[0,1] mu\n",
                     model_from_text(SCALAR))
    r = falsify(task, seed=0)
    assert r["delta_upper"] == 0.0 and r["counterexample"]["method"] == "nominal"
    assert r["counterexample"]["x0"]["x"] > 0.2 and r["counterexample"]["binding"]["time"] == 0.0


def test_cli_falsify(tmp_path, capsys):
    (tmp_path / "m.yaml").write_text(SCALAR)
    (tmp_path / "s.stl").write_text(SPEC.format(T=1))
    spec, model, out = str(tmp_path / "s.stl"), str(tmp_path / "m.yaml"), str(tmp_path / "f.json")
    assert main(["falsify", spec, "--model", model, "--evaluations", "3000", "--json", out]) == 0
    doc = json.loads((tmp_path / "f.json").read_text())["falsification"]
    assert doc["delta_upper"] == pytest.approx(exact_radius(1.0), rel=1e-3)
    assert "a violating disturbance exists at ‖d‖ = 1.29" in capsys.readouterr().out
    assert main(["falsify", spec, "--model", model, "--evaluations", "3000", "--certified", "2"]) == 1
    assert "the claim δ = 2 does NOT hold" in capsys.readouterr().out
    assert main(["falsify", spec, "--model", model, "--evaluations", "3000", "--certified", "1"]) == 0
    assert "the claim δ = 1 held against this search" in capsys.readouterr().out


@pytest.mark.slow
def test_segway_default_budget_finds_0_3632():
    """The default evaluation budget finds the Segway's known violation (0.3632), converged,
    whatever the time cap (above what it needs)."""
    seg = load_task("examples/segway.stl")
    a = falsify(seg, seed=0, dt=0.01)
    b = falsify(seg, seed=0, dt=0.01, budget_s=1000.0)
    assert a["stopped"] == "converged" and a["delta_upper"] <= 0.3632
    assert a["delta_upper"] == b["delta_upper"] and a["evaluations"] == b["evaluations"]
    m = a["methods"]
    assert m["optimal_control"] is not None and m["greedy"] is not None
    assert m["optimal_control"] < 0.7 * m["greedy"]
