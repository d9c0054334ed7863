"""The stlc benchmark suite: ratios against baselines measured in the same run.

    python -m benchmarks            # the default run (about 10 minutes on 2 cores)
    python -m benchmarks --quick    # a smoke run (under a minute)
    python -m benchmarks --full     # adds 10⁷ grid points, 10⁵ trials and the 81⁴ memory row

Prints a markdown table and writes ``benchmarks/results/latest.json`` and
``benchmarks/results/scaling.png``.  Every figure is a ratio against a baseline timed in this
run on the same inputs, with equality of the results asserted (a benchmark whose results differ
fails); times are medians of several runs.  Where a baseline is timed on a subsample and scaled
to the full size, the table says "extrapolated".

Rows (issue 8): δ⁰ grid (Segway 41⁴ and 61⁴, generated kernels vs hand-written numpy vs a naive
Python loop, points/s, peak RSS of a child process per grid size); Δ_d nominal simulation (21⁴
initial states); Monte Carlo (1,000 trials, 2 s, the task's dt 0.01) vs per-trial solve_ivp at
matched robustness error and vs a hand-written batched RK4; monitor
(10⁶ samples, a 1000 × 2000 batch) vs the naive reference and RTAMT; the whole ``stlc check
examples/segway.stl`` with a cold and a warm cache against the machine-speed yardstick (a
hand-written batched RK4, 20 × 1,000 trials, timed in the same run; ``--only check`` runs these
rows alone); scaling in grid points and trials
(log-log slope); workers (serial, 2 processes, Dask LocalCluster with 2 workers).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
RESULTS = ROOT / "benchmarks" / "results"


def _slope(xs, ys) -> float:
    return float(np.polyfit(np.log(np.asarray(xs, float)), np.log(np.asarray(ys, float)), 1)[0])


def _machine() -> dict:
    info = {"python": platform.python_version(), "numpy": np.__version__,
            "platform": platform.platform(), "cpus": os.cpu_count()}
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                info["cpu"] = line.split(":", 1)[1].strip()
    except OSError:
        pass
    try:
        with open("/proc/meminfo") as fh:
            kb = int(fh.readline().split()[1])
        info["memory_gib"] = round(kb / 2**20, 1)
    except (OSError, ValueError, IndexError):
        pass
    return info


_VOLATILE = ("timings", "bounds_timings", "elapsed_s", "time_s", "estimate_time_s", "command")


def _scrub(x):
    if isinstance(x, dict):
        return {k: _scrub(v) for k, v in x.items() if k not in _VOLATILE}
    if isinstance(x, list):
        return [_scrub(v) for v in x]
    return x


def _env(cache_dir: str) -> dict:
    """The environment of a timed run: its own cache folder, and Python's bytecode of stlc read
    from the checkout's ``__pycache__`` (an installed package has its bytecode; a machine that
    sets PYTHONDONTWRITEBYTECODE would otherwise recompile stlc's modules on every run, ≈ 0.2 s)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["STLC_CACHE_DIR"] = cache_dir
    return env


def _compile_bytecode(cache_dir: str) -> None:
    """stlc's bytecode, as ``pip install`` writes it (``__pycache__`` is git-ignored)."""
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(ROOT / "stlc")], cwd=str(ROOT),
                   capture_output=True, check=False, env=_env(cache_dir))


def _check_once(cache_dir: str, out: Path, *extra: str) -> tuple[float, dict | str]:
    cmd = [sys.executable, "-m", "stlc", "check", "examples/segway.stl", "--json", str(out), "--quiet", *extra]
    env = _env(cache_dir)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=str(ROOT), capture_output=True, text=True, check=False, env=env)
    wall = time.perf_counter() - t0
    if p.returncode not in (0, 1) or not out.exists():
        return wall, f"exit {p.returncode}: {p.stderr.strip()[-500:]}"
    return wall, json.loads(out.read_text())


