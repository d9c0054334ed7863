"""Models: YAML schema, controllers (LQR against closed forms and the issue's Segway values),
Python models and entry points, and the corpus of malformed model files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from stlc.errors import ModelError
from stlc.model import builtin_names, load_model, model_from_text
from stlc.model import controllers as C
from stlc.model import registry

DATA = Path(__file__).parent / "data"
BAD = DATA / "bad_models"
BUILTINS = ["segway", "single_integrator", "double_integrator", "inverted_pendulum", "segway_molnar"]


# --------------------------------------------------------------------------- built-ins


def test_builtins_listed():
    assert set(BUILTINS) <= set(builtin_names())


@pytest.mark.parametrize("name", BUILTINS)
def test_builtin_loads_and_is_locally_stable(name):
    m = load_model(name)
    assert m.name == name
    assert m.source, "each model file names its source"
    assert np.all(m.lo < m.hi)
    c = m.controller
    assert c.eigenvalues is not None
    assert max(z.real for z in c.eigenvalues) < 0
    P = c.matrix("P")
    assert P is not None and np.allclose(P, P.T)
    assert np.linalg.eigvalsh(P).min() > 0
    Acl = c.matrix("A_cl")
    # P is a Lyapunov matrix of the linearised closed loop: A_cl' P + P A_cl < 0
    assert np.linalg.eigvalsh(Acl.T @ P + P @ Acl).max() < 0
    kinds = m.kinds()
    assert all(kinds[s] == "state" for s in m.state_names)
    assert all(kinds[u] == "input" for u in m.input_names)


def test_segway_lqr_matches_issue():
    m = load_model("segway")
    K = m.controller.matrix("K")
    assert K.shape == (1, 4)
    np.testing.assert_allclose(K[0], [-1.0, -13.825, -18.565, -6.676], atol=6e-4)
    eig = sorted(m.controller.eigenvalues, key=lambda z: (z.real, z.imag))
    expected = sorted([-4.89, -2.20 + 0.42j, -2.20 - 0.42j, -0.157], key=lambda z: (z.real, z.imag))
    for got, want in zip(eig, expected):
        assert abs(got - want) < 6e-3


def test_segway_riccati_and_gain_consistent():
    c = load_model("segway").controller
    A, B, Q, R, P, K = (c.matrix(k) for k in ("A", "B", "Q", "R", "P", "K"))
    residual = A.T @ P + P @ A - P @ B @ np.linalg.solve(R, B.T @ P) + Q
    assert np.abs(residual).max() < 1e-8
    np.testing.assert_allclose(K, np.linalg.solve(R, B.T @ P), rtol=1e-10)
    # sign convention: the law is u = -K x
    law = dict(c.law)["u"]
    from stlc.symbolic.expr import evaluate_at

    x = {"x": 0.1, "v": -0.2, "theta": 0.05, "dtheta": 0.3}
    assert math.isclose(evaluate_at([law], x)[0], -(K @ np.array(list(x.values())))[0], rel_tol=1e-12)


def test_double_integrator_lqr_closed_form():
    # Q = I, R = 1: P = [[sqrt3, 1], [1, sqrt3]], K = [1, sqrt3]
    c = load_model("double_integrator").controller
    np.testing.assert_allclose(c.matrix("K"), [[1.0, math.sqrt(3.0)]], rtol=1e-9)
    np.testing.assert_allclose(c.matrix("P"), [[math.sqrt(3), 1.0], [1.0, math.sqrt(3)]], rtol=1e-9)


def test_inverted_pendulum_linearisation():
    c = load_model("inverted_pendulum").controller
    np.testing.assert_allclose(c.matrix("A"), [[0.0, 1.0], [9.81, -0.1]], rtol=1e-12)
    np.testing.assert_allclose(c.matrix("B"), [[0.0], [1.0]], rtol=1e-12)


def test_single_integrator_expression_controller():
    m = load_model("single_integrator")
    c = m.controller
    assert c.type == "expression"
    assert dict(c.equilibrium) == {"x1": 0.75, "x2": 0.75, "u1": 0.0, "u2": 0.0}
    np.testing.assert_allclose(c.matrix("A_cl"), -4 * np.eye(2))
    np.testing.assert_allclose(c.matrix("P"), np.eye(2) / 8)
    assert [(u.lo, u.hi) for u in m.inputs] == [(-0.5, 0.5), (-0.5, 0.5)]
    assert c.P_kind == "lyapunov"


def test_segway_molnar_matches_lagrangian_form():
    """The explicit [v̇, θ̈] in the YAML equals D(θ)⁻¹ (B u - H) computed with numpy."""
    m = load_model("segway_molnar")
    p = m.parameter_values
    from stlc.symbolic.expr import evaluate_at

    rng = np.random.default_rng(3)
    for _ in range(5):
        x, v, th, dth, u = rng.uniform(-1, 1, 5)
        mL = p["m"] * p["L"]
        D = np.array([[p["m0"], mL * np.cos(th)], [mL * np.cos(th), p["J0"]]])
        H = np.array([-mL * np.sin(th) * dth**2 + p["bt"] * (v - p["R"] * dth) / p["R"],
                      -p["m"] * p["g"] * p["L"] * np.sin(th) - p["bt"] * (v - p["R"] * dth)])
        Bv = np.array([p["Km"] / p["R"], -p["Km"]])
        want = np.linalg.solve(D, Bv * u - H)
        got = evaluate_at([e for _, e in m.dynamics], {"x": x, "v": v, "theta": th, "dtheta": dth, "u": u}, p)
        np.testing.assert_allclose(got, [v, want[0], dth, want[1]], rtol=1e-12, atol=1e-12)


def test_autonomous_model():
    m = model_from_text("name: decay\nstates:\n  - {name: x1, min: -1, max: 1}\ndynamics:\n  x1: -x1\n")
    assert m.controller.type == "none"
    assert m.controller.eigenvalues == (-1 + 0j,)
    np.testing.assert_allclose(m.controller.matrix("P"), [[0.5]])


def test_linear_controller_and_numeric_strings():
    text = """
