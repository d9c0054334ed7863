"""Monte Carlo validation (stlc.validate.montecarlo) and ``stlc simulate``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from stlc.cli import main
from stlc.model.schema import model_from_text
from stlc.results import clopper_pearson_upper
from stlc.task import load_task
from stlc.validate import sample_set, validate

SCALAR = "name: scalar\nstates:\n  - {name: x, min: -5, max: 5}\ndynamics:\n  x: -x\n"
SCALAR_SPEC = "predicate mu = 1 - x >= 0\ninitial x in [0, 0.5]\nspec = G[0,1] mu\n"
EXACT = (1 - 0.5 * math.exp(-1)) / (1 - math.exp(-1))  # the scalar task's rejectable radius
KEYS = ("trials", "satisfied", "min_robustness", "violation_upper95", "left_domain", "delta",
        "disturbances", "histogram", "trajectories", "state_names", "dt", "horizon", "integrator",
        "seed", "blew_up", "violations", "intersample_margin", "initial_set")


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
    assert sum(r["histogram"]["counts"]) == 40 - r["blew_up"]
    assert len(r["histogram"]["edges"]) == len(r["histogram"]["counts"]) + 1
    assert r["violation_upper95"] == clopper_pearson_upper(40 - r["satisfied"], 40)
    labels = [t["label"] for t in r["trajectories"]]
    assert labels[0] == "worst" and "nominal" in labels and len(labels) == 5
    worst = r["trajectories"][0]
    assert worst["robustness"] == r["min_robustness"]  # the re-simulated worst trial matches
    assert len(worst["times"]) <= 400 and len(worst["states"][0]) == 4
    assert set(worst["predicates"]) == {"mu1", "mu2"}
    assert r["intersample_margin"] > 0 and r["dt"] == 0.01 and r["horizon"] == 2.0
    json.dumps(r, allow_nan=False)


def test_chunking_bit_for_bit(segway):
    a = validate(segway, delta=0.6, trials=50, seed=11, chunk=1000)
    b = validate(segway, delta=0.6, trials=50, seed=11, chunk=7)
    assert json.dumps(a, allow_nan=False) == json.dumps(b, allow_nan=False)
    c = validate(segway, delta=0.6, trials=50, seed=12, chunk=7)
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
