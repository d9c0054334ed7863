"""Interval engine speed on the Segway closed loop, as ratios to float evaluation in the same run.

    python benchmarks/bench_interval.py [--boxes 100000] [--repeat 5]

Measures: compiling and evaluating the two nontrivial Segway right-hand sides (LQR feedback
substituted) on M boxes, against the float reference evaluator ``evaluate_expr`` on M points;
``norm2_upper`` / ``lognorm_upper`` on M interval 4×4 matrices against ``numpy.linalg.norm`` /
``eigvalsh`` on M point matrices; and one branch and bound of ``max |v̇|`` over the domain.
"""

from __future__ import annotations

import argparse
import re
import time

import numpy as np

from stlc.numerics import interval as I
from stlc.numerics.evaluate import evaluate_expr
from stlc.spec import parse_expression

# models/segway.yaml, with u = -K x, K ≈ [-1, -13.825, -18.565, -6.676]
U = "(1.0*x + 13.825*v + 18.565*theta + 6.676*dtheta)"
VDOT = ("(cos(theta)*(-1.8*u + 11.5*v + 9.8*sin(theta)) - 10.9*u + 68.4*v "
        "- 1.2*dtheta^2*sin(theta)) / (cos(theta) - 24.7)")
WDOT = ("((9.3*u - 58.8*v)*cos(theta) + 38.6*u - 243.5*v - sin(theta)*(208.3 + "
        "dtheta^2*cos(theta))) / (cos(theta)^2 - 24.7)")
DOMAIN = {"x": (-1.0, 1.0), "v": (-1.0, 1.0), "theta": (-0.4, 0.4), "dtheta": (-1.5, 1.5)}


def segway_exprs():
    return [parse_expression(re.sub(r"\bu\b", U, t), names=None) for t in (VDOT, WDOT)]


def best_of(fn, repeat):
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return min(ts)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--boxes", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    m = args.boxes
    rng = np.random.default_rng(0)
    exprs = segway_exprs()
    nodes = sum(1 for e in exprs for _ in _walk(e))
    lo = {k: rng.uniform(a, b, m) for k, (a, b) in DOMAIN.items()}
    boxes = {k: (lo[k], lo[k] + 0.01 * (DOMAIN[k][1] - DOMAIN[k][0])) for k in DOMAIN}
    t_compile = best_of(lambda: I.compile_interval(*exprs), args.repeat)
    prog = I.compile_interval(*exprs)
    t_iv = best_of(lambda: prog.evaluate(boxes), args.repeat)
    t_pt = best_of(lambda: [evaluate_expr(e, lo) for e in exprs], args.repeat)
    print(f"segway f_cl (2 expressions, {nodes} IR nodes, {len(prog.code)} instructions), M={m}")
    print(f"  compile                 {t_compile * 1e3:8.2f} ms")
    print(f"  interval eval           {t_iv * 1e3:8.2f} ms   ({t_iv / t_pt:.1f}x float eval)")
    print(f"  float eval (reference)  {t_pt * 1e3:8.2f} ms")

    c = rng.normal(size=(m, 4, 4))
    r = 0.01 * rng.random((m, 4, 4))
    t_fast = best_of(lambda: I.norm2_upper(c - r, c + r, method="fast"), args.repeat)
    t_auto = best_of(lambda: I.norm2_upper(c - r, c + r), args.repeat)
    t_np = best_of(lambda: np.linalg.norm(c, 2, axis=(-2, -1)), args.repeat)
    t_mu = best_of(lambda: I.lognorm_upper(c - r, c + r), args.repeat)
    t_eig = best_of(lambda: np.linalg.eigvalsh(0.5 * (c + c.transpose(0, 2, 1))), args.repeat)
    print(f"interval 4x4 matrices, M={m}")
    print(f"  norm2_upper fast        {t_fast * 1e3:8.2f} ms   ({t_fast / t_np:.2f}x numpy norm(ord=2))")
    print(f"  norm2_upper auto        {t_auto * 1e3:8.2f} ms   ({t_auto / t_np:.2f}x numpy norm(ord=2))")
    print(f"  lognorm_upper           {t_mu * 1e3:8.2f} ms   ({t_mu / t_eig:.2f}x numpy eigvalsh)")

    vabs = parse_expression("abs(" + re.sub(r"\bu\b", U, VDOT) + ")", names=None)
    t0 = time.perf_counter()
    res = I.bound_max(vabs, DOMAIN, tol=1e-3, max_boxes=200_000)
    t_bb = time.perf_counter() - t0
    print(f"branch and bound max |vdot| over the domain, tol 1e-3: upper {res.upper:.6f}, "
          f"sampled {res.lower_sampled:.6f}, {res.boxes_used} boxes, converged={res.converged}, "
          f"{t_bb:.2f} s")
    return 0


def _walk(e):
    stack = [e]
    while stack:
        n = stack.pop()
        yield n
        stack.extend(I.ir.expr_children(n))


if __name__ == "__main__":
    raise SystemExit(main())