name: lin
states:
  - {name: p, min: -1, max: 1e0}
  - {name: v, min: -1, max: 1}
inputs:
  - {name: u, min: -2}
dynamics:
  p: v
  v: u
controller:
  type: linear
  K: [2, 3]
"""
    m = model_from_text(text)
    assert m.states[0].hi == 1.0
    assert m.inputs[0].lo == -2.0 and m.inputs[0].hi is None
    np.testing.assert_allclose(m.controller.matrix("K"), [[2.0, 3.0]])
    assert sorted(np.round(np.array(m.controller.eigenvalues).real, 9)) == [-2.0, -1.0]


# --------------------------------------------------------------------------- controllers (unit)


def test_lqr_rejects_unstabilisable_pair():
    A = np.array([[1.0, 0.0], [0.0, -1.0]])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(ModelError, match="not stabilisable"):
        C.lqr(A, B, np.eye(2), np.eye(1), where="m.yaml: controller")
    # a stable uncontrollable mode is fine
    K, P, eig = C.lqr(np.array([[-1.0, 0.0], [0.0, 1.0]]), B, np.eye(2), np.eye(1), where="w")
    assert np.all(eig.real < 0)


def test_uncontrollable_modes_pbh():
    A = np.diag([2.0, 3.0])
    assert C.uncontrollable_modes(A, np.array([[1.0], [1.0]])) == []
    assert C.uncontrollable_modes(A, np.array([[1.0], [0.0]])) == [3.0 + 0j]


def test_saturation_helpers():
    u = np.array([-3.0, -1.0, 0.0, 1.0, 3.0])
    np.testing.assert_array_equal(C.clip(u, -1.0, 1.0), [-1, -1, 0, 1, 1])
    # kinks: the unsaturated side (slope 1)
    np.testing.assert_array_equal(C.saturation_slope(u, -1.0, 1.0), [0, 1, 1, 1, 0])
    np.testing.assert_array_equal(C.saturation_slope(u, None, 1.0), [1, 1, 1, 1, 0])


def test_linear_law_ir():
    from stlc.symbolic.expr import evaluate_at

    K = np.array([[1.5, -2.0], [0.0, 4.0]])
    laws = C.linear_law(K, ["a", "b"], [0.5, 0.0], [1.0, 0.0])
    got = evaluate_at(laws, {"a": 0.2, "b": -0.3})
    want = np.array([1.0, 0.0]) - K @ (np.array([0.2, -0.3]) - [0.5, 0.0])
    np.testing.assert_allclose(got, want, rtol=1e-12)


# --------------------------------------------------------------------------- Python models


@pytest.mark.parametrize("attr,source", [("PENDULUM", "user"), ("PENDULUM_NO_JAC", "finite-difference"),
                                         ("make_pendulum", "user"), ("PENDULUM_DICT", "user")])
def test_python_model(attr, source):
    m = load_model(f"{DATA / 'pymodel.py'}:{attr}")
    assert m.kind == "python"
    assert m.jacobian_source == source
    assert m.state_names == ("theta", "omega")
    np.testing.assert_allclose(m.lo, [-0.5, -2.0])
    X = np.array([[0.1, 0.2], [-0.3, 1.0]])
    np.testing.assert_allclose(m.python.f_cl(X)[:, 0], X[:, 1])


def test_entry_point(monkeypatch):
    class EP:
        name = "ep_pendulum"
        value = "pymodel:PENDULUM"

        def load(self):
            import importlib.util

            spec = importlib.util.spec_from_file_location("_ep_pymodel", DATA / "pymodel.py")
            mod = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(mod)
            return mod.PENDULUM

    class EPYaml:
        name = "ep_yaml"
        value = "x"

        def load(self):
            return str(registry._resources.data_dir("models").joinpath("double_integrator.yaml"))

    monkeypatch.setattr(registry, "_entry_points", lambda: {"ep_pendulum": EP(), "ep_yaml": EPYaml()})
    m = load_model("ep_pendulum")
    assert m.origin == "entry-point:ep_pendulum" and m.jacobian_source == "user"
    assert load_model("ep_yaml").name == "double_integrator"
    with pytest.raises(ModelError, match="unknown model 'ep_pendulun'") as ei:
        load_model("ep_pendulun")
    assert "ep_pendulum" in ei.value.render()


def test_unknown_builtin_did_you_mean():
    with pytest.raises(ModelError) as ei:
        load_model("segwya")
    assert "did you mean 'segway'" in ei.value.render()


# --------------------------------------------------------------------------- malformed corpus


def _bad_cases():
    cases = []
    for f in sorted(BAD.iterdir()):
        first = f.read_text(encoding="utf-8").splitlines()[0]
        expect = first.split("expect:", 1)[1].strip().strip('"')
        target = f"{f}:MODEL" if f.suffix == ".py" else str(f)
        cases.append(pytest.param(target, expect, id=f.name))
    cases.append(pytest.param(str(BAD / "does_not_exist.py") + ":MODEL", "does not exist", id="missing.py"))
    cases.append(pytest.param(str(BAD / "does_not_exist.yaml"), "does not exist", id="missing.yaml"))
    cases.append(pytest.param(f"{DATA / 'pymodel.py'}:PENDULUMM", "did you mean 'PENDULUM'", id="py-name"))
    cases.append(pytest.param(str(DATA / "pymodel.py"), "name the model object", id="py-no-name"))
    return cases


def test_corpus_is_large_enough():
    assert len(list(BAD.iterdir())) > 15


@pytest.mark.parametrize("target,expect", _bad_cases())
def test_bad_model_load_model(target, expect):
    with pytest.raises(ModelError) as ei:
        load_model(target)
    assert expect in ei.value.render()


@pytest.mark.parametrize("target,expect", _bad_cases())
def test_bad_model_cli_exit_2(target, expect, capsys):
    from stlc.cli import main

    rc = main(["models", "show", target])
    out, err = capsys.readouterr()
    assert rc == 2
    assert expect in err
    assert "Traceback" not in err and "Traceback" not in out
    assert "error:" in err


def test_expression_error_points_at_column():
    text = "name: m\nstates:\n  - {name: x, min: -1, max: 1}\ndynamics:\n  x: \"-x + sin(y)\"\n"
    with pytest.raises(ModelError) as ei:
        model_from_text(text, source="m.yaml")
    e = ei.value
    assert e.span is not None and (e.span.source, e.span.line) == ("m.yaml", 5)
    # the column of 'y' in the file: `  x: "-x + sin(y)"` -> 'y' is column 16
    assert e.span.column == 16
    assert "dynamics.x" in e.render()


# --------------------------------------------------------------------------- CLI


def test_cli_models_list_and_show(capsys):
    from stlc.cli import main

    assert main(["models"]) == 0
    out = capsys.readouterr().out
    for n in BUILTINS:
        assert n in out
    assert main(["models", "show", "segway"]) == 0
    out = capsys.readouterr().out
    for word in ("theta", "[-0.4, 0.4]", "dtheta/dt", "-13.825", "-4.89294", "Riccati"):
        assert word in out


# --------------------------------------------------------------------------- units


BUILTIN_UNITS = {
    "segway": ({"x": "m", "v": "m/s", "theta": "rad", "dtheta": "rad/s"}, {"u": None}),
    "segway_molnar": ({"x": "m", "v": "m/s", "theta": "rad", "dtheta": "rad/s"}, {"u": "V"}),
    "inverted_pendulum": ({"theta": "rad", "omega": "rad/s"}, {"u": "N m"}),
    "double_integrator": ({"p": "m", "v": "m/s"}, {"u": "N"}),
    "single_integrator": ({"x1": None, "x2": None}, {"u1": None, "u2": None}),
}


@pytest.mark.parametrize("name", BUILTINS)
def test_builtin_units(name):
    m = load_model(name)
    states, inputs = BUILTIN_UNITS[name]
    assert {s.name: s.unit for s in m.states} == states
    assert {u.name: u.unit for u in m.inputs} == inputs


def test_units_in_yaml_and_certificate_summary():
    from stlc.pipeline import model_summary

    text = """
