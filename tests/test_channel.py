"""Disturbance channels: ``ẋ = f_cl(x) + B_d d`` with ``‖d‖_p ≤ δ`` (stlc/numerics/channel.py).

* the channel's sound helpers against slow, obviously-correct references (vertex enumeration of
  the ∞-ball, numpy's norms), and the default's fast path bit for bit;
* the model key: a YAML and a Python channel load; bad keys are exit 2 with a location;
* certification: ẋ = −x in the plane with d on x₂ only — the x₁ task is limited only by x₂
  leaving the domain X (the predicate never binds), the x₂ task gives the full-state radius;
  an ∞-norm case against its exact radius; B_d = 0 proves every δ; the fallback δ/‖B_d‖ is stated
  as an assumption;
* the default channel (no key) changes nothing: simulation and Monte Carlo bit for bit;
* Monte Carlo at the certified δ (adversarial and mixed) finds no violation, and the falsifier's
  δ_upper is above the certified δ.
"""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from stlc.certify import CertifyOptions, certify_task
from stlc.errors import ModelError
from stlc.model import python_model
from stlc.model.schema import model_from_text
from stlc.numerics.channel import Channel, identity_channel
from stlc.numerics.disturbances import (ConstantDisturbance, MixedDisturbance, PiecewiseDisturbance,
                                        SmoothDisturbance, in_norm_ball)
from stlc.numerics.simulate import simulate
from stlc.task import load_task
from stlc.validate import falsify
from stlc.validate.montecarlo import validate

ROOT = Path(__file__).resolve().parent.parent

PLANE = """name: plane
states:
  - {name: x1, min: -2, max: 2}
  - {name: x2, min: -2, max: 2}
dynamics: {x1: "-x1", x2: "-x2"}
"""


def _plane(channel: str = "") -> str:
    return PLANE + (f"disturbance: {channel}\n" if channel else "")


def _task(spec: str, model_text: str, name: str = "plane.yaml"):
    return load_task(spec, model_from_text(model_text, source=name))


def _linearised(task) -> float | None:
    r = certify_task(task, CertifyOptions(methods=("linearised",), paving=False))
    return r.delta


SPEC_X1 = "predicate p = 1 - x1 >= 0\ninitial x1 in [-0.5, 0.5]\ninitial x2 in [-0.5, 0.5]\nspec = G[0,1] p\n"
SPEC_X2 = SPEC_X1.replace("1 - x1", "1 - x2")


# --------------------------------------------------------------------------- the helpers


def _support_reference(B: np.ndarray, v: np.ndarray, norm: str) -> float:
    """max over the unit p-ball of v·B d: for ∞ the maximum of a linear function over the box is
    at a vertex (enumerate them all); for 2 it is ‖Bᵀv‖₂ (Cauchy–Schwarz, attained)."""
    g = B.T @ v
    if norm == "2":
        return float(np.linalg.norm(g))
    return max(float(g @ np.array(s)) for s in itertools.product((-1.0, 1.0), repeat=B.shape[1]))


def _gain_reference(B: np.ndarray, norm: str) -> float:
    if norm == "2":
        return float(np.linalg.norm(B, 2))
    return max(float(np.linalg.norm(B @ np.array(s))) for s in itertools.product((-1.0, 1.0), repeat=B.shape[1]))


@pytest.mark.parametrize("norm", ["2", "inf"])
def test_support_and_gain_bound_their_references(norm):
    rng = np.random.default_rng(3)
    for _ in range(20):
        n, m = rng.integers(1, 5), rng.integers(1, 4)
        B = rng.normal(size=(n, m))
        ch = Channel(tuple(map(tuple, B)), norm)
        V = rng.normal(size=(6, n))
        got = ch.support(V)
        ref = np.array([_support_reference(B, v, norm) for v in V])
        assert np.all(got >= ref) and np.allclose(got, ref, rtol=1e-12, atol=1e-300)
        # magnitudes: an upper bound for every V with |V| ≤ M, attained by no worse than |V|=M
        M = np.abs(V) + 0.1
        up = ch.support_of_magnitudes(M)
        for _ in range(5):
            W = M * rng.uniform(-1, 1, size=M.shape)
            assert np.all(ch.support(W) <= up)
        g = ch.gain()
        gref = _gain_reference(B, norm)
        assert g >= gref
        if norm == "2" or m == 1:
            assert g <= gref * (1 + 1e-9)      # exact for the 2-norm and one column


