"""Regenerate the synthetic report-test certificates in this folder (``python make_certificates.py``).

They are hand-designed ``stlc.certificate/1`` documents for the Segway task of Akella & Ames
(§IV: ψ = F[0,2] μ1 ∧ G[0,2] μ2).  The figure data (trajectories, histogram, δ⁰ landscape
slices, the δ¹ robustness map, the δ⁰(γ) curve) comes from a small, self-contained RK4
simulation of the reduced Segway under its LQR gain, so that the pictures look like the real
thing; the bound values themselves are chosen by hand (the report only renders them, it never
checks them).  Independent of stlc on purpose: the report tests must not depend on the pipeline.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
STATES = ["x", "v", "theta", "dtheta"]
LO = np.array([-1.0, -1.0, -0.4, -1.5])
HI = -LO
K = np.array([-1.0, -13.825015071042841, -18.565047554099998, -6.676310781880339])
EIGS = [[-4.89294, 0.0], [-2.20308, -0.422475], [-2.20308, 0.422475], [-0.157343, 0.0]]
P = [[7.43555, 7.4168, 6.67631, 2.46124], [7.4168, 37.6663, 47.5264, 16.827],
     [6.67631, 47.5264, 62.6594, 21.7866], [2.46124, 16.827, 21.7866, 7.76476]]
EQUATIONS = {
    "x": "v",
    "v": "(cos(theta) * (-1.8 * u + 11.5 * v + 9.8 * sin(theta)) - 10.9 * u + 68.4 * v - 1.2 * dtheta ^ 2 * sin(theta)) / (cos(theta) - 24.7)",
    "theta": "dtheta",
    "dtheta": "((9.3 * u - 58.8 * v) * cos(theta) + 38.6 * u - 243.5 * v - sin(theta) * (208.3 + dtheta ^ 2 * cos(theta))) / (cos(theta) ^ 2 - 24.7)",
}


def r6(x):
    """Round to 6 significant digits (small files), NaN -> None."""
    if isinstance(x, (list, tuple, np.ndarray)):
        return [r6(v) for v in x]
    x = float(x)
    if not math.isfinite(x):
        return None
    return float(f"{x:.6g}")


def f_cl(X):
    x, v, th, dth = X.T
    u = -(X @ K)
    dv = (np.cos(th) * (-1.8 * u + 11.5 * v + 9.8 * np.sin(th)) - 10.9 * u + 68.4 * v
          - 1.2 * dth ** 2 * np.sin(th)) / (np.cos(th) - 24.7)
    ddth = ((9.3 * u - 58.8 * v) * np.cos(th) + 38.6 * u - 243.5 * v
            - np.sin(th) * (208.3 + dth ** 2 * np.cos(th))) / (np.cos(th) ** 2 - 24.7)
    return np.stack([v, dv, dth, ddth], axis=1)


def h1(X):
    return 0.25 - np.linalg.norm(X, axis=-1)


TM = 0.3  # the angle bound of μ2 (0.04 in the "tight" spec of the unsound example)


def h2(X):
    th, dth = X[..., 2], X[..., 3]
    return 10 * (TM ** 2 - th ** 2) - 2 * th * dth


def grad_h2(X):
    th, dth = X[..., 2], X[..., 3]
    g = np.zeros_like(X)
    g[..., 2] = -20 * th - 2 * dth
    g[..., 3] = -2 * th
    return g


def simulate(x0, dfun, T=2.0, dt=0.02):
    """RK4 with a zero-order-hold disturbance d_k on [t_k, t_k+dt)."""
    n = int(round(T / dt))
    X = np.empty((n + 1, x0.shape[0], 4))
    D = np.empty((n + 1, x0.shape[0], 4))
    X[0] = x0
    for k in range(n):
        d = dfun(k)
        D[k] = d
        x = X[k]
        k1 = f_cl(x) + d
        k2 = f_cl(x + dt / 2 * k1) + d
        k3 = f_cl(x + dt / 2 * k2) + d
        k4 = f_cl(x + dt * k3) + d
        X[k + 1] = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    D[n] = D[n - 1]
    return np.arange(n + 1) * dt, X, D


def robustness(X):
    """ρ(F[0,2] μ1 ∧ G[0,2] μ2, 0) = min(max_t h1, min_t h2) on the samples."""
    return np.minimum(h1(X).max(axis=0), h2(X).min(axis=0))


def monte_carlo(delta, trials, seed, x0_half=0.025):
    rng = np.random.default_rng(seed)
    x0 = rng.uniform(-x0_half, x0_half, size=(trials, 4))
    dirs = rng.normal(size=(trials, 4))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    mags = delta * rng.uniform(0.0, 1.0, size=(trials, 1)) ** 0.25
    const = dirs * mags
    t, X, D = simulate(x0, lambda k: const)
    return t, X, D, robustness(X), x0


def trajectory(label, t, X, i):
    return {"label": label, "times": r6(t), "states": [r6(row) for row in X[:, i, :]],
            "robustness": r6(robustness(X[:, i:i + 1, :])[0]),
            "predicates": {"mu1": r6(h1(X[:, i, :])), "mu2": r6(h2(X[:, i, :]))}}


def validation(delta, trials, seed):
    t, X, D, rho, x0 = monte_carlo(delta, trials, seed)
    sat = int((rho > 0).sum())
    counts, edges = np.histogram(rho, bins=30)
    worst, typical = int(np.argmin(rho)), int(np.argsort(rho)[len(rho) // 2])
    tn, Xn, _ = simulate(x0[worst:worst + 1], lambda k: np.zeros((1, 4)))
    trajs = [trajectory("nominal", tn, Xn, 0), trajectory("worst", t, X, worst),
             trajectory("typical", t, X, typical)]
    from scipy.stats import beta
    fails = trials - sat
    up = 1.0 if fails >= trials else float(beta.ppf(0.95, fails + 1, trials - fails))
    return {"trials": trials, "satisfied": sat, "min_robustness": r6(rho.min()),
            "violation_upper95": r6(up), "left_domain": 0, "delta": delta,
            "disturbances": {"constant": trials // 2, "piecewise": trials // 4,
                             "smooth": trials - trials // 2 - trials // 4},
            "histogram": {"edges": r6(edges), "counts": [int(c) for c in counts]},
            "trajectories": trajs, "state_names": STATES}


SHIFT = 2.1835  # lifts the toy objective so that its minimum is the hand-chosen estimate 0.8712


def delta0_objective(X, gamma=10.0):
    """δ⁰ inner objective (paper eq. (8)): (∂h/∂x·f_cl + γ h)/‖∂h/∂x‖ (+ SHIFT), masked outside C_ω."""
    g = grad_h2(X)
    fx = f_cl(X.reshape(-1, 4)).reshape(X.shape)
    num = (g * fx).sum(-1) + gamma * h2(X)
    nrm = np.linalg.norm(g, axis=-1)
    val = np.where(nrm > 1e-9, num / np.maximum(nrm, 1e-12) + SHIFT, np.nan)
    return np.where(h2(X) >= 0, val, np.nan)


def argmin_point():
    """The sampled minimiser of the δ⁰ inner objective over C_ω (for the current TM)."""
    rng = np.random.default_rng(3)
    S = LO + (HI - LO) * rng.uniform(size=(200000, 4))
    S = S[h2(S) >= 0]
    v = delta0_objective(S[None], 10.0)[0]
    return [float(f"{x:.4g}") for x in S[int(np.nanargmin(v))]]


def landscape(argmin, pairs, n=25):
    out = []
    for i, j in pairs:
        xs, ys = np.linspace(LO[i], HI[i], n), np.linspace(LO[j], HI[j], n)
        G = np.tile(np.array(argmin), (n, n, 1))
        G[:, :, i] = xs[None, :]
        G[:, :, j] = ys[:, None]
        vals = delta0_objective(G)
        out.append({"axes": [STATES[i], STATES[j]], "x": r6(xs), "y": r6(ys),
                    "values": [r6(r) for r in vals], "h": [r6(r) for r in h2(G)],
                    "argmin": [argmin[i], argmin[j]]})
    return out


def delta0_by_gamma():
    rng = np.random.default_rng(3)
    S = LO + (HI - LO) * rng.uniform(size=(20000, 4))
    S = S[h2(S) >= 0]
    out = []
    for g in np.logspace(-2, 2, 17):
        v = np.nanmin(delta0_objective(S[None, :, :], g))
        out.append([r6(g), r6(v)])
    out[0][1] = None  # as the pipeline records a γ where the inner problem was infeasible
    return out


def robustness_map(n=21, half=0.025):
    xs = np.linspace(-half, half, n)
    ys = np.linspace(-half, half, n)
    G = np.zeros((n, n, 4))
    G[:, :, 0] = xs[None, :]
    G[:, :, 2] = ys[:, None]
    _, X, _ = simulate(G.reshape(-1, 4), lambda k: np.zeros((n * n, 4)))
    rho = h1(X).max(axis=0).reshape(n, n)
    return {"axes": ["x", "theta"], "x": r6(xs), "y": r6(ys), "values": [r6(r) for r in rho]}


def model(description="Reduced Segway model (Gurriet et al., ICCPS 2018), LQR-balanced"):
    return {"name": "segway", "description": description,
            "source": "T. Gurriet et al., ICCPS 2018; domain X from Akella & Ames (§V)",
            "states": [{"name": s, "min": float(a), "max": float(b)} for s, a, b in zip(STATES, LO, HI)],
            "inputs": [{"name": "u", "min": None, "max": None}],
            "equations": EQUATIONS,
            "controller": {"type": "lqr", "K": [K.tolist()], "eigenvalues": EIGS, "P": P}}


SPEC = """model segway
predicate mu1 = 0.25 - norm(x, v, theta, dtheta) >= 0
predicate mu2 = 10 * (0.3 ^ 2 - theta ^ 2) - 2 * theta * dtheta >= 0
initial x in [-0.025, 0.025]
initial v in [-0.025, 0.025]
initial theta in [-0.025, 0.025]
initial dtheta in [-0.025, 0.025]
spec = F[0, 2] mu1 & G[0, 2] mu2
"""

KERNEL = '''def f_cl(X):
    x0 = X[:, 0]; x1 = X[:, 1]; x2 = X[:, 2]; x3 = X[:, 3]
    u = 1.0*x0 + 13.825015071042841*x1 + 18.565047554099998*x2 + 6.676310781880339*x3
    c = numpy.cos(x2); s = numpy.sin(x2)
    return numpy.stack([x1, (c*(-1.8*u + 11.5*x1 + 9.8*s) - 10.9*u + 68.4*x1 - 1.2*x3**2*s)/(c - 24.7),
                        x3, ((9.3*u - 58.8*x1)*c + 38.6*u - 243.5*x1 - s*(208.3 + x3**2*c))/(c**2 - 24.7)], axis=1)
'''

VERSIONS = {"stlc": "0.1.0", "python": "3.11.2", "numpy": "1.26.4", "scipy": "1.11.4",
            "sympy": "1.12", "lark": "1.1.9"}


def certified_set(initial=True):
    d = {"description": "C_ψ = X₀ ∩ C_ω(μ2): the initial box, inside the safe set of G[0, 2] mu2",
         "domain": {s: [float(a), float(b)] for s, a, b in zip(STATES, LO, HI)},
         "initial_constraints": [], "region": {"kind": "box ∩ {h_mu2 ≥ 0}"}}
    if initial:
        d["initial_box"] = {s: [-0.025, 0.025] for s in STATES}
    return d


def conjuncts(*, paper_mode=False):
    argmin = argmin_point()
    lip = ({"name": "lipschitz L_f", "status": "violated",
            "detail": "stated L_f ≤ 1 (assume lipschitz 1), but the interval Jacobian bound on X gives L_f ≥ 58.93"}
           if paper_mode else
           {"name": "lipschitz L_f", "status": "verified",
            "detail": "L_f ≤ 61.27 from an interval bound of ‖∂f_cl/∂x‖₂ on X (margin 4.0 %)"})
    c0 = {"formula": "F[0, 2] mu1", "fragment": "delta1", "theorem": "Theorem 2 (δ¹, F[0,b] with Δ, L_ρ, L_f)",
          "paper": 0.01, "certified": None if paper_mode else 0.00214, "unbounded": False,
          "reason": "assumption 'lipschitz L_f' is violated" if paper_mode else None,
          "method": None if paper_mode else "lognorm",
          "bounds": {"paper": 0.01, "gronwall": None if paper_mode else 3.17e-52,
                     "lognorm": None if paper_mode else 0.00214, "contraction": None},
          "Delta": 0.2 if paper_mode else 0.1961, "L_f": 1.0 if paper_mode else 61.27, "L_rho": 1.0, "b": 2.0,
          "alpha": None, "delta0_by_gamma": None, "argmin": {"x": 0.025, "v": -0.025, "theta": 0.025, "dtheta": 0.025},
          "assumptions": [
              {"name": "robustness Lipschitz L_ρ", "status": "verified", "detail": "‖∇h_mu1‖ = 1 away from 0, so L_ρ = 1"},
              lip,
              {"name": "Δ > 0 on the initial set", "status": "verified" if not paper_mode else "assumed",
               "detail": ("grid minimum 0.2010 minus Lipschitz margin 0.0049 (resolution 9 per axis)"
                          if not paper_mode else "the paper's Δ_d = 0.2, taken at face value")},
          ],
          "details": {"robustness_map": robustness_map()}}
    c1 = {"formula": "G[0, 2] mu2", "fragment": "delta0", "theorem": "Theorem 1 (δ⁰, G[0,b] ω with a CBF-like condition)",
          "paper": 0.89, "certified": 0.8423, "unbounded": False, "reason": None, "method": "grid+lipschitz",
          "bounds": {"paper": 0.89, "estimate": 0.8712, "certified": 0.8423},
          "Delta": None, "L_f": None, "L_rho": None, "b": 2.0, "alpha": "gamma * h, gamma = 10",
          "delta0_by_gamma": delta0_by_gamma(), "argmin": dict(zip(STATES, argmin)),
          "assumptions": [
              {"name": "∇h_mu2 ≠ 0 on ∂C_ω (Assumption 1)", "status": "verified",
               "detail": "min ‖∇h_mu2‖ on the boundary ≥ 0.52"},
              {"name": "α class-K∞", "status": "verified", "detail": "α(h) = γ h with γ = 10 > 0"},
              {"name": "grid margin", "status": "verified",
               "detail": "grid minimum 0.8712 minus L·r/2 = 0.0289 (resolution 25 per axis)"},
          ],
          "details": {"landscape": landscape(argmin, [(2, 3), (1, 3), (0, 1)])}}
    return [c0, c1]


def base(**kw):
    d = {"schema": "stlc.certificate/1", "verdict": "certified", "delta": 0.00214, "paper_delta": 0.01,
         "spec": SPEC, "model": model(), "certified_set": certified_set(), "conjuncts": conjuncts(),
         "unbounded": False, "reason": None, "require": 0.001, "meets_requirement": True,
         "validation": None, "falsification": None,
         "settings": {"spec_file": "examples/segway.stl", "resolution": 25, "dt": 0.02, "trials": 1000,
                      "seed": 7, "falsify": True, "budget_s": 20, "workers": 1},
         "timings": {"parse": 0.012, "compile": 0.41, "bounds": 3.84, "validation": 6.2, "falsification": 8.93,
                     "report": 0.0},
         "versions": VERSIONS, "seed": 7,
         "kernel": {"sha256": "5d1c3f0e9a7b2c4d6e8f00112233445566778899aabbccddeeff001122334455", "source": KERNEL},
         "command": "stlc check examples/segway.stl --report segway.html --seed 7"}
    d.update(kw)
    return d


# the worst constant direction found by a bisection search from x0 = (0.025, -0.025, 0.025, 0.025)
DIRECTION = np.array([0.02234449, -0.97166231, -0.189151, -0.13998209])


def falsification(delta_upper, cap):
    """A constant disturbance of norm ``delta_upper`` (just past the bisected violation point)."""
    x0 = np.array([[0.025, -0.025, 0.025, 0.025]])
    d = DIRECTION / np.linalg.norm(DIRECTION) * delta_upper
    t, X, D = simulate(x0, lambda k: d[None, :])
    return {"delta_upper": delta_upper, "cap": cap, "evaluations": 1840, "budget_s": 20.0,
            "method": "cma-es over constant and piecewise disturbances",
            "counterexample": {"x0": dict(zip(STATES, r6(x0[0]))), "delta": delta_upper, "times": r6(t),
                               "states": [r6(r) for r in X[:, 0, :]], "disturbance": [r6(r) for r in D[:, 0, :]],
                               "robustness": r6(robustness(X)[0]), "method": "cma-es (piecewise, 4 pieces)"}}


def main() -> None:
    cert = base(validation=validation(0.00214, 1000, 7), falsification=falsification(0.5158, 2.0))
    (HERE / "certified.json").write_text(json.dumps(cert, indent=1, ensure_ascii=False) + "\n")

    nc = base(verdict="not_certified", delta=None, paper_delta=0.01,
              reason="conjunct 0 (F[0, 2] mu1): assumption 'lipschitz L_f' is violated; conjunct 2 "
                     "(F[0, 5] G[0, 1] mu1) is monitor-only",
              conjuncts=conjuncts(paper_mode=True) + [
                  {"formula": "F[0, 5] G[0, 1] mu1", "fragment": "monitor-only", "theorem": None,
                   "paper": None, "certified": None, "unbounded": False,
                   "reason": "nested temporal operator G[0, 1] under F[0, 5]: neither Theorem 1 nor 2 applies",
                   "method": None, "bounds": None, "Delta": None, "L_f": None, "L_rho": None, "b": None,
                   "alpha": None, "delta0_by_gamma": None, "argmin": None, "assumptions": [], "details": {}}],
              spec=SPEC.replace("initial x in [-0.025, 0.025]\ninitial v in [-0.025, 0.025]\n"
                                "initial theta in [-0.025, 0.025]\ninitial dtheta in [-0.025, 0.025]\n",
                                "assume lipschitz 1\n").replace(
                  "spec = F[0, 2] mu1 & G[0, 2] mu2", "spec = F[0, 2] mu1 & G[0, 2] mu2 & F[0, 5] G[0, 1] mu1"),
              certified_set=dict(certified_set(initial=False),
                                 description="C_ψ = X ∩ C_ω(μ2): the domain, inside the safe set of G[0, 2] mu2"),
              require=0.005, meets_requirement=False,
              validation=validation(0.01, 200, 8), falsification=None,
              command="stlc check examples/segway_paper.stl --trials 200 --no-falsify --require 0.005")
    nc["settings"] = dict(nc["settings"], spec_file="examples/segway_paper.stl", trials=200, falsify=False)
    (HERE / "not_certified.json").write_text(json.dumps(nc, indent=1, ensure_ascii=False) + "\n")

    global TM
    TM = 0.04
    tight = SPEC.replace("10 * (0.3 ^ 2", "10 * (0.04 ^ 2")
    val = validation(0.09, 1000, 9)
    un = base(verdict="unsound", delta=0.09, paper_delta=0.01, spec=tight,
              reason=f"falsification found a disturbance with ‖d‖ = 0.07002 < δᵀ = 0.09 that violates the "
                     f"spec, and {val['trials'] - val['satisfied']} of {val['trials']} Monte Carlo trials at δᵀ "
                     "violated it: the certificate is unsound (a bug in a bound or an unchecked assumption)",
              validation=val, falsification=falsification(0.07002, 0.09),
              require=None, meets_requirement=None,
              command="stlc check examples/segway_tight.stl --seed 9")
    un["conjuncts"][0] = dict(un["conjuncts"][0], certified=0.09, method="contraction",
                              bounds={"paper": 0.01, "gronwall": 3.17e-52, "lognorm": 0.00214, "contraction": 0.09})
    un["conjuncts"][1] = dict(un["conjuncts"][1], certified=0.1184, paper=0.1302,
                              bounds={"paper": 0.1302, "estimate": 0.1257, "certified": 0.1184})
    un["settings"] = dict(un["settings"], spec_file="examples/segway_tight.stl", seed=9)
    un["seed"] = 9
    (HERE / "unsound.json").write_text(json.dumps(un, indent=1, ensure_ascii=False) + "\n")
    TM = 0.3

    minimal = {"schema": "stlc.certificate/1", "verdict": "certified", "delta": 0.5, "paper_delta": None,
               "spec": "model single_integrator\npredicate safe = 1 - x ^ 2 >= 0\nspec = G[0, 1] safe\n",
               "model": {"name": "single_integrator"}, "certified_set": {},
               "conjuncts": [{"formula": "G[0, 1] safe", "fragment": "delta0", "certified": 0.5}]}
    (HERE / "minimal.json").write_text(json.dumps(minimal, indent=1, ensure_ascii=False) + "\n")


if __name__ == "__main__":
    main()
