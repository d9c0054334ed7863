"""The bounds-method protocol: every way of bounding δ is one module behind one small interface.

A method (a module of :mod:`stlc.certify.methods` exporting ``METHOD``) has

* ``name`` — its key in the certificate (``linearised``, ``delta0_region``, ...);
* ``role`` — ``"sound"`` (its value is a certificate, once its assumptions hold) or
  ``"paper"`` (the paper's formula with the paper's assumptions at face value: an estimate,
  reported as the conjunct's ``paper`` value, never certified);
* ``theorem`` — the theorem whose conclusion it proves or evaluates;
* ``cost`` — an expected-seconds class used to order the methods (cheap, decisive ones first);
* ``applies(conj, ctx) -> str | None`` — None when it can run on the conjunct, else why not;
* ``run(conj, ctx) -> MethodResult``;
* optionally ``dominated(conj, ctx, beat) -> str | None``: why the method cannot certify more
  than ``beat`` (the conjunct's value in hand), from a cheap stage whose every step gives an
  upper bound of the value ``run`` would return; None when it might.  The composition then
  records the method ``not computed (dominated …)`` instead of running it.

:class:`MethodResult` is the one result type: a value (or ``unbounded``), the method's
assumptions with their status, and its *evidence*, a frozen dataclass of one kind per method
(:class:`stlc.results.Evidence`), which is all the report reads about the method.  The
composition (:mod:`stlc.certify.compose`) runs every applicable method, keeps for each conjunct
the largest certified value whose assumptions all hold, and takes Theorem 3's minimum.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

from ..results import Assumption, Evidence, _clean

SOUND, PAPER = "sound", "paper"

#: the statuses of a method's run in a certificate
CHOSEN, VERIFIED, FAILED, SKIPPED, NOT_APPLICABLE = "chosen", "verified", "failed", "skipped", "not applicable"


@dataclass(frozen=True)
class MethodResult:
    """One method's result on one conjunct.

    ``value`` is the certified δ (sound methods, with every assumption verified or assumed) or
    the paper's estimate (paper methods); ``unbounded`` means every δ (the task holds however
    large the disturbance, e.g. it is met at t = 0 where a tube has zero width).  ``reason``
    says why there is no value.  ``skipped`` is set when the composition did not run it
    (dominated by another result, or not applicable), with why.
    """

    method: str
    role: str
    theorem: str
    value: float | None = None
    unbounded: bool = False
    assumptions: tuple[Assumption, ...] = ()
    evidence: Evidence | None = None
    reason: str | None = None
    skipped: str | None = None
    time_s: float = 0.0
    status: str = ""

    @property
    def violated(self) -> tuple[Assumption, ...]:
        return tuple(a for a in self.assumptions if a.status == "violated")

    @property
    def holds(self) -> bool:
        """A sound result that certifies something: a value (or unbounded) and no violated
        assumption."""
        return (self.role == SOUND and self.skipped is None and not self.violated
                and (self.unbounded or (self.value is not None and math.isfinite(self.value) and self.value >= 0)))

    def to_json(self) -> dict:
        return _clean({
            "method": self.method, "role": self.role, "theorem": self.theorem, "status": self.status,
            "value": self.value, "unbounded": self.unbounded, "reason": self.reason, "skipped": self.skipped,
            "assumptions": [a.to_json() for a in self.assumptions],
            "evidence": None if self.evidence is None else self.evidence.to_json(),
            "time_s": self.time_s,
        })


class Method(Protocol):
    name: str
    role: str
    theorem: str
    cost: int

    def applies(self, conj: Any, ctx: Any) -> str | None:
        ...

    def run(self, conj: Any, ctx: Any) -> MethodResult:
        ...


@dataclass(frozen=True)
class MethodBase:
    """Common fields of a method; subclasses implement ``applies`` and ``run``."""

    name: str
    role: str
    theorem: str
    cost: int = 1
    notes: tuple[str, ...] = field(default=())
    #: does the proof use the disturbance channel B_d and its norm?  If not, the context divides
    #: the value by ‖B_d‖_{p→2} (:func:`stlc.certify.context.through_channel`)
    channel_aware: bool = False

    def result(self, **kw: Any) -> MethodResult:
        return MethodResult(method=self.name, role=self.role, theorem=self.theorem, **kw)

    def applies(self, conj: Any, ctx: Any) -> str | None:  # pragma: no cover - interface
        raise NotImplementedError

    def run(self, conj: Any, ctx: Any) -> MethodResult:  # pragma: no cover - interface
        raise NotImplementedError


__all__ = ["MethodResult", "Method", "MethodBase", "SOUND", "PAPER", "CHOSEN", "VERIFIED", "FAILED",
           "SKIPPED", "NOT_APPLICABLE"]
