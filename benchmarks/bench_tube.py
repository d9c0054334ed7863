"""The linearised tube's horizon scaling, and the paving's cost per cell.

    python -m benchmarks.bench_tube [--repeats 3]

**Horizon.**  ``G[0,b] mu2`` of ``examples/segway.stl`` for b = 2 and b = 8: the whole
``linearised`` method (:func:`stlc.certify.linearised.certify_linearised`: the tube proofs of
the bisection), timed in this process, and its peak memory measured in a child process per
horizon (``ru_maxrss``).  The tube's convolution is direct (O(N²) time per state pair, O(N)
memory), so the tube of b = 8 should cost far less than the (8/2)² = 16× of a dense Toeplitz
product; the issue's aim is ≤ 4.5×, memory within 1.5×.  The certified δ of each horizon is
printed with it.

**Paving with the reference tube.**  Van der Pol's ``F[3,5] near`` with budgets 1, 4, 8, 12:
δ, time and how many cells each tube proved.

**Paving.**  The double integrator's ``G[2,3] settle`` (``examples/double_integrator.stl``)
with cell budgets 1 (the single tube), 4, 8, 16 and 32: time, δ and cells; time per tube search
is the slope.  Each δ is at least the previous budget's (checked).
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

SEGWAY = ROOT / "examples" / "segway.stl"


def _segway(b: float):
    from stlc.spec import ir
    from stlc.task import load_task

    text = SEGWAY.read_text().replace("spec = F[0,2] mu1 & G[0,2] mu2", f"spec = G[0,{b:g}] mu2")
    task = load_task(text, None)
    if not isinstance(task.spec.formula, ir.Always) or task.spec.formula.b != b:
        raise SystemExit("examples/segway.stl changed: its spec line is not the one this benchmark rewrites")
    return task


def tube_once(b: float) -> tuple[float, float | None]:
    from stlc.certify.linearised import certify_linearised

    task = _segway(b)
    t0 = time.perf_counter()
    res = certify_linearised(task, task.spec.formula)
    return time.perf_counter() - t0, res.delta


def _child_peak(b: float) -> dict:
    code = ("import json, resource, sys; sys.path.insert(0, %r)\n"
            "from benchmarks.bench_tube import tube_once\n"
            "t, d = tube_once(%r)\n"
            "print(json.dumps({'seconds': t, 'delta': d, 'peak_kb': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}))"
            ) % (str(ROOT), b)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def horizon_rows(repeats: int) -> dict:
    times = {2.0: [], 8.0: []}
    deltas = {}
    tube_once(2.0)                                  # warm-up: imports and kernel compilation
    for _ in range(repeats):
        for b in (2.0, 8.0):
            t, d = tube_once(b)
            times[b].append(t)
            deltas[b] = d
    peaks = {b: _child_peak(b)["peak_kb"] for b in (2.0, 8.0)}
    med = {b: statistics.median(v) for b, v in times.items()}
    return {"seconds": med, "delta": deltas, "peak_kb": peaks, "ratio": med[8.0] / med[2.0],
            "memory_ratio": peaks[8.0] / peaks[2.0]}


def paving_rows(budgets=(1, 4, 8, 16, 32)) -> list[dict]:
    from stlc.certify import CertifyOptions, certify_task
    from stlc.certify.paving import PavingOptions
    from stlc.task import load_task

    text = (ROOT / "examples" / "double_integrator.stl").read_text()
    text = text.replace("spec = G[0,3] stay & G[2,3] settle", "spec = G[2,3] settle")
    task = load_task(text, None)
    rows, last = [], 0.0
    for n in budgets:
        opts = CertifyOptions(methods=("linearised", "paved"), cache=False,
                              paving=PavingOptions(max_cells=n, time_budget_s=600) if n > 1 else False)
        t0 = time.perf_counter()
        (c,) = certify_task(task, opts).conjuncts
        secs = time.perf_counter() - t0
        paved = {m["method"]: m for m in c.methods}.get("paved") or {}
        ev = paved.get("evidence") or {}
        if c.certified < last * (1 - 1e-9):
            raise SystemExit(f"the paving's δ fell from {last} to {c.certified} at budget {n}")
        last = c.certified
        rows.append({"budget": n, "seconds": secs, "delta": c.certified, "method": c.method,
                     "searched": ev.get("searched", 1), "paving_seconds": paved.get("time_s")})
    return rows


def tv_paving_rows(budgets=(1, 4, 8, 12)) -> list[dict]:
    """The Van der Pol example's binding conjunct ``F[3,5] near``, where the cells away from x*
    are proved by the tube linearised along their reference (``tvlin``): δ, time and the cells
    each tube proved, per cell budget, in this process."""
    from stlc.certify import CertifyOptions, certify_task
    from stlc.certify.paving import PavingOptions
    from stlc.task import load_task

    text = (ROOT / "examples" / "vanderpol.stl").read_text()
    text = text.replace("spec = G[0,5] stay & F[3,5] near", "spec = F[3,5] near")
    if "spec = F[3,5] near" not in text:
        raise SystemExit("examples/vanderpol.stl changed: its spec line is not the one this benchmark rewrites")
    task = load_task(text, ROOT / "examples" / "vanderpol.yaml")
    rows = []
    for n in budgets:
        opts = CertifyOptions(methods=("linearised", "paved"), cache=False,
                              paving=PavingOptions(max_cells=n) if n > 1 else False)
        t0 = time.perf_counter()
        (c,) = certify_task(task, opts).conjuncts
        secs = time.perf_counter() - t0
        ev = ({m["method"]: m for m in c.methods}.get("paved") or {}).get("evidence") or {}
        rows.append({"budget": n, "seconds": secs, "delta": c.certified, "method": c.method,
                     "searched": ev.get("searched", 1), "by_tube": ev.get("cells_by_tube") or {}})
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    h = horizon_rows(args.repeats)
    print("| linearised tube, Segway G[0,b] mu2 | b = 2 | b = 8 | ratio | aim |")
    print("|---|---|---|---|---|")
    print(f"| time (median of {args.repeats}) | {h['seconds'][2.0]:.2f} s | {h['seconds'][8.0]:.2f} s | "
          f"{h['ratio']:.2f}× | ≤ 4.5× (a dense Toeplitz product: 16×) |")
    print(f"| peak RSS of a child process | {h['peak_kb'][2.0] / 1024:.0f} MB | {h['peak_kb'][8.0] / 1024:.0f} MB | "
          f"{h['memory_ratio']:.2f}× | ≤ 1.5× |")
    print(f"| certified δ | {h['delta'][2.0]} | {h['delta'][8.0]} | | |")
    print()
    rows = paving_rows()
    print("| paving, double integrator G[2,3] settle | budget | tube searches | time | δ |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['method']} | {r['budget']} | {r['searched']} | {r['seconds']:.2f} s | {r['delta']:.6g} |")
    per = [(r["paving_seconds"] or 0) / max(r["searched"] - 1, 1) for r in rows if r["budget"] > 1 and r["searched"] > 1]
    if per:
        print(f"\ntime per tube search of the paving: median {statistics.median(per) * 1e3:.0f} ms")
    print()
    print("| paving with the reference tube, Van der Pol F[3,5] near | budget | tube searches | time | δ | cells: linearised / tvlin |")
    print("|---|---|---|---|---|---|")
    for r in tv_paving_rows():
        by = r["by_tube"]
        print(f"| {r['method']} | {r['budget']} | {r['searched']} | {r['seconds']:.2f} s | {r['delta']:.6g} | "
              f"{by.get('linearised', '–')} / {by.get('tvlin', '–')} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
