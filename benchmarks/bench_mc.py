"""Monte Carlo, nominal Δ_d simulation, workers and trial scaling, on examples/segway.stl.

    python -m benchmarks.bench_mc [--quick]

* **Monte Carlo at matched accuracy** (``stlc.validate``'s chunk: N trials from X₀, 2 s, at the
  task's default dt = 0.01, δ = 0.5, constant and piecewise families, scored with ρ(φ, 0) of
  ``F[0,2] mu1 & G[0,2] mu2`` and of each conjunct).  The robustness error of every method is
  measured against DOP853 at rtol 1e-12 on the first ``ref`` trials (same held disturbances:
  the solve restarts at every piece boundary).  The baseline is a per-trial ``solve_ivp`` RK45
  loop at the largest rtol (of 1e-3, 3e-4, …) whose robustness error is at most stlc's (atol =
  rtol·1e-3), with two right-hand sides: a *scalar* one (the closed loop in ``math``, the fastest
  fair per-trial RHS) and the *kernel* one (stlc's generated f_cl on a batch of one, what
  ``simulate_scipy`` does).  Its time on the ``ref`` trials is extrapolated to N (per-trial cost
  does not depend on the trial).  Also: a hand-written numpy batched RK4
  (:mod:`benchmarks.hand_rk4`) on the same trials and held tables (given to it, not drawn),
  whose robustness must agree with stlc's.
* **Δ_d nominal**: the undisturbed runs from a 21⁴ grid of X₀ over the horizon at the
  certification's default dt, in chunks, scored the same way; the baseline is the same
  solve_ivp loop on an evenly spaced subsample, extrapolated (labelled).
* **Workers**: ``validate`` serially, with 2 worker processes and with a 2-worker Dask
  LocalCluster; the JSON of the results must be identical.  Times are of a warm executor (the
  pool started and the kernels compiled once per worker beforehand); the cold start is
  reported separately.
* **Scaling**: ``validate`` time against the number of trials; log-log slope.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

SPEC = ROOT / "examples" / "segway.stl"
RTOLS = (1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 3e-6, 1e-6, 3e-7, 1e-7, 3e-8, 1e-8)


def _task():
    from stlc.task import load_task

    return load_task(str(SPEC))


def _med(ts):
    return float(statistics.median(ts))


def _scalar_rhs(K):
    """The Segway closed loop (models/segway.yaml, u = −K x) in ``math``, plus a held ``d``."""
    k0, k1, k2, k3 = (float(k) for k in K)
    sin, cos = math.sin, math.cos

    def rhs(t, y, d):
        x, v, th, w = y
        u = -(k0 * x + k1 * v + k2 * th + k3 * w)
        s, c = sin(th), cos(th)
        dv = (c * (-1.8 * u + 11.5 * v + 9.8 * s) - 10.9 * u + 68.4 * v - 1.2 * w * w * s) / (c - 24.7)
        dw = ((9.3 * u - 58.8 * v) * c + 38.6 * u - 243.5 * v - s * (208.3 + w * w * c)) / (c * c - 24.7)
        return [v + d[0], dv + d[1], w + d[2], dw + d[3]]

    return rhs


def _kernel_rhs(f_cl):
    def rhs(t, y, d):
        return f_cl(y[None, :])[0] + d

    return rhs


def _ivp_states(rhs, X0, values, cuts, times, method, rtol, atol):
    """Per-trial solve_ivp with d constant on each ``[cuts[j], cuts[j+1]]``: ``(N, T+1, n)``."""
    from scipy.integrate import solve_ivp

    N, n = X0.shape
    out = np.empty((N, times.size, n))
    for i in range(N):
        y = X0[i]
        out[i, 0] = y
        for j in range(len(cuts) - 1):
            a, b = cuts[j], cuts[j + 1]
            ks = np.flatnonzero((times > a + 1e-12) & (times <= b + 1e-12))
            sol = solve_ivp(rhs, (a, b), y, method=method, rtol=rtol, atol=atol,
                            t_eval=times[ks] if ks.size else None, args=(values[i, j],))
            if ks.size:
                out[i, ks] = sol.y.T[-ks.size:]
            y = sol.y[:, -1]
    return out


def _rho(scorer, S, times):
    N, T1, n = S.shape
    Hh = scorer.h_all(S.reshape(N * T1, n)).reshape(N, T1, -1)
    return scorer.score(times, {j: Hh[:, :, j] for j in range(Hh.shape[2])})[0]


def monte_carlo(trials: int, ref: int, repeats: int, delta: float = 0.5, seed: int = 0,
                chunk: int = 1024) -> list[dict]:
    from benchmarks import hand_rk4
    from stlc.numerics.simulate import simulate
    from stlc.validate._common import Scorer, pick_dt
    from stlc.validate.montecarlo import _Context, _family, _simulate_chunk
    from stlc.validate.sampling import sample_set

    task = _task()
    scorer = Scorer(task)
    dt, H = pick_dt(task, None), scorer.horizon
    T = int(round(H / dt))
    times = dt * np.arange(T + 1)
    X0 = sample_set((task.initial.box.lo, task.initial.box.hi), trials, seed=seed)
    dom = (task.domain.lo, task.domain.hi)
    K = np.asarray(task.model.controller.K, dtype=np.float64).reshape(-1)
    f_hand = hand_rk4.segway_closed_loop(K)
    probe = np.random.default_rng(1).uniform(-0.5, 0.5, (64, 4))
    if not np.allclose(f_hand(probe), task.kernels.f_cl(probe), rtol=1e-13, atol=1e-13):
        raise AssertionError("the hand-written closed loop differs from the model's")
    rows = []
    for family in ("constant", "piecewise"):
        fam = _family(family, delta, seed, scorer)
        ctx = _Context(scorer, task.kernels.f_cl, fam, dom, H, dt, simulate)
        # the held values, piece by piece, and the table the hand-written RK4 is given
        b = fam.bind(np.arange(trials), 4, 0.0, float(times[-1]))
        cuts = np.unique(np.r_[0.0, b.breakpoints(), times[-1]])
        values = np.stack([b(0.5 * (cuts[j] + cuts[j + 1])) for j in range(len(cuts) - 1)], axis=1)
        table = np.stack([b(float(t)) for t in times[:-1]], axis=1)
        # stlc and the hand-written RK4 alternate, so that a change of the machine's load hits both
        t_stlc, t_hand, rho, rho_hand = [], [], None, None
        for _ in range(repeats):
            t0 = time.perf_counter()
            parts = [_simulate_chunk(ctx, s, X0[s:s + chunk]) for s in range(0, trials, chunk)]
            t_stlc.append(time.perf_counter() - t0)
            rho = np.concatenate([p.rho for p in parts])
            t0 = time.perf_counter()
            rho_hand = hand_rk4.monte_carlo(f_hand, X0, table, dt, *dom)[0]
            t_hand.append(time.perf_counter() - t0)
        d_hand = float(np.max(np.abs(rho_hand - rho)))
        if not d_hand < 1e-9:
            raise AssertionError(f"Monte Carlo {family}: hand-written RK4 and stlc disagree, {d_hand}")
        # the truth on the first `ref` trials, and each RK45 tolerance's robustness error
        truth = _rho(scorer, _ivp_states(_kernel_rhs(task.kernels.f_cl), X0[:ref], values[:ref], cuts,
                                          times, "DOP853", 1e-12, 1e-14), times)
        err_stlc = float(np.max(np.abs(rho[:ref] - truth)))
        row = {"family": family, "trials": trials, "dt": dt, "ref_trials": ref, "delta": delta,
               "t_stlc_s": _med(t_stlc), "runs_stlc": t_stlc, "err_stlc": err_stlc,
               "t_hand_s": _med(t_hand), "runs_hand": t_hand, "ratio_hand": _med(t_stlc) / _med(t_hand),
               "max_abs_drho_hand": d_hand, "min_rho": float(np.nanmin(rho))}
        for name, rhs in (("scalar", _scalar_rhs(K)), ("kernel", _kernel_rhs(task.kernels.f_cl))):
            chosen = None
            for rtol in RTOLS:
                t0 = time.perf_counter()
                S = _ivp_states(rhs, X0[:ref], values[:ref], cuts, times, "RK45", rtol, rtol * 1e-3)
                t_ref = (time.perf_counter() - t0) * trials / ref
                err = float(np.max(np.abs(_rho(scorer, S, times) - truth)))
                chosen = (rtol, err, t_ref)
                if err <= err_stlc:
                    break
            rtol, err, t_ref = chosen
            row[f"rk45_{name}"] = {"rtol": rtol, "err": err, "t_s_extrapolated": t_ref,
                                   "ratio": t_ref / _med(t_stlc), "matched": err <= err_stlc}
        rows.append(row)
    return rows


def _nominal_chunk(sim, task, scorer, X0c: np.ndarray, H: float, dt: float) -> np.ndarray:
    """As Δ_d's nominal stage does: full states, then h on them, then ρ(φ, 0) per run."""
    res = sim(task.kernels.f_cl, X0c, H, dt, record="full")
    X = res.states
    N, T1, n = X.shape
    flat = X.reshape(-1, n)
    sig = {j: np.asarray(k.h(flat), dtype=np.float64).reshape(N, T1)
           for j, k in enumerate(scorer.kernels)}
    return scorer.score(res.times, sig)[0]


