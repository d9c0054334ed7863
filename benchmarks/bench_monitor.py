"""Benchmark of the vectorised robustness (stlc.numerics.robustness), ratios measured in one run.

    python -m benchmarks.bench_monitor            # from the repository root
    python -m benchmarks.bench_monitor --quick    # smaller sizes, for a smoke run

Cases, all with the nested formula (sampling step 10 ms, so windows of 100-500 samples)::

    φ = G[0,5]( F[0,1] p0  |  p1 U[0,2] p0 )  &  F[0,3] G[0,1] p1

1. one trace of 10⁵ samples; 2. one trace of 10⁶ samples; 3. a batch of 1000 traces × 2000.
Baselines, timed on the same inputs in the same run:

- the naive reference interpreter of ``tests/reference`` (per sample, straight from the
  definitions) on a 200-sample prefix, and
- RTAMT's discrete-time offline monitor (``pip install rtamt``), if it imports, with bounds in
  seconds via ``set_sampling_period``.  It costs milliseconds per sample, so it is timed on two
  traces of the batch and its per-sample time scaled to each case (marked ``RTAMT*``).  RTAMT's until is ``[t, t')`` (φ need not hold at t'),
  ours is closed ``[t, t']``; ``φ U ψ`` (closed) equals ``φ U (φ ∧ ψ)`` (half-open), so RTAMT is
  given that formula.  Values are asserted equal wherever both are finite.

4. the online monitor (:class:`stlc.OnlineMonitor`), one ``update`` per sample over a stream of
   2·10⁴ samples (first horizon included; with and without the bounds of ρ(φ, t₀) at every
   update, which RTAMT does not compute), against RTAMT's discrete-time online monitor
   (``pastify``-ed, one ``update`` per sample) on the first 1,500 samples of the same stream: a
   ratio of costs per sample.  RTAMT's pastified output at update k is ρ at sample k − 700 (the
   horizon, 7 s); those values are asserted equal to ours.

Predicate signals are smooth random waveforms from a seeded generator.  Times are the median
of a few repeats.  Not part of the test suite.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
if str(ROOT / "tests") not in sys.path:
    sys.path.insert(0, str(ROOT / "tests"))

from stlc.numerics.robustness import robustness  # noqa: E402
from stlc.spec import ir  # noqa: E402

DT = 0.01
P0 = ir.Pred(ir.Var("p0"), False, "p0")
P1 = ir.Pred(ir.Var("p1"), False, "p1")
FORMULA = ir.mk_and([
    ir.Always(0, 5, ir.mk_or([ir.Eventually(0, 1, P0), ir.Until(0, 2, P1, P0)])),
    ir.Eventually(0, 3, ir.Always(0, 1, P1)),
])
RTAMT_TEXT = ("(always[0,5]((eventually[0,1](p0)) or (p1 until[0,2] (p1 and p0)))) "
              "and (eventually[0,3](always[0,1](p1)))")


def waveforms(rng: np.random.Generator, batch: int, T: int) -> dict[ir.Pred, np.ndarray]:
    """Sums of a few random sinusoids plus noise, (batch, T) per predicate."""
    t = np.arange(T) * DT
    out = {}
    for p in (P0, P1):
        freq = rng.uniform(0.05, 2.0, size=(batch, 3, 1))
        phase = rng.uniform(0, 2 * np.pi, size=(batch, 3, 1))
        x = np.sin(2 * np.pi * freq * t + phase).sum(axis=1) * 0.5 + 0.4
        x += 0.05 * rng.standard_normal((batch, T))
        out[p] = x if batch > 1 else x[0]
    return out


def best_of(fn, repeats: int) -> tuple[float, object]:
    best, result = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def rtamt_monitor():
    try:
        import rtamt  # type: ignore[import-not-found]
    except Exception:  # noqa: BLE001 - any import failure means "not available"
        return None

    def run(times: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        spec = rtamt.StlDiscreteTimeSpecification()
        spec.declare_var("p0", "float")
        spec.declare_var("p1", "float")
        spec.set_sampling_period(int(round(DT * 1000)), "ms", 0.1)
        spec.spec = RTAMT_TEXT
        spec.parse()
        out = spec.evaluate({"time": times.tolist(), "p0": p0.tolist(), "p1": p1.tolist()})
        return np.array([v for _, v in out], dtype=np.float64)

    return run


def compare(ours: np.ndarray, theirs: np.ndarray, what: str) -> int:
    """Assert equality where both are finite; return how many samples were compared."""
    n = min(ours.size, theirs.size)
    a, b = ours[:n], theirs[:n]
    both = np.isfinite(a) & np.isfinite(b)
    if not np.allclose(a[both], b[both], rtol=0, atol=1e-12):
        k = int(np.flatnonzero(both & ~np.isclose(a, b, rtol=0, atol=1e-12))[0])
        raise AssertionError(f"{what}: stlc {a[k]!r} != baseline {b[k]!r} at sample {k}")
    return int(both.sum())


def median_of(fn, repeats: int) -> tuple[float, object]:
    """Median wall time of ``repeats`` calls (these machines are noisy) and the last result."""
    ts, result = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), result


def run(quick: bool = False) -> dict:
    """Measure every case; ``rows`` are dicts (case, samples, stlc_s, baseline, baseline_s,
    ratio = baseline_s / stlc_s, baseline_measured), ``checks`` the equality checks that passed."""
    rng = np.random.default_rng(20240611)
    sizes = (10**4, 10**5) if quick else (10**5, 10**6)
    batch = (100, 500) if quick else (1000, 2000)
    rows: list[dict] = []
    checks: list[str] = []

    from reference import robustness_ref as ref

    rt = rtamt_monitor()

    def row(case, n, ours, base, theirs, measured=True):
        rows.append({"case": case, "samples": int(n), "stlc_s": ours, "baseline": base,
                     "baseline_s": theirs, "ratio": None if theirs is None else theirs / ours,
                     "baseline_measured": measured})

    # naive reference on a prefix
    n_ref = 200
    sig = waveforms(rng, 1, n_ref)
    times = np.arange(n_ref) * DT
    t_fast, r_fast = median_of(lambda: robustness(FORMULA, times, sig), 5)
    t_ref, r_ref = median_of(lambda: np.array(ref.signal(FORMULA, list(times), lambda p, j: sig[p][j])),
                             1 if quick else 3)
    checks.append(f"reference, {n_ref} samples: {compare(r_fast.signal[0], r_ref, 'reference')} samples equal")
    row(f"1 × {n_ref} (naive reference)", n_ref, t_fast, "naive ref", t_ref)

    # RTAMT is O(T·W) in Python (milliseconds per sample), so it runs on a few traces of the
    # batch (the very inputs stlc scores) and its time per sample is scaled to each case; it is
    # linear in T for fixed windows.
    B, T = batch
    bsig = waveforms(rng, B, T)
    btimes = np.arange(T) * DT
    t_batch, r_batch = median_of(lambda: robustness(FORMULA, btimes, bsig), 3)
    rt_per_sample = None
    sub = 1 if quick else 2
    if rt is not None:
        t0 = time.perf_counter()
        for b in range(sub):
            v_rt = rt(btimes, bsig[P0][b], bsig[P1][b])
            n_eq = compare(r_batch.signal[b], v_rt, f"RTAMT on batch trace {b}")
            checks.append(f"RTAMT, batch trace {b} ({T} samples): {n_eq} samples equal")
        t_rt_sub = time.perf_counter() - t0
        rt_per_sample = t_rt_sub / (sub * T)
        one = {p: bsig[p][:sub] for p in (P0, P1)}
        t_one, _ = median_of(lambda: robustness(FORMULA, btimes, one), 5)
        row(f"{sub} × {T} (RTAMT measured)", sub * T, t_one, "RTAMT", t_rt_sub)

    def scaled(n: int) -> float | None:
        return None if rt_per_sample is None else rt_per_sample * n

    for T1 in sizes:
        sig = waveforms(rng, 1, T1)
        times = np.arange(T1) * DT
        reps = 3
        t_ours, r = median_of(lambda: robustness(FORMULA, times, sig), reps)
        row(f"1 × {T1:.0e}", T1, t_ours, "RTAMT*" if rt else "-", scaled(T1), False)
    row(f"{B} × {T}", B * T, t_batch, "RTAMT*" if rt else "-", scaled(B * T), False)
    online_row(rng, quick, row, checks)
    return {"rows": rows, "checks": checks, "rtamt": rt is not None,
            "rtamt_s_per_sample": rt_per_sample, "rtamt_traces": sub, "trace_samples": T,
            "formula": RTAMT_TEXT.replace("(p1 and p0)", "p0  [closed U]")}


def rtamt_online():
    try:
        import rtamt  # type: ignore[import-not-found]
    except Exception:  # noqa: BLE001
        return None
    spec = rtamt.StlDiscreteTimeSpecification()
    spec.declare_var("p0", "float")
    spec.declare_var("p1", "float")
    spec.set_sampling_period(int(round(DT * 1000)), "ms", 0.1)
    spec.spec = RTAMT_TEXT
    spec.parse()
    spec.pastify()
    return spec


def online_row(rng, quick: bool, row, checks) -> None:
    """Cost per sample of stlc.OnlineMonitor against RTAMT's online monitor (case 4)."""
    from stlc.online import OnlineMonitor

    text = ("predicate p0 = p0 >= 0\npredicate p1 = p1 >= 0\n"
            "spec = G[0,5] (F[0,1] p0 | p1 U[0,2] p0) & F[0,3] G[0,1] p1\n")
    n_ours = 3000 if quick else 20000
    n_rt = 900 if quick else 1500
    sig = waveforms(rng, 1, n_ours)
    a, b = sig[P0].tolist(), sig[P1].tolist()

    def ours(bounds: bool):
        m = OnlineMonitor(text, bounds=bounds)
        out = []
        for k in range(n_ours):
            out.extend(v for _, v in m.update(k * DT, p0=a[k], p1=b[k]).decided)
        return out

    t_ours, decided = median_of(lambda: ours(False), 1 if quick else 3)
    t_bounds, decided_b = median_of(lambda: ours(True), 1)
    if decided_b != decided:
        raise AssertionError("the online monitor's values depend on bounds=")
    per_ours = t_ours / n_ours
    spec = rtamt_online()
    if spec is None:
        row(f"online, 1 × {n_ours:.0e} stream", n_ours, t_ours, "-", None)
        return
    t0 = time.perf_counter()
    theirs = [spec.update(k, [("p0", a[k]), ("p1", b[k])]) for k in range(n_rt)]
    t_rt = time.perf_counter() - t0
    delay = int(round(7.0 / DT))
    n_eq = compare(np.array(decided[: n_rt - delay]), np.array(theirs[delay:]), "RTAMT online")
    checks.append(f"RTAMT online, {n_rt} updates: {n_eq} delayed values equal")
    per_rt = t_rt / n_rt
    row(f"online, per sample ({n_ours:.0e} stream)", 1, per_ours, "RTAMT online", per_rt)
    row("online + bounds at each update, per sample", 1, t_bounds / n_ours, "RTAMT online", per_rt)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller sizes (a smoke run)")
    args = ap.parse_args(argv)
    res = run(args.quick)
    print(f"formula: {res['formula']}")
    print(f"sampling step {DT} s; rtamt: {'available' if res['rtamt'] else 'not installed'}\n")
    head = f"{'case':<44} {'samples':>8} {'stlc [s]':>10} {'baseline':>12} {'base [s]':>10} {'ratio':>9}"
    print(head)
    print("-" * len(head))
    for r in res["rows"]:
        ratio = f"{r['ratio']:8.1f}x" if r["ratio"] is not None else "-"
        th = f"{r['baseline_s']:10.4g}" if r["baseline_s"] is not None else f"{'-':>10}"
        print(f"{r['case']:<44} {r['samples']:>8.0e} {r['stlc_s']:10.4g} {r['baseline']:>12} {th} {ratio:>9}")
    print()
    if res["rtamt"]:
        print(f"RTAMT*: measured on {res['rtamt_traces']} traces x {res['trace_samples']} samples "
              f"({res['rtamt_s_per_sample'] * 1e3:.2f} ms per sample), scaled linearly to the case size")
    for c in res["checks"]:
        print("check:", c)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
