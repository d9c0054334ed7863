"""Monte Carlo validation (stlc.validate.montecarlo) and ``stlc simulate``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from stlc.cli import main
from stlc.model.schema import model_from_text
from stlc.errors import UsageError
from stlc.numerics.disturbances import DRAWS_VERSION
from stlc.results import clopper_pearson_upper
from stlc.spec.fragments import classify
from stlc.task import load_task
from stlc.validate import sample_set, validate

SCALAR = "name: scalar\nstates:\n  - {name: x, min: -5, max: 5}\ndynamics:\n  x: -x\n"
SCALAR_SPEC = "predicate mu = 1 - x >= 0\ninitial x in [0, 0.5]\nspec = G[0,1] mu\n"
EXACT = (1 - 0.5 * math.exp(-1)) / (1 - math.exp(-1))  # the scalar task's rejectable radius
KEYS = ("trials", "satisfied", "min_robustness", "violation_upper95", "left_domain", "delta",
        "disturbances", "histogram", "trajectories", "state_names", "dt", "horizon", "integrator",
        "seed", "blew_up", "violations", "intersample_margin", "initial_set", "left_domain_count",
        "in_domain_violations", "conjuncts", "draws_version", "dt_requested")
MODELS = Path(__file__).resolve().parent / "data" / "models"


@pytest.fixture(scope="module")
def scalar():
    return load_task(SCALAR_SPEC, model_from_text(SCALAR))


@pytest.fixture(scope="module")
def segway():
    return load_task("examples/segway.stl")


def test_clopper_pearson_known_values():
    from scipy.special import bdtr  # the binomial CDF, P[Bin(n, p) <= k]

    assert clopper_pearson_upper(0, 1000) == pytest.approx(0.002991, abs=5e-7)
    assert clopper_pearson_upper(0, 1000) == pytest.approx(1 - 0.05 ** (1 / 1000), rel=1e-9)
    assert clopper_pearson_upper(10, 10) == 1.0
    for k, n in ((3, 100), (38, 1000)):
        p = clopper_pearson_upper(k, n)
        assert bdtr(k, n, p) == pytest.approx(0.05, abs=1e-9)


@pytest.mark.slow  # a fresh interpreter imports stlc and runs the segway (~1.5 s idle)
def test_no_scipy_stats_import(tmp_path):
    """Monte Carlo (and its Clopper–Pearson bound) never imports scipy.stats (~1 s of imports)."""
    import subprocess
    import sys

    code = ("import sys\nfrom stlc.task import load_task\nfrom stlc.validate import validate\n"
            "validate(load_task('examples/segway.stl'), delta=0.2, trials=8, keep=2)\n"
            "assert 'scipy.stats' not in sys.modules, 'scipy.stats was imported'\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       cwd=str(Path(__file__).resolve().parent.parent))
    assert p.returncode == 0, p.stderr


def test_keys_and_consistency(segway):
    r = validate(segway, delta=0.5, trials=40, seed=3)
    for k in KEYS:
        assert k in r
    assert r["trials"] == 40 and 0 <= r["satisfied"] <= 40
    assert sum(r["disturbances"].values()) == 40
    assert set(r["disturbances"]) == {"constant", "piecewise", "smooth", "adversarial"}
    # every trial is exactly one of: satisfied, left the domain, violated inside the domain
    assert r["satisfied"] + r["left_domain_count"] + r["in_domain_violations"] == 40
    assert r["left_domain"] == r["left_domain_count"] / 40
    assert r["violated"] == 40 - r["satisfied"]
    in_domain = 40 - r["left_domain_count"]
    assert sum(r["histogram"]["counts"]) == in_domain - r["blew_up"]
    assert len(r["histogram"]["edges"]) == len(r["histogram"]["counts"]) + 1
    assert r["violation_upper95"] == clopper_pearson_upper(40 - r["satisfied"], 40)
    assert r["draws_version"] == DRAWS_VERSION
    # one entry per top-level conjunct, in the certificate's order
    assert [c["formula"] for c in r["conjuncts"]] == [c.text for c in classify(segway.spec.formula)]
    assert min(c["min_robustness"] for c in r["conjuncts"]) == r["min_robustness"]
    for c in r["conjuncts"]:
        assert c["satisfied"] >= r["satisfied"] and sum(c["histogram"]["counts"]) == in_domain
    labels = [t["label"] for t in r["trajectories"]]
    assert labels[0] == "worst" and "nominal" in labels and len(labels) == 5
    worst = r["trajectories"][0]
    assert worst["robustness"] == r["min_robustness"]  # the re-simulated worst trial matches
    assert len(worst["times"]) <= 400 and len(worst["states"][0]) == 4
    assert set(worst["predicates"]) == {"mu1", "mu2"}
    assert r["intersample_margin"] > 0 and r["dt"] == 0.01 and r["horizon"] == 2.0
    json.dumps(r, allow_nan=False)


def test_nominal_is_the_undisturbed_run_from_the_worst_x0(segway):
    """The ``nominal`` trajectory starts where the worst trial starts and has no disturbance."""
    from stlc.numerics.simulate import simulate

    r = validate(segway, delta=0.6, trials=30, seed=5, keep=3)
    worst, nominal = r["trajectories"][0], r["trajectories"][1]
    assert nominal["label"] == "nominal" and nominal["x0"] == worst["x0"] and nominal["trial"] is None
    x0 = np.array([list(worst["x0"].values())])
    res = simulate(segway.kernels.f_cl, x0, 2.0, 0.01, record="full")
    keep = [int(round(t / 0.01)) for t in nominal["times"]]
    np.testing.assert_array_equal(np.array(nominal["states"]), res.states[0][keep])
    assert nominal["states"] != worst["states"]


def test_representatives_are_one_batch(segway, monkeypatch):
    import stlc.validate.montecarlo as mc

    calls = []
    real = mc._sim("rk4")

    def counting(*a, **k):
        calls.append(np.shape(a[1])[0])
        return real(*a, **k)

    monkeypatch.setattr(mc, "_sim", lambda name: counting)
    r = validate(segway, delta=0.3, trials=20, seed=1, family="constant", keep=5)
    assert calls == [20, 5] and len(r["trajectories"]) == 5


def test_chunking_bit_for_bit(segway):
    a = validate(segway, delta=0.6, trials=26, seed=11, chunk=1000)
    b = validate(segway, delta=0.6, trials=26, seed=11, chunk=7)
    assert a["disturbances"]["adversarial"] == 6 and a["violated"] > 0
    assert json.dumps(a, allow_nan=False) == json.dumps(b, allow_nan=False)
    c = validate(segway, delta=0.6, trials=26, seed=12, chunk=13)
    assert c["min_robustness"] != a["min_robustness"]


def test_robustness_against_closed_form(scalar):
    """Constant family on ẋ = −x + d: x(t) = d + (x₀ − d)e^{−t}, ρ = min_k (1 − x(t_k))."""
    from stlc.numerics.disturbances import ConstantDisturbance

    n, seed, delta = 30, 4, 1.5
    r = validate(scalar, delta=delta, trials=n, seed=seed, family="constant", keep=0)
    x0 = sample_set((np.array([0.0]), np.array([0.5])), n, seed=seed)[:, 0]
    d = ConstantDisturbance(delta, seed=seed).bind(np.arange(n), 1, 0.0, 1.0)(0.0)[:, 0]
    t = 0.01 * np.arange(101)
    rho = np.min(1 - (d[:, None] + (x0 - d)[:, None] * np.exp(-t)[None]), axis=1)
    assert r["min_robustness"] == pytest.approx(rho.min(), abs=1e-8)
    assert r["satisfied"] == int(np.sum(rho > 0))
    for v in r["violations"]:
        assert v["robustness"] == pytest.approx(rho[v["trial"]], abs=1e-8)


def test_below_and_above_exact_radius(scalar):
    lo = validate(scalar, delta=0.8 * EXACT, trials=200, seed=0, family="adversarial")
    assert lo["satisfied"] == 200 and lo["min_robustness"] > 0
    hi = validate(scalar, delta=1.2 * EXACT, trials=200, seed=0, family="adversarial")
    assert hi["satisfied"] < 200 and hi["min_robustness"] < 0
    assert hi["violations"] and hi["violations"][0]["family"] == "adversarial"


def test_per_conjunct_robustness_against_closed_form(scalar):
    """ẋ = −x + d, d constant: x(t) = d + (x₀ − d)e^{−t}; ρ(F[0,1] x ≤ 0.2) = max_k (0.2 − x_k)
    and ρ(G[0,1] x ≤ 1) = min_k (1 − x_k), reported separately; the aggregate is their min."""
    from stlc.numerics.disturbances import ConstantDisturbance

    task = load_task("predicate near = 0.2 - x >= 0\npredicate low = 1 - x >= 0\n"
                     "initial x in [0, 0.5]\nspec = F[0,1] near & G[0,1] low\n", model_from_text(SCALAR))
    n, seed, delta = 40, 2, 0.9
    r = validate(task, delta=delta, trials=n, seed=seed, family="constant", keep=0)
    x0 = sample_set((np.array([0.0]), np.array([0.5])), n, seed=seed)[:, 0]
    d = ConstantDisturbance(delta, seed=seed).bind(np.arange(n), 1, 0.0, 1.0)(0.0)[:, 0]
    t = 0.01 * np.arange(101)
    x = d[:, None] + (x0 - d)[:, None] * np.exp(-t)[None]
    rho_f, rho_g = np.max(0.2 - x, axis=1), np.min(1 - x, axis=1)
    f, g = r["conjuncts"]
    assert (f["formula"], g["formula"]) == ("F[0, 1] near", "G[0, 1] low")
    assert f["min_robustness"] == pytest.approx(rho_f.min(), abs=1e-8)
    assert g["min_robustness"] == pytest.approx(rho_g.min(), abs=1e-8)
    assert f["satisfied"] == int(np.sum(rho_f > 0)) and g["satisfied"] == int(np.sum(rho_g > 0))
    assert r["min_robustness"] == pytest.approx(min(rho_f.min(), rho_g.min()), abs=1e-8)
    assert r["satisfied"] == int(np.sum((rho_f > 0) & (rho_g > 0)))
    # the G conjunct's margin is not the aggregate's (the aggregate is dominated by F here)
    assert g["min_robustness"] > r["min_robustness"] + 0.1


def test_trials_that_leave_the_domain_are_not_satisfied():
    """ẋ = 1 on the domain [−1, 1]: from x₀ > 0 the run leaves X (x(1) = x₀ + 1 > 1) while the
    spec G[0,1] (x ≤ 10) holds all along.  Those trials are counted as having left the domain,
    never as satisfied, and they are not in-domain violations either."""
    model = model_from_text("name: drift\nstates:\n  - {name: x, min: -1, max: 1}\ndynamics:\n  x: 1\n")
    task = load_task("predicate p = 10 - x >= 0\ninitial x in [-1, 0.5]\nspec = G[0,1] p\n", model)
    r = validate(task, delta=0.0, trials=60, seed=4, family="constant", keep=2)
    x0 = sample_set((np.array([-1.0]), np.array([0.5])), 60, seed=4)[:, 0]
    out = int(np.sum(x0 > 0))
    assert 10 < out < 50
    assert r["left_domain_count"] == out and r["left_domain"] == out / 60
    assert r["satisfied"] == 60 - out and r["in_domain_violations"] == 0
    assert r["conjuncts"][0]["satisfied"] == 60 - out
    assert r["violation_upper95"] == clopper_pearson_upper(out, 60)
    assert r["violations"] and all(v["left_domain"] for v in r["violations"])
    assert sum(r["histogram"]["counts"]) == 60 - out   # the histogram is of in-domain trials


@pytest.mark.slow
def test_adversarial_family_finds_violations_above_the_radius(segway):
    """The falsifier breaks the Segway task at ‖d‖ = 0.3632; the optimal-control family, from
    random x₀, finds in-domain violations at δ = 0.5 within 200 trials, and none at δ = 0.2
    (below the certified 0.2057)."""
    hi = validate(segway, delta=0.5, trials=200, seed=0, family="adversarial", keep=1)
    assert hi["in_domain_violations"] > 0 and hi["min_robustness"] < 0
    lo = validate(segway, delta=0.2, trials=200, seed=0, family="adversarial", keep=0)
    assert lo["in_domain_violations"] == 0 and lo["satisfied"] == 200


@pytest.mark.slow  # Monte Carlo on a grid refined to dt = 0.001 (~2.5 s idle)
def test_empty_window_is_aligned_not_scored_infinite():
    """G[4.005,4.009] holds no sample of t_k = 0.01k; the grid is refined to dt = 0.001 so the
    window is scored.  ẋ = −x + d, d ≡ δ: x(4.009) = e^{−4.009}x₀ + δ(1 − e^{−4.009}) with
    x₀ ≤ 0.1, so the radius is δ* = (0.3 − 0.1e^{−4.009})/(1 − e^{−4.009}) ≈ 0.30369."""
    task = load_task(str(MODELS / "window.stl"), str(MODELS / "window.yaml"))
    star = (0.3 - 0.1 * math.exp(-4.009)) / (1 - math.exp(-4.009))
    hi = validate(task, delta=1.2 * star, trials=6, seed=0, family="adversarial", keep=0, dt=0.01)
    assert hi["dt"] == pytest.approx(0.001) and hi["dt_requested"] == 0.01
    assert hi["min_robustness"] is not None and hi["min_robustness"] < 0 and hi["in_domain_violations"] > 0
    lo = validate(task, delta=0.9 * star, trials=6, seed=0, family="adversarial", keep=0, dt=0.01)
    assert lo["satisfied"] == 6 and 0 < lo["min_robustness"] < 0.1


def test_unalignable_window_is_refused():
    task = load_task("predicate p = 1 - x >= 0\ninitial x in [0, 0.5]\nspec = G[0.0012345, 1] p\n",
                     model_from_text(SCALAR))
    with pytest.raises(UsageError) as err:
        validate(task, delta=0.1, trials=4, dt=0.01)
    msg = err.value.render()
    assert "window end" in msg and "--dt" in msg


def test_blow_up_is_a_violation_never_scored(tmp_path):
    model = model_from_text("name: boom\nstates:\n  - {name: x, min: -10, max: 10}\ndynamics:\n  x: x^2\n")
    task = load_task("predicate p = 1000 - x >= 0\ninitial x in [1, 2]\nspec = G[0,3] p\n", model)
    r = validate(task, delta=0.0, trials=5, seed=0, family="constant")
    assert r["blew_up"] == 5 and r["satisfied"] == 0 and r["min_robustness"] is None
    assert all(v["robustness"] is None and v["blew_up"] for v in r["violations"])
    assert r["left_domain"] == 1.0 and r["violation_upper95"] == 1.0


def test_custom_initial_set(scalar):
    from stlc.task import Box

    box = Box(("x",), np.array([0.0]), np.array([0.5]))
    r = validate(scalar, delta=0.1, trials=30, seed=0, initial=(box, lambda X: X[:, 0] >= 0.4), keep=2)
    assert all(v >= 0.4 for t in r["trajectories"] if t["label"] == "worst" for v in t["x0"].values())
    assert r["initial_set"]["constraints"]


def test_cli_simulate(tmp_path, capsys):
    (tmp_path / "m.yaml").write_text(SCALAR)
    (tmp_path / "s.stl").write_text(SCALAR_SPEC)
    spec, model, out = str(tmp_path / "s.stl"), str(tmp_path / "m.yaml"), str(tmp_path / "o.json")
    assert main(["simulate", spec, "--model", model, "--delta", "0.5", "--trials", "50", "--json", out]) == 0
    doc = json.loads((tmp_path / "o.json").read_text())
    assert doc["validation"]["trials"] == 50 and doc["validation"]["satisfied"] == 50
    assert "satisfied        50/50" in capsys.readouterr().out
    assert main(["simulate", spec, "--model", model, "--delta", "2", "--trials", "20",
                 "--family", "adversarial"]) == 1
    # without --delta: at the certified δ, which is sound (below the exact radius) and survives
    capsys.readouterr()
    assert main(["simulate", spec, "--model", model, "--trials", "40", "--json", out]) == 0
    delta = json.loads((tmp_path / "o.json").read_text())["validation"]["delta"]
    assert 0 < delta <= EXACT
