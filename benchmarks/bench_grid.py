"""δ⁰ grid pass on the Segway: generated kernels vs hand-written numpy vs a naive Python loop.

    python -m benchmarks.bench_grid [--n 41 61] [--repeats 3] [--chunk 65536]

The quotient of Akella & Ames (Thm. 1) for h₂ = 10(0.3² − θ²) − 2θθ̇, α(h) = h,

    q(x) = (∇h(x) · f_cl(x) + α(h(x))) / ‖∇h(x)‖,    δ⁰ estimate = min_{x ∈ grid} q(x),

over an n⁴ grid of the Segway domain, **chunked**: the points of flat indices ``[s, s+chunk)``
are generated from the multi-index (never the whole grid), q is evaluated, and each chunk
returns ``(min q, flat index)`` through :func:`stlc.parallel.map_chunks`; the chunks are reduced
with :func:`stlc.parallel.reduce_min` (smallest index wins ties).  Points with ∇h = 0 (q not
finite) are skipped, as in :mod:`benchmarks.bench_codegen`.

Each grid size runs in a **child process** (``--child``), which reports its own peak RSS
(``getrusage(RUSAGE_SELF).ru_maxrss``): with chunking it stays flat as the grid grows.  The
generated and the hand-written passes are interleaved, median of ``--repeats``; before them,
every chunk of the two is compared in an untimed pass (rtol 1e-12) and the minima must agree.  The naive baseline
(a Python loop with ``math``, point by point) runs on an evenly spaced subsample and is compared
point by point with the generated kernels; its time is per point, scaled to the grid (labelled).

**The stage itself** (``--stage N [--workers W]``): stlc's own δ⁰ grid pass,
:func:`stlc.certify.delta0.grid_estimate`, for ``G[0,2] mu2`` of ``examples/segway.stl`` (its
literal barrier and all 19 gains γ of the sweep) on the N⁴ grid of the domain, serially or on a
pool of W processes (chunks shipped through :func:`stlc.parallel.map_chunks`, workers rebuilding
the barriers from the task's recipe).  The child reports its wall time, its own peak RSS and the
largest peak RSS of its pool workers (``RUSAGE_CHILDREN``), and a digest of the full grid stats so
that serial and parallel runs are compared for equality.  ``--full`` adds the 81⁴ row
(43 M points; aim: peak RSS < 1 GB).

    python -m benchmarks.bench_grid --stage 81            # the 81⁴ memory row alone
    python -m benchmarks.bench_grid --stage 41 --workers 2
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks.bench_codegen import SPEC, make_hand  # noqa: E402

CHUNK = 65_536


def setup():
    from stlc.model import load_model
    from stlc.spec import parse_spec
    from stlc.symbolic import compile_kernels

    model = load_model("segway")
    kernels = compile_kernels(model, parse_spec(SPEC, model.signature()))
    lo = np.array([float(s.lo) for s in model.states])
    hi = np.array([float(s.hi) for s in model.states])
    return model, kernels, lo, hi


def grid_points(axes: list[np.ndarray], start: int, stop: int) -> np.ndarray:
    """Points of flat (C-order) indices start..stop−1, shape (stop − start, n)."""
    idx = np.unravel_index(np.arange(start, stop), tuple(len(a) for a in axes))
    return np.stack([a[i] for a, i in zip(axes, idx)], axis=1)


def q_generated(kernels, X: np.ndarray) -> np.ndarray:
    p = kernels.predicate("mu2")
    F = kernels.f_cl(X)
    G = p.grad_h(X)
    h = p.h(X)
    return (np.einsum("ij,ij->i", G, F) + p.alpha(h)) / np.sqrt(np.einsum("ij,ij->i", G, G))


def q_naive(K: np.ndarray, X: np.ndarray) -> np.ndarray:
    """The same formula point by point in plain Python (the obviously-correct slow baseline)."""
    k0, k1, k2, k3 = (float(v) for v in K.ravel())
    out = np.empty(len(X))
    for i, (x, v, th, dth) in enumerate(X.tolist()):
        u = -(k0 * x + k1 * v + k2 * th + k3 * dth)
        c, s = math.cos(th), math.sin(th)
        d2 = dth * dth
        f2 = dth
        f3 = ((9.3 * u - 58.8 * v) * c + 38.6 * u - 243.5 * v - s * (208.3 + d2 * c)) / (c * c - 24.7)
        h = 10.0 * (0.09 - th * th) - 2.0 * th * dth
        g2, g3 = -20.0 * th - 2.0 * dth, -2.0 * th
        nrm = math.sqrt(g2 * g2 + g3 * g3)
        out[i] = (g2 * f2 + g3 * f3 + h) / nrm if nrm > 0 else math.nan
    return out


def _chunk_min(q: np.ndarray, start: int) -> tuple[float, int]:
    ok = np.isfinite(q)
    if not ok.any():
        return math.nan, -1
    qq = np.where(ok, q, np.inf)
    k = int(np.argmin(qq))
    return float(qq[k]), start + k


# The worker state of a process: compiled once, then reused by every chunk.
_STATE: dict = {}


def grid_chunk(i: int, payload: tuple) -> tuple[float, int]:
    """Module-level chunk function for :func:`stlc.parallel.map_chunks`: ``(n, lo, hi, start,
    stop)`` → (min q, flat index) with the generated kernels."""
    n, lo, hi, start, stop = payload
    if "kernels" not in _STATE:
        _STATE["kernels"] = setup()[1]
    axes = [np.linspace(a, b, n) for a, b in zip(lo, hi)]
    with np.errstate(divide="ignore", invalid="ignore"):
        return _chunk_min(q_generated(_STATE["kernels"], grid_points(axes, start, stop)), start)


def grid_pass(n: int, lo, hi, chunk: int = CHUNK, executor=None) -> tuple[float, int]:
    """min q over the n⁴ grid through the execution seam (chunks are tiny descriptors)."""
    from stlc.parallel import map_chunks, reduce_min

    total = n ** len(lo)
    payloads = ((n, lo, hi, s, min(total, s + chunk)) for s in range(0, total, chunk))
    return reduce_min(map_chunks(grid_chunk, payloads, executor))


def child(n: int, repeats: int, chunk: int, hand_too: bool) -> dict:
    """One grid size, in this (child) process: timings, minima and peak RSS."""
    from stlc.parallel import estimate_and_check, reduce_min

    model, kernels, lo, hi = setup()
    _STATE["kernels"] = kernels
    hand = make_hand(model.controller.matrix("K"))
    axes = [np.linspace(a, b, n) for a, b in zip(lo, hi)]
    total = n ** 4
    # per chunk: X, F, G (3 × 4 floats) and ~8 temporaries of one float per point
    estimate_and_check(chunk, 8 * (12 + 8), what=f"δ⁰ grid {n}⁴, chunks of {chunk}")
    t_gen: list[float] = []
    t_hand: list[float] = []
    res_hand = None

    def hand_pass(check: bool) -> tuple[float, int]:
        parts = []
        for s in range(0, total, chunk):
            X = grid_points(axes, s, min(total, s + chunk))
            qh = hand(X, len(X))
            if check:  # equality of results, chunk by chunk (an untimed pass)
                np.testing.assert_allclose(q_generated(kernels, X), qh, rtol=1e-12, atol=1e-12,
                                           equal_nan=True)
            parts.append(_chunk_min(qh, s))
        return reduce_min(parts)

    with np.errstate(divide="ignore", invalid="ignore"):
        if hand_too:
            res_hand = hand_pass(check=True)
        for _ in range(repeats):  # interleaved, so that machine noise hits both alike
            t0 = time.perf_counter()
            res_gen = grid_pass(n, lo, hi, chunk)
            t_gen.append(time.perf_counter() - t0)
            if hand_too:
                t0 = time.perf_counter()
                hand_pass(check=False)
                t_hand.append(time.perf_counter() - t0)
    out = {"n": n, "points": total, "chunk": chunk, "t_gen": t_gen, "t_hand": t_hand,
           "min_gen": res_gen[0], "argmin_gen": res_gen[1],
           "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}
    if hand_too:
        out["min_hand"], out["argmin_hand"] = res_hand
        if not (abs(res_gen[0] - res_hand[0]) <= 1e-12 * max(1.0, abs(res_gen[0]))):
            raise AssertionError(f"grid minima differ: generated {res_gen} vs hand-written {res_hand}")
    return out


def run_child(n: int, repeats: int, chunk: int = CHUNK, hand_too: bool = True) -> dict:
    cmd = [sys.executable, "-m", "benchmarks.bench_grid", "--child", str(n), "--repeats",
           str(repeats), "--chunk", str(chunk)] + ([] if hand_too else ["--gen-only"])
    p = subprocess.run(cmd, cwd=str(ROOT), capture_output=True, text=True, check=False)
    if p.returncode != 0:
        raise RuntimeError(f"grid child {n}⁴ failed:\n{p.stderr[-3000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def naive_row(n: int, sub: int) -> dict:
    """The naive loop on ``sub`` evenly spaced points of the n⁴ grid, vs the generated kernels."""
    model, kernels, lo, hi = setup()
    axes = [np.linspace(a, b, n) for a, b in zip(lo, hi)]
    total = n ** 4
    flat = np.linspace(0, total - 1, sub).astype(np.int64)
    idx = np.unravel_index(flat, (n,) * 4)
    X = np.stack([a[i] for a, i in zip(axes, idx)], axis=1)
    K = model.controller.matrix("K")
    t0 = time.perf_counter()
    qn = q_naive(K, X)
    t_naive = time.perf_counter() - t0
    with np.errstate(divide="ignore", invalid="ignore"):
        qg = q_generated(kernels, X)
    qg = np.where(np.isfinite(qg), qg, np.nan)  # ∇h = 0: ±inf or nan, "skipped" either way
    np.testing.assert_allclose(qg, qn, rtol=1e-12, atol=1e-12, equal_nan=True)
    return {"points": sub, "t_naive": t_naive, "s_per_point": t_naive / sub}


def _worker_peak(i: int, pause: float) -> tuple[int, float]:
    """(pid, peak RSS in MB) of the worker process that runs it: ``VmHWM`` of /proc/self/status
    (Linux), else ``ru_maxrss``.  Pool workers are grandchildren under forkserver, so the
    parent's ``RUSAGE_CHILDREN`` does not see them while the pool lives."""
    import os

    time.sleep(pause)  # so that every worker of the pool takes one of these
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return os.getpid(), int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return os.getpid(), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def stage_child(n: int, workers: int = 1, repeats: int = 1, chunk: int = CHUNK) -> dict:
    """stlc's δ⁰ grid pass on the Segway's n⁴ grid, in this (child) process (see the docstring)."""
    import hashlib

    from stlc.certify import grid as G
    from stlc.certify.delta0 import GAMMAS, _member_fns, grid_estimate, grid_source, literal_barriers
    from stlc.parallel import get_executor
    from stlc.spec.fragments import classify
    from stlc.task import load_task

    task = load_task(str(ROOT / "examples" / "segway.stl"))
    conj = next(c for c in classify(task.spec.formula) if c.fragment == "delta0")
    lits = literal_barriers(conj, task)
    ax = G.axes(task.domain.lo, task.domain.hi, n)
    runs: list[float] = []
    t_cold = math.nan
    with get_executor(workers) as ex:
        src = grid_source(conj, task, lits, executor=ex)
        for k in range(repeats + (1 if workers > 1 else 0)):   # the first pool run starts workers
            t0 = time.perf_counter()
            st = grid_estimate(lits, _member_fns(lits), task.kernels.f_cl, ax, gammas=GAMMAS,
                               chunk=chunk, executor=ex, source=src)
            dt = time.perf_counter() - t0
            if workers > 1 and k == 0:
                t_cold = dt
            else:
                runs.append(dt)
        peaks = dict(ex.map(_worker_peak, range(4 * workers), [0.2] * (4 * workers))) if workers > 1 else {}
    best = sorted((bi, gi, v, i) for (bi, gi), (v, i) in st.best.items())
    digest = hashlib.sha256(repr((best, st.total, st.points_in_set, st.zero_grad_inside,
                                  st.zero_grad_boundary)).encode()).hexdigest()
    v, i = min(((v, i) for _, _, v, i in best), key=lambda t: (t[0], t[1]))
    return {"n": n, "points": st.total, "workers": workers, "chunk": chunk, "gammas": len(GAMMAS),
            "t_runs": runs, "t_cold_s": t_cold, "points_in_set": st.points_in_set,
            "min_q_over_gammas": v, "argmin": i, "stats_sha256": digest,
            "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            "maxrss_workers_mb": max(peaks.values(), default=0.0), "worker_peaks_mb": peaks}


def run_stage(n: int, workers: int = 1, repeats: int = 1, chunk: int = CHUNK) -> dict:
    cmd = [sys.executable, "-m", "benchmarks.bench_grid", "--stage", str(n), "--workers",
           str(workers), "--repeats", str(repeats), "--chunk", str(chunk)]
    p = subprocess.run(cmd, cwd=str(ROOT), capture_output=True, text=True, check=False)
    if p.returncode != 0:
        raise RuntimeError(f"grid stage child {n}⁴ failed:\n{p.stderr[-3000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def stage_row(c: dict) -> dict:
    """A stage child's result as a row of :func:`run` (rendered as a memory row)."""
    g = statistics.median(c["t_runs"])
    return {"grid": f"{c['n']}^4, stlc δ⁰ stage ({c['gammas']} γ, {c['workers']} worker(s))",
            "points": c["points"], "t_generated_s": g, "t_hand_s": math.nan,
            "ratio_generated_over_hand": None, "points_per_s_generated": c["points"] / g,
            "points_per_s_naive": math.nan, "speedup_vs_naive_extrapolated": None,
            "peak_rss_mb": max(c["maxrss_mb"], c["maxrss_workers_mb"]), "chunk": c["chunk"],
            "min_q": c["min_q_over_gammas"], "argmin": c["argmin"], "runs_generated": c["t_runs"],
            "runs_hand": [], "equal_to_hand": False, "stage": c}


def run(quick: bool = False, full: bool = False) -> dict:
    """Rows for the suite: per grid size, times, ratios, throughput and peak RSS; and scaling."""
    sizes = [21, 31] if quick else [41, 61]
    if full:
        sizes.append(81)
    repeats = 2 if quick else 3
    naive = naive_row(sizes[0], 2000 if quick else 20000)
    rows = []
    for n in sizes:
        big = n >= 81
        c = run_child(n, 1 if big else repeats, hand_too=not big)
        g = statistics.median(c["t_gen"])
        h = statistics.median(c["t_hand"]) if c["t_hand"] and not big else math.nan
        rows.append({
            "grid": f"{n}^4", "points": c["points"], "t_generated_s": g, "t_hand_s": h,
            "ratio_generated_over_hand": g / h if h == h else None,
            "points_per_s_generated": c["points"] / g,
            "points_per_s_naive": 1.0 / naive["s_per_point"],
            "speedup_vs_naive_extrapolated": naive["s_per_point"] * c["points"] / g,
            "peak_rss_mb": c["maxrss_mb"], "chunk": c["chunk"], "min_q": c["min_gen"],
            "argmin": c["argmin_gen"], "runs_generated": c["t_gen"], "runs_hand": c["t_hand"],
            "equal_to_hand": not big,
        })
    if full:
        rows.append(stage_row(run_stage(81)))
    return {"rows": rows, "naive": naive}


def scaling(points_list: list[int], repeats: int = 3) -> list[dict]:
    """Time of the chunked generated pass against the number of points (in this process)."""
    _, kernels, lo, hi = setup()
    _STATE["kernels"] = kernels
    out = []
    for P in points_list:
        n = max(2, round(P ** 0.25))
        ts = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            grid_pass(n, lo, hi)
            ts.append(time.perf_counter() - t0)
        out.append({"points": n ** 4, "n": n, "t_s": statistics.median(ts), "runs": ts})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="*", default=[41, 61])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--chunk", type=int, default=CHUNK)
    ap.add_argument("--child", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--gen-only", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--stage", type=int, metavar="N",
                    help="run stlc's δ⁰ grid stage on the N⁴ grid in a child process")
    ap.add_argument("--workers", type=int, default=1, help="with --stage: worker processes")
    args = ap.parse_args(argv)
    if args.stage:
        c = stage_child(args.stage, args.workers, args.repeats, args.chunk)
        print(f"stage {args.stage}^4 = {c['points']:,} points, {args.workers} worker(s): "
              f"{statistics.median(c['t_runs']):.2f} s (runs {', '.join(f'{t:.2f}' for t in c['t_runs'])}; "
              f"pool start-up run {c['t_cold_s']:.2f} s), peak RSS {c['maxrss_mb']:.0f} MB "
              f"(workers {c['maxrss_workers_mb']:.0f} MB), min q {c['min_q_over_gammas']:.6g}",
              file=sys.stderr)
        print(json.dumps(c))
        return 0
    if args.child:
        print(json.dumps(child(args.child, args.repeats, args.chunk, not args.gen_only)))
        return 0
    for n in args.n:
        c = run_child(n, args.repeats, args.chunk)
        g, h = statistics.median(c["t_gen"]), statistics.median(c["t_hand"])
        print(f"{n}^4 = {c['points']:,} points: generated {g:.3f} s, hand {h:.3f} s, ratio {g / h:.2f}, "
              f"{c['points'] / g / 1e6:.2f} M points/s, peak RSS {c['maxrss_mb']:.0f} MB, "
              f"min q {c['min_gen']:.6g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
