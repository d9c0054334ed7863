"""Code generation: generated kernels against sympy, finite differences, a naive IR evaluator,
and the emitted standalone module."""

from __future__ import annotations

import hashlib
import importlib.util
import linecache
import math
from pathlib import Path

import numpy as np
import pytest
import sympy
from hypothesis import given, settings
from hypothesis import strategies as st

from stlc.errors import SpecError, StlcError
from stlc.model import load_model
from stlc.spec import ir, parse_spec
from stlc.symbolic import compile_kernels, finite_difference_jacobian, from_sympy, to_sympy
from stlc.symbolic.emit import closed_loop_sympy
from stlc.symbolic.expr import make_symbols

DATA = Path(__file__).parent / "data"
BUILTINS = ["segway", "single_integrator", "double_integrator", "inverted_pendulum", "segway_molnar"]


# --------------------------------------------------------------------------- a naive reference


_F = {"abs": np.abs, "sqrt": np.sqrt, "exp": np.exp, "log": np.log, "sin": np.sin, "cos": np.cos,
      "tan": np.tan, "tanh": np.tanh, "atan2": np.arctan2}


def ir_eval(e: ir.Expr, env: dict[str, np.ndarray]) -> np.ndarray:
    """Obviously-correct IR evaluation (explicit stack), the reference for the fast paths."""
    vals: dict[int, np.ndarray] = {}
    stack = [(e, False)]
    while stack:
        node, done = stack.pop()
        kids = ir.expr_children(node)
        if not done and kids:
            stack.append((node, True))
            stack.extend((k, False) for k in kids)
            continue
        a = [vals[id(k)] for k in kids]
        if isinstance(node, ir.Num):
            r = np.float64(node.value)
        elif isinstance(node, ir.Var):
            r = env[node.name]
        elif isinstance(node, ir.Neg):
            r = -a[0]
        elif isinstance(node, ir.BinOp):
            r = {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide, "^": np.power}[node.op](a[0], a[1])
        elif node.fn == "norm":
            r = np.sqrt(sum(x * x for x in a))
        elif node.fn == "min":
            r = a[0]
            for x in a[1:]:
                r = np.minimum(r, x)
        elif node.fn == "max":
            r = a[0]
            for x in a[1:]:
                r = np.maximum(r, x)
        else:
            r = _F[node.fn](*a)
        vals[id(node)] = r
    return vals[id(e)]


