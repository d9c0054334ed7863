"""Hypothesis strategies over the formula and expression IR, and over sampled traces.

Shared by the tests of several areas; everything is built through the IR's smart constructors
(``mk_not``, ``mk_and``, ``mk_or``, ``mk_neg``), so generated IR is in normal form.

- :func:`names` / :func:`exprs`: arithmetic expressions over given names (optionally only
  total functions, so that evaluation stays finite on finite inputs).
- :func:`preds`: predicates ``expr >= 0`` / ``> 0``, or predicates over given names.
- :func:`intervals`, :func:`formulas`: full STL (``negation=False`` for the negation-free
  fragment, ``temporal=False`` for propositional formulas) over a given pool of predicates.
- :func:`sample_times`, :func:`pred_signals`: time vectors (uniform or not) and predicate values.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from hypothesis import strategies as st

from stlc.spec import ir

NAMES = ("x", "v", "theta", "dtheta")

#: functions defined and finite for every finite argument (modulo overflow of exp)
TOTAL_FUNCTIONS = ("abs", "sin", "cos", "tanh", "atan2", "min", "max", "norm")


def names(pool: Sequence[str] = NAMES) -> st.SearchStrategy[str]:
    return st.sampled_from(tuple(pool))


def numbers(lo: float = -10.0, hi: float = 10.0) -> st.SearchStrategy[float]:
    """Finite constants, with the simple ones (0, 1, 0.5, ...) drawn often."""
    return st.one_of(
        st.sampled_from((0.0, 1.0, 2.0, 0.5, -1.0, 3.0)),
        st.floats(lo, hi, allow_nan=False, allow_infinity=False, width=64),
    )


def exprs(pool: Sequence[str] = NAMES, *, max_leaves: int = 8, total: bool = True,
          functions: Sequence[str] | None = None) -> st.SearchStrategy[ir.Expr]:
    """Arithmetic IR over ``pool``.  ``total=True`` avoids ``/``, ``^``, sqrt, log, tan, exp."""
    leaves = st.one_of(st.builds(ir.Var, names(pool)), st.builds(ir.Num, numbers()))
    fns = tuple(functions) if functions is not None else (
        TOTAL_FUNCTIONS if total else tuple(ir.FUNCTIONS))
    ops = ("+", "-", "*") if total else ir.BINOPS

    def extend(children: st.SearchStrategy[ir.Expr]) -> st.SearchStrategy[ir.Expr]:
        def call(fn: str) -> st.SearchStrategy[ir.Expr]:
            lo, hi = ir.FUNCTIONS[fn]
            n = st.integers(lo, hi if hi is not None else 3)
            return n.flatmap(lambda k: st.lists(children, min_size=k, max_size=k)).map(
                lambda args: ir.Call(fn, tuple(args)))

        return st.one_of(
            st.builds(ir.mk_neg, children),
            st.builds(ir.BinOp, st.sampled_from(ops), children, children),
            st.sampled_from(fns).flatmap(call),
        )

    return st.recursive(leaves, extend, max_leaves=max_leaves)


def constants_finite(e) -> bool:
    """True when every name-free sub-expression of ``e`` is a finite real number (the spec
    lowering rejects the others, e.g. ``0/0`` or ``sqrt(-1)``, as input errors)."""
    from stlc.spec.lower import _eval_node

    vals: dict[int, object] = {}
    ok = True

    def one(n, kids):
        nonlocal ok
        if isinstance(n, ir.Var) or any(k is None for k in kids):
            return None
        try:
            v = _eval_node(n, list(kids))
        except (ArithmeticError, ValueError):
            ok = False
            return None
        if isinstance(v, complex) or not math.isfinite(v):
            ok = False
            return None
        return v

    ir.fold_expr(e, one)
    return ok


def formula_constants_finite(f) -> bool:
    return all(constants_finite(p.expr) for p in ir.predicates(f))


def preds(pool: Sequence[str] = NAMES, *, named: bool = True, **expr_kw) -> st.SearchStrategy[ir.Pred]:
    """A predicate ``expr >= 0`` (sometimes strict), with a generated name or none."""
    return st.builds(
        ir.Pred,
        exprs(pool, **expr_kw),
        st.booleans(),
        st.sampled_from(("mu", "safe", "goal", None)) if named else st.none(),
    )


def atomic_preds(count: int = 3) -> list[ir.Pred]:
    """``count`` distinct predicates ``p_i >= 0`` over the names p0, p1, ... (one name each), so
    tests can supply each predicate's signal directly."""
    return [ir.Pred(ir.Var(f"p{i}"), False, f"p{i}") for i in range(count)]


def intervals(max_b: float = 3.0, *, grid: float | None = 0.25) -> st.SearchStrategy[tuple[float, float]]:
    """``(a, b)`` with ``0 ≤ a ≤ b ≤ max_b``; on a grid of ``grid`` (often sample-aligned) or
    arbitrary floats, and ``a == b`` (a point interval) sometimes."""
    def on_grid():
        n = int(round(max_b / grid))
        return st.tuples(st.integers(0, n), st.integers(0, n)).map(
            lambda ab: (min(ab) * grid, max(ab) * grid))

    free = st.tuples(st.floats(0, max_b), st.floats(0, max_b)).map(lambda ab: (min(ab), max(ab)))
    point = st.floats(0, max_b).map(lambda a: (a, a))
    parts = [free, point] + ([on_grid()] if grid else [])
    return st.one_of(*parts)