name: cart
states:
  - {name: p, min: -1, max: 1, unit: m}
  - {name: v, min: -2, max: 2}
inputs:
  - {name: u, min: -5, max: 5, unit: "N"}
dynamics:
  p: v
  v: u
controller: {type: linear, K: [1, 2]}
"""
    m = model_from_text(text)
    assert [s.unit for s in m.states] == ["m", None]
    assert m.inputs[0].unit == "N"
    summary = model_summary(m)
    assert summary["states"] == [{"name": "p", "min": -1.0, "max": 1.0, "unit": "m"},
                                 {"name": "v", "min": -2.0, "max": 2.0, "unit": None}]
    assert summary["inputs"] == [{"name": "u", "min": -5.0, "max": 5.0, "unit": "N"}]


@pytest.mark.parametrize("unit,expect", [
    ('"a\\tb"', "one short line"),
    ("'" + "x" * 40 + "'", "at most 32 characters"),
    ("[m]", "expected a string"),
])
def test_bad_units(unit, expect):
    text = f"name: m\nstates:\n  - {{name: x, min: -1, max: 1, unit: {unit}}}\ndynamics:\n  x: -x\n"
    with pytest.raises(ModelError) as ei:
        model_from_text(text, source="m.yaml")
    assert expect in ei.value.render()
    assert "states[0].unit" in ei.value.render()


def test_python_model_units():
    from stlc.model import python_model

    f = lambda X: -X  # noqa: E731
    m = python_model({"states": [{"name": "a", "min": -1, "max": 1, "unit": "rad"}, ("b", -1, 1, "rad/s"),
                                 ("c", -1, 1)], "f_cl": f}, origin="t")
    assert [s.unit for s in m.states] == ["rad", "rad/s", None]
    m = python_model({"states": ["a", "b"], "bounds": [(-1, 1), (-1, 1)], "units": ["m", None], "f_cl": f},
                     origin="t")
    assert [s.unit for s in m.states] == ["m", None]
    with pytest.raises(ModelError, match="one unit"):
        python_model({"states": ["a", "b"], "bounds": [(-1, 1), (-1, 1)], "units": ["m"], "f_cl": f}, origin="t")
    with pytest.raises(ModelError, match="states\\[0\\].unit"):
        python_model({"states": [("a", -1, 1, 3)], "f_cl": f}, origin="t")


# --------------------------------------------------------------------------- pd controller


def _segway_with(controller: str) -> str:
    from stlc import _resources

    text = _resources.read_text("models", "segway.yaml")
    head = text[: text.index("controller:")]
    return head + controller


def _same_controller(a, b):
    """Same law (IR), same K, same closed loop and eigenvalues, same Lyapunov/Riccati P."""
    assert a.controller.law == b.controller.law
    np.testing.assert_array_equal(a.controller.matrix("K"), b.controller.matrix("K"))
    np.testing.assert_array_equal(a.controller.matrix("A_cl"), b.controller.matrix("A_cl"))
    ea = sorted(a.controller.eigenvalues, key=lambda z: (z.real, z.imag))
    eb = sorted(b.controller.eigenvalues, key=lambda z: (z.real, z.imag))
    np.testing.assert_allclose(ea, eb, rtol=0, atol=0)
    np.testing.assert_array_equal(a.controller.matrix("P"), b.controller.matrix("P"))
    assert a.controller.equilibrium == b.controller.equilibrium


def test_pd_equals_linear_on_the_segway():
    """The Segway's LQR gain written as PD (positions x, θ; velocities v, θ̇) and as linear K."""
    K = load_model("segway").controller.matrix("K")[0]
    kx, kv, kth, kdth = (float(k) for k in K)   # repr() round-trips through YAML exactly
    pd = model_from_text(_segway_with(
        f"controller:\n  type: pd\n  position: [x, theta]\n  velocity: [v, dtheta]\n"
        f"  Kp: [{kx!r}, {kth!r}]\n  Kd: [{kv!r}, {kdth!r}]\n"))
    lin = model_from_text(_segway_with(f"controller:\n  type: linear\n  K: [{kx!r}, {kv!r}, {kth!r}, {kdth!r}]\n"))
    assert pd.controller.type == "pd" and lin.controller.type == "linear"
    _same_controller(pd, lin)
    assert pd.controller.position == ("x", "theta") and pd.controller.velocity == ("v", "dtheta")
    np.testing.assert_array_equal(pd.controller.matrix("Kp"), [[kx, kth]])
    np.testing.assert_array_equal(pd.controller.matrix("Kd"), [[kv, kdth]])
    # and the same closed loop as the LQR model it was copied from (eigenvalues of the issue)
    np.testing.assert_allclose(sorted(np.real(pd.controller.eigenvalues)),
                               sorted(np.real(load_model("segway").controller.eigenvalues)), atol=1e-9)
    assert pd.controller.note == ""          # d x/dt = v and d theta/dt = dtheta: a true PD


