"""A resolved task: the spec, the model, the compiled kernels, the domain and the initial set.

This is the common front end of every stage (``stlc simulate``, ``falsify``, ``certify``,
``check``): parse the spec against the model's names, compile the kernels, and build the sets

* the *domain* X: the model's state box narrowed by the spec's ``domain`` lines;
* the *initial set* X₀ = box ∩ {g_j(x) ≥ 0}: the spec's ``initial`` box lines (states without a
  line keep the domain's range) and its ``initial`` constraints.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from .errors import SpecError
from .spec import ir


@dataclass(frozen=True)
class Box:
    """An axis-aligned box ``lo ≤ x ≤ hi`` over the states, in model order."""

    names: tuple[str, ...]
    lo: NDArray[np.float64]
    hi: NDArray[np.float64]

    def contains(self, X: NDArray) -> NDArray[np.bool_]:
        return np.all((X >= self.lo) & (X <= self.hi), axis=-1)

    def as_dict(self) -> dict[str, tuple[float, float]]:
        return {n: (float(a), float(b)) for n, a, b in zip(self.names, self.lo, self.hi)}

    @property
    def width(self) -> NDArray[np.float64]:
        return self.hi - self.lo


@dataclass(frozen=True)
class InitialSet:
    """X₀ = box ∩ {g_j(x) ≥ 0 (or > 0) for every constraint j}."""

    box: Box
    constraints: tuple[Callable[[NDArray], NDArray], ...] = ()
    strict: tuple[bool, ...] = ()
    texts: tuple[str, ...] = ()

    def contains(self, X: NDArray) -> NDArray[np.bool_]:
        X = np.atleast_2d(X)
        ok = self.box.contains(X)
        for g, s in zip(self.constraints, self.strict):
            v = g(X)
            ok &= (v > 0) if s else (v >= 0)
        return ok

    def describe(self) -> dict[str, Any]:
        return {"box": {k: list(v) for k, v in self.box.as_dict().items()},
                "constraints": list(self.texts)}


@dataclass(frozen=True)
class Task:
    spec: ir.Spec
    model: Any
    kernels: Any
    domain: Box
    initial: InitialSet
    source: str = "<string>"
    notes: tuple[str, ...] = field(default=())

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.domain.names


def _narrow(names, lo: NDArray, hi: NDArray, lines, source, what: str, outer: str, hint: str):
    """Copies of ``lo, hi`` with each ``(name, (a, b))`` of ``lines`` applied; an interval that
    leaves ``[lo, hi]`` is a :class:`SpecError` naming ``what`` and ``outer``."""
    lo, hi = lo.copy(), hi.copy()
    for name, (a, b) in lines:
        i = names.index(name)
        if a < lo[i] or b > hi[i]:
            raise SpecError(f"{what} {name} in [{a:g}, {b:g}] is not inside {outer} "
                            f"[{lo[i]:g}, {hi[i]:g}]", where=source, hint=hint)
        lo[i], hi[i] = a, b
    return lo, hi


def build_sets(spec: ir.Spec, model, kernels) -> tuple[Box, InitialSet]:
    from .spec import print_expr

    names = tuple(model.state_names)
    lo = np.array([float(s.lo) for s in model.states])
    hi = np.array([float(s.hi) for s in model.states])
    lo, hi = _narrow(names, lo, hi, spec.domain, spec.source, "domain", "the model's box",
                     "a `domain` line may only narrow the model's state box")
    domain = Box(names, lo, hi)
    ilo, ihi = _narrow(names, lo, hi, spec.initial_box, spec.source, "initial", "the domain",
                       "the initial set must lie in the domain X")
    cons = tuple(k.g for k in kernels.initial)
    strict = tuple(k.constraint.strict for k in kernels.initial)
    texts = tuple(f"{print_expr(k.constraint.expr)} {'>' if k.constraint.strict else '>='} 0"
                  for k in kernels.initial)
    return domain, InitialSet(Box(names, ilo, ihi), cons, strict, texts)


def load_task(spec: str | os.PathLike | ir.Spec, model: Any = None) -> Task:
    """Parse ``spec`` (path, text or IR) against ``model`` (name, path, Model, or the spec's
    own ``model`` line), compile the kernels and build the sets."""
    from .api import resolve_spec
    from .errors import UsageError
    from .symbolic import compile_kernels

    if isinstance(spec, ir.Spec):
        if model is None and spec.model is None:
            raise UsageError("no model: the spec has no `model` line and none was given",
                             hint="pass --model NAME or add `model NAME` to the spec")
        from .model.registry import load_model, load_spec_model
        model_obj = load_model(model) if model is not None else load_spec_model(spec.model, spec.source)
        spec_ir, source = spec, spec.source
    else:
        spec_ir, model_obj = resolve_spec(spec, model)
        source = spec_ir.source
        if model_obj is None:
            raise UsageError("no model: the spec has no `model` line and none was given",
                             where=source, hint="pass --model NAME or add `model NAME` to the spec")
    kernels = compile_kernels(model_obj, spec_ir)
    domain, initial = build_sets(spec_ir, model_obj, kernels)
    return Task(spec_ir, model_obj, kernels, domain, initial, source)


_REBUILT = None   # WorkerCache of tasks rebuilt in worker processes (made on first use)


def task_recipe(task: Task) -> bytes:
    """The task as worker processes rebuild it: ``pickle((spec IR, model))``.

    Compiled kernels are code objects made at run time and do not pickle; every worker
    recompiles them (:func:`task_from_recipe`), identically, so workers compute exactly what
    this process computes.
    """
    import pickle

    from .errors import UsageError

    try:
        return pickle.dumps((task.spec, task.model), protocol=pickle.HIGHEST_PROTOCOL)
    except Exception as exc:  # noqa: BLE001 - any pickling failure means the same thing
        raise UsageError(f"this model cannot be sent to worker processes ({type(exc).__name__}: {exc})",
                         hint="run without --workers/--scheduler, or define the model in YAML "
                              "or with module-level Python functions") from None


def task_from_recipe(recipe: bytes) -> Task:
    """The :class:`Task` of :func:`task_recipe`, rebuilt once per process and cached: kernels
    recompiled with :func:`stlc.symbolic.compile_kernels`, domain and X₀ by :func:`build_sets`."""
    import hashlib
    import pickle

    from .parallel import WorkerCache

    global _REBUILT
    if _REBUILT is None:
        _REBUILT = WorkerCache()

    def build() -> Task:
        from .symbolic import compile_kernels

        spec, model = pickle.loads(recipe)
        kernels = compile_kernels(model, spec)
        domain, initial = build_sets(spec, model, kernels)
        return Task(spec, model, kernels, domain, initial, spec.source)

    return _REBUILT.get(hashlib.sha256(recipe).digest(), build)
