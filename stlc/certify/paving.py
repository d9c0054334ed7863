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
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..spec import ir


@dataclass(frozen=True)
class PavingOptions:
    max_cells: int = 12            # tube searches (cells certified), the root included
    time_budget_s: float = 10.0    # wall-clock cap of the refinement (a cap: it says it stopped)
    min_gain: float = 5e-3         # a split must raise its cell's δ by this much (relative)
    rel_tol: float = 1e-3          # each cell's δ to this relative precision (bisection)
    grow: float = 1.1              # a cell's search starts at its parent's δ and grows by this


@dataclass(eq=False)
class Cell:
    lo: NDArray
    hi: NDArray
    delta: float | None            # verified δ from this cell (None: not proved even at δ = 0)
    note: str = ""
    depth: int = 0

    def key(self) -> float:
        return -math.inf if self.delta is None else self.delta

    def to_json(self, names) -> dict:
        return {"box": {nm: [float(a), float(b)] for nm, a, b in zip(names, self.lo, self.hi)},
                "delta": self.delta, "depth": self.depth, "note": self.note or None}


@dataclass
class PavingResult:
    delta: float | None
    note: str
    cells: list[Cell] = field(default_factory=list)
    detail: dict = field(default_factory=dict)


def pave_linearised(task, formula: ir.Formula, root_delta: float | None, root_note: str = "",
                    lin_opts=None, opts: PavingOptions | None = None) -> PavingResult:
    """Refine the linearised tube of ``formula`` over a paving of X₀ (module docstring).
    ``root_delta`` is the linearised method's verified δ from X₀'s whole hull (None when it
    proved nothing, with ``root_note`` saying why)."""
    from .linearised import (LinearisedOptions, TubeRobustness, _Context, interval_ends, largest_delta,
                             tube_summary)
    from .sets import cells_outside

    opts = opts or PavingOptions()
    lin_opts = lin_opts or LinearisedOptions()
    t0 = time.perf_counter()
    try:
        ctx = _Context(task, 0.0, float(ir.horizon(formula)), lin_opts, points=interval_ends(formula))
    except ValueError as exc:
        return PavingResult(None, str(exc))
    names = task.state_names
    lo0, hi0 = ctx.initial
    scale = np.where(task.domain.hi > task.domain.lo, task.domain.hi - task.domain.lo, 1.0)
    if not np.any(hi0 > lo0):
        return PavingResult(None, "X₀ is a single point: there is nothing to pave")
    rob = TubeRobustness(task, formula)
    cells = [Cell(lo0, hi0, root_delta, "" if root_delta is not None else root_note)]
    searched, checks, dropped, splits = 1, 0, 0, 0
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
            probe_ok = True
            for lo, hi in kept:
                ctx.set_initial(lo, hi)
                checks += 1
                tb = ctx.tube(target)
                if not (tb.ok and rob.proves(rob.bounds(ctx, tb)[0])):
                    probe_ok = False
                    break
            if not probe_ok:
                stop = (f"splitting the binding cell cannot raise its δ by {opts.min_gain:.1%}: a half fails at "
                        f"δ = {target:.6g}, so the spread of X₀ is not what limits δ")
                break
        kids = []
        for lo, hi in kept:
            ctx.set_initial(lo, hi)
            s = largest_delta(ctx, rob, lin_opts, start=target, rel_tol=opts.rel_tol, grow_from_start=opts.grow)
            checks += s.checks
            searched += 1
            d = s.delta if s.delta is not None and s.delta > 0 else None
            kids.append(Cell(lo, hi, d, s.note if d is None else "", binding.depth + 1))
        cells.remove(binding)
        cells.extend(kids)
        splits += 1
        if not cells:
            break
        history.append(min(c.key() for c in cells))
    detail: dict[str, Any] = {
        "cells": len(cells), "searched": searched, "splits": splits, "dropped_outside_X0": dropped,
        "tube_checks": checks, "stopped": stop or "every cell was dropped",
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
        ctx.set_initial(binding.lo, binding.hi)
        tb = ctx.tube(binding.delta)
        if tb.ok:
            detail["tube"] = tube_summary(ctx, tb, binding.delta)
    if binding.delta is None:
        return PavingResult(None, f"a cell is not proved even at δ = 0 ({binding.note})", cells, detail)
    return PavingResult(binding.delta, "", cells, detail)


__all__ = ["PavingOptions", "PavingResult", "Cell", "pave_linearised"]
