"""The certified region at a given radius: from which initial states the task holds.

Given δ = D (``--at-delta D``), the initial set's proven hull is split into cells, and a cell
is *certified* when, for every top-level conjunct, the linearised tube from that cell at δ = D
proves the conjunct (the first-exit argument of :mod:`stlc.certify.linearised`, with the
cell as the tube's initial box).  Then every trajectory from every x₀ in the cell meets the task
under every disturbance with ‖d‖ ≤ D.  A cell that fails is bisected along its widest dimension
(scaled by the domain) while the cell budget lasts and the cell is wider than
``min_width`` of X₀'s hull; what is left is reported *not certified*, with the reason of the
first conjunct whose tube failed.  Cells that X₀'s constraints provably exclude are dropped.

The region is a union of boxes, each proved; ``volume_fraction`` is the certified share of the
kept cells' volume (over the dimensions in which X₀ has width).  It is a subset of what holds:
a cell left uncertified may hold too (the tube over-approximates).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

from ..spec import ir


@dataclass(frozen=True)
class RegionOptions:
    max_cells: int = 256          # cells examined (each costs one tube proof per conjunct)
    min_width: float = 1 / 64     # a cell is not split below this fraction of X₀'s hull width
    time_budget_s: float = 60.0   # a cap: the rest is reported not refined


def _conjuncts(task):
    f = task.spec.formula
    return list(f.args) if isinstance(f, ir.And) else [f]


def certified_region(task, delta: float, opts: RegionOptions | None = None, lin_opts=None) -> dict:
    """The region of X₀ certified at ``delta`` (module docstring), as a JSON-ready mapping:
    ``{delta, method, cells: [{box, certified, reason}], volume_fraction, cells_examined,
    dropped_outside_X0, stopped}``."""
    from ..parallel import blas_threads
    from ..spec.printer import print_formula
    from .linearised import LinearisedOptions, TubeRobustness, _Context, interval_ends
    from .methods.linearised import tube_applies
    from .sets import cells_outside

    opts = opts or RegionOptions()
    lin_opts = lin_opts or LinearisedOptions()
    if not (math.isfinite(delta) and delta >= 0):
        raise ValueError("the radius of a certified region must be finite and >= 0")
    t0 = time.perf_counter()
    names = task.state_names
    out: dict[str, Any] = {"delta": float(delta), "method": "linearised tube per cell", "cells": [],
                           "volume_fraction": 0.0, "cells_examined": 0, "dropped_outside_X0": 0, "stopped": None}
    K = task.kernels
    if K.f_cl_expr is None or K.jac_f_cl_expr is None:
        out["stopped"] = "no symbolic closed loop and Jacobian (a Python model): no tube per cell"
        return out
    provers = []
    for k, conj in enumerate(_conjuncts(task)):
        why = tube_applies(SimpleNamespace(formula=conj), None)
        if why:
            out["stopped"] = f"conjunct {k} `{print_formula(conj)}`: {why}"
            return out
        try:
            ctx = _Context(task, 0.0, float(ir.horizon(conj)), lin_opts, points=interval_ends(conj))
        except ValueError as exc:
            out["stopped"] = f"conjunct {k} `{print_formula(conj)}`: {exc}"
            return out
        provers.append((k, print_formula(conj), ctx, TubeRobustness(task, conj)))
    lo0, hi0 = provers[0][2].initial
    scale = np.where(task.domain.hi > task.domain.lo, task.domain.hi - task.domain.lo, 1.0)
    wide = hi0 > lo0
    min_w = (hi0 - lo0) * opts.min_width

    def proves(lo, hi) -> str | None:
        for k, text, ctx, rob in provers:
            ctx.set_initial(lo, hi)
            tb = ctx.tube(float(delta))
            if not tb.ok:
                return f"conjunct {k} `{text}`: {tb.reason}"
            rho, _ = rob.bounds(ctx, tb)
            if not rob.proves(rho):
                return f"conjunct {k} `{text}`: pessimistic robustness {rho:.4g} < 0 at δ = {delta:.6g}"
        return None

    queue = [(lo0.copy(), hi0.copy())]
    done: list[tuple[Any, Any, bool, str | None]] = []
    examined = dropped = 0
    stop = None
    with blas_threads(1):
        while queue:
            if examined >= opts.max_cells:
                stop = f"the cell budget ({opts.max_cells} cells) is used up"
                break
            if time.perf_counter() - t0 > opts.time_budget_s:
                stop = f"the time budget ({opts.time_budget_s:g} s) is used up"
                break
            lo, hi = queue.pop(0)
            if cells_outside(task, lo[None, :], hi[None, :])[0]:
                dropped += 1
                continue
            examined += 1
            why = proves(lo, hi)
            if why is None:
                done.append((lo, hi, True, None))
                continue
            w = np.where(wide, (hi - lo) / scale, 0.0)
            k = int(np.argmax(w))
            if w[k] > 0 and (hi[k] - lo[k]) > 2 * min_w[k] * (1 - 1e-12):
                mid = 0.5 * (lo[k] + hi[k])
                a_hi, b_lo = hi.copy(), lo.copy()
                a_hi[k], b_lo[k] = mid, mid
                queue.extend([(lo, a_hi), (b_lo, hi)])
            else:
                done.append((lo, hi, False, why))
    for lo, hi in queue:
        done.append((lo, hi, False, "not refined: " + (stop or "budget")))

    def vol(lo, hi) -> float:
        return float(np.prod(np.where(wide, hi - lo, 1.0)))

    v_ok = sum(vol(lo, hi) for lo, hi, ok, _ in done if ok)
    v_all = sum(vol(lo, hi) for lo, hi, _, _ in done)
    out.update({
        "cells": [{"box": {nm: [float(a), float(b)] for nm, a, b in zip(names, lo, hi)}, "certified": ok,
                   "reason": why} for lo, hi, ok, why in done],
        "volume_fraction": (v_ok / v_all) if v_all > 0 else (1.0 if done and all(c[2] for c in done) else 0.0),
        "cells_examined": examined, "dropped_outside_X0": dropped,
        "stopped": stop or "every cell is certified or at the smallest width",
        "time_s": time.perf_counter() - t0})
    return out


__all__ = ["RegionOptions", "certified_region"]
