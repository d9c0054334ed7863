"""The frozen context every bounds method runs in: the task, the options, the seed, the executor
and the caches shared by the methods of one certification.

Nothing mutates the options: :class:`CertifyOptions` is frozen, and the per-stage option
objects (:class:`~stlc.certify.delta0.Delta0Options`, :class:`~stlc.certify.delta1.Delta1Options`)
are derived from it once, here.  The caches hold what several methods of a conjunct (or several
conjuncts) share — the nominal cells of X₀, the sound rates, the chosen ellipsoid, tube contexts
— keyed by what they depend on; a cache is part of the context, so two certifications never
share one (the cross-run cache on disk is a separate layer).

Every sampled choice draws from :meth:`Context.rng`, seeded from the run's seed and the name of
the choice (``rng("ellipsoid")``), so ``--seed`` reaches all of them and seed 0 reproduces the
default of earlier versions (each use keeps its former constant as an offset).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

#: per use, the constant its generator was seeded with before --seed reached it (seed 0 keeps it)
SEED_OFFSETS = {"ellipsoid": 7, "delta_refine": 12345, "metric": 0}


@dataclass(frozen=True)
class CertifyOptions:
    """Every option of the bounds stage (frozen; ``replace`` makes a changed copy).

    ``resolution`` δ⁰ grid points per dimension (0: automatic); ``cells`` δ¹ cells per dimension
    over X₀ (0: automatic); ``dt`` the certification step (None: automatic); ``metric`` the
    contraction variant's metric (``lyapunov`` or ``optimised``); ``executor`` a
    :func:`stlc.parallel.get_executor` executor for the δ⁰ grids and the nominal simulations
    (None: serial, with the same results bit for bit); ``time_budget_s`` refuses, before it
    starts, work estimated to take longer; ``seed`` seeds every sampled choice; ``thorough``
    runs every method even where its best value cannot change the answer; ``delta0``/``delta1``
    override the stage options (None: built from the fields above).
    """

    resolution: int = 0
    dt: float | None = None
    cells: int = 0
    metric: str = "lyapunov"
    executor: Any = None
    time_budget_s: float | None = None
    seed: int = 0
    thorough: bool = True
    methods: tuple[str, ...] | None = None     # restrict to these method names (None: all)
    paving: Any = None                         # PavingOptions of the paved tube (None: defaults)
    delta0: Any = None
    delta1: Any = None

    def replace(self, **kw: Any) -> "CertifyOptions":
        return replace(self, **kw)


@dataclass(frozen=True)
class Context:
    """One certification's task, options and shared caches (see the module docstring)."""

    task: Any
    options: CertifyOptions
    delta0: Any
    delta1: Any
    progress: Callable[[str], None] | None = None
    _cache: dict = field(default_factory=dict, repr=False, compare=False)
    _lock: Any = field(default_factory=threading.Lock, repr=False, compare=False)

    @classmethod
    def make(cls, task, options: CertifyOptions | None = None, *, progress=None) -> "Context":
        from .delta0 import Delta0Options
        from .delta1 import Delta1Options

        o = options or CertifyOptions()
        d0 = o.delta0 if o.delta0 is not None else Delta0Options()
        d1 = o.delta1 if o.delta1 is not None else Delta1Options()
        # the stage options are derived once, as copies: the caller's objects are never changed
        d0 = replace(d0, **{k: v for k, v in (("resolution", o.resolution or d0.resolution),
                                              ("executor", o.executor if o.executor is not None else d0.executor),
                                              ("time_budget_s", o.time_budget_s if o.time_budget_s is not None
                                               else d0.time_budget_s))})
        d1 = replace(d1, **{k: v for k, v in (("dt", o.dt or d1.dt), ("cells", o.cells or d1.cells),
                                              ("executor", o.executor if o.executor is not None else d1.executor),
                                              ("time_budget_s", o.time_budget_s if o.time_budget_s is not None
                                               else d1.time_budget_s))})
        return cls(task, o, d0, d1, progress)

    @property
    def seed(self) -> int:
        return int(self.options.seed)

    def rng(self, use: str) -> np.random.Generator:
        """The generator of one sampled choice: seeded by the run's seed and the use."""
        return np.random.default_rng(SEED_OFFSETS.get(use, 0) + self.seed if use in SEED_OFFSETS
                                     else np.random.SeedSequence([self.seed, *map(ord, use)]))

    def seed_for(self, use: str) -> int:
        """An integer seed for code that takes one (same rule as :meth:`rng`)."""
        if use in SEED_OFFSETS:
            return SEED_OFFSETS[use] + self.seed
        return int(np.random.SeedSequence([self.seed, *map(ord, use)]).generate_state(1)[0])

    def cached(self, key: Any, build: Callable[[], Any]) -> Any:
        """The value of ``build()`` for ``key``, computed once per certification."""
        with self._lock:
            if key in self._cache:
                return self._cache[key]
        value = build()
        with self._lock:
            return self._cache.setdefault(key, value)

    def say(self, msg: str) -> None:
        if self.progress:
            self.progress(msg)


__all__ = ["CertifyOptions", "Context", "SEED_OFFSETS"]
