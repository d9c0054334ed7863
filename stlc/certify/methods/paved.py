"""The tube proofs over an adaptive paving of X₀: δ = min over cells, each cell's δ proved by
its own tube — the linearised tube at x* or the tube linearised along the cell's reference
trajectory, whichever proves more (see :mod:`stlc.certify.paving` and
:mod:`stlc.certify.tvlin`)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, ClassVar

from ...results import Assumption, Evidence
from ..protocol import SOUND, MethodBase, MethodResult
from .linearised import Linearised

THEOREM = "Theorem 2 (linearised tubes over a paving of X₀, sound)"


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
    tubes: Any = None
    tubes_unusable: Any = None
    cells_by_tube: Any = None
    reference_defect_max: float | None = None
    step_refinements: Any = None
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
            from ..paving import tube_kinds

            if len(tube_kinds(ctx.task)) == 1:
                return "X₀ is a single point and Df_cl is constant: there is nothing to pave or relinearise"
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
            res = pave_linearised(ctx.task, conj.formula, root.delta, root.note, lin_opts, pav_opts,
                                  executor=opts.executor)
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
            by = d.get("cells_by_tube") or {}
            tv = by.get("tvlin", 0)
            rate = (f"linearisation at x* = ({eq}); the remainder f_cl(x) - A(x - x*) bounded by an interval "
                    "enclosure of Df_cl - A on each step's box of each cell's tube; e^(At) enclosed rigorously")
            fc = by.get("faces", 0)
            if tv or fc:
                parts = [f"{by.get('linearised', 0)} cells by the linearisation at x* = ({eq})"]
                if tv:
                    parts.append(f"{tv} by the linearisation along the cell's reference trajectory")
                if fc:
                    parts.append(f"{fc} by the face tube (each face of a box moved at a speed f_cl provably beats "
                                 "on it, interval arithmetic; no linearisation)")
                rate = ("; ".join(parts) + "; each linearisation's remainder bounded by an interval enclosure of "
                        "Df_cl - A on each step's box, the transition matrices enclosed rigorously")
            integration = "no numerical integration: each tube bounds the exact solution by variation of constants"
            if tv or fc:
                notes = []
                if by.get("linearised", 0):
                    notes.append("the tubes linearised at x* bound the exact solution by variation of constants "
                                 "(no numerical integration)")
                if tv:
                    notes.append("each reference is a polyline through integrated nodes; its defect (<= "
                                 f"{d.get('reference_defect_max') or 0:.3g}, interval arithmetic per segment) enters "
                                 "its tube as a forcing term, so the tube bounds the exact solution")
                if fc:
                    notes.append("each step of a face tube starts from a validated a priori enclosure "
                                 "(Picard-Lindelöf: the box plus [0, h] times f_cl's enclosure on it lies in it), "
                                 "so the tube bounds the exact solution")
                integration = "; ".join(notes)
            assumptions = (
                Assumption("rate", "verified", rate),
                Assumption("invariance", "verified",
                           f"each cell's componentwise reach tube closes (first-exit argument) and stays in the "
                           f"domain X up to the horizon ({d.get('searched')} tube searches, {d.get('tube_checks')} "
                           "further tube proofs)"),
                Assumption("initial set covered", "verified",
                           f"{d.get('cells')} cells cover X₀'s proven hull; {d.get('dropped_outside_X0', 0)} dropped "
                           "as provably outside X₀'s constraints (interval evaluation)"),
                Assumption("integration", "verified", integration),
                Assumption("sampling", "verified",
                           "window ends on the tube's step grid; each step's literal bound (interval arithmetic "
                           f"over the step's box) holds on the whole step; δ = min over cells = {value:.6g}"),
            )
        return self.result(value=value, evidence=ev, reason=reason, assumptions=assumptions,
                           time_s=time.perf_counter() - t0)


    def verify(self, result, conj, ctx) -> bool:
        """A result read from the disk cache is used only if every cell is recorded, the cells
        tile X₀'s proven hull (each inside it, volumes summing to its volume) and each cell's
        tube still proves the conjunct at the cell's δ (one tube proof per cell)."""
        import math

        import numpy as np

        ev = result.evidence
        if result.value is None or ev is None or not getattr(ev, "cells", None):
            return result.value is None
        cells = list(ev.cells)
        if len(cells) < int(getattr(ev, "cells_by_tube", None) and sum(ev.cells_by_tube.values()) or len(cells)):
            return False            # more cells than the certificate records: cannot re-prove them all
        from ..linearised import LinearisedOptions
        from ..paving import CellProver, PavingOptions
        from ..sets import initial_hull

        names = ctx.task.state_names
        lo0, hi0 = initial_hull(ctx.task)
        width = np.where(hi0 > lo0, hi0 - lo0, 1.0)
        vol = 0.0
        boxes = []
        for c in cells:
            box = c.get("box") or {}
            lo = np.array([box[nm][0] for nm in names], float)
            hi = np.array([box[nm][1] for nm in names], float)
            if np.any(lo < lo0) or np.any(hi > hi0) or np.any(lo > hi):
                return False
            vol += math.prod(((hi - lo) / width)[hi0 > lo0]) if np.any(hi0 > lo0) else 1.0
            boxes.append((lo, hi, c.get("delta"), c.get("tube") or "linearised", c.get("step")))
        dropped = int(getattr(ev, "dropped_outside_X0", 0) or 0)
        if not dropped and abs(vol - 1.0) > 1e-9:
            return False
        opts = ctx.delta1.linearised if isinstance(ctx.delta1.linearised, LinearisedOptions) else LinearisedOptions()
        pav = ctx.options.paving if isinstance(ctx.options.paving, PavingOptions) else PavingOptions()
        kinds = tuple(getattr(ev, "tubes", None) or ("linearised",))
        try:
            prover = CellProver(ctx.task, conj.formula, kinds, opts, pav)
        except ValueError:
            return False
        for lo, hi, delta, kind, step in boxes:
            if delta is None or delta < result.value or kind not in kinds:
                return False
            kc = prover.context_at(kind, lo, hi, step)
            if kc is None or not prover._proves(kc, float(delta)):
                return False
        return True


METHOD = Paved("paved", SOUND, THEOREM, cost=3, channel_aware=True)
