"""The paper's δ⁰ (Theorem 1 at face value) is the global minimum of the CBF quotient to a
stated tolerance: faces, edges and vertices of the domain included, the boundary value
min_{h = 0} ∇h·f/‖∇h‖ computed explicitly, and a δ⁰(γ) curve of refined values.

Reference values come from hand derivations (in the docstrings) or from plain numpy
(``tests/reference/cbf_quotient_ref.py``), never from stlc's kernels.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from reference import cbf_quotient_ref as R
from stlc.certify import CertifyOptions, certify_task
from stlc.certify import quotient as Q
from stlc.model.schema import model_from_text
from stlc.task import load_task

ROOT = Path(__file__).resolve().parent.parent
SEGWAY_PAPER = (ROOT / "examples" / "segway_paper.stl").read_text()
PAPER_ONLY = CertifyOptions(methods=("delta0_paper",))


def paper_of(task, opts: CertifyOptions = PAPER_ONLY):
    """(the δ⁰ conjunct's paper value, its delta0_paper evidence, the certificate)."""
    res = certify_task(task, opts)
    (c,) = [c for c in res.conjuncts if c.fragment == "delta0"]
    (m,) = [m for m in c.methods if m["method"] == "delta0_paper"]
    return c.paper, m["evidence"], res


def segway_task(extra: str = ""):
    return load_task(SEGWAY_PAPER + extra, None)


@pytest.fixture(scope="module")
def segway_100h():
    return paper_of(segway_task("alpha mu2 = 100*h\n"))


@pytest.fixture(scope="module")
def segway_auto():
    return paper_of(segway_task())


def _bracket_holds(ev, truth: float | None = None) -> None:
    """lower_bound ≤ value, tolerance = value − lower_bound ≤ its target; truth inside."""
    assert ev["lower_bound"] is not None and ev["tolerance"] is not None
    assert ev["lower_bound"] <= ev["value"]
    assert ev["tolerance"] == pytest.approx(ev["value"] - ev["lower_bound"], abs=1e-15)
    assert 0.0 <= ev["tolerance"] <= ev["tolerance_target"]
    assert ev["search"]["converged"] is True
    assert "branch and bound" in ev["tolerance_method"]
    if truth is not None:
        assert ev["lower_bound"] - 1e-12 <= truth <= ev["value"] + 1e-12


# --------------------------------------------------------------------------- the Segway (issue 13)


def test_segway_alpha_100h_finds_the_corner_minimum(segway_100h):
    """Issue 13: with ``alpha mu2 = 100*h`` over the paper's domain stlc reported −0.83 (a grid
    minimum); the quotient at the corner (1, 1, −0.4, 0.875), on h = 0, is −1.3052."""
    paper, ev, _ = segway_100h
    assert paper <= -1.30
    assert ev["value"] == paper and ev["refined_minimum"] == paper
    assert ev["grid_minimum"] > -0.9          # the raw grid is still what it was: fooled
    _bracket_holds(ev)
    assert ev["tolerance"] <= 3e-3


def test_segway_boundary_value_against_plain_numpy(segway_100h):
    """The boundary value, pinned at the known boundary point x_b = (1, 1, −0.4, 0.875).

    h = 10(0.3² − θ²) − 2θθ̇ = 10(0.09 − 0.16) + 0.8·0.875 = 0 at x_b, ∇h = (0, 0, −20θ − 2θ̇,
    −2θ); on h = 0 the α term vanishes, so q(x_b) = ∇h·f_cl/‖∇h‖ for every α.  f_cl is
    evaluated from the model's equations in plain numpy (tests/reference)."""
    _, ev, _ = segway_100h
    xb = np.array([1.0, 1.0, -0.4, 0.875])
    th, dth = xb[2], xb[3]
    h = 10 * (0.3 ** 2 - th ** 2) - 2 * th * dth
    assert abs(h) <= 1e-12
    grad = np.array([0.0, 0.0, -20 * th - 2 * dth, -2 * th])
    q_ref = R.quotient(grad, R.segway_f_cl(xb), h, 0.0)
    assert q_ref == pytest.approx(-1.3052, abs=5e-5)
    # the boundary value is a minimum over {h = 0}: at most the value at x_b, and within its
    # tolerance below it; here it is attained at x_b itself
    assert ev["boundary_value"] <= q_ref + 1e-9
    assert ev["boundary_value"] == pytest.approx(q_ref, abs=1e-9)
    bp = ev["boundary_point"]
    np.testing.assert_allclose([bp[k] for k in ("x", "v", "theta", "dtheta")], xb, atol=1e-9)
    assert ev["boundary_barrier"] == "mu2"
    (b,) = ev["boundary_values"]
    assert b["lower_bound"] <= ev["boundary_value"] and b["tolerance"] <= 3e-3
    # with the spec's α = 100h the value is that of the same point: q = ∇h·f/‖∇h‖ + 100h/‖∇h‖
    assert ev["value"] == pytest.approx(q_ref, abs=1e-9)


def test_segway_curve_is_refined_non_decreasing_and_capped(segway_auto):
    """δ⁰(γ) = min_{C_ω} (∇h·f + γh)/‖∇h‖ is non-decreasing in γ (h ≥ 0 on C_ω) and at most its
    boundary value (at a point of h = 0 the γ term vanishes).  The old curve held raw grid
    minima, +11 at γ = 10⁴; the refined one never exceeds −1.3052."""
    paper, ev, _ = segway_auto
    curve = ev["delta0_by_gamma"]
    gam = [g for g, _ in curve]
    val = [v for _, v in curve]
    assert gam == sorted(gam) and len(gam) == 19
    assert all(b >= a for a, b in zip(val, val[1:]))
    bv = ev["boundary_value"]
    assert bv == pytest.approx(-1.3052, abs=5e-5)
    assert max(val) <= bv
    # the reported value is the best of the sweep, at the first γ attaining it, and it is the
    # boundary value (reached from γ ≈ 21.5 on)
    assert paper == max(val) == val[gam.index(ev["gamma"])]
    assert ev["gamma"] == min(g for g, v in curve if v == max(val))
    assert paper == pytest.approx(bv, abs=1e-12)
    _bracket_holds(ev)


# --------------------------------------------------------------------------- a hand-derived vertex

OSC = """
name: osc
description: x1' = x2, x2' = -2 x1
states:
  - {name: x1, min: -1.0, max: 1.0}
  - {name: x2, min: -1.0, max: 1.0}
dynamics:
  x1: x2
  x2: -2*x1
"""
OSC_SPEC = ("predicate p = 0.37 - x1 - x2 >= 0\ninitial x1 in [-0.1, 0.1]\ninitial x2 in [-0.1, 0.1]\n"
            "spec = G[0,2] p\n")


def _osc(alpha: str = ""):
    return load_task(OSC_SPEC + alpha, model_from_text(OSC, source="osc.yaml"))


def test_hand_derived_minimum_on_a_face_and_a_vertex():
    """ẋ₁ = x₂, ẋ₂ = −2x₁ on X = [−1, 1]², h = 0.37 − x₁ − x₂ (∇h = (−1, −1), ‖∇h‖ = √2).

    √2·q(x; γ) = ∇h·f + γh = 2x₁ − x₂ + γ(0.37 − x₁ − x₂) is linear, so its minimum over the
    polygon C_ω = X ∩ {x₁ + x₂ ≤ 0.37} is at a vertex.  The vertices and (∇h·f, h):

        (−1, −1): (−1, 2.37)   (1, −1): (3, 0.37)   (1, −0.63): (2.63, 0)
        (−0.63, 1): (−2.26, 0)   (−1, 1): (−3, 0.37)

    so √2·δ⁰(γ) = min(−3 + 0.37γ, −2.26): at small γ the minimum is the domain's vertex
    (−1, 1), from γ = 2 on it is (−0.63, 1), where the face x₂ = 1 meets h = 0 — off every
    grid of [−1, 1] with an even number of cells.  The boundary value is −2.26/√2 (the γ → ∞
    limit, reached at γ = 2), so the sweep's best is −2.26/√2 at its first γ ≥ 2 (2.154).
    With the spec's α(h) = h: √2·q = 0.37 + x₁ − 2x₂, least at (−1, 1): −2.63/√2.
    """
    paper, ev, _ = paper_of(_osc())
    s2 = math.sqrt(2.0)
    for g, v in ev["delta0_by_gamma"]:
        assert v == pytest.approx(min(-3 + 0.37 * g, -2.26) / s2, abs=1e-9), g
    assert paper == pytest.approx(-2.26 / s2, abs=1e-9)
    assert ev["gamma"] == pytest.approx(2.154434690031882)
    assert ev["boundary_value"] == pytest.approx(-2.26 / s2, abs=1e-9)
    bp = ev["boundary_point"]
    assert (bp["x1"], bp["x2"]) == (pytest.approx(-0.63, abs=1e-9), pytest.approx(1.0, abs=1e-12))
    _bracket_holds(ev, truth=-2.26 / s2)

    paper_h, ev_h, _ = paper_of(_osc("alpha p = h\n"))
    assert paper_h == pytest.approx(-2.63 / s2, abs=1e-9)
    am = ev_h["argmin"]
    assert (am["x1"], am["x2"]) == (pytest.approx(-1.0), pytest.approx(1.0))
    _bracket_holds(ev_h, truth=-2.63 / s2)


def test_nonlinear_alpha_is_bracketed_too():
    """α(h) = h³ (not linear: the interval bound composes α with h) on the oscillator above.

    Write x = (−1 + a, 1 − b), a, b ≥ 0: √2·q = 2x₁ − x₂ + h³ = −3 + 2a + b + h³ with
    h = 0.37 − a + b ≥ 0.  ∂/∂b = 1 + 3h² > 0, so b is as small as h ≥ 0 allows: b = 0 for
    a ≤ 0.37, where ∂/∂a = 2 − 3h² > 0 (h ≤ 0.37), least at a = 0; and b = a − 0.37 (h = 0) for
    a > 0.37, where √2·q = −3.37 + 3a > −2.26.  So δ⁰ = (−3 + 0.37³)/√2 at the vertex (−1, 1)."""
    paper, ev, _ = paper_of(_osc("alpha p = h^3\n"))
    truth = (-3.0 + 0.37 ** 3) / math.sqrt(2.0)
    assert paper == pytest.approx(truth, abs=1e-9)
    _bracket_holds(ev, truth=truth)


# --------------------------------------------------------------------------- a held-out-style task

VDP = """
name: vdp
description: Van der Pol oscillator, mu = 1
states:
  - {name: x1, min: -3.0, max: 3.0}
  - {name: x2, min: -3.0, max: 3.0}
dynamics:
  x1: x2
  x2: (1 - x1^2)*x2 - x1
"""
VDP_SPEC = "predicate p = 1.37 - x1 >= 0\ninitial x1 in [1.0, 1.2]\ninitial x2 in [0.5, 1.0]\nspec = G[0,3] p\n"


def test_held_out_task_with_failing_nominal_runs_is_not_grid_fooled():
    """Van der Pol (μ = 1) on X = [−3, 3]², G[0,3] (1.37 − x₁ ≥ 0) from x₁ ∈ [1, 1.2], x₂ ∈
    [0.5, 1]: the limit cycle reaches x₁ ≈ 2, so nominal runs fail.

    ∇h = (−1, 0) and ẋ₁ = x₂, so q(x; γ) = −x₂ + γ(1.37 − x₁) ≥ −3 on C_ω, with equality only
    at (1.37, 3), a point of h = 0 on the face x₂ = 3: δ⁰(γ) = −3 for every γ, and the boundary
    value is −3.  The grid point nearest that boundary has h = 0.05, so the raw grid minimum at
    γ = 10⁴ is −3 + 500 = 497: that is the number stlc used to report (with alpha auto it chose
    γ = 10⁴ from the raw grid curve)."""
    from scipy.integrate import solve_ivp

    sol = solve_ivp(lambda t, x: [x[1], (1 - x[0] ** 2) * x[1] - x[0]], (0.0, 3.0), [1.2, 1.0],
                    max_step=0.01, rtol=1e-9, atol=1e-12)
    assert sol.y[0].max() > 1.37            # the nominal run leaves the safe set

    task = load_task(VDP_SPEC, model_from_text(VDP, source="vdp.yaml"))
    paper, ev, res = paper_of(task)
    assert paper == pytest.approx(-3.0, abs=1e-9)
    assert res.paper_delta == pytest.approx(-3.0, abs=1e-9)
    assert all(v == pytest.approx(-3.0, abs=1e-9) for _, v in ev["delta0_by_gamma"])
    bp = ev["boundary_point"]
    assert (bp["x1"], bp["x2"]) == (pytest.approx(1.37, abs=1e-12), pytest.approx(3.0))
    _bracket_holds(ev, truth=-3.0)

    # the grid alone is still fooled at γ = 10⁴: the refinement is what fixes it
    from stlc.certify import delta0 as D
    from stlc.certify import grid as G
    from stlc.spec.fragments import classify

    (conj,) = classify(task.spec.formula)
    lits = D.literal_barriers(conj, task)
    ax = G.axes(task.domain.lo, task.domain.hi, D.default_resolution(2))
    st = D.grid_estimate(lits, D._member_fns(lits), task.kernels.f_cl, ax, gammas=D.GAMMAS)
    assert st.best[(0, len(D.GAMMAS) - 1)][0] == pytest.approx(497.0, abs=1e-6)


# --------------------------------------------------------------------------- a Python model


def test_python_model_estimate_is_sampled_without_a_bracket():
    """The PD pendulum of tests/data/pymodel.py (θ̇ = ω), G[0,1] (0.3 − θ ≥ 0) on θ ∈ [−0.5,
    0.5], ω ∈ [−2, 2]: q = −ω + γ(0.3 − θ) ≥ −2, equality only at (0.3, 2).  A Python model has no
    symbolic form, so the estimate comes from the sampled methods, with no stated tolerance."""
    from stlc.model import load_model

    m = load_model(f"{ROOT / 'tests' / 'data' / 'pymodel.py'}:PENDULUM")
    task = load_task("predicate p = 0.3 - theta >= 0\ninitial theta in [0, 0.1]\ninitial omega in [0, 0.1]\n"
                     "spec = G[0,1] p\n", m)
    paper, ev, _ = paper_of(task)
    assert paper == pytest.approx(-2.0, abs=1e-9)
    assert ev["boundary_value"] == pytest.approx(-2.0, abs=1e-9)
    assert ev["lower_bound"] is None and ev["tolerance"] is None
    assert ev["tolerance_method"].startswith("none: the model has no symbolic form")


# --------------------------------------------------------------------------- the pieces


def test_face_combinations_are_every_active_set():
    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 4):
        c = Q.face_combinations(n, rng)
        assert c.shape == (3 ** n, n)
        assert len({tuple(r) for r in c}) == 3 ** n
        assert set(np.unique(c)) == {-1, 0, 1}
    C = Q.face_combinations(2, rng)
    X, idx = Q.face_samples(np.array([-1.0, 0.0]), np.array([1.0, 2.0]), C, rng, total=80)
    at = C[idx]
    assert np.all(X[at[:, 0] == -1, 0] == -1.0) and np.all(X[at[:, 0] == 1, 0] == 1.0)
    assert np.all(X[at[:, 1] == -1, 1] == 0.0) and np.all(X[at[:, 1] == 1, 1] == 2.0)
    assert np.all((X >= [-1.0, 0.0]) & (X <= [1.0, 2.0]))
    # a vertex gets one point; the 4 edges and the interior share the 80 points
    counts = np.bincount(idx, minlength=len(C))
    assert [int(k) for k in counts] == [1 if np.all(r != 0) else 80 // 5 for r in C]


def test_projection_lands_on_the_boundary_moving_free_coordinates_only():
    h = lambda X: 1.0 - X[:, 0] ** 2 - X[:, 1] ** 2  # noqa: E731
    grad = lambda X: -2.0 * X  # noqa: E731
    lo, hi = np.array([-2.0, -2.0]), np.array([2.0, 2.0])
    X = np.array([[0.3, 0.2], [1.5, 0.5], [0.5, 0.5]])
    movable = np.array([[True, True], [True, True], [True, False]])
    P, on = Q.project(h, grad, X, movable, lo, hi)
    assert on.all()
    assert np.all(np.abs(h(P)) <= Q.ON_TOL)
    assert P[2, 1] == 0.5 and P[2, 0] == pytest.approx(math.sqrt(0.75))


def test_pool_table_matches_the_reference_loop():
    rng = np.random.default_rng(3)
    pool = Q.Pool([], lambda X: X, np.zeros(2), np.ones(2))
    nb, m = 3, 40_000                       # more than one chunk of the table
    pool.D, pool.H = rng.normal(size=(nb, m)), np.abs(rng.normal(size=(nb, m)))
    pool.Aterm = np.where(rng.random((nb, m)) < 0.5, 0.0, rng.normal(size=(nb, m)))
    gam = [0.0, 0.3, 7.0, 1e4]
    U, idx = pool.table(gam)
    ref = R.table(pool.D[:, :2000], pool.H[:, :2000], pool.Aterm[:, :2000], gam)
    U2, _ = Q.Pool.table(_sliced(pool, 2000), gam)
    np.testing.assert_array_equal(U2, ref)
    for b in range(nb):
        for gi, g in enumerate(gam):
            j = idx[b, gi]
            assert U[b, gi] == pool.D[b, j] + g * pool.H[b, j] + pool.Aterm[b, j]
            assert U[b, gi] == np.min(pool.D[b] + g * pool.H[b] + pool.Aterm[b])


def _sliced(pool, k):
    p = Q.Pool([], pool.f_cl, pool.lo, pool.hi)
    p.D, p.H, p.Aterm = pool.D[:, :k], pool.H[:, :k], pool.Aterm[:, :k]
    return p


# --------------------------------------------------------------------------- the δ⁰(γ) figure


def test_delta0_gamma_figure_data_is_the_refined_curve_and_its_best_is_the_tables(segway_auto):
    """The δ⁰(γ) figure of the Segway conjunct ``G[0,2] mu2`` (alpha auto) from the report's own
    figure request: its values are the certificate's refined curve (the old figure plotted grid
    minima, up to +11 at γ = 10⁴), non-decreasing in γ and at most the boundary value (its
    asymptote); the legend's largest value is the table's δ⁰, printed as the table prints it,
    and marks the γ used."""
    from stlc.report import explain, figdata, figures, view

    paper, ev, res = segway_auto
    conj = [c.to_json() for c in res.conjuncts]
    (i,) = [k for k, c in enumerate(conj) if c["fragment"] == "delta0"]
    c = conj[i]
    reqs = {f["key"]: f for f in view.figure_requests({"conjuncts": conj})}
    req = reqs[f"delta0-gamma-{i}"]
    assert not req["why"], req["why"]
    data = req["data"]
    assert data["gamma"] == [g for g, _ in ev["delta0_by_gamma"]] == [g for g, _ in c["delta0_by_gamma"]]
    assert data["value"] == [v for _, v in ev["delta0_by_gamma"]] == [v for _, v in c["delta0_by_gamma"]]
    val = data["value"]
    assert all(b >= a for a, b in zip(val, val[1:]))
    assert data["boundary_value"] == ev["boundary_value"]
    assert max(val) <= data["boundary_value"]
    assert data["ylim"][0] <= min(val) and data["ylim"][1] >= max(0.0, data["boundary_value"])
    assert data["consistent"] and data["paper"] == c["paper"] == paper
    assert data["largest"]["value"] == c["paper"]
    assert data["largest"]["gamma"] == data["gamma_used"] == ev["gamma"]
    assert "Note" not in figdata.delta0_gamma_caption(data)

    with figures.style("test"):
        ax = figures.delta0_gamma_plot(data)
    curve = ax.get_lines()[0]
    np.testing.assert_array_equal(curve.get_ydata(), val)
    labels = [t.get_text() for lg in ax.figure.legends for t in lg.get_texts()]
    (best,) = [t for t in labels if t.startswith("largest")]
    table = explain.paper_text(c)
    assert f"δ⁰ = {table} at" in best and best.endswith("the table's δ⁰"), (best, table)
    import matplotlib.pyplot as plt
    plt.close(ax.figure)
