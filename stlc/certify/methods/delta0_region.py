"""Theorem 1 made sound: a rigorous lower bound of the CBF min-max on a region that provably
keeps its trajectories (C_ω strictly inside X, the faces of X as barriers, or a Lyapunov
ellipsoid), or on C_ω under the user's ``assume invariant``.  See
:func:`stlc.certify.delta0.region_delta0`."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, ClassVar

from ...results import Assumption, Evidence
from ..protocol import SOUND, MethodBase, MethodResult


@dataclass(frozen=True)
class Delta0RegionEvidence(Evidence):
    """``region`` (inside | faces | lyapunov | assumed) and the ``certified_set`` it proves,
    ``barriers`` (per barrier: γ, the rigorous lower bound, the sampled value, boxes), the
    ``ellipsoid`` of a Lyapunov region, and every region tried with its outcome."""

    kind: ClassVar[str] = "delta0_region"
    value: float | None = None
    region: str | None = None
    certified_set: str | None = None
    barriers: Any = None
    ellipsoid: Any = None
    regions_tried: Any = None


class Delta0Region(MethodBase):
    def applies(self, conj, ctx) -> str | None:
        from .delta0_paper import theorem1_applies

        return theorem1_applies(conj)

    def dominated(self, conj, ctx, beat: float) -> str | None:
        """Why no region can certify more than ``beat``: each fails a structural check, or the
        grid of q on it already has a value ≤ beat (the sound bound is ≤ q at any point of the
        region, so ≤ beat); the grids are those the full run uses (cached)."""
        from ..delta0 import region_ceilings

        if ctx.task.kernels.f_cl_expr is None:
            return None          # fails at once, with its own reason
        out = region_ceilings(ctx, conj)
        ch = getattr(ctx.task, "channel", None)
        if ch is not None and not ch.default and any(v is not None and v >= 0 for _, v, _ in out):
            # the grid's q divides by ‖∇h‖₂, the proof under a channel by ‖B_dᵀ∇h‖_q: only the
            # sign of a grid value bounds the proof's (a negative one fails the region either way)
            return None
        # a grid value is a float evaluation of q: keep a relative margin against its rounding
        if not out or any(v is not None and v > beat * (1 - 1e-9) + 1e-300 for _, v, _ in out):
            return None
        return "no region of Theorem 1 can give more: " + "; ".join(
            f"{k}: {why}" if v is None else f"{k}: {why} <= {beat:.6g}" for k, v, why in out)

    def run(self, conj, ctx) -> MethodResult:
        from ..delta0 import region_delta0

        t0 = time.perf_counter()
        d = region_delta0(ctx, conj)
        det = d["details"]
        ev = Delta0RegionEvidence(value=d["value"], region=det.get("region"), certified_set=det.get("certified_set"),
                                  barriers=det.get("barriers"), ellipsoid=det.get("ellipsoid"),
                                  regions_tried=det.get("regions_tried"))
        value, unbounded = d["value"], False
        if value is not None and value == float("inf"):
            # every barrier's ‖B_dᵀ∇h‖ vanishes where the CBF condition binds: the disturbance
            # cannot move h there, so Theorem 1 holds for every δ
            value, unbounded = None, True
        return self.result(value=value, unbounded=unbounded, evidence=ev, reason=d["reason"],
                           assumptions=tuple(d["assumptions"]) + channel_assumption(ctx.task),
                           time_s=time.perf_counter() - t0)


def channel_assumption(task) -> tuple:
    """Under a declared channel, the step of Theorem 1 that uses it, stated."""
    ch = getattr(task, "channel", None)
    if ch is None or ch.default:
        return ()
    q = "2" if ch.norm == "2" else "1"
    return (Assumption("disturbance channel", "verified",
                       f"the CBF condition ∇h·(f_cl + B_d d) + α(h) ≥ 0 for every ‖d‖_{ch.norm} ≤ δ is "
                       f"∇h·f_cl + α(h) ≥ δ‖B_dᵀ∇h‖_{q} (Hölder, with equality); the sound minimum bounds "
                       f"the quotient with ‖B_dᵀ∇h‖_{q} enclosed by interval arithmetic"),)


METHOD = Delta0Region("delta0_region", SOUND, "Theorem 1 (delta0)", cost=4, channel_aware=True)
