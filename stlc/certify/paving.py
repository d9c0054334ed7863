"""Adaptive paving of X₀ for the linearised tube: δ = min over cells.

The linearised tube (:mod:`stlc.certify.linearised`) covers the whole of X₀ at once: its linear
part ``e^{Aτ}(x₀ − x*)`` is an interval over X₀'s box, and the remainder ``g`` is bounded on
boxes that hold every trajectory from every x₀.  On a wide X₀ that spread is what binds.  A
paving splits X₀ into cells C₁ … C_K (boxes whose union covers X₀) and proves a tube from each:

    δ_k = the largest δ the tube from C_k proves,   δ = min_k δ_k.

**Soundness.**  Each δ_k is verified by its own tube proof (the first-exit argument of the
linearised module, from the box C_k).  For x₀ ∈ X₀ there is a cell C_k ∋ x₀, and every
disturbance with ‖d‖ ≤ δ ≤ δ_k is one with ‖d‖ ≤ δ_k, so the task holds from x₀.  A cell that
X₀'s constraints provably exclude (interval evaluation: some g_j < 0 on the whole cell) holds no
initial state and is dropped (:func:`stlc.certify.sets.cells_outside`); a cell that meets X₀ is
kept whole (a superset, sound).

**Refinement.**  Start from one cell, X₀'s proven hull (the linearised method's own result).
Repeatedly bisect the *binding* cell (the smallest δ_k) along its widest dimension, scaled by the
domain's width; each half is searched from its parent's δ (a warm start that is verified first:
a smaller box gives a tube inside the parent's, so the parent's δ normally holds).  Before a split is searched it is
probed: both halves must hold at the parent's δ·(1 + ``min_gain``), one tube proof each; if one
fails the split cannot pay, the initial spread is not what limits δ, and the paving stops (two
tube proofs, where a search costs about ten).  It also stops at the cell budget, at the time
budget, and when the binding cell is a point.  The
reported δ is the minimum over the final cells, every one verified.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..spec import ir


@dataclass(frozen=True)
class PavingOptions:
    max_cells: int = 12            # tube searches (cells certified), the root included
    time_budget_s: float = 120.0   # a wall-clock cap (it says it stopped); the cell budget decides normally
    min_gain: float = 5e-3         # a split must raise its cell's δ by this much (relative)
    rel_tol: float = 1e-3          # each cell's δ to this relative precision (bisection)
    grow: float = 1.1              # a cell's search starts at its parent's δ and grows by this
    refine_cells: int = 4          # binding cells whose tube step is refined at the end


@dataclass(eq=False)
class Cell:
    lo: NDArray
    hi: NDArray
    delta: float | None            # verified δ from this cell (None: not proved even at δ = 0)
    note: str = ""
    depth: int = 0
    tube: str = ""                 # the tube that proved delta ("linearised", "tvlin")
    step: float = 0.0              # that tube's time step
    refined: bool = False          # its step was refined as far as it gained

    def key(self) -> float:
        return -math.inf if self.delta is None else self.delta

    def to_json(self, names) -> dict:
        return {"box": {nm: [float(a), float(b)] for nm, a, b in zip(names, self.lo, self.hi)},
                "delta": self.delta, "depth": self.depth, "tube": self.tube or None,
                "step": self.step or None, "note": self.note or None}


@dataclass
class PavingResult:
    delta: float | None
    note: str
    cells: list[Cell] = field(default_factory=list)
    detail: dict = field(default_factory=dict)


class CellProver:
    """Proves cells of X₀: :meth:`search` (a cell's best δ over the tubes) and :meth:`holds`
    (does some tube prove the cell at δ).  Every answer depends only on the cell and the
    arguments, never on the cells proved before (each tube context is reset to the cell), so a
    worker process that rebuilds the prover (:func:`_search_chunk`) computes exactly what this
    process would."""

    def __init__(self, task, formula: ir.Formula, kinds: tuple[str, ...], lin_opts, opts: PavingOptions):
        from .linearised import TubeRobustness, _Context, interval_ends

        self.task, self.formula, self.kinds = task, formula, kinds
        self.lin_opts, self.opts = lin_opts, opts
        self.lin_ctx = _Context(task, 0.0, float(ir.horizon(formula)), lin_opts, points=interval_ends(formula))
        self.rob = TubeRobustness(task, formula)
        self.contexts: dict[str, Any] = {"linearised": self.lin_ctx}
        self.unusable: dict[str, str] = {}
        self.defect = 0.0              # the largest reference defect of a time-varying tube built
        self.checks = 0

    def context(self, kind: str, lo, hi):
        """The tube context of ``kind`` set to the box [lo, hi] (None when it cannot be built for
        this box; the first reason is kept in ``unusable``, and the next box tries again, so that
        no answer depends on which boxes came before)."""
        if kind == "tvlin" and np.array_equal(0.5 * (np.asarray(lo) + np.asarray(hi)), self.lin_ctx.xs):
            # a reference from x* stays there: it would linearise where the first tube does
            return None
        ctx = self.contexts.get(kind)
        if ctx is None:
            try:
                if kind == "faces":
                    from .faces import FaceContext

                    # the x* tube's step: the same grid for every cell, whichever comes first
                    ctx = FaceContext(self.task, self.formula, self.lin_opts, initial=(lo, hi), h=self.lin_ctx.h)
                else:
                    from .tvlin import tv_context

                    ctx = tv_context(self.task, self.formula, self.lin_opts, initial=(lo, hi))
                self.contexts[kind] = ctx
            except ValueError as exc:
                self.unusable.setdefault(kind, str(exc))
                return None
        else:
            ctx.set_initial(lo, hi)
        if kind == "tvlin" and not ctx.failed:
            self.defect = max(self.defect, float(np.max(ctx.eta)))
        return ctx

    def context_at(self, kind: str, lo, hi, step: float | None):
        """The context of ``kind`` on [lo, hi] with the tube step ``step`` (None or the base
        step: :meth:`context`; else a fresh context on that grid, None if it cannot be built)."""
        base = self.lin_ctx.h if kind == "linearised" else None
        if step is None or step == base:
            return self.context(kind, lo, hi)
        from dataclasses import replace

        from .linearised import _Context, interval_ends

        fine = replace(self.lin_opts, h=float(step))
        try:
            if kind == "tvlin":
                from .tvlin import tv_context

                ctx = tv_context(self.task, self.formula, fine, initial=(lo, hi))
                return None if ctx.failed else ctx
            if kind == "faces":
                from .faces import FaceContext

                return FaceContext(self.task, self.formula, fine, initial=(lo, hi), h=float(step))
            ctx = _Context(self.task, 0.0, float(ir.horizon(self.formula)), fine,
                           points=interval_ends(self.formula))
            ctx.set_initial(lo, hi)
            return ctx
        except ValueError:
            return None

    def _proves(self, ctx, delta: float) -> bool:
        self.checks += 1
        tb = ctx.tube(delta)
        return bool(tb.ok and self.rob.proves(self.rob.bounds(ctx, tb)[0]))

    def holds(self, lo, hi, delta: float) -> str | None:
        """The first tube that proves the formula from [lo, hi] at δ (one proof each), or None."""
        for kind in self.kinds:
            ctx = self.context(kind, lo, hi)
            if ctx is not None and self._proves(ctx, delta):
                return kind
        return None

    def search(self, lo, hi, start: float, first: tuple[float | None, str] | None = None) -> Cell:
        """The cell [lo, hi] with the best δ any tube verifies, each searched from ``start`` (a
        later tube only when it holds at the best so far times 1 + min_gain, then from there);
        ``first`` is the first tube's result when already known."""
        from .linearised import largest_delta

        opts = self.opts
        best: float | None = None
        how, note, step = "", "", 0.0
        for i, kind in enumerate(self.kinds):
            if i == 0 and first is not None:
                best, note = first
                how = kind if best is not None else ""
                continue
            ctx = self.context(kind, lo, hi)
            if ctx is None:
                continue
            if best is None:
                s = largest_delta(ctx, self.rob, self.lin_opts, start=start, rel_tol=opts.rel_tol,
                                  grow_from_start=opts.grow)
            else:
                target = best * (1 + opts.min_gain)
                if not self._proves(ctx, target):
                    continue
                s = largest_delta(ctx, self.rob, self.lin_opts, start=target, rel_tol=opts.rel_tol,
                                  grow_from_start=opts.grow)
            self.checks += s.checks
            d = s.delta if s.delta is not None and s.delta > 0 else None
            if d is not None and (best is None or d > best):
                best, how, note, step = d, kind, "", ctx.h
            elif best is None and not note:
                note = s.note
        if first is not None and how == self.kinds[0] and step == 0.0:
            step = self.lin_ctx.h
        return Cell(np.asarray(lo, float), np.asarray(hi, float), best, note if best is None else "", 0, how, step)

    def refine(self, cell: Cell) -> Cell:
        """The cell with its tube's step halved while that gains (at most ``lin_opts.refine``
        halvings, by ``refine_min_gain`` each, up to ``refine_max_steps`` steps): each grid step
        costs the enclosures about ‖A‖h relatively, so where a cell binds a finer grid proves
        more.  Each finer search starts from the coarser δ, verified first.  Deterministic (the
        decisions depend on values only)."""
        from .linearised import largest_delta

        if cell.delta is None or not cell.tube or cell.step <= 0:
            return cell
        horizon = float(ir.horizon(self.formula))
        best, h = cell, cell.step
        # the reference tube costs O(N²) per proof (no convolution structure), the face tube a
        # pass of interval evaluations per step: lower caps
        cap = min(self.lin_opts.refine_max_steps, REFINE_MAX_STEPS.get(best.tube, self.lin_opts.refine_max_steps))
        for _ in range(self.lin_opts.refine):
            h2 = 0.5 * h
            if int(round(horizon / h2)) > cap:
                break
            ctx = self.context_at(best.tube, cell.lo, cell.hi, h2)
            if ctx is None:
                break
            s = largest_delta(ctx, self.rob, ctx.opts, start=best.delta, rel_tol=self.opts.rel_tol,
                              grow_from_start=self.opts.grow)
            self.checks += s.checks
            h = ctx.h
            if s.delta is None or s.delta <= best.delta:
                break
            gain = s.delta / best.delta - 1.0
            best = Cell(cell.lo, cell.hi, s.delta, "", cell.depth, best.tube, ctx.h)
            if gain < self.lin_opts.refine_min_gain:
                break
        best.refined = True
        return best


#: the most steps a refined reference tube (tvlin) may have
TV_REFINE_MAX_STEPS = 1024
#: the most steps a refined tube of each kind may have (beyond the options' own cap)
REFINE_MAX_STEPS = {"tvlin": TV_REFINE_MAX_STEPS, "faces": 512}


#: provers rebuilt in workers, one cache per thread: a prover's tube contexts are reset to each
#: cell, so two threads of one worker (a threaded Dask cluster) must never share one
_PROVERS = threading.local()


def _search_chunk(chunk_index: int, payload: tuple) -> tuple:
    """Worker function of the paving: ``payload = (key, blob, lo, hi, start)`` with ``blob =
    pickle((task recipe, formula, kinds, lin_opts, opts))``; the prover is rebuilt once per
    process.  Returns the cell's (δ, note, tube) and the prover's counters, which the caller
    adds up."""
    import pickle

    from ..parallel import WorkerCache
    from ..task import task_from_recipe

    cache = getattr(_PROVERS, "cache", None)
    if cache is None:
        cache = _PROVERS.cache = WorkerCache()
    key, blob, lo, hi, start = payload

    def build():
        recipe, formula, kinds, lin_opts, opts = pickle.loads(blob)
        return CellProver(task_from_recipe(recipe), formula, kinds, lin_opts, opts)

    prover = cache.get(key, build)
    checks0 = prover.checks
    prover.unusable = {}
    c = prover.search(lo, hi, start)
    return c.delta, c.note, c.tube, c.step, prover.checks - checks0, prover.defect, dict(prover.unusable)


def pave_linearised(task, formula: ir.Formula, root_delta: float | None, root_note: str = "",
                    lin_opts=None, opts: PavingOptions | None = None, *, tubes=None, executor=None) -> PavingResult:
    """Refine the tube proofs of ``formula`` over a paving of X₀ (module docstring).
    ``root_delta`` is the linearised method's verified δ from X₀'s whole hull (None when it
    proved nothing, with ``root_note`` saying why).

    ``tubes`` names the tubes a cell may be proved by, in order (default ``("linearised",
    "tvlin")`` where the time-varying tube applies, see :func:`tube_kinds`): each cell's δ is the
    largest any of them verifies from it (:class:`CellProver`).  The halves of each split are
    searched through ``executor`` (:func:`stlc.parallel.map_chunks`; None: in this process),
    with the same result on every executor."""
    from .linearised import LinearisedOptions
    from .sets import cells_outside

    opts = opts or PavingOptions()
    lin_opts = lin_opts or LinearisedOptions()
    t0 = time.perf_counter()
    kinds = tuple(tubes) if tubes is not None else tube_kinds(task)
    try:
        prover = CellProver(task, formula, kinds, lin_opts, opts)
    except ValueError as exc:
        return PavingResult(None, str(exc))
    names = task.state_names
    lo0, hi0 = prover.lin_ctx.initial
    scale = np.where(task.domain.hi > task.domain.lo, task.domain.hi - task.domain.lo, 1.0)
    search_halves = _half_searcher(prover, task, formula, kinds, lin_opts, opts, executor)
    extra_checks = [0]
    root = prover.search(lo0, hi0, 0.0, first=(root_delta, "" if root_delta is not None else root_note))
    cells = [root]
    searched, dropped, splits = 1, 0, 0
    history = [cells[0].key()]
    stop = ""
    while True:
        binding = min(cells, key=Cell.key)
        if searched + 2 > opts.max_cells:
            stop = f"the cell budget ({opts.max_cells} tube searches) is used up"
            break
        if time.perf_counter() - t0 > opts.time_budget_s:
            stop = f"the time budget ({opts.time_budget_s:g} s) is used up"
            break
        w = (binding.hi - binding.lo) / scale
        if not np.any(w > 0):
            stop = "the binding cell is a point"
            break
        k = int(np.argmax(w))
        mid = 0.5 * (binding.lo[k] + binding.hi[k])
        halves = []
        for side in (0, 1):
            lo, hi = binding.lo.copy(), binding.hi.copy()
            if side == 0:
                hi[k] = mid
            else:
                lo[k] = mid
            halves.append((lo, hi))
        out = cells_outside(task, np.array([h[0] for h in halves]), np.array([h[1] for h in halves]))
        kept = [h for h, gone in zip(halves, out) if not gone]
        dropped += len(halves) - len(kept)
        # probe: a split can only pay if every half holds at the parent's δ·(1 + min_gain) —
        # one tube proof per half (a search costs ten), so a paving that cannot help stops cheaply
        target = 0.0 if binding.delta is None else binding.delta * (1 + opts.min_gain)
        if binding.delta is not None:
            if not all(prover.holds(lo, hi, target) for lo, hi in kept):
                stop = (f"splitting the binding cell cannot raise its δ by {opts.min_gain:.1%}: a half fails at "
                        f"δ = {target:.6g}, so the spread of X₀ is not what limits δ")
                break
        kids = search_halves(kept, target, extra_checks)
        for c in kids:
            c.depth = binding.depth + 1
        searched += len(kids)
        cells.remove(binding)
        cells.extend(kids)
        splits += 1
        if not cells:
            break
        history.append(min(c.key() for c in cells))
    # refine the tube step of the binding cell, then of the next one that binds, while it gains
    refinements = []
    while cells and len(refinements) < opts.refine_cells:
        binding = min(cells, key=Cell.key)
        if binding.delta is None or binding.refined:
            break
        better = prover.refine(binding)
        refinements.append({"box": binding.to_json(names)["box"], "from": binding.delta, "to": better.delta,
                            "step": better.step})
        cells[cells.index(binding)] = better
    if refinements:
        history.append(min(c.key() for c in cells))
    detail: dict[str, Any] = {
        "cells": len(cells), "searched": searched, "splits": splits, "dropped_outside_X0": dropped,
        "step_refinements": refinements or None,
        "tube_checks": prover.checks + extra_checks[0], "stopped": stop or "every cell was dropped",
        "tubes": list(kinds), "tubes_unusable": dict(prover.unusable) or None,
        "reference_defect_max": prover.defect if "tvlin" in kinds else None,
        "cells_by_tube": {kd: sum(1 for c in cells if c.tube == kd) for kd in kinds},
        "delta_by_split": [None if not math.isfinite(v) else v for v in history],
        "time_s": time.perf_counter() - t0}
    if not cells:
        # every cell lies outside X₀: X₀ is empty as far as the constraints show
        return PavingResult(None, "every cell of the paving lies outside X₀ (its constraints are empty on the box)",
                            [], detail)
    binding = min(cells, key=Cell.key)
    detail["binding_cell"] = binding.to_json(names)
    if binding.delta is not None:
        # the binding cell's tube at its δ, for the report (its search proved it; re-proved here
        # because the search keeps only the value)
        from .linearised import tube_summary

        kc = prover.context_at(binding.tube or kinds[0], binding.lo, binding.hi, binding.step or None)
        tb = kc.tube(binding.delta) if kc is not None else None
        if tb is not None and tb.ok:
            detail["tube"] = tube_summary(kc, tb, binding.delta)
    if binding.delta is None:
        return PavingResult(None, f"a cell is not proved even at δ = 0 ({binding.note})", cells, detail)
    return PavingResult(binding.delta, "", cells, detail)


def _half_searcher(prover: CellProver, task, formula, kinds, lin_opts, opts, executor):
    """``search(halves, start, counter) -> [Cell]``: the halves' searches in this process, or
    one chunk per half on the executor (its counters and notes merged into ``prover``)."""
    from ..parallel import is_serial, map_chunks

    if is_serial(executor):
        return lambda halves, start, counter: [prover.search(lo, hi, start) for lo, hi in halves]
    import hashlib
    import pickle

    from ..task import task_recipe

    blob = pickle.dumps((task_recipe(task), formula, kinds, lin_opts, opts), protocol=pickle.HIGHEST_PROTOCOL)
    key = hashlib.sha256(blob).digest()

    def search(halves, start, counter):
        parts = map_chunks(_search_chunk, [(key, blob, lo, hi, start) for lo, hi in halves], executor)
        cells = []
        for (lo, hi), (delta, note, tube, step, checks, defect, unusable) in zip(halves, parts):
            counter[0] += checks
            prover.defect = max(prover.defect, defect)
            for k, v in unusable.items():
                prover.unusable.setdefault(k, v)
            cells.append(Cell(np.asarray(lo, float), np.asarray(hi, float), delta, note, 0, tube, step))
        return cells

    return search


def tube_kinds(task) -> tuple[str, ...]:
    """The tubes a paving's cells are proved by: the linearised tube at x*, the tube linearised
    along each cell's own reference trajectory (:mod:`stlc.certify.tvlin`) and the face tube
    (:mod:`stlc.certify.faces`), unless Df_cl is constant (an affine loop, where the first is
    the tightest: the others prove what it does or, through coupling, less, at more cost)."""
    from .tvlin import jacobian_is_constant

    return ("linearised",) if jacobian_is_constant(task) else ("linearised", "tvlin", "faces")


__all__ = ["PavingOptions", "PavingResult", "Cell", "pave_linearised", "tube_kinds"]
