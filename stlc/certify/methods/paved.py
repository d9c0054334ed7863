"""The linearised tube over an adaptive paving of X₀: δ = min over cells, each cell's δ proved
by its own tube (see :mod:`stlc.certify.paving`)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, ClassVar

from ...results import Assumption, Evidence
from ..protocol import SOUND, MethodBase, MethodResult
from .linearised import Linearised

THEOREM = "Theorem 2 (linearised tube over a paving of X₀, sound)"


@dataclass(frozen=True)
class PavedEvidence(Evidence):
    """The paving: the final ``cells`` (box, δ, depth), the ``binding_cell``, how many tube
    searches and splits it took, the cells dropped as provably outside X₀, δ after each split
    (``delta_by_split``, the first entry the single-cell tube), why it ``stopped``, and the
    single-cell δ it started from (``root_delta``), and the ``tube`` of the cell whose δ is
    reported (the binding cell's; the single cell's when the paving gained nothing), in the form
    of :func:`stlc.certify.linearised.tube_summary`."""

    kind: ClassVar[str] = "paved"
    value: float | None = None
    root_delta: float | None = None
    cells: Any = None
    binding_cell: Any = None
    searched: int = 0
    splits: int = 0
    dropped_outside_X0: int = 0
    tube_checks: int = 0
    delta_by_split: Any = None
    stopped: str | None = None
    tube: Any = None
    time_s: float = 0.0


#: at most this many cells are written to the certificate (the binding cell always is)
MAX_CELLS_RECORDED = 256


class Paved(MethodBase):
    def applies(self, conj, ctx) -> str | None:
        why = Linearised.applies(self, conj, ctx)
        if why:
            return why
        if ctx.options.paving is False:
            return "turned off in the options"
        box = ctx.task.initial.box
        if not (box.hi > box.lo).any():
            return "X₀ is a single point: there is nothing to pave"
        return None

    def run(self, conj, ctx) -> MethodResult:
        from ..linearised import LinearisedOptions, certify_linearised
        from ..paving import PavingOptions, pave_linearised

        t0 = time.perf_counter()
        opts = ctx.delta1
        lin_opts = opts.linearised if isinstance(opts.linearised, LinearisedOptions) else None
        root = ctx.cached(("linearised", conj.formula),
                          lambda: certify_linearised(ctx.task, conj.formula, lin_opts))
        pav_opts = ctx.options.paving if isinstance(ctx.options.paving, PavingOptions) else PavingOptions()
        from ...parallel import blas_threads

        with blas_threads(1):
            res = pave_linearised(ctx.task, conj.formula, root.delta, root.note, lin_opts, pav_opts)
        d = dict(res.detail)
        names = ctx.task.state_names
        cells = [c.to_json(names) for c in sorted(res.cells, key=lambda c: c.key())[:MAX_CELLS_RECORDED]]
        value, reason = res.delta, res.note or None
        if value is not None and root.delta is not None and value <= root.delta * (1 + pav_opts.min_gain):
            # no gain over the single cell: report that tube's value (the composition then
            # prefers the plain linearised method on the tie), and that tube
            value, reason = root.delta, f"the paving gained nothing over the single cell ({d.get('stopped')})"
            d["tube"] = (root.detail or {}).get("tube")
        ev = PavedEvidence(value=res.delta, root_delta=root.delta, cells=cells,
                           **{k: v for k, v in d.items() if k in PavedEvidence.__dataclass_fields__
                              and k not in ("value", "cells", "root_delta")})
        assumptions: tuple[Assumption, ...] = ()
        if value is not None:
            lin = root.detail or {}
            eq = ", ".join(f"{k} = {v:.4g}" for k, v in (lin.get("equilibrium") or {}).items())
            assumptions = (
                Assumption("rate", "verified",
                           f"linearisation at x* = ({eq}); the remainder f_cl(x) - A(x - x*) bounded by an interval "
                           "enclosure of Df_cl - A on each step's box of each cell's tube; e^(At) enclosed rigorously"),
                Assumption("invariance", "verified",
                           f"each cell's componentwise reach tube closes (first-exit argument) and stays in the "
                           f"domain X up to the horizon ({d.get('searched')} tube searches, {d.get('tube_checks')} "
                           "further tube proofs)"),
                Assumption("initial set covered", "verified",
                           f"{d.get('cells')} cells cover X₀'s proven hull; {d.get('dropped_outside_X0', 0)} dropped "
                           "as provably outside X₀'s constraints (interval evaluation)"),
                Assumption("integration", "verified",
                           "no numerical integration: each tube bounds the exact solution by variation of constants"),
                Assumption("sampling", "verified",
                           "window ends on the tube's step grid; each step's literal bound (interval arithmetic "
                           f"over the step's box) holds on the whole step; δ = min over cells = {value:.6g}"),
            )
        return self.result(value=value, evidence=ev, reason=reason, assumptions=assumptions,
                           time_s=time.perf_counter() - t0)


METHOD = Paved("paved", SOUND, THEOREM, cost=3)