def nominal(n: int, ref: int, repeats: int, chunk: int = 8192) -> dict:
    """Δ_d's nominal runs: undisturbed, from an n⁴ grid of X₀, at the task's default dt."""
    from stlc.numerics.simulate import simulate, simulate_scipy
    from stlc.validate._common import Scorer, pick_dt

    task = _task()
    scorer = Scorer(task)
    dt, H = pick_dt(task, None), scorer.horizon
    lo, hi = task.initial.box.lo, task.initial.box.hi
    mesh = np.meshgrid(*[np.linspace(a, b, n) for a, b in zip(lo, hi)], indexing="ij")
    X0 = np.stack([m.ravel() for m in mesh], axis=1)
    N = len(X0)
    ts, rho = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        rho = np.concatenate([_nominal_chunk(simulate, task, scorer, X0[s:s + chunk], H, dt)
                              for s in range(0, N, chunk)])
        ts.append(time.perf_counter() - t0)
    sub = np.linspace(0, N - 1, ref).astype(np.int64)
    ivp = functools.partial(simulate_scipy, method="RK45", rtol=1e-6, atol=1e-9)
    t0 = time.perf_counter()
    base = _nominal_chunk(ivp, task, scorer, X0[sub], H, dt)
    t_ref = (time.perf_counter() - t0) * N / ref
    drho = float(np.max(np.abs(rho[sub] - base)))
    if not drho < 1e-4:
        raise AssertionError(f"nominal: RK4 and solve_ivp disagree, max |Δρ| {drho}")
    return {"grid": f"{n}^4", "states": N, "dt": dt, "horizon": H, "ref_states": ref,
            "t_stlc_s": _med(ts), "t_solve_ivp_s_extrapolated": t_ref, "ratio": t_ref / _med(ts),
            "max_abs_drho": drho, "min_rho": float(np.nanmin(rho)), "runs_stlc": ts}