def random_points(model, n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(model.lo, model.hi, size=(n, model.n))


def central_fd(f, X, h=1e-6):
    """J[:, i, j] = (f(X + h e_j) - f(X - h e_j))_i / 2h, with f: (N, n) -> (N, m) or (N,)."""
    cols = []
    for j in range(X.shape[1]):
        E = np.zeros_like(X)
        E[:, j] = h
        cols.append((f(X + E) - f(X - E)) / (2 * h))
    return np.stack(cols, axis=-1)


def away_from_kinks(model, X, margin=1e-4):
    """Rows where no saturated input is within ``margin`` of a bound (FD is meaningless there)."""
    keep = np.ones(len(X), dtype=bool)
    env = dict(zip(model.state_names, X.T))
    env.update(model.parameter_values)
    for u in model.inputs:
        if not u.saturated:
            continue
        k = ir_eval(dict(model.controller.law)[u.name], env) * np.ones(len(X))
        for b in (u.lo, u.hi):
            if b is not None:
                keep &= np.abs(k - b) > margin
    return X[keep]


# --------------------------------------------------------------------------- IR <-> sympy


names = ["a", "b", "c"]
leaf = st.one_of(st.sampled_from(names).map(ir.Var),
                 st.floats(-3, 3, allow_nan=False).map(lambda v: ir.Num(round(v, 3))))


def _node(children):
    bin_ = st.tuples(st.sampled_from(["+", "-", "*"]), children, children).map(lambda t: ir.BinOp(*t))
    un = st.tuples(st.sampled_from(["sin", "cos", "tanh", "abs", "exp"]), children).map(
        lambda t: ir.Call(t[0], (t[1],)))
    div = st.tuples(children, children).map(
        lambda t: ir.BinOp("/", t[0], ir.BinOp("+", ir.Num(4.0), ir.BinOp("^", t[1], ir.Num(2.0)))))
    mm = st.tuples(st.sampled_from(["min", "max", "norm"]), st.lists(children, min_size=1, max_size=3)).map(
        lambda t: ir.Call(t[0], tuple(t[1])))
    return st.one_of(bin_, un, div, mm, children.map(ir.mk_neg))


exprs = st.recursive(leaf, _node, max_leaves=12)


@settings(deadline=None, max_examples=60)
@given(exprs)
def test_ir_sympy_round_trip(e):
    syms = make_symbols(names)
    s = to_sympy(e, syms)
    back = from_sympy(s)
    rng = np.random.default_rng(0)
    env = {n: rng.uniform(-2, 2, 16) for n in names}
    want = ir_eval(e, env) * np.ones(16)
    got = ir_eval(back, env) * np.ones(16)
    with np.errstate(all="ignore"):
        ok = np.isfinite(want) & (np.abs(want) < 1e12)
    np.testing.assert_allclose(got[ok], want[ok], rtol=1e-9, atol=1e-9)


def test_from_sympy_shapes():
    x, y = sympy.symbols("x y", real=True)
    assert from_sympy(1 / x) == ir.BinOp("/", ir.Num(1.0), ir.Var("x"))
    assert from_sympy(sympy.sqrt(x)) == ir.Call("sqrt", (ir.Var("x"),))
    assert from_sympy(x - y) == ir.BinOp("-", ir.Var("x"), ir.Var("y"))
    from stlc.symbolic import NotRepresentable

    with pytest.raises(NotRepresentable):
        from_sympy(sympy.sign(x))


# --------------------------------------------------------------------------- closed loop


@pytest.mark.parametrize("name", BUILTINS)
def test_f_cl_matches_sympy(name):
    m = load_model(name)
    k = compile_kernels(m, None)
    exprs = closed_loop_sympy(m)
    syms = make_symbols(m.state_names)
    X = random_points(m, 6, seed=1)
    got = k.f_cl(X)
    assert got.shape == X.shape
    for row, g in zip(X, got):
        subs = {syms[s]: sympy.Float(float(v), 30) for s, v in zip(m.state_names, row)}
        want = [float(e.subs(subs).evalf(20)) for e in exprs]
        np.testing.assert_allclose(g, want, rtol=1e-11, atol=1e-12)


@pytest.mark.parametrize("name", BUILTINS)
def test_jacobian_matches_central_differences(name):
    m = load_model(name)
    k = compile_kernels(m, None)
    X = away_from_kinks(m, random_points(m, 200, seed=2))
    assert len(X) > 100
    J = k.jac_f_cl(X)
    assert J.shape == (len(X), m.n, m.n)
    Jfd = central_fd(k.f_cl, X)
    np.testing.assert_allclose(J, Jfd, rtol=1e-6, atol=1e-6)


def test_saturation_is_active_and_jacobian_follows_branch():
    m = load_model("double_integrator")  # u = clip(-(p + sqrt3 v), -1, 1)
    k = compile_kernels(m, None)
    X = np.array([[0.9, 0.9], [0.1, 0.1], [-0.9, -0.9]])
    F = k.f_cl(X)
    np.testing.assert_allclose(F[:, 1], [-1.0, -(0.1 + math.sqrt(3) * 0.1), 1.0])
    J = k.jac_f_cl(X)
    np.testing.assert_allclose(J[[0, 2], 1, :], 0.0)            # saturated: du/dx = 0
    np.testing.assert_allclose(J[1, 1, :], [-1.0, -math.sqrt(3)])  # unsaturated branch
    # exactly at the kink the unsaturated side is used, consistently
    xk = np.array([[1.0 - math.sqrt(3) * 0.0, 0.0]])              # p + sqrt3 v = 1 -> u = -1
    np.testing.assert_allclose(k.jac_f_cl(xk)[0, 1, :], [-1.0, -math.sqrt(3)])
    assert [s.input for s in k.saturation] == ["u"]


@pytest.mark.parametrize("name", BUILTINS)
def test_ir_forms_match_kernels(name):
    m = load_model(name)
    k = compile_kernels(m, None)
    assert k.f_cl_expr is not None and k.jac_f_cl_expr is not None
    X = away_from_kinks(m, random_points(m, 50, seed=4))
    env = dict(zip(m.state_names, X.T))
    # the slope variables: 1 on the unsaturated branch, as the generated code does
    for s in k.saturation:
        kv = ir_eval(s.law, {**env, **m.parameter_values}) * np.ones(len(X))
        env[s.var] = ((kv >= (s.lo if s.lo is not None else -np.inf))
                      & (kv <= (s.hi if s.hi is not None else np.inf))).astype(float)
    F = np.stack([ir_eval(e, env) * np.ones(len(X)) for e in k.f_cl_expr], axis=1)
    np.testing.assert_allclose(F, k.f_cl(X), rtol=1e-10, atol=1e-12)
    J = np.stack([np.stack([ir_eval(e, env) * np.ones(len(X)) for e in row], axis=1)
                  for row in k.jac_f_cl_expr], axis=1)
    np.testing.assert_allclose(J, k.jac_f_cl(X), rtol=1e-10, atol=1e-12)


# --------------------------------------------------------------------------- predicates


SEGWAY_SPEC = """model segway
predicate mu1 = 0.25 - norm(x, v, theta, dtheta) >= 0
predicate mu2 = 10*(0.3^2 - theta^2) - 2*theta*dtheta >= 0
alpha mu2 = 2*h + h^3
initial norm(x, v) <= 0.1
spec = F[0,2] mu1 & G[0,2] mu2 & G[0,1] (u <= 3) & G[0,1] (x >= -0.9)
"""


def test_predicates_alpha_initial_segway():
    m = load_model("segway")
    spec = parse_spec(SEGWAY_SPEC, m.signature())
    k = compile_kernels(m, spec)
    assert [p.name for p in k.predicates] == ["mu1", "mu2", "p1", "p2"]
    assert [p.generated for p in k.predicates] == [False, False, True, True]
    X = random_points(m, 300, seed=5)
    env = dict(zip(m.state_names, X.T))
    for p in k.predicates:
        h = p.h(X)
        assert h.shape == (len(X),)
        # h against the reference evaluation of the predicate expression (u through the law)
        env_u = dict(env, u=ir_eval(dict(m.controller.law)["u"], env))
        np.testing.assert_allclose(h, ir_eval(p.pred.expr, env_u) * np.ones(len(X)), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(p.grad_h(X), central_fd(p.h, X), rtol=1e-6, atol=1e-7)
        assert k.for_pred(p.pred) is p
    hs = np.linspace(-1, 1, 7)
    np.testing.assert_allclose(k.predicate("mu1").alpha(hs), hs)
    np.testing.assert_allclose(k.predicate("mu2").alpha(hs), 2 * hs + hs**3)
    np.testing.assert_allclose(k.predicate("mu2").alpha(hs.reshape(7, 1)), (2 * hs + hs**3).reshape(7, 1))
    (init,) = k.initial
    np.testing.assert_allclose(init.g(X), 0.1 - np.hypot(X[:, 0], X[:, 1]))


def test_predicate_through_saturated_input():
    m = load_model("double_integrator")
    spec = parse_spec("spec = G[0,1] (u >= -0.5)\n", m.signature())
    k = compile_kernels(m, spec)
    (p,) = k.predicates
    X = away_from_kinks(m, random_points(m, 300, seed=6))
    np.testing.assert_allclose(p.grad_h(X), central_fd(p.h, X), rtol=1e-6, atol=1e-7)
    u = np.clip(-(X[:, 0] + math.sqrt(3) * X[:, 1]), -1, 1)
    np.testing.assert_allclose(p.h(X), u + 0.5, rtol=1e-12)
    assert p.grad_h_expr is None  # depends on the saturation branch


def test_generated_names_skip_taken():
    m = load_model("single_integrator")
    spec = parse_spec("predicate p1 = x1 >= 0\nspec = G[0,1] p1 & F[0,1] (x2 >= 0.5) & F[0,1] (x2 >= 0.5)\n",
                      m.signature())
    k = compile_kernels(m, spec)
    assert [p.name for p in k.predicates] == ["p1", "p2"]


def test_alpha_auto_uses_linear_default():
    m = load_model("single_integrator")
    spec = parse_spec("predicate near = 0.5 - norm(x1 - g1, x2 - g2) >= 0\nalpha near = auto\n"
                      "spec = G[0,1] near\n", m.signature())
    k = compile_kernels(m, spec)
    p = k.predicate("near")
    assert p.alpha_auto
    np.testing.assert_allclose(p.alpha(np.array([0.3, -0.2])), [0.3, -0.2])


def test_predicate_with_unknown_name_is_a_spec_error():
    m = load_model("single_integrator")
    spec = ir.Spec(
        formula=ir.Pred(ir.BinOp("-", ir.Var("speed"), ir.Num(0.0))))
    with pytest.raises(SpecError, match="speed"):
        compile_kernels(m, spec)


# --------------------------------------------------------------------------- Python models


def test_python_model_kernels():
    m_user = load_model(f"{DATA / 'pymodel.py'}:PENDULUM")
    m_fd = load_model(f"{DATA / 'pymodel.py'}:PENDULUM_NO_JAC")
    spec = ir.Spec(formula=ir.Always(0.0, 1.0, ir.Pred(ir.BinOp("-", ir.Num(0.3), ir.Var("theta")), name="mu")),
                   predicates=(("mu", ir.Pred(ir.BinOp("-", ir.Num(0.3), ir.Var("theta")), name="mu")),))
    ku = compile_kernels(m_user, spec)
    kf = compile_kernels(m_fd, spec)
    assert (ku.jacobian_source, kf.jacobian_source) == ("user", "finite-difference")
    assert ku.f_cl_expr is None
    X = random_points(m_user, 100, seed=7)
    np.testing.assert_allclose(kf.jac_f_cl(X), ku.jac_f_cl(X), rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(ku.predicate("mu").grad_h(X), np.tile([-1.0, 0.0], (100, 1)))


def test_finite_difference_jacobian_on_polynomial():
    f = lambda X: np.stack([X[:, 0] ** 3, X[:, 0] * X[:, 1]], axis=1)  # noqa: E731
    X = np.array([[2.0, -1.0], [0.5, 3.0]])
    J = finite_difference_jacobian(f)(X)
    want = np.array([[[12.0, 0.0], [-1.0, 2.0]], [[0.75, 0.0], [3.0, 0.5]]])
    np.testing.assert_allclose(J, want, rtol=1e-8)


# --------------------------------------------------------------------------- the source text


def test_source_is_kept_hashed_and_in_linecache():
    m = load_model("segway")
    k = compile_kernels(m, parse_spec(SEGWAY_SPEC, m.signature()))
    assert hashlib.sha256(k.source.encode()).hexdigest() == k.sha256
    assert linecache.getlines(k.filename) == k.source.splitlines(True)
    assert k.f_cl.__code__.co_filename == k.filename
    # the namespace holds numpy and our functions only
    g = k.f_cl.__globals__
    assert g["numpy"] is np
    assert {key for key in g if not callable(g[key]) or key == "numpy"} <= {
        "numpy", "__builtins__", "__name__", "__doc__", "STATES", "PREDICATES"}
    # deterministic: the same inputs give the same text
    assert compile_kernels(m, parse_spec(SEGWAY_SPEC, m.signature())).sha256 == k.sha256
    with pytest.raises(ValueError, match="shape"):
        k.f_cl(np.zeros((3, 2)))


def _import(path: Path):
    spec = importlib.util.spec_from_file_location(f"gen_{path.stem}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_standalone_module_via_cli(tmp_path, capsys):
    from stlc.cli import main

    spec_file = tmp_path / "task.stl"
    spec_file.write_text(SEGWAY_SPEC)
    out = tmp_path / "kernels.py"
    assert main(["compile", str(spec_file), "-o", str(out)]) == 0
    text = out.read_text()
    head = text.split('"""')[1]
    # no user text in the source: neither the spec's file name nor the model's name, so the
    # kernel (and its hash) is the same for the same model and predicates wherever they live
    assert "stlc version: " in head and "task.stl" not in text and "segway" not in text
    assert str(tmp_path) not in text
    mod = _import(out)
    m = load_model("segway")
    k = compile_kernels(m, parse_spec(SEGWAY_SPEC, m.signature()))
    X = random_points(m, 64, seed=8)
    np.testing.assert_array_equal(mod.f_cl(X), k.f_cl(X))
    np.testing.assert_array_equal(mod.jac_f_cl(X), k.jac_f_cl(X))
    for p in ("mu1", "mu2", "p1", "p2"):
        np.testing.assert_array_equal(getattr(mod, f"h_{p}")(X), k.predicate(p).h(X))
        np.testing.assert_array_equal(getattr(mod, f"grad_h_{p}")(X), k.predicate(p).grad_h(X))
        np.testing.assert_array_equal(getattr(mod, f"alpha_{p}")(X[:, 0]), k.predicate(p).alpha(X[:, 0]))
    assert mod.STATES == ("x", "v", "theta", "dtheta")
    assert mod.PREDICATES == ("mu1", "mu2", "p1", "p2")
    # only numpy is imported by the module
    imports = [ln for ln in text.splitlines() if ln.startswith(("import ", "from "))]
    assert imports == ["import numpy"]
    # stdout form
    assert main(["compile", str(spec_file), "--model", "segway"]) == 0
    assert capsys.readouterr().out == text


def test_compile_cli_rejects_python_model(tmp_path, capsys):
    from stlc.cli import main

    spec_file = tmp_path / "t.stl"
    spec_file.write_text("spec = G[0,1] (theta <= 0.3)\n")
    rc = main(["compile", str(spec_file), "--model", f"{DATA / 'pymodel.py'}:PENDULUM"])
    assert rc == 2
    assert "Python model" in capsys.readouterr().err


def test_state_names_that_are_not_python_identifiers_are_renamed():
    from stlc.model import model_from_text

    m = model_from_text("name: odd\nstates:\n  - {name: lambda_, min: -1, max: 1}\n"
                        "  - {name: X, min: -1, max: 1}\n  - {name: numpy, min: -1, max: 1}\n"
                        "dynamics:\n  lambda_: -X\n  X: -numpy\n  numpy: -lambda_\n")
    k = compile_kernels(m, None)
    X = np.array([[1.0, 2.0, 3.0]])
    np.testing.assert_allclose(k.f_cl(X), [[-2.0, -3.0, -1.0]])
