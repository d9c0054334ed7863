"""Frozen result dataclasses and their JSON form (the stable public interface).

Schema ``stlc.certificate/2``.  The key names below are public: fields may be added, never renamed.
(``/1`` documents are still read: ``/2`` added ``conjuncts[].methods`` with each method's typed
evidence, and moved the large per-method arrays — the δ⁰ landscape, the nominal robustness map,
the linearised tube — from ``details`` into that evidence; see the README's "The certificate".)

::

    {"schema": "stlc.certificate/1",
     "verdict": "certified" | "not_certified" | "unsound",
     "delta": float | null,          # certified δᵀ (Theorem 3): min over conjuncts' certified values
     "paper_delta": float | null,    # the paper's formulas with the paper's assumptions taken at face value
     "unbounded": bool,              # every conjunct holds for every δ (delta is then null)
     "reason": str | null,           # why not certified (null when certified)
     "require": float | null,        # the bar (spec `require` line or --require)
     "meets_requirement": bool | null,
     "spec": str,                    # canonical spec text
     "model": {...},                 # name, description, states, bounds, equations, controller, eigenvalues
     "certified_set": {...},         # description of C_ψ = X₀ ∩ ⋂ C_ω (∩ invariance region)
     "conjuncts": [ConjunctResult...],
     "validation": {...} | null,     # Monte Carlo (trials, satisfied, min_robustness, violation_upper95,
                                     #   left_domain, delta, disturbances, histogram, trajectories)
     "falsification": {...} | null,  # delta_upper, cap, counterexample, evaluations, budget
     "settings": {...},              # resolutions, dt, seed, options actually used
     "timings": {stage: seconds},
     "versions": {package: version},
     "seed": int,
     "kernel": {"sha256": str, "source": str},
     "command": str | null,
     "certified_region": {...} | null,   # with --at-delta D: cells of X₀ certified at δ = D
     "phase_plane": {...} | null}        # the phase-plane figure's data (stlc.validate.phase)

Each conjunct::

    {"formula": str, "fragment": "delta0" | "delta1" | "monitor-only", "theorem": str | null,
     "paper": float | null, "certified": float | null, "unbounded": bool, "reason": str | null,
     "method": str | null,           # the method whose value was kept (a key of "methods")
     "bounds": {"paper": .., "gronwall": .., "lognorm": .., "contraction": .., ...} | null,
     "methods": [{"method", "role": "sound" | "paper", "theorem", "status", "value", "unbounded",
                  "reason", "skipped", "assumptions", "evidence": {"kind": ..., ...}, "time_s"}],
     "Delta": float | null, "L_f": float | null, "L_rho": float | null, "b": float | null,
     "alpha": str | null, "delta0_by_gamma": [[gamma, value], ...] | null, "argmin": {state: value} | null,
     "assumptions": [{"name": str, "status": "verified" | "assumed" | "violated", "detail": str}],
     "details": {...}}
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, ClassVar, Mapping

SCHEMA = "stlc.certificate/2"
#: schemas this version reads (``/1`` lacks ``methods`` and keeps the arrays in ``details``)
READABLE_SCHEMAS = ("stlc.certificate/1", "stlc.certificate/2")
VERDICTS = ("certified", "not_certified", "unsound")
STATUSES = ("verified", "assumed", "violated")


def _clean(x: Any) -> Any:
    """JSON-safe: numpy scalars/arrays to Python, non-finite floats to None, tuples to lists."""
    try:
        import numpy as np
    except ImportError:  # pragma: no cover
        np = None
    if np is not None:
        if isinstance(x, np.ndarray):
            return _clean(x.tolist())
        if isinstance(x, np.generic):
            x = x.item()
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, Mapping):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    return x


@dataclass(frozen=True)
class Assumption:
    """One condition a proof needs, with how it was settled."""

    name: str
    status: str
    detail: str

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"assumption status must be one of {STATUSES}, got {self.status!r}")

    def to_json(self) -> dict:
        return {"name": self.name, "status": self.status, "detail": self.detail}


EVIDENCE_KINDS: dict[str, type] = {}


@dataclass(frozen=True)
class Evidence:
    """What a bounds method found, as one frozen dataclass per method kind.

    A subclass sets ``kind`` (a class attribute) and declares its fields; it registers itself
    so that :meth:`from_json` rebuilds the right type.  ``to_json`` gives ``{"kind": ..., <fields>}``
    with JSON-safe values (numpy values to Python, non-finite floats to null).  Fields hold plain
    data (numbers, strings, lists, dicts), never callables or arrays of objects.
    """

    kind: ClassVar[str] = "evidence"

    def __init_subclass__(cls, **kw: Any) -> None:
        super().__init_subclass__(**kw)
        if "kind" in cls.__dict__:
            EVIDENCE_KINDS[cls.kind] = cls

    def to_json(self) -> dict:
        d: dict[str, Any] = {"kind": self.kind}
        d.update({f.name: getattr(self, f.name) for f in fields(self)})
        return _clean(d)

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "Evidence":
        sub = EVIDENCE_KINDS.get(str(d.get("kind")))
        if sub is None:
            raise ValueError(f"unknown evidence kind {d.get('kind')!r}")
        names = {f.name for f in fields(sub)}
        return sub(**{k: v for k, v in d.items() if k in names})


@dataclass(frozen=True)
class ConjunctResult:
    formula: str
    fragment: str
    theorem: str | None = None
    paper: float | None = None
    certified: float | None = None
    unbounded: bool = False
    reason: str | None = None
    method: str | None = None
    bounds: Mapping[str, float | None] | None = None
    Delta: float | None = None
    L_f: float | None = None
    L_rho: float | None = None
    b: float | None = None
    alpha: str | None = None
    delta0_by_gamma: tuple[tuple[float, float | None], ...] | None = None
    argmin: Mapping[str, float] | None = None
    assumptions: tuple[Assumption, ...] = ()
    details: Mapping[str, Any] = field(default_factory=dict)
    methods: tuple[Mapping[str, Any], ...] = ()

    @property
    def violated(self) -> tuple[Assumption, ...]:
        return tuple(a for a in self.assumptions if a.status == "violated")

    def method_result(self, name: str) -> Mapping[str, Any] | None:
        """The JSON of one method's result on this conjunct (None if it did not run)."""
        for m in self.methods:
            if m.get("method") == name:
                return m
        return None

    def to_json(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["assumptions"] = [a.to_json() for a in self.assumptions]
        d["methods"] = [dict(m) for m in self.methods]
        return _clean(d)

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "ConjunctResult":
        kw = {f.name: d[f.name] for f in fields(cls) if f.name in d}
        kw["assumptions"] = tuple(Assumption(**a) for a in d.get("assumptions", []))
        if kw.get("delta0_by_gamma") is not None:
            kw["delta0_by_gamma"] = tuple(tuple(p) for p in kw["delta0_by_gamma"])
        kw.setdefault("details", {})
        kw["methods"] = tuple(d.get("methods", ()) or ())
        return cls(**kw)


@dataclass(frozen=True)
class Certificate:
    verdict: str
    delta: float | None
    paper_delta: float | None
    spec: str
    model: Mapping[str, Any]
    certified_set: Mapping[str, Any]
    conjuncts: tuple[ConjunctResult, ...]
    unbounded: bool = False
    reason: str | None = None
    require: float | None = None
    meets_requirement: bool | None = None
    validation: Mapping[str, Any] | None = None
    falsification: Mapping[str, Any] | None = None
    settings: Mapping[str, Any] = field(default_factory=dict)
    timings: Mapping[str, float] = field(default_factory=dict)
    versions: Mapping[str, str] = field(default_factory=dict)
    seed: int = 0
    kernel: Mapping[str, str] = field(default_factory=dict)
    command: str | None = None
    certified_region: Mapping[str, Any] | None = None
    phase_plane: Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ValueError(f"verdict must be one of {VERDICTS}, got {self.verdict!r}")

    @property
    def passed(self) -> bool:
        """Certified, and the bar (if any) met: exit code 0."""
        return self.verdict == "certified" and self.meets_requirement is not False

    def replace(self, **changes: Any) -> "Certificate":
        return replace(self, **changes)

    def to_json(self) -> dict:
        d: dict[str, Any] = {"schema": SCHEMA}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "conjuncts":
                v = [c.to_json() for c in v]
            d[f.name] = v
        return _clean(d)

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "Certificate":
        if d.get("schema") not in READABLE_SCHEMAS:
            raise ValueError(f"not a {SCHEMA} document (schema: {d.get('schema')!r})")
        kw = {f.name: d[f.name] for f in fields(cls) if f.name in d}
        kw["conjuncts"] = tuple(ConjunctResult.from_json(c) for c in d.get("conjuncts", []))
        return cls(**kw)


def clopper_pearson_upper(failures: int, trials: int, confidence: float = 0.95) -> float:
    """One-sided Clopper–Pearson upper bound on a failure probability.

    With k failures in n trials, p_upper solves P[Bin(n, p) ≤ k] = 1 − confidence, i.e.
    p_upper = Beta⁻¹(confidence; k + 1, n − k); for k = n it is 1.
    """
    if trials <= 0:
        return 1.0
    if failures >= trials:
        return 1.0
    # scipy.special only: scipy.stats costs about a second of import time for this one quantile
    from scipy.special import betaincinv

    return float(betaincinv(failures + 1, trials - failures, confidence))


__all__ = ["SCHEMA", "READABLE_SCHEMAS", "Assumption", "Evidence", "EVIDENCE_KINDS", "ConjunctResult",
           "Certificate", "clopper_pearson_upper", "asdict"]
