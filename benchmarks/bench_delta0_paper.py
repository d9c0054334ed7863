"""The paper's δ⁰ on the Segway: the refined global minimum against the raw grid pass it starts from.

    python -m benchmarks.bench_delta0_paper [--repeats 5]

For ``G[0,2] mu2`` of ``examples/segway.stl`` (the paper's domain), with ``alpha auto`` (the
sweep of 19 gains γ) and with ``alpha mu2 = 100*h``, it times

* **baseline**, the grid pass alone, :func:`stlc.certify.delta0.grid_estimate` at the default
  resolution with every γ of the sweep: what the paper δ⁰ cost when it was a grid minimum;
* **refined**, the whole ``delta0_paper`` method (:func:`stlc.certify.certify_task` with only that
  method): the same grid pass, face screening, boundary projections, local searches at every γ
  and the interval branch and bound that brackets the result (:mod:`stlc.certify.quotient`).

Medians of ``--repeats`` interleaved runs after one untimed warm-up (kernel compilation); the
ratio refined/baseline is the price of the stated tolerance.  The values are checked, not only
printed: the refined value is at most the grid's at the same γ, lies in [lower_bound, value]
with the tolerance at most its target, and is at most the boundary value.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def _task(extra: str):
    from stlc.task import load_task

    return load_task((ROOT / "examples" / "segway.stl").read_text() + extra, None)


def _grid_pass(task) -> float:
    from stlc.certify import delta0 as D
    from stlc.certify import grid as G
    from stlc.spec.fragments import classify

    (conj,) = [c for c in classify(task.spec.formula) if c.fragment == "delta0"]
    lits = D.literal_barriers(conj, task)
    ax = G.axes(task.domain.lo, task.domain.hi, D.default_resolution(len(task.state_names)))
    t0 = time.perf_counter()
    D.grid_estimate(lits, D._member_fns(lits), task.kernels.f_cl, ax, gammas=D.GAMMAS)
    return time.perf_counter() - t0


def _refined(task) -> tuple[float, dict]:
    from stlc.certify import CertifyOptions, certify_task

    t0 = time.perf_counter()
    res = certify_task(task, CertifyOptions(methods=("delta0_paper",)))
    dt = time.perf_counter() - t0
    (c,) = [c for c in res.conjuncts if c.fragment == "delta0"]
    (m,) = [m for m in c.methods if m["method"] == "delta0_paper"]
    return dt, m["evidence"]


def run(repeats: int = 5) -> list[dict]:
    rows = []
    for label, extra in (("alpha auto", ""), ("alpha mu2 = 100*h", "alpha mu2 = 100*h\n")):
        task = _task(extra)
        _grid_pass(task)
        _, ev = _refined(task)                       # warm-up, and the values to check
        if not (ev["value"] <= ev["grid_minimum"] and ev["lower_bound"] <= ev["value"]
                and ev["tolerance"] <= ev["tolerance_target"] and ev["value"] <= ev["boundary_value"] + 1e-12):
            raise RuntimeError(f"{label}: the refined estimate fails its own checks: {ev}")
        tg, tr = [], []
        for _ in range(repeats):
            tg.append(_grid_pass(task))
            tr.append(_refined(task)[0])
        g, r = statistics.median(tg), statistics.median(tr)
        rows.append({"alpha": label, "grid_pass_s": g, "refined_s": r, "ratio": r / g,
                     "grid_minimum": ev["grid_minimum"], "value": ev["value"], "lower_bound": ev["lower_bound"],
                     "tolerance": ev["tolerance"], "gamma": ev.get("gamma"), "boundary_value": ev["boundary_value"],
                     "boundary_point": ev["boundary_point"], "search": ev["search"]})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args(argv)
    rows = run(a.repeats)
    print("| alpha | grid pass (s) | paper δ⁰, refined (s) | ratio | grid min | δ⁰ | lower bound | boundary value |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['alpha']} | {r['grid_pass_s']:.3f} | {r['refined_s']:.3f} | {r['ratio']:.2f} | "
              f"{r['grid_minimum']:.5g} | {r['value']:.5g} | {r['lower_bound']:.5g} | {r['boundary_value']:.5g} |")
    print(json.dumps(rows, ensure_ascii=False, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
