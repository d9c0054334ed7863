"""Batched RK4 (stlc.numerics.simulate) against a per-trial solve_ivp loop, on the Segway.

    python -m benchmarks.bench_simulate [--trials 1000] [--ref-trials 200] [--repeats 5]

Workload (issue 5): N Segway trials over 2 s at dt = 1e-3 (2,000 RK4 steps, 2,001 samples,
full trajectories recorded), initial states uniform in ``|x_i| ≤ 0.1`` (seeded), disturbances
at δ = 0.5 from the ``constant`` and ``piecewise`` (τ = 0.1 s) families.

Baseline, measured in the same run on the same trials and the same disturbance draws: a loop of
``scipy.integrate.solve_ivp`` (RK45, rtol 1e-6, atol 1e-9, ``t_eval`` = the 2,001 sample times)
with two right-hand sides: a hand-written *scalar* one (``math.sin``, no numpy overhead, the
fastest fair per-trial baseline) and the *numpy* one (the batched ``f_segway`` on a batch of one,
what a per-trial loop over a vectorised model does, and what ``simulate_scipy`` does).  The piecewise case restarts the solve at each of the 20 piece boundaries,
the correct way to integrate a discontinuous input.  The baseline runs on the first
``--ref-trials`` trials and its time is extrapolated linearly to N (per-trial cost is
independent of the trial); ``--ref-trials N`` runs it on all trials.

Also reported (untimed): RK4's own error against DOP853 at rtol 1e-12 on ``--check-trials``
trials, which shows that the baseline agreement is limited by the baseline's tolerance.

Reported: median over ``--repeats`` runs of each time and of the per-run ratio, and the
agreement of trajectories, final states and the robustness ``ρ = min_k (0.4 − |θ_k|)`` of
``G[0,2] |θ| ≤ 0.4`` between the two integrators.  The Segway closed loop is written by hand
here (issue 3's equations, LQR ``u = −K x``, K ≈ [−1, −13.825, −18.565, −6.676]).
"""

from __future__ import annotations

import argparse
import math
import platform
import statistics
import time

import numpy as np
from scipy.integrate import solve_ivp

from stlc.numerics.disturbances import ConstantDisturbance, PiecewiseDisturbance
from stlc.numerics.simulate import simulate

K = (-1.0, -13.825, -18.565, -6.676)
KA = np.array(K)


def f_segway(X: np.ndarray) -> np.ndarray:
    """Batched closed loop ``(N, 4) -> (N, 4)``."""
    v, th, w = X[:, 1], X[:, 2], X[:, 3]
    u = -(X @ KA)
    s, c = np.sin(th), np.cos(th)
    dv = (c * (-1.8 * u + 11.5 * v + 9.8 * s) - 10.9 * u + 68.4 * v - 1.2 * w * w * s) / (c - 24.7)
    dw = ((9.3 * u - 58.8 * v) * c + 38.6 * u - 243.5 * v - s * (208.3 + w * w * c)) / (c * c - 24.7)
    out = np.empty_like(X)
    out[:, 0] = v
    out[:, 1] = dv
    out[:, 2] = w
    out[:, 3] = dw
    return out


def f_row(t: float, y, d) -> list[float]:
    """Scalar closed loop plus a held disturbance ``d`` (the baseline's RHS)."""
    x, v, th, w = y
    u = -(K[0] * x + K[1] * v + K[2] * th + K[3] * w)
    s, c = math.sin(th), math.cos(th)
    dv = (c * (-1.8 * u + 11.5 * v + 9.8 * s) - 10.9 * u + 68.4 * v - 1.2 * w * w * s) / (c - 24.7)
    dw = ((9.3 * u - 58.8 * v) * c + 38.6 * u - 243.5 * v - s * (208.3 + w * w * c)) / (c * c - 24.7)
    return [v + d[0], dv + d[1], w + d[2], dw + d[3]]