def workers(trials: int, repeats: int, dt: float | None = None) -> dict:
    """validate() on serial / 2 processes / Dask LocalCluster(2): speed-up and equality."""
    from stlc.parallel import get_executor
    from stlc.validate import validate

    task = _task()
    chunk = max(1, -(-trials // 4))  # 4 chunks: 2 per worker
    kw = dict(delta=0.5, trials=trials, seed=0, chunk=chunk, keep=2, dt=dt)
    out: dict = {"trials": trials, "chunk": chunk, "dt": dt, "rows": []}
    ref_json = None
    kinds = [("serial", {}), ("2 processes", {"workers": 2})]
    try:
        import distributed  # noqa: F401
        kinds.append(("Dask LocalCluster, 2 workers", {"workers": 2, "scheduler": "local"}))
    except ImportError:
        out["dask"] = "not installed"
    for label, ex_kw in kinds:
        t0 = time.perf_counter()
        with get_executor(**ex_kw) as ex:
            t_start = time.perf_counter() - t0
            t0 = time.perf_counter()
            validate(task, executor=ex, **{**kw, "trials": 2 * ex.workers, "chunk": 1})  # warm-up
            t_warm = t_start + time.perf_counter() - t0
            ts = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                res = validate(task, executor=ex, **kw)
                ts.append(time.perf_counter() - t0)
        js = json.dumps(res, allow_nan=False, sort_keys=True)
        if ref_json is None:
            ref_json = js
        equal = js == ref_json
        if not equal:
            raise AssertionError(f"workers: {label} gave a different result from the serial run")
        out["rows"].append({"executor": label, "t_s": _med(ts), "runs": ts, "cold_start_s": t_warm,
                            "identical_to_serial": equal})
    base = out["rows"][0]["t_s"]
    for r in out["rows"]:
        r["speedup"] = base / r["t_s"]
    return out


def scaling(trial_list: list[int], repeats: int = 2) -> list[dict]:
    from stlc.validate import validate

    task = _task()
    validate(task, delta=0.5, trials=8, seed=0, keep=0)  # warm-up
    out = []
    for n in trial_list:
        ts = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            validate(task, delta=0.5, trials=n, seed=0, keep=0)
            ts.append(time.perf_counter() - t0)
        out.append({"trials": n, "t_s": _med(ts), "runs": ts})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--part", choices=("all", "monte_carlo", "nominal", "workers", "scaling"), default="all",
                    help="run one part only (default: all)")
    args = ap.parse_args(argv)
    q, part = args.quick, args.part
    if part in ("all", "monte_carlo"):
        for r in monte_carlo(200 if q else 1000, 10 if q else 40, 2 if q else 7):
            sc, kn = r["rk45_scalar"], r["rk45_kernel"]
            print(f"Monte Carlo {r['trials']} trials, {r['family']}, dt {r['dt']:g}: stlc {r['t_stlc_s']:.3f} s "
                  f"(robustness error {r['err_stlc']:.1e}); RK45 rtol {sc['rtol']:g} (error {sc['err']:.1e}) "
                  f"scalar RHS {sc['t_s_extrapolated']:.2f} s = {sc['ratio']:.1f}x, kernel RHS "
                  f"{kn['t_s_extrapolated']:.2f} s = {kn['ratio']:.1f}x; hand-written RK4 {r['t_hand_s']:.3f} s, "
                  f"stlc/hand = {r['ratio_hand']:.2f}")
            print(json.dumps({k: v for k, v in r.items() if not k.startswith("runs")}))
    if part in ("all", "nominal"):
        print(nominal(9 if q else 21, 10 if q else 40, 1 if q else 3))
    if part in ("all", "workers"):
        print(workers(100 if q else 1000, 1 if q else 3))
    if part in ("all", "scaling"):
        print(scaling([100, 1000] if q else [100, 1000, 10000]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
