"""Throughput of the generated kernels against hand-written numpy, in one run.

    python -m benchmarks.bench_codegen [--n 41] [--repeat 5] [--chunk 65536]

Evaluates the δ⁰ quotient of Akella & Ames (Thm. 1) for the Segway predicate
h₂ = 10(0.3² - θ²) - 2θθ̇ with α(h) = h,

    q(x) = (∇h(x) · f_cl(x) + α(h(x))) / ‖∇h(x)‖,

on an n⁴ grid of the Segway domain X = [-1,1]² × [-0.4,0.4] × [-1.5,1.5], in chunks, once with
the generated ``f_cl``/``h``/``grad_h``/``alpha`` and once with a hand-written numpy version of the
same formula (LQR gain taken from the loaded model).  Reports the median time of several runs
of each and their ratio, and asserts that both give the same numbers.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

SPEC = """predicate mu2 = 10*(0.3^2 - theta^2) - 2*theta*dtheta >= 0
spec = G[0,2] mu2
"""


def grid(model, n: int) -> np.ndarray:
    axes = [np.linspace(s.lo, s.hi, n) for s in model.states]
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1)


def quotient_generated(k, X: np.ndarray, chunk: int) -> np.ndarray:
    p = k.predicate("mu2")
    out = np.empty(len(X))
    for s in range(0, len(X), chunk):
        Xc = X[s:s + chunk]
        F = k.f_cl(Xc)
        G = p.grad_h(Xc)
        h = p.h(Xc)
        out[s:s + chunk] = (np.einsum("ij,ij->i", G, F) + p.alpha(h)) / np.sqrt(np.einsum("ij,ij->i", G, G))
    return out


def make_hand(K: np.ndarray):
    k0, k1, k2, k3 = (float(v) for v in K.ravel())

    def f_cl(X):
        x, v, th, dth = X[:, 0], X[:, 1], X[:, 2], X[:, 3]
        u = -(k0 * x + k1 * v + k2 * th + k3 * dth)
        c, s = np.cos(th), np.sin(th)
        d2 = dth * dth
        out = np.empty_like(X)
        out[:, 0] = v
        out[:, 1] = (c * (-1.8 * u + 11.5 * v + 9.8 * s) - 10.9 * u + 68.4 * v - 1.2 * d2 * s) / (c - 24.7)
        out[:, 2] = dth
        out[:, 3] = ((9.3 * u - 58.8 * v) * c + 38.6 * u - 243.5 * v - s * (208.3 + d2 * c)) / (c * c - 24.7)
        return out

    def quotient(X, chunk):
        out = np.empty(len(X))
        for s0 in range(0, len(X), chunk):
            Xc = X[s0:s0 + chunk]
            F = f_cl(Xc)
            th, dth = Xc[:, 2], Xc[:, 3]
            h = 10.0 * (0.09 - th * th) - 2.0 * th * dth
            g2 = -20.0 * th - 2.0 * dth
            g3 = -2.0 * th
            out[s0:s0 + chunk] = (g2 * F[:, 2] + g3 * F[:, 3] + h) / np.sqrt(g2 * g2 + g3 * g3)
        return out

    return quotient


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=41, help="grid points per state (default 41)")
    ap.add_argument("--repeat", type=int, default=5, help="runs of each version (default 5)")
    ap.add_argument("--chunk", type=int, default=65536, help="rows per chunk (default 65536)")
    args = ap.parse_args(argv)

    from stlc.model import load_model
    from stlc.spec import parse_spec
    from stlc.symbolic import compile_kernels

    model = load_model("segway")
    t0 = time.perf_counter()
    kernels = compile_kernels(model, parse_spec(SPEC, model.signature()))
    t_compile = time.perf_counter() - t0
    hand = make_hand(model.controller.matrix("K"))
    X = grid(model, args.n)

    with np.errstate(divide="ignore", invalid="ignore"):  # ∇h = 0 at θ = θ̇ = 0
        q_gen = quotient_generated(kernels, X, args.chunk)
        q_hand = hand(X, args.chunk)
        np.testing.assert_allclose(q_gen, q_hand, rtol=1e-12, atol=1e-12, equal_nan=True)
        t_gen, t_hand = [], []
        for _ in range(args.repeat):  # interleaved so that machine noise hits both alike
            t = time.perf_counter()
            quotient_generated(kernels, X, args.chunk)
            t_gen.append(time.perf_counter() - t)
            t = time.perf_counter()
            hand(X, args.chunk)
            t_hand.append(time.perf_counter() - t)
    finite = np.isfinite(q_gen)
    g, h = statistics.median(t_gen), statistics.median(t_hand)
    print(f"segway, {args.n}^4 = {len(X)} points, chunks of {args.chunk}, median of {args.repeat} runs")
    print(f"  codegen (sympy diff + CSE + compile): {t_compile * 1e3:.0f} ms")
    print(f"  generated  f_cl + delta0 quotient: {g * 1e3:8.1f} ms  ({len(X) / g / 1e6:.1f} M points/s)")
    print(f"  hand-written numpy, same formula:  {h * 1e3:8.1f} ms  ({len(X) / h / 1e6:.1f} M points/s)")
    print(f"  ratio generated / hand-written:    {g / h:8.2f}  (target <= 1.5)")
    print(f"  results equal (rtol 1e-12); min quotient over the grid = {q_gen[finite].min():.6g} "
          f"({int((~finite).sum())} points with grad h = 0 skipped)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