def f_row_numpy(t: float, y: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The batched closed loop on a batch of one, plus ``d``: the naive per-trial RHS."""
    return f_segway(y[None, :])[0] + d


def baseline(x0: np.ndarray, times: np.ndarray, bound, cuts: np.ndarray, rtol: float, atol: float,
             rhs: str, method: str = "RK45") -> np.ndarray:
    """Per-trial solve_ivp loop; the disturbance is constant on each ``[cuts[j], cuts[j+1]]``."""
    N = x0.shape[0]
    out = np.empty((N, times.size, 4))
    fun = f_row if rhs == "scalar" else f_row_numpy
    for i in range(N):
        x = x0[i]
        for a, b in zip(cuts[:-1], cuts[1:]):
            d = bound(0.5 * (a + b))[i]
            d = tuple(d) if rhs == "scalar" else np.array(d)
            mask = (times >= a) & (times <= b)
            sol = solve_ivp(fun, (a, b), x, method=method, rtol=rtol, atol=atol,
                            t_eval=times[mask], args=(d,))
            out[i, mask] = sol.y.T
            x = sol.y[:, -1]
    return out


def robustness(states: np.ndarray) -> np.ndarray:
    return np.min(0.4 - np.abs(states[:, :, 2]), axis=1)


def run(args: argparse.Namespace) -> None:
    rng = np.random.default_rng(args.seed)
    x0 = rng.uniform(-0.1, 0.1, (args.trials, 4))
    t_final, dt = 2.0, 1e-3
    families = {
        "constant": ConstantDisturbance(args.delta, seed=args.seed),
        "piecewise": PiecewiseDisturbance(args.delta, seed=args.seed, tau=0.1),
    }
    M = min(args.ref_trials, args.trials)
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}")
    print(f"workload: {args.trials} Segway trials, t_final={t_final} s, dt={dt}, record=full, "
          f"delta={args.delta}, seed={args.seed}")
    print(f"baseline: per-trial solve_ivp RK45 rtol={args.rtol:g} atol={args.atol:g}, "
          f"{M} of {args.trials} trials timed and extrapolated x{args.trials / M:g}; "
          f"{args.repeats} runs, medians")
    rhs_kinds = ["scalar", "numpy"] if args.baseline == "both" else [args.baseline]
    for name, fam in families.items():
        t_rk4: list[float] = []
        t_ref: dict[str, list[float]] = {k: [] for k in rhs_kinds}
        ratios: dict[str, list[float]] = {k: [] for k in rhs_kinds}
        refs: dict[str, np.ndarray] = {}
        for _ in range(args.repeats):
            t = time.perf_counter()
            res = simulate(f_segway, x0, t_final, dt, disturbance=fam)
            t_rk4.append(time.perf_counter() - t)
            bound = fam.bind(np.arange(M), 4, 0.0, float(res.times[-1]))
            cuts = np.r_[0.0, bound.breakpoints(), res.times[-1]]
            for kind in rhs_kinds:
                t = time.perf_counter()
                refs[kind] = baseline(x0[:M], res.times, bound, cuts, args.rtol, args.atol, kind)
                t_ref[kind].append((time.perf_counter() - t) * args.trials / M)
                ratios[kind].append(t_ref[kind][-1] / t_rk4[-1])
        print(f"{name}: stlc RK4 {statistics.median(t_rk4):.3f} s "
              f"(runs: {', '.join(f'{v:.3f}' for v in t_rk4)}); blow-ups {int(res.blew_up.sum())}, "
              f"min robustness {robustness(res.states).min():.4f}")
        # RK4's own error: against a tight DOP853 solve on a few trials (not timed)
        C = min(args.check_trials, args.trials)
        if C:
            tight = baseline(x0[:C], res.times, bound, cuts, 1e-12, 1e-14, "scalar", method="DOP853")
            print(f"  RK4 error vs solve_ivp DOP853 rtol=1e-12 on {C} trials: "
                  f"max|dx| {np.max(np.abs(res.states[:C] - tight)):.2e}")
        for kind in rhs_kinds:
            ref = refs[kind]
            traj = np.max(np.abs(res.states[:M] - ref))
            fin = np.max(np.abs(res.final[:M] - ref[:, -1]))
            rho = np.max(np.abs(robustness(res.states[:M]) - robustness(ref)))
            print(f"  vs solve_ivp loop, {kind:6s} RHS: {statistics.median(t_ref[kind]):7.3f} s  "
                  f"ratio {statistics.median(ratios[kind]):5.1f}x "
                  f"(runs: {', '.join(f'{r:.1f}' for r in ratios[kind])})")
            print(f"    agreement on {M} trials: max|dx| trajectory {traj:.2e}, final {fin:.2e}, "
                  f"robustness {rho:.2e}")


def measure(trials: int = 1000, ref_trials: int = 40, repeats: int = 3, delta: float = 0.5,
            seed: int = 0, rtol: float = 1e-6, atol: float = 1e-9,
            rhs_kinds: tuple[str, ...] = ("scalar", "numpy")) -> list[dict]:
    """The comparison of :func:`run` as data, for ``python -m benchmarks``: one dict per
    (family, RHS) with the median times (the baseline extrapolated from ``ref_trials``), the
    median ratio and the agreement; raises if the robustness differs by 1e-4 or more."""
    rng = np.random.default_rng(seed)
    x0 = rng.uniform(-0.1, 0.1, (trials, 4))
    t_final, dt = 2.0, 1e-3
    families = {"constant": ConstantDisturbance(delta, seed=seed),
                "piecewise": PiecewiseDisturbance(delta, seed=seed, tau=0.1)}
    M = min(ref_trials, trials)
    rows = []
    for name, fam in families.items():
        t_rk4: list[float] = []
        t_ref: dict[str, list[float]] = {k: [] for k in rhs_kinds}
        refs: dict[str, np.ndarray] = {}
        for _ in range(repeats):
            t = time.perf_counter()
            res = simulate(f_segway, x0, t_final, dt, disturbance=fam)
            t_rk4.append(time.perf_counter() - t)
            bound = fam.bind(np.arange(M), 4, 0.0, float(res.times[-1]))
            cuts = np.r_[0.0, bound.breakpoints(), res.times[-1]]
            for kind in rhs_kinds:
                t = time.perf_counter()
                refs[kind] = baseline(x0[:M], res.times, bound, cuts, rtol, atol, kind)
                t_ref[kind].append((time.perf_counter() - t) * trials / M)
        for kind in rhs_kinds:
            drho = float(np.max(np.abs(robustness(res.states[:M]) - robustness(refs[kind]))))
            if not drho < 1e-4:
                raise AssertionError(f"{name}/{kind}: RK4 and solve_ivp disagree, |Δρ| = {drho}")
            rows.append({"family": name, "rhs": kind, "trials": trials, "ref_trials": M,
                         "t_stlc_s": statistics.median(t_rk4), "t_ref_s": statistics.median(t_ref[kind]),
                         "ratio": statistics.median(t_ref[kind]) / statistics.median(t_rk4),
                         "max_abs_drho": drho, "runs_stlc": t_rk4, "runs_ref": t_ref[kind]})
    return rows


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=1000)
    p.add_argument("--ref-trials", type=int, default=200)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--delta", type=float, default=0.5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rtol", type=float, default=1e-6)
    p.add_argument("--atol", type=float, default=1e-9)
    p.add_argument("--check-trials", type=int, default=5,
                   help="trials compared with a tight DOP853 solve to show RK4's own error")
    p.add_argument("--baseline", choices=["both", "scalar", "numpy"], default="both",
                   help="per-trial RHS: scalar math (fastest) and/or the batched f on one row")
    run(p.parse_args(argv))


if __name__ == "__main__":
    main()