def check_e2e() -> dict:
    """The whole ``stlc check examples/segway.stl`` (default options: 1,000 trials, the
    falsifier's default evaluation budget), in a subprocess, with an empty cache folder (cold)
    and again with the folder the cold run filled (warm), and once with ``--thorough
    --no-cache`` (every bounds method, nothing cached: the work before the decisive stage and the
    cache), against the machine-speed yardstick
    (:func:`benchmarks.hand_rk4.yardstick`, 20 × 1,000 Segway trials of a hand-written batched
    RK4) timed before and after in the same run; the ratios divide by the yardsticks' mean.
    The warm certificate must equal the cold one apart from timings.  "Cold" is stlc's result
    cache: Python's bytecode of stlc is compiled beforehand, as an installed package has it
    (:func:`_env`)."""
    from benchmarks import hand_rk4
    from stlc.task import load_task

    K = np.asarray(load_task(str(ROOT / "examples" / "segway.stl"), cache=False).model.controller.K).reshape(-1)
    y0 = hand_rk4.yardstick(K)
    with tempfile.TemporaryDirectory() as tmp:
        cache_dir = str(Path(tmp) / "cache")
        _compile_bytecode(cache_dir)
        cold_s, cold = _check_once(cache_dir, Path(tmp) / "cold.json")
        warm_s, warm = _check_once(cache_dir, Path(tmp) / "warm.json")
        full_s, full = _check_once(cache_dir, Path(tmp) / "full.json", "--thorough", "--no-cache")
    y1 = hand_rk4.yardstick(K)
    y = 0.5 * (y0 + y1)
    for doc in (cold, warm, full):
        if isinstance(doc, str):
            return {"error": doc, "wall_s": cold_s}
    return {"command": "stlc check examples/segway.stl", "exit": 0,
            "wall_s": cold_s, "warm_wall_s": warm_s, "yardstick_s": y, "yardsticks_s": [y0, y1],
            "ratio_cold": cold_s / y, "ratio_warm": warm_s / y,
            "warm_equals_cold": _scrub(cold) == _scrub(warm),
            "thorough_wall_s": full_s, "ratio_thorough": full_s / y, "thorough_timings": full.get("timings", {}),
            "thorough_delta": full.get("delta"),
            "timings": cold.get("timings", {}), "warm_timings": warm.get("timings", {}),
            "verdict": cold.get("verdict"), "delta": cold.get("delta"),
            "stopped": (cold.get("falsification") or {}).get("stopped")}


def check_rows(ch: dict) -> list[str]:
    """The end-to-end rows of the table (cold and warm cache)."""
    if "timings" not in ch:
        return [f"| `stlc check` end to end | – | – | – | {ch.get('error', 'skipped')} |"]
    y = ch["yardstick_s"]
    ys = f"machine yardstick {_fmt_t(y)} (hand-written batched RK4, 20 × 1,000 trials, mean of before/after)"
    out = []
    for what, wall, tim, aim in (("cold cache", ch["wall_s"], ch["timings"], 3.0),
                                 ("warm cache", ch["warm_wall_s"], ch["warm_timings"], 1.5),
                                 ("--thorough --no-cache", ch["thorough_wall_s"], ch["thorough_timings"], None)):
        stages = ", ".join(f"{k} {_fmt_t(v)}" for k, v in tim.items())
        out.append(f"| `{ch['command']}` end to end, {what} | {_fmt_t(wall)} wall | {ys} | "
                   f"{wall / y:.1f}× the yardstick" + (f" (aim ≤ {aim:g}×)" if aim else "")
                   + f" | {stages}; δ = {ch['thorough_delta'] if aim is None else ch['delta']}; "
                   f"verdict {ch['verdict']}; falsifier stopped: {ch.get('stopped')}"
                   + ("; warm certificate = cold" if what == "warm cache" and ch.get("warm_equals_cold") else
                      "; WARM CERTIFICATE DIFFERS" if what == "warm cache" else "") + " |")
    return out


def _fmt_t(s: float | None) -> str:
    if s is None or (isinstance(s, float) and math.isnan(s)):
        return "–"
    if s >= 100:
        return f"{s:.0f} s"
    if s >= 1:
        return f"{s:.2f} s"
    return f"{s * 1e3:.1f} ms"


def _x(r: float | None) -> str:
    return "–" if r is None else (f"{r:.0f}×" if r >= 100 else f"{r:.1f}×")


