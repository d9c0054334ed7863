"""The frozen context every bounds method runs in: the task, the options, the seed, the executor
and the caches shared by the methods of one certification.

Nothing mutates the options: :class:`CertifyOptions` is frozen, and the per-stage option
objects (:class:`~stlc.certify.delta0.Delta0Options`, :class:`~stlc.certify.delta1.Delta1Options`)
are derived from it once, here.  The caches hold what several methods of a conjunct (or several
conjuncts) share — the nominal cells of X₀, the sound rates, the chosen ellipsoid, tube contexts
— keyed by what they depend on; a cache is part of the context, so two certifications never
share one.

**Across runs.**  With ``CertifyOptions(cache=True)`` a result asked for with
``ctx.cached(key, build, persist=True)`` is also kept on disk (:mod:`stlc.cache`), under the
hash of :meth:`Context.fingerprint` (the task's content: kernels' SHA-256, canonical spec
text, model, domain and initial set; and every option that can change a result) and of the
key (IR in it as canonical text), and of stlc's code.  Entries are pickles in which the run's
task, kernels, model, spec, sets and executor are named rather than stored, and are bound to
this run's objects when read (:meth:`Context._dump_id`).  ``verify(value) -> bool`` re-checks a
value read from disk (e.g. that a tube still closes); a value that fails it is rebuilt and
rewritten.  A Python model is never cached across runs (its code is not in any key).

Every sampled choice draws from :meth:`Context.rng`, seeded from the run's seed and the name of
the choice (``rng("ellipsoid")``), so ``--seed`` reaches all of them and seed 0 reproduces the
default of earlier versions (each use keeps its former constant as an offset).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from ..results import Assumption

def beat_before_channel(method: Any, beat: float, channel: Any) -> float | None:
    """The value a method's own proof must exceed so that its result, after
    :func:`through_channel`, exceeds ``beat``: ``beat`` itself for a ``channel_aware`` method or
    the default channel, else ``beat·g`` rounded down (the result is ``δ_w/g`` rounded down, so
    ``δ_w ≤ beat·g`` gives a result ≤ beat); None where no value is dominated (``g = 0``: any
    proof is unbounded)."""
    if channel is None or channel.default or getattr(method, "channel_aware", False):
        return beat
    g = channel.gain()
    if g == 0.0:
        return None
    from ..numerics import interval as iv

    return float(iv.round_down(np.float64(beat) * np.float64(g)))


def through_channel(method: Any, result: Any, channel: Any) -> Any:
    """A method's result under the task's disturbance channel.

    A method that is ``channel_aware`` used ``B_d`` and the norm in its own proof, and its result
    is returned as it is; so is every result under the default channel (B_d = I, 2-norm).  The
    other methods proved a bound δ_w on a state-space disturbance ``w`` with ``‖w(t)‖₂ ≤ δ_w``;
    since ``w = B_d d`` has ``‖w‖₂ ≤ g ‖d‖_p`` with ``g ≥ ‖B_d‖_{p→2}``
    (:meth:`stlc.numerics.channel.Channel.gain`), their proof covers every ``‖d‖_p ≤ δ_w / g``
    (rounded down).  ``g = 0`` (B_d = 0) means that no disturbance reaches the state: a method
    that proved the task at any δ_w ≥ 0 proves it for every δ (unbounded).  The step is stated
    as an assumption of the result, so that no certificate hides it."""
    from dataclasses import replace as _replace

    if channel is None or channel.default or getattr(method, "channel_aware", False) or result is None:
        return result
    if result.unbounded or result.value is None or not np.isfinite(result.value):
        return result
    g = channel.gain()
    nm = "‖d‖₂" if channel.norm == "2" else "‖d‖∞"
    if g == 0.0:
        if result.value < 0.0:
            return result    # not proved even without a disturbance: B_d = 0 cannot help
        a = Assumption("disturbance channel", "verified",
                       f"B_d = 0: the disturbance never reaches the state, and the method proved the task at "
                       f"δ = {result.value:.6g} ≥ 0 for a state disturbance, so it holds for every δ")
        return _replace(result, value=None, unbounded=True, assumptions=tuple(result.assumptions) + (a,))
    from ..numerics import interval as iv

    v = float(iv.round_down(np.float64(result.value) / np.float64(g)))   # keeps the sign (g > 0)
    if result.value >= 0.0 and v < 0.0:
        v = 0.0     # the downward rounding of a tiny non-negative value: 0 is still proved
    a = Assumption("disturbance channel", "verified",
                   f"this method bounds a disturbance w entering every state with ‖w‖₂ ≤ {result.value:.6g}; "
                   f"w = B_d d has ‖w‖₂ ≤ {g:.6g}·{nm} (an upper bound of ‖B_d‖ from the {channel.norm}-norm to "
                   f"the 2-norm), so δ = {result.value:.6g}/{g:.6g} = {v:.6g}; the method itself does not use "
                   "the channel's shape")
    return _replace(result, value=v, assumptions=tuple(result.assumptions) + (a,))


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
    override the stage options (None: built from the fields above); ``cache`` keeps the shared
    results on disk across runs (see the module docstring).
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
    cache: bool = False                        # read and write shared results on disk (stlc.cache)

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
    store: Any = field(default=None, repr=False, compare=False)     # stlc.cache.Store or None
    _persist: dict = field(default_factory=dict, repr=False, compare=False)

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
        store = None
        if o.cache:
            from ..cache import open_store

            store = open_store()
        return cls(task, o, d0, d1, progress, store=store)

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

    def cached(self, key: Any, build: Callable[[], Any], *, persist: bool = False,
               verify: Callable[[Any], bool] | None = None) -> Any:
        """The value of ``build()`` for ``key``, computed once per certification; with
        ``persist=True`` also kept across runs on disk when the context has a store, and read
        back if ``verify`` (when given) accepts it (see the module docstring)."""
        with self._lock:
            if key in self._cache:
                return self._cache[key]
        pkey = self._disk_key(key) if persist else None
        found = None
        if pkey is not None:
            found = self.store.get_pickle("certify", pkey, self._load_id)
            if not (isinstance(found, tuple) and len(found) == 1):
                found = None
            elif verify is not None and not verify(found[0]):
                found = None
        if found is not None:
            value = found[0]
        else:
            value = build()
            if pkey is not None:
                self.store.put_pickle("certify", pkey, (value,), self._dump_id)
        with self._lock:
            return self._cache.setdefault(key, value)

    def run_method(self, method: Any, conj: Any) -> Any:
        """``method.run(conj, self)``, once per certification and, with a store, across runs:
        a method's result is a function of the task, the options and the conjunct, all in its
        key.  A method may define ``verify(result, conj, ctx) -> bool`` to re-check a result
        read from disk (a tube that must still close); ``time_s`` of a result read from disk is
        the time it took to read it."""
        import time
        from dataclasses import replace as _replace

        verify = getattr(method, "verify", None)
        t0 = time.perf_counter()
        fresh: list[bool] = []

        def build():
            fresh.append(True)
            return through_channel(method, method.run(conj, self), self.task.channel)

        result = self.cached(("method", method.name, conj.formula), build, persist=True,
                             verify=None if verify is None else (lambda r: verify(r, conj, self)))
        if not fresh and hasattr(result, "time_s"):
            result = _replace(result, time_s=time.perf_counter() - t0)
        return result

    # -- the cache on disk

    def fingerprint(self) -> Any:
        """The run's part of every key on disk: the task's content
        (:func:`stlc.task.task_fingerprint`) and every option that can change a result (the
        executor, the time budget and the cache switch cannot: results are identical on every
        executor, and a budget only refuses work).  None when nothing may be cached."""
        if "fingerprint" not in self._persist:
            from ..task import task_fingerprint

            fp = None
            try:
                task = task_fingerprint(self.task)
                if task is not None:
                    skip = {"executor", "time_budget_s", "cache", "delta0", "delta1", "thorough", "methods"}
                    opts = {f: _stable(getattr(self.options, f)) for f in self.options.__dataclass_fields__
                            if f not in skip}
                    stage = {name: {f: _stable(getattr(o, f)) for f in o.__dataclass_fields__
                                    if f not in ("executor", "time_budget_s")}
                             for name, o in (("delta0", self.delta0), ("delta1", self.delta1))}
                    fp = {"task": task, "options": opts, "stages": stage}
            except (_Unstable, TypeError, AttributeError):
                fp = None
            self._persist["fingerprint"] = fp
        return self._persist["fingerprint"]

    def _disk_key(self, key: Any) -> str | None:
        if self.store is None:
            return None
        fp = self.fingerprint()
        if fp is None:
            return None
        try:
            from ..cache import key as disk_key

            return disk_key("certify", fp, _stable(key))
        except (_Unstable, TypeError):
            return None

    def _named(self) -> dict[int, tuple]:
        """id → name of this run's objects, which an entry on disk names instead of storing:
        the task and its parts, every compiled kernel function, the executors, the progress
        callback and the context itself (none of them pickles, and all are the run's own)."""
        if "named" not in self._persist:
            t, K = self.task, self.task.kernels
            named: dict[int, tuple] = {}
            by_name: dict[tuple, Any] = {}

            def add(obj, *name):
                if obj is not None and id(obj) not in named and name not in by_name:
                    named[id(obj)] = name
                    by_name[name] = obj

            add(self, "context")
            add(t, "task")
            for f in ("spec", "model", "kernels", "domain", "initial"):
                add(getattr(t, f, None), f)
            add(getattr(K, "f_cl", None), "kernels", "f_cl")
            add(getattr(K, "jac_f_cl", None), "kernels", "jac_f_cl")
            for i, pk in enumerate(getattr(K, "predicates", ())):
                add(pk, "predicate", i)
                for f in ("h", "grad_h", "alpha"):
                    add(getattr(pk, f), "predicate", i, f)
            for i, ik in enumerate(getattr(K, "initial", ())):
                add(ik, "initial-constraint", i)
                add(ik.g, "initial-constraint", i, "g")
            add(self.options.executor, "executor", "options")
            add(getattr(self.delta0, "executor", None), "executor", "delta0")
            add(getattr(self.delta1, "executor", None), "executor", "delta1")
            add(self.progress, "progress")
            self._persist["named"], self._persist["by_name"] = named, by_name
        return self._persist["named"]

    def _dump_id(self, obj: Any) -> Any:
        return self._named().get(id(obj))

    def _load_id(self, pid: Any) -> Any:
        """The object of this run named ``pid``; an executor named in an entry written by a run
        on another executor is this run's (results are the same on every executor)."""
        self._named()
        name = tuple(pid) if isinstance(pid, (tuple, list)) else ()
        by_name = self._persist["by_name"]
        if name in by_name:
            return by_name[name]
        if name[:1] == ("executor",):
            return self.options.executor if self.options.executor is not None else getattr(
                self.delta1 if name[1:] != ("delta0",) else self.delta0, "executor", None)
        if name[:1] == ("progress",):
            return None
        raise ValueError(f"a cached entry names an unknown object {pid!r}")

    def say(self, msg: str) -> None:
        if self.progress:
            self.progress(msg)


class _Unstable(Exception):
    """A key with no stable form across runs (it is then not kept on disk)."""


def _stable(x: Any) -> Any:
    """``x`` as data that means the same in every run: IR formulas, predicates and expressions
    as canonical text, dataclasses (options) by their fields; :class:`_Unstable` otherwise."""
    import dataclasses

    from ..spec import ir
    from ..spec.printer import print_expr, print_formula, print_pred

    if x is None or isinstance(x, (bool, int, float, str, np.ndarray, np.generic)):
        return x
    if isinstance(x, (list, tuple)):
        return [_stable(v) for v in x]
    if isinstance(x, dict) and all(isinstance(k, str) for k in x):
        return {k: _stable(v) for k, v in x.items()}
    if isinstance(x, ir.Pred):
        return ["pred", print_pred(x)]
    if isinstance(x, ir.EXPR_TYPES):
        return ["expr", print_expr(x)]
    if isinstance(x, ir.FORMULA_TYPES):
        return ["formula", print_formula(x)]
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return [type(x).__qualname__, {f.name: _stable(getattr(x, f.name)) for f in dataclasses.fields(x)}]
    raise _Unstable(type(x).__name__)


__all__ = ["CertifyOptions", "Context", "SEED_OFFSETS"]
