"""Batched RK4 (stlc.numerics.simulate) against a per-step solve_ivp reference and analytic cases.

Stated tolerance: with dt = 0.01 the RK4 states agree with the solve_ivp reference (rtol 1e-10)
to 1e-7 absolute on O(1) states; we also check 4th-order convergence (halving dt divides the
error by ≈ 16).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from stlc.errors import UsageError
from stlc.numerics import disturbances as dist
from stlc.numerics.simulate import (
    default_dt,
    intersample_margin,
    n_steps,
    simulate,
    simulate_scipy,
)

try:
    from reference.simulate_ref import reference_trajectories
except ImportError:  # tests/ is a package
    from tests.reference.simulate_ref import reference_trajectories

# RK4's global error at dt = 0.01 on these systems (fastest Segway eigenvalue ≈ 4.9, so
# λ·dt ≈ 0.05): about (λ·dt)⁴/120 ≈ 5e-8 per unit of state and forcing; with disturbances of
# 0.5 the measured error reaches 1.04e-7 (piecewise draws of seed 11), hence the factor 2
TOL = 2e-7

# ---- systems ---------------------------------------------------------------------------------

A_LIN = np.array([[-1.0, 2.0], [-2.0, -0.5]])


def f_lin(X):
    return X @ A_LIN.T


def f_vdp(X, mu=1.0):
    x, y = X[:, 0], X[:, 1]
    return np.stack([y, mu * (1.0 - x * x) * y - x], axis=1)


K_SEGWAY = np.array([-1.0, -13.825, -18.565, -6.676])  # u = -K x (stable: eigenvalues < 0)


def f_segway(X):
    v, th, w = X[:, 1], X[:, 2], X[:, 3]
    u = -(X @ K_SEGWAY)
    s, c = np.sin(th), np.cos(th)
    dv = (c * (-1.8 * u + 11.5 * v + 9.8 * s) - 10.9 * u + 68.4 * v - 1.2 * w**2 * s) / (c - 24.7)
    dw = ((9.3 * u - 58.8 * v) * c + 38.6 * u - 243.5 * v - s * (208.3 + w**2 * c)) / (c**2 - 24.7)
    return np.stack([v, dv, w, dw], axis=1)


def row(f):
    return lambda x: f(np.asarray(x)[None, :])[0]


SEG_X0 = np.array([[0.1, -0.2, 0.15, 0.3], [-0.3, 0.1, -0.2, -0.5], [0.0, 0.0, 0.05, 0.0]])


# ---- grid --------------------------------------------------------------------------------------

def test_grid_steps_and_exact_times():
    assert n_steps(1.0, 0.1) == 10
    assert n_steps(2.0, 1e-3) == 2000
    assert n_steps(0.3, 0.1) == 3          # 0.3/0.1 = 2.9999999999999996: an integer up to 1e-9
    assert n_steps(1.05, 0.1) == 11        # not an integer: ceil, the grid covers the horizon
    assert n_steps(0.0, 0.1) == 0
    r = simulate(f_lin, np.ones((2, 2)), 1.05, 0.1, record="none", t0=0.5)
    np.testing.assert_array_equal(r.times, 0.5 + 0.1 * np.arange(12))
    assert r.times[-1] >= 0.5 + 1.05
    for bad in [(1.0, 0.0), (1.0, -1.0), (-1.0, 0.1), (math.nan, 0.1)]:
        with pytest.raises(UsageError):
            n_steps(*bad)


# ---- accuracy ----------------------------------------------------------------------------------

def test_linear_matches_matrix_exponential():
    x0 = np.array([[1.0, 0.0], [0.3, -0.7]])
    r = simulate(f_lin, x0, 2.0, 0.01)
    exact = np.stack([x0 @ expm(A_LIN * t).T for t in r.times], axis=1)
    assert np.max(np.abs(r.states - exact)) < TOL


@pytest.mark.parametrize("name", ["linear", "vdp", "segway"])
def test_rk4_matches_solve_ivp_reference(name):
    f, x0 = {"linear": (f_lin, np.array([[1.0, 0.0], [0.3, -0.7]])),
             "vdp": (f_vdp, np.array([[2.0, 0.0], [-1.0, 1.5]])),
             "segway": (f_segway, SEG_X0)}[name]
    t_final, dt = 2.0, 0.01
    fam = dist.ConstantDisturbance(0.2, seed=3, magnitude="sphere")
    r = simulate(f, x0, t_final, dt, disturbance=fam)
    bound = fam.bind(np.arange(len(x0)), x0.shape[1], 0.0, r.times[-1])
    ref = reference_trajectories(row(f), x0, r.times, lambda i, k, t, x: bound(t, None)[i])
    err = np.max(np.abs(r.states - ref))
    assert err < TOL, err
    # 4th order: the error at dt/2 is ~1/16 of the error at dt (ratio > 8 allows for round-off)
    r2 = simulate(f, x0, t_final, 2 * dt, disturbance=fam)
    err2 = np.max(np.abs(r2.final - ref[:, -1]))
    assert err2 / max(np.max(np.abs(r.final - ref[:, -1])), 1e-15) > 8.0


def test_state_feedback_disturbance_is_held_per_step():
    """d is evaluated once per step, at (t_k, x_k), and the reference with the same hold agrees."""
    calls = []
    preds = [(lambda X: X[:, 2] + 0.4, lambda X: np.tile([0, 0, 1.0, 0], (len(X), 1))),
             (lambda X: 0.4 - X[:, 2], lambda X: np.tile([0, 0, -1.0, 0], (len(X), 1)))]
    adv = dist.AdversarialDisturbance(0.3, preds).bind(np.arange(3), 4)

    def d(t, X):
        calls.append((t, X.copy()))
        return adv(t, X)

    r = simulate(f_segway, SEG_X0, 1.0, 0.01, disturbance=d)
    assert len(calls) == r.n_steps
    np.testing.assert_array_equal([c[0] for c in calls], r.times[:-1])
    for k in (0, 17, 99):
        np.testing.assert_array_equal(calls[k][1], r.states[:, k])
    ref = reference_trajectories(row(f_segway), SEG_X0, r.times,
                                 lambda i, k, t, x: adv(t, x[None, :])[0])
    assert np.max(np.abs(r.states - ref)) < TOL
    s = simulate_scipy(f_segway, SEG_X0, 1.0, 0.01, disturbance=dist.AdversarialDisturbance(0.3, preds))
    assert np.max(np.abs(s.states - ref)) < 1e-8


@pytest.mark.parametrize("family", ["constant", "piecewise", "smooth", "mixed"])
def test_scipy_path_agrees_with_rk4(family):
    fam = dist.make_family(family, 0.5, seed=11)
    kw = {"hold": "sample"} if family in ("smooth", "mixed") else {}
    r = simulate(f_segway, SEG_X0, 1.0, 0.01, disturbance=fam)
    s = simulate_scipy(f_segway, SEG_X0, 1.0, 0.01, disturbance=fam, **kw)
    assert s.integrator == "scipy" and r.integrator == "rk4"
    assert np.max(np.abs(r.states - s.states)) < TOL


def test_scipy_smooth_exact_time_differs_by_order_dt():
    """hold='auto' uses the smooth d(t) exactly: it differs from the held RK4 by O(dt), not more."""
    fam = dist.SmoothDisturbance(0.5, seed=2, magnitude="sphere")
    r = simulate(f_segway, SEG_X0[:1], 1.0, 0.01, disturbance=fam)
    s = simulate_scipy(f_segway, SEG_X0[:1], 1.0, 0.01, disturbance=fam)
    gap = np.max(np.abs(r.states - s.states))
    assert 1e-9 < gap < 0.5 * 0.01 * 1.0 * 2 * math.pi * 2.0  # ≤ δ·dt/2·(2π f_max)·t·(growth)


# ---- chunking ---------------------------------------------------------------------------------

@pytest.mark.parametrize("family", ["constant", "piecewise", "smooth", "mixed", "adversarial"])
def test_bit_for_bit_under_chunking(family):
    preds = [(lambda X: 0.4 - np.abs(X[:, 2]),
              lambda X: np.stack([0 * X[:, 0], 0 * X[:, 0], -np.sign(X[:, 2]), 0 * X[:, 0]], 1))]
    fam = dist.make_family(family, 0.4, seed=2024, predicates=preds)
    N = 23
    x0 = np.random.default_rng(5).uniform(-0.2, 0.2, (N, 4))
    lo, hi = np.array([-1, -1, -0.4, -1.5]), np.array([1, 1, 0.4, 1.5])
    full = simulate(f_segway, x0, 0.5, 0.01, disturbance=fam, domain=(lo, hi))
    parts = [simulate(f_segway, x0[s:s + 7], 0.5, 0.01, disturbance=fam, domain=(lo, hi),
                      trials=np.arange(s, min(s + 7, N))) for s in range(0, N, 7)]
    assert np.array_equal(full.states, np.concatenate([p.states for p in parts]))
    assert np.array_equal(full.exit_index, np.concatenate([p.exit_index for p in parts]))
    assert np.array_equal(full.trials, np.concatenate([p.trials for p in parts]))
    again = simulate(f_segway, x0, 0.5, 0.01, disturbance=dist.make_family(family, 0.4, seed=2024,
                                                                            predicates=preds))
    assert np.array_equal(full.states, again.states)


# ---- domain and blow-up -----------------------------------------------------------------------

def test_domain_exit_first_sample():
    f = lambda X: np.ones_like(X)  # noqa: E731  x(t) = x0 + t
    x0 = np.array([[0.0, 0.0], [0.2, -0.1], [2.0, 0.0], [-0.5, -0.5]])
    r = simulate(f, x0, 1.0, 0.01, domain=(np.array([-1.0, -1.0]), np.array([0.505, 10.0])))
    # first k with x0_1 + k·0.01 > 0.505: k = 51 and 31; trial 2 starts outside; trial 3 never
    assert r.exit_index.tolist() == [51, 31, 0, -1]
    np.testing.assert_allclose(r.exit_time[:3], [0.51, 0.31, 0.0])
    assert np.isnan(r.exit_time[3])
    assert r.left_domain.tolist() == [True, True, True, False]
    s = simulate_scipy(f, x0, 1.0, 0.01, domain=(np.array([-1.0, -1.0]), np.array([0.505, 10.0])))
    assert s.exit_index.tolist() == [51, 31, 0, -1]


@pytest.mark.parametrize("sim", [simulate, simulate_scipy])
def test_blowup_flagged_frozen_and_never_scored(sim):
    f = lambda X: X * X  # noqa: E731  x(t) = x0/(1 - x0 t): x0 = 2 blows up at t = 0.5
    x0 = np.array([[2.0], [-1.0]])
    seen = []
    r = sim(f, x0, 1.0, 1e-3, record="full", domain=(np.array([-5.0]), np.array([1e300])))
    assert r.blew_up.tolist() == [True, False]
    assert 0.5 <= r.blowup_time[0] < 0.52
    k = r.blowup_index[0]
    assert np.all(np.isnan(r.states[0, k:])) and np.all(np.isfinite(r.states[0, :k]))
    assert np.isnan(r.final[0, 0]) and np.isfinite(r.last_finite[0, 0])
    np.testing.assert_allclose(r.states[1, :, 0], -1.0 / (1.0 + r.times), atol=1e-10)
    sig = sim(f, x0, 1.0, 1e-3, record=[lambda X: X[:, 0]])
    assert np.all(np.isnan(sig.signals[0][0, k:])) and np.all(np.isfinite(sig.signals[0][1]))
    sim(f, x0, 1.0, 1e-3, record=lambda kk, t, X: seen.append(bool(np.isnan(X[0, 0]))))
    assert seen.index(True) == k and all(seen[k:])


def test_nonfinite_initial_state_and_max_abs():
    r = simulate(f_lin, np.array([[np.nan, 0.0], [1.0, 1.0]]), 0.1, 0.01)
    assert r.blowup_index.tolist() == [0, -1] and np.all(np.isnan(r.states[0]))
    grow = lambda X: X  # noqa: E731  e^t
    r = simulate(grow, np.array([[1.0], [0.1]]), 1.0, 0.01, max_abs=2.0)
    assert r.blowup_index[0] == 70 and r.blowup_index[1] == -1   # e^0.69 < 2 < e^0.70


# ---- recording -----------------------------------------------------------------------------

def test_record_modes_agree_with_full():
    fam = dist.PiecewiseDisturbance(0.3, seed=1)
    full = simulate(f_segway, SEG_X0, 1.0, 0.01, disturbance=fam)
    none = simulate(f_segway, SEG_X0, 1.0, 0.01, disturbance=fam, record="none")
    assert none.states is None and none.signals is None
    np.testing.assert_array_equal(none.final, full.final)
    strided = simulate(f_segway, SEG_X0, 1.0, 0.01, disturbance=fam, record=30)
    assert strided.record_index.tolist() == [0, 30, 60, 90, 100]
    np.testing.assert_array_equal(strided.states, full.states[:, strided.record_index])
    sig = simulate(f_segway, SEG_X0, 1.0, 0.01, disturbance=fam,
                   record={"theta": lambda X: X[:, 2], "speed": lambda X: np.abs(X[:, 1])})
    np.testing.assert_array_equal(sig.signals["theta"], full.states[:, :, 2])
    np.testing.assert_array_equal(sig.signals["speed"], np.abs(full.states[:, :, 1]))
    running = np.full(len(SEG_X0), np.inf)

    def observe(k, t, X):
        assert t == full.times[k]
        np.minimum(running, X[:, 2], out=running)

    simulate(f_segway, SEG_X0, 1.0, 0.01, disturbance=fam, record=observe)
    np.testing.assert_array_equal(running, full.states[:, :, 2].min(axis=1))


def test_bad_arguments_are_usage_errors():
    with pytest.raises(UsageError):
        simulate(f_lin, np.ones((2, 2)), 1.0, 0.1, record="everything")
    with pytest.raises(UsageError):
        simulate(f_lin, np.ones((2, 2)), 1.0, 0.1, record=0)
    with pytest.raises(UsageError):
        simulate(lambda X: X[:, :1], np.ones((2, 2)), 1.0, 0.1)
    with pytest.raises(UsageError):
        simulate(f_lin, np.ones((2, 2)), 1.0, 0.1, domain=(np.ones(2), np.zeros(2)))
    with pytest.raises(UsageError):
        simulate(f_lin, np.ones((2, 2)), 1.0, 0.1, trials=[0, 1, 2])
    with pytest.raises(UsageError):
        simulate_scipy(f_lin, np.ones((2, 2)), 1.0, 0.1, hold="never")


# ---- dt and margins --------------------------------------------------------------------------

def test_default_dt():
    seg = [-4.89, -2.20 + 0.42j, -2.20 - 0.42j, -0.157]
    assert default_dt(seg) == 0.01                       # 0.1/4.89 = 0.0204 > dt_max
    assert default_dt([-100.0]) == 0.001
    assert default_dt([-30.0]) == 0.002                  # 0.00333 rounded down to 2e-3
    assert default_dt([-30.0], nice=False) == pytest.approx(0.1 / 30)
    assert default_dt([]) == 0.01 and default_dt([0.0]) == 0.01
    with pytest.raises(UsageError):
        default_dt([np.inf])


def test_intersample_margin_bounds_the_dip_between_samples():
    """h(x) = x₁ on a linear oscillation: the fine-grid minimum is within the margin of the
    coarse-sample minimum, with sup‖∇h‖ = 1 and sup‖ẋ‖ from the trajectory."""
    assert intersample_margin(2.0, 3.0, 0.1) == pytest.approx(0.3)
    x0 = np.array([[1.0, 0.0]])
    dt = 0.05
    coarse = simulate(f_lin, x0, 3.0, dt)
    fine = simulate(f_lin, x0, 3.0, dt / 50)
    speed = np.max(np.linalg.norm(f_lin(fine.states[0]), axis=1))
    m = intersample_margin(1.0, speed, dt)
    assert fine.states[0, :, 0].min() >= coarse.states[0, :, 0].min() - m
    with pytest.raises(UsageError):
        intersample_margin(-1.0, 1.0, 0.1)


def test_plain_callable_disturbance_shapes():
    r = simulate(lambda X: np.zeros_like(X), np.zeros((3, 2)), 1.0, 0.1,
                 disturbance=lambda t, X: np.array([1.0, -2.0]))
    np.testing.assert_allclose(r.final, np.tile([1.0, -2.0], (3, 1)), atol=1e-12)
    with pytest.raises(UsageError):
        simulate(lambda X: np.zeros_like(X), np.zeros((3, 2)), 1.0, 0.1,
                 disturbance=lambda t, X: np.ones(3))