def test_default_fast_path_is_the_old_code_and_apply_is_the_product():
    rng = np.random.default_rng(0)
    V = rng.normal(size=(50, 4))
    ch = identity_channel(4)
    assert ch.default and ch.identity and ch.gain() == 1.0
    assert np.array_equal(ch.support(V), np.sqrt(np.sum(V * V, axis=1)))
    assert ch.apply(V) is V
    B = Channel(((0.0,), (2.0,), (-1.0,)))
    D = rng.normal(size=(7, 1))
    assert np.array_equal(B.apply(D), D @ np.array([[0.0, 2.0, -1.0]]))


def test_zero_columns_give_exact_zeros():
    ch = Channel(((0.0,), (1.0,)))
    assert ch.support(np.array([[5.0, 0.0]]))[0] == 0.0
    assert ch.support_of_magnitudes(np.array([[3.0, 0.0]]))[0] == 0.0
    assert Channel(((0.0,), (0.0,))).gain() == 0.0


def test_steepest_and_projection_stay_in_the_ball():
    rng = np.random.default_rng(1)
    B = rng.normal(size=(3, 2))
    G = rng.normal(size=(40, 3))
    for norm in ("2", "inf"):
        ch = Channel(tuple(map(tuple, B)), norm)
        D = ch.steepest(G, 0.7)
        g = G @ B
        if norm == "2":
            assert np.all(np.sqrt(np.sum(D * D, axis=1)) <= 0.7)
            assert np.allclose(D, -0.7 * g / np.linalg.norm(g, axis=1)[:, None])
        else:
            assert np.all(np.abs(D) <= 0.7)
            assert np.array_equal(D, -0.7 * np.sign(g))
        # the steepest d attains −δ·support: no d of the ball pushes v·B_d d lower
        assert np.allclose(np.sum(g * D, axis=1), -0.7 * ch.support(G), rtol=1e-12)
        from stlc.numerics.disturbances import project_to_ball
        R = ch.from_unit_2ball(project_to_ball(rng.normal(size=(100, 2)), 0.7), 0.7)
        ok = (np.sqrt(np.sum(R * R, axis=1)) <= 0.7) if norm == "2" else (np.abs(R) <= 0.7).all(axis=1)
        assert ok.all()


def test_pontryagin_update_through_the_channel():
    """The PMP adversary's best response d* = argmin λᵀB_d d over the p-ball:
    −δ B_dᵀλ/‖B_dᵀλ‖₂ (2-norm), −δ sign(B_dᵀλ) (∞-norm); the default keeps the old update."""
    from stlc.validate.adversary import update_tables

    rng = np.random.default_rng(2)
    Lam = rng.normal(size=(3, 5, 2))                 # (rows, steps, n)
    delta = np.array([0.5, 0.5, 1.5])
    B = np.array([[0.3, -1.0], [2.0, 0.5]])
    g = Lam @ B                                       # B_dᵀλ per step, (3, 5, m)
    two = update_tables(np.zeros((3, 5, 2)), Lam, delta, 1.0, channel=Channel(tuple(map(tuple, B)), "2"))
    assert np.allclose(two, -delta[:, None, None] * g / np.linalg.norm(g, axis=2, keepdims=True))
    inf = update_tables(np.zeros((3, 5, 2)), Lam, delta, 1.0, channel=Channel(tuple(map(tuple, B)), "inf"))
    assert np.array_equal(inf, -delta[:, None, None] * np.sign(g))
    # a half step from the old table stays in the box
    half = update_tables(inf[:, ::-1].copy(), Lam, delta, 0.5, channel=Channel(tuple(map(tuple, B)), "inf"))
    assert np.all(np.abs(half) <= delta[:, None, None])
    assert np.array_equal(update_tables(np.zeros((3, 5, 2)), Lam, delta, 1.0),
                          update_tables(np.zeros((3, 5, 2)), Lam, delta, 1.0, channel=identity_channel(2)))


# --------------------------------------------------------------------------- the model key


def test_yaml_and_python_channels_load():
    m = model_from_text(_plane("{matrix: [[0], [1]], norm: inf}"), source="p.yaml")
    assert m.channel == Channel(((0.0,), (1.0,)), "inf") and not m.channel.default
    assert model_from_text(_plane("{matrix: [0, 1]}"), source="p.yaml").channel.matrix == ((0.0,), (1.0,))
    assert model_from_text(PLANE, source="p.yaml").channel.default
    obj = {"states": ["a", "b"], "bounds": [(-1, 1), (-1, 1)], "f_cl": lambda X: -X,
           "disturbance": {"matrix": np.array([[1.0], [0.0]]), "norm": "inf"}}
    pm = python_model(obj, origin="mod.py:M")
    assert pm.channel == Channel(((1.0,), (0.0,)), "inf")
    with pytest.raises(ModelError, match="expected 2 rows"):
        python_model({**obj, "disturbance": {"matrix": [[1.0]]}}, origin="mod.py:M")