def formulas(atoms: Sequence[ir.Formula] | st.SearchStrategy[ir.Formula] | None = None, *,
             max_leaves: int = 6, negation: bool = True, temporal: bool = True,
             constants: bool = True, max_b: float = 3.0,
             interval: st.SearchStrategy[tuple[float, float]] | None = None,
             past: bool = True, samples: bool = True, unbounded: bool = True) -> st.SearchStrategy[ir.Formula]:
    """Full STL over ``atoms`` (a list of predicates or a strategy; default: three atomic ones).

    ``negation=False`` gives the negation-free fragment (no ``!``, ``->``, ``<->``, ``xor``,
    ``rise``, ``fall``); ``temporal=False`` gives propositional formulas (with ``<->``/``xor``);
    ``past`` adds O, H, S; ``samples`` adds X and prev (and rise/fall with negation);
    ``unbounded`` draws the interval [0, ∞] sometimes.  ``true``/``false`` leaves appear when
    ``constants``.
    """
    if atoms is None:
        atoms = atomic_preds(3)
    leaf = atoms if isinstance(atoms, st.SearchStrategy) else st.sampled_from(tuple(atoms))
    if constants:
        leaf = st.one_of(leaf, st.sampled_from((ir.TrueF(), ir.FalseF())))
    iv = interval if interval is not None else intervals(max_b)
    if unbounded:
        iv = st.one_of(iv, st.just((0.0, math.inf)))

    def extend(children: st.SearchStrategy[ir.Formula]) -> st.SearchStrategy[ir.Formula]:
        options = [
            st.lists(children, min_size=2, max_size=3).map(ir.mk_and),
            st.lists(children, min_size=2, max_size=3).map(ir.mk_or),
        ]
        if negation:
            options.append(children.map(ir.mk_not))
            options.append(st.tuples(children, children).map(lambda lr: ir.mk_implies(*lr)))
            options.append(st.tuples(st.sampled_from((ir.Iff, ir.Xor)), children, children).map(
                lambda x: x[0](x[1], x[2])))
        unary = []
        binary = []
        if temporal:
            unary += [ir.Always, ir.Eventually]
            binary += [ir.Until]
            if past:
                unary += [ir.Once, ir.Historically]
                binary += [ir.Since]
        if unary:
            options.append(st.tuples(st.sampled_from(unary), iv, children).map(
                lambda x: x[0](x[1][0], x[1][1], x[2])))
            options.append(st.tuples(st.sampled_from(binary), iv, children, children).map(
                lambda x: x[0](x[1][0], x[1][1], x[2], x[3])))
        if temporal and samples:
            ops = [ir.Next, ir.Prev] + ([ir.Rise, ir.Fall] if negation else [])
            options.append(st.tuples(st.sampled_from(ops), children).map(lambda x: x[0](x[1])))
        return st.one_of(*options)

    return st.recursive(leaf, extend, max_leaves=max_leaves)


def sample_times(min_size: int = 1, max_size: int = 20, *, uniform: bool | None = None) -> st.SearchStrategy[np.ndarray]:
    """Strictly increasing time vectors starting at 0: a uniform grid ``k·dt`` or random steps
    (``uniform=None`` draws both)."""
    def grid(n: int) -> st.SearchStrategy[np.ndarray]:
        return st.sampled_from((0.1, 0.25, 0.5, 1.0)).map(lambda dt: np.arange(n) * dt)

    def ragged(n: int) -> st.SearchStrategy[np.ndarray]:
        steps = st.lists(st.one_of(st.sampled_from((0.25, 0.5, 1.0)), st.floats(0.01, 1.5)),
                         min_size=n - 1, max_size=n - 1)
        return steps.map(lambda s: np.concatenate([[0.0], np.cumsum(s)]) if s else np.zeros(1))

    def pick(n: int) -> st.SearchStrategy[np.ndarray]:
        if uniform is True:
            return grid(n)
        if uniform is False:
            return ragged(n)
        return st.one_of(grid(n), ragged(n))

    return st.integers(min_size, max_size).flatmap(pick)


def pred_signals(n_preds: int, T: int, *, batch: int = 1, ties: bool = True,
                 infinities: bool = True) -> st.SearchStrategy[np.ndarray]:
    """An array (n_preds, batch, T) of predicate values: floats in [-5, 5], with repeated small
    integers (ties) and ±inf sometimes.

    Drawn from a seeded numpy Generator (fast for long traces; Hypothesis shrinks the seed and
    the mix), so each example is reproducible.
    """
    shape = (n_preds, batch, T)

    def build(args: tuple[int, float, float]) -> np.ndarray:
        seed, p_tie, p_inf = args
        rng = np.random.default_rng(seed)
        x = rng.uniform(-5, 5, size=shape)
        if ties:
            tie = rng.random(shape) < p_tie
            x[tie] = rng.integers(-2, 3, size=int(tie.sum()))
        if infinities:
            inf = rng.random(shape) < p_inf
            x[inf] = rng.choice([math.inf, -math.inf], size=int(inf.sum()))
        return x

    return st.tuples(st.integers(0, 2**32 - 1), st.sampled_from((0.0, 0.3, 0.8)),
                     st.sampled_from((0.0, 0.0, 0.1))).map(build)