def table(res: dict) -> str:
    L = ["| benchmark | stlc | baseline | ratio | notes |", "|---|---|---|---|---|"]
    g = res["grid"]
    for r in g["rows"]:
        if r["equal_to_hand"]:
            L.append(f"| δ⁰ grid Segway {r['grid']} ({r['points']:,} pts), generated kernels | "
                     f"{_fmt_t(r['t_generated_s'])} | hand-written numpy {_fmt_t(r['t_hand_s'])} | "
                     f"{r['ratio_generated_over_hand']:.2f} (gen/hand; aim ≤ 1.5) | "
                     f"{r['points_per_s_generated'] / 1e6:.1f} M pts/s; peak RSS {r['peak_rss_mb']:.0f} MB "
                     f"(chunks of {r['chunk']:,}); equal (rtol 1e-12) |")
            L.append(f"| ↳ same grid vs naive Python loop | {_fmt_t(r['t_generated_s'])} | "
                     f"{_fmt_t(g['naive']['s_per_point'] * r['points'])} (extrapolated from "
                     f"{g['naive']['points']:,} pts) | {_x(r['speedup_vs_naive_extrapolated'])} | "
                     f"naive {r['points_per_s_naive'] / 1e3:.0f} k pts/s; equal on the subsample |")
        else:
            L.append(f"| memory: δ⁰ grid {r['grid']} ({r['points']:,} pts), chunked | "
                     f"{_fmt_t(r['t_generated_s'])} | – | – | peak RSS {r['peak_rss_mb']:.0f} MB "
                     f"(aim < 1 GB); {r['points_per_s_generated'] / 1e6:.1f} M pts/s |")
    nm = res["nominal"]
    L.append(f"| Δ_d nominal simulation, {nm['grid']} = {nm['states']:,} initial states, "
             f"{nm['horizon']:g} s, dt {nm['dt']:g} | {_fmt_t(nm['t_stlc_s'])} | per-trial solve_ivp "
             f"{_fmt_t(nm['t_solve_ivp_s_extrapolated'])} (extrapolated from {nm['ref_states']}) | "
             f"{_x(nm['ratio'])} | max \\|Δρ\\| {nm['max_abs_drho']:.1e} |")
    for r in res["monte_carlo"]:
        sc, kn = r["rk45_scalar"], r["rk45_kernel"]
        L.append(f"| Monte Carlo {r['trials']:,} Segway trials, 2 s, dt {r['dt']:g} (the task's default), "
                 f"{r['family']} d, matched accuracy | {_fmt_t(r['t_stlc_s'])} (robustness error "
                 f"{r['err_stlc']:.1e}) | per-trial solve_ivp RK45 at rtol {sc['rtol']:g} (error "
                 f"{sc['err']:.1e}), scalar-math RHS {_fmt_t(sc['t_s_extrapolated'])} (extrapolated from "
                 f"{r['ref_trials']}) | {_x(sc['ratio'])} (aim ≥ 30×) | kernel RHS (rtol {kn['rtol']:g}, "
                 f"error {kn['err']:.1e}): {_fmt_t(kn['t_s_extrapolated'])}, {_x(kn['ratio'])}; errors "
                 f"against DOP853 at rtol 1e-12 |")
        L.append(f"| ↳ same trials vs a hand-written numpy batched RK4 (benchmarks/hand_rk4.py) | "
                 f"{_fmt_t(r['t_stlc_s'])} | {_fmt_t(r['t_hand_s'])} (tables given, not drawn) | "
                 f"{r['ratio_hand']:.2f} (stlc/hand; aim ≤ 1.3) | max \\|Δρ\\| {r['max_abs_drho_hand']:.0e} |")
    for r in res.get("integrator", []):
        L.append(f"| ↳ raw batched RK4, hand-written f, {r['family']} | {_fmt_t(r['t_stlc_s'])} | "
                 f"solve_ivp loop, {r['rhs']} RHS {_fmt_t(r['t_ref_s'])} (extrapolated) | "
                 f"{_x(r['ratio'])} | max \\|Δρ\\| {r['max_abs_drho']:.1e} |")
    mon = res["monitor"]
    for r in mon["rows"]:
        if r["ratio"] is None:
            continue
        base = {"naive ref": "naive reference", "RTAMT": "RTAMT (measured)",
                "RTAMT*": "RTAMT (per-sample time scaled)"}.get(r["baseline"], r["baseline"])
        L.append(f"| monitor, {r['case']} | {_fmt_t(r['stlc_s'])} | {base} "
                 f"{_fmt_t(r['baseline_s'])} | {_x(r['ratio'])} | equal where both finite |")
    ch = res.get("check")
    if ch:
        L.extend(check_rows(ch))
    sc = res["scaling"]
    L.append(f"| scaling: δ⁰ grid pass, {sc['points'][0]['points']:.0e} … {sc['points'][-1]['points']:.0e} pts | "
             f"{_fmt_t(sc['points'][-1]['t_s'])} at the largest | – | – | log-log slope "
             f"{sc['points_slope']:.2f} (fit over ≥ 1e5 pts: {sc['points_slope_large']:.2f}) |")
    L.append(f"| scaling: Monte Carlo, {sc['trials'][0]['trials']:.0e} … {sc['trials'][-1]['trials']:.0e} trials | "
             f"{_fmt_t(sc['trials'][-1]['t_s'])} at the largest | – | – | log-log slope "
             f"{sc['trials_slope']:.2f} (over the last two: {sc['trials_slope_large']:.2f}) |")
    w = res["workers"]
    for r in w["rows"]:
        L.append(f"| workers: Monte Carlo {w['trials']:,} trials, {r['executor']} | {_fmt_t(r['t_s'])} | "
                 f"serial {_fmt_t(w['rows'][0]['t_s'])} | {r['speedup']:.2f}× speed-up | identical JSON: "
                 f"{'yes' if r['identical_to_serial'] else 'NO'}; start-up {_fmt_t(r['cold_start_s'])} |")
    return "\n".join(L)