TWO_AXES = """
name: two_axes
states:
  - {name: p1, min: -1, max: 1, unit: m}
  - {name: p2, min: -1, max: 1, unit: m}
  - {name: v1, min: -1, max: 1, unit: m/s}
  - {name: v2, min: -1, max: 1, unit: m/s}
inputs:
  - {name: u1, min: -3, max: 3}
  - {name: u2}
dynamics:
  p1: v1
  p2: v2
  v1: u1 - 0.2*v1
  v2: u2 + 0.5*p1
"""


def test_pd_equals_linear_two_inputs_with_set_point():
    """Two inputs, full gain matrices, a set point off the origin (u_eq ≠ 0 to hold it)."""
    eq = "  equilibrium: {p1: 0.5, p2: -0.25, u2: -0.25}\n"
    Kp, Kd = [[4.0, 0.5], [0.0, 9.0]], [[2.0, 0.0], [0.25, 6.0]]
    pd = model_from_text(TWO_AXES + f"controller:\n  type: pd\n  position: [p1, p2]\n  velocity: [v1, v2]\n"
                         f"  Kp: {Kp}\n  Kd: {Kd}\n" + eq)
    K = np.zeros((2, 4))
    K[:, [0, 1]] = Kp
    K[:, [2, 3]] = Kd
    lin = model_from_text(TWO_AXES + f"controller:\n  type: linear\n  K: {K.tolist()}\n" + eq)
    _same_controller(pd, lin)
    # the law at a state, by hand: u = u_eq - Kp (p - p_eq) - Kd (v - v_eq)
    from stlc.symbolic.expr import evaluate_at

    x = {"p1": 0.1, "p2": 0.2, "v1": -0.3, "v2": 0.4}
    want = np.array([0.0, -0.25]) - np.array(Kp) @ (np.array([0.1, 0.2]) - [0.5, -0.25]) \
        - np.array(Kd) @ np.array([-0.3, 0.4])
    np.testing.assert_allclose(evaluate_at([e for _, e in pd.controller.law], x), want, rtol=1e-12)
    assert pd.controller.note == ""          # d p_j/dt = v_j for both axes


