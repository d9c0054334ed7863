"""Monte Carlo, nominal Δ_d simulation, workers and trial scaling, on examples/segway.stl.

    python -m benchmarks.bench_mc [--quick]

* **Monte Carlo** (``stlc.validate``: N trials from X₀, 2 s, dt = 1e-3, δ = 0.5, constant and
  piecewise families, predicate signals recorded and scored with ρ(φ, 0) of the spec
  ``F[0,2] mu1 & G[0,2] mu2``): batched RK4 against a per-trial ``solve_ivp`` loop (RK45,
  rtol 1e-6, atol 1e-9, restarted at each breakpoint of the disturbance:
  ``stlc.numerics.simulate.simulate_scipy``) on the *same* trials, draws, kernels and scoring.
  The loop runs on the first ``ref`` trials, and its time is scaled by N/ref (per-trial cost does
  not depend on the trial); the robustness of every compared trial is reported as max |Δρ|.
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
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

SPEC = ROOT / "examples" / "segway.stl"


def _task():
    from stlc.task import load_task

    return load_task(str(SPEC))


def _contexts(task, family: str, delta: float, seed: int, dt: float):
    from stlc.numerics.simulate import simulate, simulate_scipy
    from stlc.validate._common import Scorer
    from stlc.validate.montecarlo import _Context, _family

    scorer = Scorer(task)
    fam = _family(family, delta, seed, scorer) if family != "none" else None
    dom = (task.domain.lo, task.domain.hi)
    ivp = functools.partial(simulate_scipy, method="RK45", rtol=1e-6, atol=1e-9)
    rk4 = _Context(scorer, task.kernels.f_cl, fam, dom, scorer.horizon, dt, simulate)
    ref = _Context(scorer, task.kernels.f_cl, fam, dom, scorer.horizon, dt, ivp)
    return rk4, ref


def _med(ts):
    return float(statistics.median(ts))


def monte_carlo(trials: int, ref: int, repeats: int, dt: float = 1e-3, delta: float = 0.5,
                seed: int = 0, chunk: int = 1024) -> list[dict]:
    from stlc.validate.montecarlo import _simulate_chunk
    from stlc.validate.sampling import sample_set

    task = _task()
    X0 = sample_set((task.initial.box.lo, task.initial.box.hi), trials, seed=seed)
    rows = []
    for family in ("constant", "piecewise"):
        rk4, ivp = _contexts(task, family, delta, seed, dt)
        t_rk4, t_ref, rho_rk4 = [], [], None
        for _ in range(repeats):
            t0 = time.perf_counter()
            parts = [_simulate_chunk(rk4, s, X0[s:s + chunk]) for s in range(0, trials, chunk)]
            t_rk4.append(time.perf_counter() - t0)
            rho_rk4 = np.concatenate([p.rho for p in parts])
        for _ in range(max(1, repeats // 2)):
            t0 = time.perf_counter()
            base = _simulate_chunk(ivp, 0, X0[:ref])
            t_ref.append((time.perf_counter() - t0) * trials / ref)
        drho = float(np.max(np.abs(rho_rk4[:ref] - base.rho)))
        if not drho < 1e-4:
            raise AssertionError(f"Monte Carlo {family}: RK4 and solve_ivp disagree, max |Δρ| {drho}")
        rows.append({"family": family, "trials": trials, "dt": dt, "ref_trials": ref,
                     "t_stlc_s": _med(t_rk4), "t_solve_ivp_s_extrapolated": _med(t_ref),
                     "ratio": _med(t_ref) / _med(t_rk4), "max_abs_drho": drho,
                     "min_rho": float(np.nanmin(rho_rk4)), "runs_stlc": t_rk4, "runs_ref": t_ref})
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
    args = ap.parse_args(argv)
    q = args.quick
    for r in monte_carlo(200 if q else 1000, 10 if q else 40, 2 if q else 3):
        print(r)
    print(nominal(9 if q else 21, 10 if q else 40, 1 if q else 3))
    print(workers(100 if q else 1000, 1 if q else 3))
    print(scaling([100, 1000] if q else [100, 1000, 10000]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