BAD_KEYS = [
    ("{matrix: [[0], [1], [2]]}", "6:23", "expected 2 rows (one per state), got 3"),
    ("{matrix: [[0, 1], [1]]}", "6:32", "expected 2 columns (as in row 0), got 1"),
    ("{matrix: [[.nan], [1]]}", "6:25", "expected a finite number, got NaN"),
    ("{matrix: [[0], [1]], norm: 3}", "6:41", "unknown disturbance norm 3"),
    ("{matrix: [[0], [1]], nrom: 2}", "6:35", "unknown key 'nrom' in the disturbance channel"),
]


@pytest.mark.parametrize("channel,line_col,message", BAD_KEYS)
def test_bad_disturbance_keys_are_located(channel, line_col, message):
    with pytest.raises(ModelError) as ei:
        model_from_text(_plane(channel), source="bad.yaml")
    text = ei.value.render()
    first = text.splitlines()[0]
    assert first.startswith(f"bad.yaml:{line_col}: error: disturbance") and message in first
    assert "^" in text and "hint:" in text


def test_a_bad_disturbance_key_is_exit_2(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(_plane(BAD_KEYS[3][0]))
    p = subprocess.run([sys.executable, "-m", "stlc", "models", "show", str(path)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    assert p.stderr.startswith(f"{path}:6:41: error: disturbance.norm: unknown disturbance norm 3")
    assert "Traceback" not in p.stderr


# --------------------------------------------------------------------------- certification


def test_d_on_x2_only_leaves_x1_tasks_limited_by_the_domain():
    """ẋ = −x, d on x₂ only: x₁ is the nominal solution whatever d is, so 1 − x₁ ≥ 0 never binds.
    Leaving X counts as a violation (the model is trusted on X only), so the exact radius is the
    one at which x₂ = e⁻ᵗx₂(0) + (1 − e⁻ᵗ)δ reaches 2 by t = 1; the full-state radius is the one
    at which x₁ reaches 1."""
    task = _task(SPEC_X1, _plane("{matrix: [[0], [1]]}"))
    r = certify_task(task, CertifyOptions(methods=("linearised",), paving=False))
    e = math.exp(-1.0)
    domain_exit = (2.0 - 0.5 * e) / (1.0 - e)
    full_state = (1.0 - 0.5 * e) / (1.0 - e)
    assert r.delta is not None and 0.95 * domain_exit <= r.delta <= domain_exit
    assert r.delta > 2 * full_state
    assert "domain" in (r.conjuncts[0].reason or "") or "domain" in json.dumps(r.conjuncts[0].details)
    # the full-state model is limited by the predicate instead
    full = _linearised(_task(SPEC_X1, PLANE))
    assert full is not None and 0.97 * full_state <= full <= full_state


def test_theorem1_uses_the_channel_and_a_zero_rate_is_every_delta():
    """Theorem 1 with the channel: the CBF quotient (∇h·f + α(h))/‖B_dᵀ∇h‖_q.  For h = 1 − x₁ and
    B_d = [0; 1], B_dᵀ∇h = 0: under `assume invariant` the disturbance cannot move h at all, and the
    task holds for every δ.  With the faces of X as barriers (proved invariance) the faces
    x₂ = ±2 bind: ∇h·f = x₂ on x₂ = 2 (and γh = 0 there), so δ⁰ = 2 (the γ → ∞ limit)."""
    inv = SPEC_X1.replace("spec =", "assume invariant\nspec =")
    r = certify_task(_task(inv, _plane("{matrix: [[0], [1]]}")), CertifyOptions(methods=("delta0_region",)))
    assert r.unbounded and r.certified
    meth = [m for m in r.conjuncts[0].methods if m.get("method") == "delta0_region"][0]
    assert any(a["name"] == "disturbance channel" for a in meth["assumptions"])
    faces = certify_task(_task(SPEC_X1, _plane("{matrix: [[0], [1]]}")), CertifyOptions(methods=("delta0_region",)))
    assert faces.delta is not None and 0.95 * 2.0 <= faces.delta <= 2.0


def test_d_on_x2_gives_the_full_state_radius_on_x2():
    chan = _linearised(_task(SPEC_X2, _plane("{matrix: [[0], [1]]}")))
    full = _linearised(_task(SPEC_X2, PLANE))
    assert chan is not None and full is not None
    assert chan == pytest.approx(full, rel=1e-3)


def test_zero_channel_proves_every_delta():
    """B_d = 0: no disturbance reaches the state; the fallback of a method that is not
    channel-aware turns its nominal proof into 'every δ', and says so."""
    task = _task(SPEC_X1, _plane("{matrix: [[0], [0]]}"))
    r = certify_task(task, CertifyOptions(methods=("polyline",)))
    assert r.unbounded and r.certified
    meth = [m for m in r.conjuncts[0].methods if m.get("method") == "polyline"][0]
    assert any(a["name"] == "disturbance channel" and "B_d = 0" in a["detail"] for a in meth["assumptions"])


def test_fallback_divides_by_the_gain_and_says_so():
    """A method that ignores the channel is divided by ‖B_d‖_{p→2}: B_d = 2I halves the full-state
    value of the polyline tubes exactly (up to the downward rounding)."""
    full = certify_task(_task(SPEC_X2, PLANE), CertifyOptions(methods=("polyline",)))
    two = certify_task(_task(SPEC_X2, _plane("{matrix: [[2, 0], [0, 2]]}")), CertifyOptions(methods=("polyline",)))
    assert two.delta == pytest.approx(full.delta / 2.0, rel=1e-12) and two.delta <= full.delta / 2.0
    meth = [m for m in two.conjuncts[0].methods if m.get("method") == "polyline"][0]
    assert any(a["name"] == "disturbance channel" for a in meth["assumptions"])


INF_SPEC = ("predicate p = 1 - x1 - x2 >= 0\ninitial x1 in [-0.25, 0.25]\ninitial x2 in [-0.25, 0.25]\n"
            "spec = G[0,1] p\n")
#: ẋ = −x + d, |d_j| ≤ δ: x₁ + x₂ is largest for d = (δ, δ), x₁ + x₂ = e⁻ᵗ·0.5 + 2δ(1 − e⁻ᵗ)
INF_EXACT = (1.0 - 0.5 * math.exp(-1.0)) / (2.0 * (1.0 - math.exp(-1.0)))


def test_infinity_norm_matches_its_exact_radius():
    task = _task(INF_SPEC, _plane("{matrix: [[1, 0], [0, 1]], norm: inf}"))
    d = _linearised(task)
    assert d is not None and 0.97 * INF_EXACT <= d <= INF_EXACT
    # the 2-norm ball is smaller than the box: its radius is √2 times larger, never smaller
    d2 = _linearised(_task(INF_SPEC, PLANE))
    assert d2 is not None and d2 >= d


def test_infinity_norm_validation_and_falsifier_bracket_the_exact_radius():
    task = _task(INF_SPEC, _plane("{matrix: [[1, 0], [0, 1]], norm: inf}"))
    d = _linearised(task)
    for family in ("mixed", "adversarial"):
        v = validate(task, delta=d, trials=60, seed=0, family=family, keep=0)
        assert v["in_domain_violations"] == 0 and v["satisfied"] == v["trials"]
    f = falsify(task, seed=0, evaluations=3000, budget_s=None)
    assert f["delta_upper"] is not None and d < f["delta_upper"] <= INF_EXACT * 1.02
    D = np.array(f["counterexample"]["disturbance"])
    assert np.all(np.abs(D) <= f["delta_upper"])                    # the ∞-ball, not the 2-ball
    assert np.max(np.sqrt(np.sum(D * D, axis=1))) > f["delta_upper"] * 1.2   # it uses the corners
    # the report's disturbance plot shows the norm δ bounds (‖d‖∞ here), never above δ_upper
    from stlc.pipeline import model_summary
    from stlc.report.figdata import counterexample_data
    fig = counterexample_data({"model": model_summary(task.model), "falsification": f})
    assert max(v for v in fig["d_norm"] if v is not None) == pytest.approx(np.max(np.abs(D)))


# --------------------------------------------------------------------------- the default changes nothing


def test_default_channel_simulation_and_monte_carlo_are_unchanged():
    rng = np.random.default_rng(5)
    X0 = rng.uniform(-0.5, 0.5, size=(16, 2))
    f = lambda X: -X  # noqa: E731
    fam = MixedDisturbance([ConstantDisturbance(0.3, seed=1), PiecewiseDisturbance(0.3, seed=1),
                            SmoothDisturbance(0.3, seed=1)])
    a = simulate(f, X0, 1.0, 0.01, disturbance=fam)
    b = simulate(f, X0, 1.0, 0.01, disturbance=fam, channel=identity_channel(2))
    assert np.array_equal(a.states, b.states)
    assert in_norm_ball(fam, identity_channel(2)) is fam
    # a model without the key and one declaring the identity: the same Monte Carlo, bit for bit
    t0 = _task(SPEC_X2, PLANE)
    t1 = _task(SPEC_X2, _plane("{matrix: [[1, 0], [0, 1]], norm: 2}"))
    assert t0.channel.default and not t1.channel.default and t1.channel.identity
    v0 = validate(t0, delta=0.8, trials=40, seed=3, keep=0)
    v1 = validate(t1, delta=0.8, trials=40, seed=3, keep=0)
    assert v0["min_robustness"] == v1["min_robustness"] and v0["histogram"] == v1["histogram"]


def test_channel_block_of_the_certificate_and_the_view():
    from stlc.pipeline import model_summary
    from stlc.report.view import disturbance_view

    block = model_summary(model_from_text(_plane("{matrix: [[0], [1]], norm: inf}"), source="p.yaml"))
    assert block["disturbance"] == {"matrix": [[0.0], [1.0]], "norm": "inf", "default": False}
    schema = json.loads((ROOT / "stlc" / "schema" / "certificate-2.json").read_text())
    sub = {**schema["properties"]["model"], "definitions": schema["definitions"]}
    jsonschema.Draft7Validator(sub).validate(block)
    bad = {**block, "disturbance": {**block["disturbance"], "norm": "1"}}
    assert list(jsonschema.Draft7Validator(sub).iter_errors(bad))
    assert disturbance_view({"model": block})["text"] == "ẋ = f_cl(x) + B_d d, B_d = [0; 1] (2×1), ‖d‖∞ ≤ δ"
    default = model_summary(model_from_text(PLANE, source="p.yaml"))["disturbance"]
    assert default == {"matrix": [[1.0, 0.0], [0.0, 1.0]], "norm": "2", "default": True}
    assert disturbance_view({"model": {"disturbance": default}})["text"] == \
        "d enters every state (B_d = I), ‖d‖₂ ≤ δ (the default)"
    assert disturbance_view({"model": {}})["default"]          # a certificate from before channels


@pytest.mark.slow
def test_channel_is_in_the_certificate_and_its_schema(tmp_path):
    spec = tmp_path / "x2.stl"
    spec.write_text(SPEC_X2)
    model = tmp_path / "plane.yaml"
    model.write_text(_plane("{matrix: [[0], [1]], norm: inf}"))
    out = tmp_path / "c.json"
    p = subprocess.run([sys.executable, "-m", "stlc", "certify", str(spec), "--model", str(model),
                        "--json", str(out), "--cells-budget", "1"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    doc = json.loads(out.read_text())
    assert doc["model"]["disturbance"] == {"matrix": [[0.0], [1.0]], "norm": "inf", "default": False}
    schema = json.loads((ROOT / "stlc" / "schema" / "certificate-2.json").read_text())
    jsonschema.Draft7Validator(schema).validate(doc)
    assert "disturbance: ẋ = f_cl(x) + B_d d, B_d = [0; 1] (2×1), ‖d‖∞ ≤ δ" in p.stdout
    from stlc.report.view import build_view
    assert build_view(doc)["model"]["disturbance"]["text"].endswith("‖d‖∞ ≤ δ")


# --------------------------------------------------------------------------- the example


@pytest.mark.slow
def test_matched_example_is_sound():
    """examples/matched.stl: Monte Carlo (adversarial and mixed) at the certified δ finds no
    violation, and the falsifier's δ_upper lies above it."""
    task = load_task(str(ROOT / "examples" / "matched.stl"))
    assert task.channel.matrix == ((0.0,), (1.0,))
    r = certify_task(task)
    assert r.certified and r.delta is not None
    for family in ("mixed", "adversarial"):
        v = validate(task, delta=r.delta, trials=300, seed=0, family=family, keep=0)
        assert v["in_domain_violations"] == 0 and v["satisfied"] == v["trials"], family
    f = falsify(task, seed=0)
    assert f["delta_upper"] is not None and f["delta_upper"] > r.delta