def test_pd_note_when_velocity_is_not_the_rate():
    text = TWO_AXES.replace("p1: v1", "p1: 2*v1") + (
        "controller:\n  type: pd\n  position: [p1, p2]\n  velocity: [v1, v2]\n"
        "  Kp: [[1, 0], [0, 1]]\n  Kd: [[1, 0], [0, 1]]\n")
    m = model_from_text(text)
    assert "dp1/dt is not v1" in m.controller.note
    assert "dp2/dt" not in m.controller.note


def test_pd_in_models_show(capsys, tmp_path):
    from stlc.cli import main

    f = tmp_path / "two.yaml"
    f.write_text(TWO_AXES + "controller:\n  type: pd\n  position: [p1, p2]\n  velocity: [v1, v2]\n"
                 "  Kp: [[4, 0.5], [0, 9]]\n  Kd: [[2, 0], [0.25, 6]]\n")
    assert main(["models", "show", str(f)]) == 0
    out = capsys.readouterr().out
    assert "controller: pd" in out
    assert "p = (p1, p2), v = (v1, v2)" in out
    assert "Kp =\n    [  4  0.5]\n    [  0    9]" in out
    assert "Kd =\n    [   2     0]\n    [0.25     6]" in out


@pytest.mark.parametrize("word", sorted(__import__("stlc.model.schema", fromlist=["x"]).SPEC_WORDS))
def test_spec_formula_words_cannot_name_a_state(word):
    """Each reserved formula word is refused as a model name; in a spec it is an operator."""
    from stlc.errors import SpecError
    from stlc.spec import Signature, parse_spec

    with pytest.raises(ModelError, match=f"'{word}' is reserved"):
        model_from_text(f"name: m\nstates:\n  - {{name: '{word}', min: -1, max: 1}}\ndynamics:\n  '{word}': 0\n")
    with pytest.raises(SpecError):          # a predicate could not start with it
        parse_spec(f"predicate p = {word} >= 0\nspec = G[0,1] p\n", Signature.free())