def plot(res: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sc = res["scaling"]
    fig, axs = plt.subplots(1, 3, figsize=(13, 4))
    P = [r["points"] for r in sc["points"]]
    T = [r["t_s"] for r in sc["points"]]
    axs[0].loglog(P, T, "o-", label=f"generated δ⁰ pass (slope {sc['points_slope']:.2f})")
    axs[0].loglog(P, [T[-1] * p / P[-1] for p in P], "k:", label="linear")
    axs[0].set_xlabel("grid points")
    axs[0].set_ylabel("time [s]")
    axs[0].set_title("δ⁰ grid pass, Segway")
    axs[0].legend()
    N = [r["trials"] for r in sc["trials"]]
    Tn = [r["t_s"] for r in sc["trials"]]
    axs[1].loglog(N, Tn, "o-", label=f"validate (slope {sc['trials_slope']:.2f})")
    axs[1].loglog(N, [Tn[-1] * n / N[-1] for n in N], "k:", label="linear")
    axs[1].set_xlabel("Monte Carlo trials")
    axs[1].set_title("Monte Carlo, Segway, dt 0.01")
    axs[1].legend()
    w = res["workers"]["rows"]
    axs[2].bar([r["executor"].replace(", ", "\n") for r in w], [r["speedup"] for r in w])
    axs[2].axhline(1.0, color="k", lw=0.8)
    axs[2].set_ylabel("speed-up vs serial")
    axs[2].set_title(f"workers, {res['workers']['trials']} trials (identical results)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _integrator_rows(quick: bool) -> list[dict]:
    """bench_simulate's raw-integrator comparison (hand-written f, scalar-math solve_ivp RHS)."""
    from scipy.integrate import solve_ivp  # noqa: F401 - fail early if scipy is missing

    from benchmarks import bench_simulate as bs

    return bs.measure(trials=200 if quick else 1000, ref_trials=10 if quick else 40,
                      repeats=1 if quick else 3, rhs_kinds=("scalar",))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a short smoke run (< 60 s)")
    ap.add_argument("--full", action="store_true",
                    help="also 1e7 grid points, 1e5 trials and the 81⁴ memory row")
    ap.add_argument("--out", default=str(RESULTS), help="results folder (default benchmarks/results)")
    ap.add_argument("--only", choices=("check",),
                    help="run one group of rows only: `check`, the end-to-end rows (printed, not written)")
    args = ap.parse_args(argv)
    quick, full = args.quick, args.full and not args.quick
    if args.only == "check":
        ch = check_e2e()
        print("| benchmark | stlc | baseline | ratio | notes |\n|---|---|---|---|---|")
        print("\n".join(check_rows(ch)))
        if "yardsticks_s" in ch:
            print(f"\nyardsticks {ch['yardsticks_s'][0]:.3f} s / {ch['yardsticks_s'][1]:.3f} s; "
                  f"cold {ch['wall_s']:.2f} s, warm {ch['warm_wall_s']:.2f} s, "
                  f"thorough without cache {ch['thorough_wall_s']:.2f} s")
        return 0 if "error" not in ch and ch.get("warm_equals_cold") and ch["thorough_delta"] == ch["delta"] else 1
    from benchmarks import bench_grid, bench_mc, bench_monitor

    t_start = time.perf_counter()
    res: dict = {"machine": _machine(), "mode": "quick" if quick else ("full" if full else "default"),
                 "command": "python -m benchmarks" + (" --quick" if quick else " --full" if full else "")}

    def stage(name):
        print(f"[{time.perf_counter() - t_start:6.1f} s] {name}", file=sys.stderr, flush=True)

    # first, while this process holds no worker pools, thread pools or large arrays: the later
    # stages' leftovers slowed the checks (subprocesses on the same 2 cores) by about 25 %
    if quick:
        res["check"] = {"error": "skipped with --quick"}
    else:
        stage("stlc check end to end")
        res["check"] = check_e2e()
    stage("δ⁰ grid")
    res["grid"] = bench_grid.run(quick=quick, full=full)
    stage("scaling: grid points")
    pts = [10**4, 10**5] if quick else [10**4, 10**5, 10**6]
    if full:
        pts.append(10**7)
    sp = bench_grid.scaling(pts, repeats=2 if quick else 3)
    stage("Δ_d nominal simulation")
    res["nominal"] = bench_mc.nominal(9 if quick else 21, 10 if quick else 40, 1 if quick else 3)
    stage("Monte Carlo")
    res["monte_carlo"] = bench_mc.monte_carlo(200 if quick else 1000, 10 if quick else 40,
                                              2 if quick else 7)
    stage("raw integrator")
    res["integrator"] = _integrator_rows(quick)
    stage("workers")
    res["workers"] = bench_mc.workers(100 if quick else 1000, 1 if quick else 3,
                                      dt=None)
    stage("scaling: trials")
    tl = [100, 1000] if quick else [100, 1000, 10000]
    if full:
        tl.append(100000)
    st = bench_mc.scaling(tl, repeats=1 if quick else 2)
    res["scaling"] = {
        "points": sp, "points_slope": _slope([r["points"] for r in sp], [r["t_s"] for r in sp]),
        "points_slope_large": _slope([r["points"] for r in sp[-2:]], [r["t_s"] for r in sp[-2:]]),
        "trials": st, "trials_slope": _slope([r["trials"] for r in st], [r["t_s"] for r in st]),
        "trials_slope_large": _slope([r["trials"] for r in st[-2:]], [r["t_s"] for r in st[-2:]]),
    }
    stage("monitor")
    res["monitor"] = bench_monitor.run(quick=quick)
    res["total_s"] = time.perf_counter() - t_start
    md = table(res)
    res["table_markdown"] = md
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from stlc.io import write_json

    write_json(str(out / "latest.json"), res)
    plot(res, out / "scaling.png")
    m = res["machine"]
    print(f"\n{res['command']}  ({m.get('cpu', '?')}, {m.get('cpus')} CPUs, "
          f"{m.get('memory_gib', '?')} GiB, Python {m['python']}, numpy {m['numpy']}; "
          f"{res['total_s']:.0f} s)\n")
    print(md)
    print(f"\nwrote {out / 'latest.json'} and {out / 'scaling.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
