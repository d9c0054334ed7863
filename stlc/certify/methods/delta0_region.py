"""Theorem 1 made sound: a rigorous lower bound of the CBF min-max on a region that provably
keeps its trajectories (C_ω strictly inside X, the faces of X as barriers, or a Lyapunov
ellipsoid), or on C_ω under the user's ``assume invariant``.  See
:func:`stlc.certify.delta0.region_delta0`."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, ClassVar

from ...results import Evidence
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

    def run(self, conj, ctx) -> MethodResult:
        from ..delta0 import region_delta0

        t0 = time.perf_counter()
        d = region_delta0(ctx, conj)
        det = d["details"]
        ev = Delta0RegionEvidence(value=d["value"], region=det.get("region"), certified_set=det.get("certified_set"),
                                  barriers=det.get("barriers"), ellipsoid=det.get("ellipsoid"),
                                  regions_tried=det.get("regions_tried"))
        return self.result(value=d["value"], evidence=ev, reason=d["reason"], assumptions=tuple(d["assumptions"]),
                           time_s=time.perf_counter() - t0)


METHOD = Delta0Region("delta0_region", SOUND, "Theorem 1 (delta0)", cost=4)
