"""A resolved task: the spec, the model, the compiled kernels, the domain and the initial set.

This is the common front end of every stage (``stlc simulate``, ``falsify``, ``certify``,
``check``): parse the spec against the model's names, compile the kernels, and build the sets

* the *domain* X: the model's state box narrowed by the spec's ``domain`` lines;
* the *initial set* X₀ = box ∩ {g_j(x) ≥ 0}: the spec's ``initial`` box lines (states without a
  line keep the domain's range) and its ``initial`` constraints.
"""

from __future__ import annotations

import os
import re
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from .errors import SpecError
from .spec import ir


def box_vertices(lo: NDArray, hi: NDArray, limit: int = 10) -> NDArray[np.float64]:
    """The vertices of the box [lo, hi] (2ⁿ rows; only lo and hi for n > ``limit``)."""
    import itertools

    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    if lo.size > limit:
        return np.stack([lo, hi])
    return np.array(list(itertools.product(*zip(lo, hi))), dtype=float).reshape(-1, lo.size)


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

    def vertices(self, limit: int = 10) -> NDArray[np.float64]:
        """The box's 2ⁿ vertices, shape (2ⁿ, n), in the order of ``itertools.product`` over
        (lo, hi) per state; for n > ``limit`` only the two corners lo and hi."""
        return box_vertices(self.lo, self.hi, limit)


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
    #: seconds :func:`load_task` took (parse, compile or read the cached kernels, build the sets)
    load_s: float | None = field(default=None, compare=False)

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.domain.names

    @property
    def channel(self):
        """The disturbance channel ``B_d`` and its norm (:class:`stlc.numerics.channel.Channel`):
        the model's, or the paper's identity with the 2-norm."""
        from .numerics.channel import identity_channel

        ch = getattr(self.model, "channel", None)
        return ch if ch is not None else identity_channel(len(self.domain.names))

    def predicate_expr(self, p: ir.Pred) -> ir.Expr:
        """The predicate's function of the states alone: the kernels' closed-loop IR (inputs
        replaced by the saturated law, parameters by their values), or the same substitution
        done here for a predicate the kernels do not hold or hold without IR."""
        from .symbolic.emit import closed_expression

        try:
            e = self.kernels.for_pred(p).h_expr
        except KeyError:
            e = None
        return e if e is not None else closed_expression(p.expr, self.model)

    def input_files(self) -> list[str]:
        """The files this task was read from (an output must never replace one): the spec and
        the model's file (a YAML file, or a Python model's source)."""
        out = []
        if self.source and os.path.isfile(self.source):
            out.append(self.source)
        origin = str(getattr(self.model, "origin", "") or "")
        m = _PY_ORIGIN.match(origin)
        path = m.group("path") if m else origin
        if path and not path.startswith(("builtin:", "entry-point:")) and os.path.isfile(path):
            out.append(path)
        return out


def _narrow(names, lo: NDArray, hi: NDArray, lines, spec: ir.Spec, what: str, outer: str, hint: str):
    """Copies of ``lo, hi`` with each ``(name, (a, b))`` of ``lines`` applied; an interval that
    leaves ``[lo, hi]`` is a :class:`SpecError` naming ``what`` and ``outer``, at its line."""
    lo, hi = lo.copy(), hi.copy()
    spans = dict(spec.line_spans)
    for name, (a, b) in lines:
        i = names.index(name)
        if a < lo[i] or b > hi[i]:
            span = spans.get((what, name))
            raise SpecError(f"{what} {name} in [{a:g}, {b:g}] is not inside {outer} "
                            f"[{lo[i]:g}, {hi[i]:g}]", span=span,
                            where=None if span is not None else spec.source, hint=hint)
        lo[i], hi[i] = a, b
    return lo, hi


def build_sets(spec: ir.Spec, model, kernels) -> tuple[Box, InitialSet]:
    from .spec import print_expr

    names = tuple(model.state_names)
    lo = np.array([float(s.lo) for s in model.states])
    hi = np.array([float(s.hi) for s in model.states])
    lo, hi = _narrow(names, lo, hi, spec.domain, spec, "domain", "the model's box",
                     "a `domain` line may only narrow the model's state box")
    domain = Box(names, lo, hi)
    ilo, ihi = _narrow(names, lo, hi, spec.initial_box, spec, "initial", "the domain",
                       "the initial set must lie in the domain X")
    cons = tuple(k.g for k in kernels.initial)
    strict = tuple(k.constraint.strict for k in kernels.initial)
    texts = tuple(f"{print_expr(k.constraint.expr)} {'>' if k.constraint.strict else '>='} 0"
                  for k in kernels.initial)
    return domain, InitialSet(Box(names, ilo, ihi), cons, strict, texts)


def resolve_spec(text_or_path: str | os.PathLike, model: Any = None, *,
                 free_names: bool = False) -> tuple[ir.Spec, Any]:
    """Parse a spec and resolve its names against ``model`` (a name, path or Model: the command
    line's ``--model``, relative to the current folder), or else against the model named by the
    spec's own ``model`` line (a built-in or entry-point name, or a YAML path relative to the
    spec file's folder; never Python).  Returns (spec, model or None).

    Without any model, names are an error each (the default), or with ``free_names=True``
    accepted unchecked (``stlc parse`` checks the syntax of a spec that names no model)."""
    from .spec import Signature, parse_spec, read_spec_text
    from .spec.parse import parse_file

    text, source = read_spec_text(text_or_path)
    if model is None:
        # the model line is read from the AST before resolution: the names depend on the model
        for st in parse_file(text, source).statements:
            if st.kind == "model_stmt":
                from .model.registry import load_spec_model

                model_obj = load_spec_model(st.name or "", source, span=st.name_span)
                break
        else:
            return parse_spec(text, Signature.free() if free_names else None, source=source), None
    else:
        from .model.registry import load_model

        model_obj = load_model(model)
    return parse_spec(text, model_obj.signature(), source=source), model_obj


def initial_warnings(task: "Task") -> list[str]:
    """Warnings about an X₀ that may be larger than meant: a state with no ``initial`` line
    (and no initial constraint that could bound it) spans its whole domain."""
    spec = task.spec
    if spec.initial_constraints:
        return []
    given = {name for name, _ in spec.initial_box}
    out = []
    for i, name in enumerate(task.state_names):
        if name not in given and task.domain.lo[i] < task.domain.hi[i]:
            out.append(f"X₀ uses the whole domain for {name}, [{task.domain.lo[i]:g}, {task.domain.hi[i]:g}] "
                       f"(the spec has no `initial {name} in [lo, hi]` line)")
    return out


def require_horizon(spec: ir.Spec, what: str) -> None:
    """Refuse a formula with an unbounded future operator (``G φ``, ``F φ``, ``φ U ψ``) before
    any work: simulating, validating or falsifying it needs a finite horizon."""
    for node in ir.postorder(spec.formula):
        if isinstance(node, ir.TEMPORAL_TYPES) and not np.isfinite(node.b):
            from .spec import print_formula

            text = print_formula(node)
            text = text if len(text) <= 40 else text[:37] + "..."
            raise SpecError(f"`{text}` has no time bound, and {what} needs a finite horizon",
                            span=node.span, where=None if node.span is not None else spec.source,
                            hint="give the operator an interval, e.g. `G[0, T]`; unbounded operators are "
                                 "for `stlc monitor` on a recorded trace")


def load_task(spec: str | os.PathLike | ir.Spec, model: Any = None, *, cache: bool = False,
              need_horizon: str | None = None) -> Task:
    """Parse ``spec`` (path, text or IR) against ``model`` (name, path, Model, or the spec's
    own ``model`` line), compile the kernels and build the sets.  With ``cache=True`` the
    kernels come from the cache on disk when it has them (:func:`cached_kernels`).  With
    ``need_horizon`` (what needs it, e.g. ``"stlc check"``), a formula without a finite horizon
    is refused before the kernels are compiled."""
    t_start = time.perf_counter()
    from .errors import UsageError

    from .model.memo import enabled as model_memo

    if isinstance(spec, ir.Spec):
        if model is None and spec.model is None:
            raise UsageError("no model: the spec has no `model` line and none was given",
                             hint="pass --model NAME or add `model NAME` to the spec")
        from .model.registry import load_model, load_spec_model
        with model_memo(cache):
            model_obj = load_model(model) if model is not None else load_spec_model(spec.model, spec.source)
        spec_ir, source = spec, spec.source
    else:
        with model_memo(cache):
            spec_ir, model_obj = resolve_spec(spec, model)
        source = spec_ir.source
        if model_obj is None:
            raise UsageError("no model: the spec has no `model` line and none was given",
                             where=source, hint="pass --model NAME or add `model NAME` to the spec")
    if need_horizon:
        require_horizon(spec_ir, need_horizon)
    kernels = cached_kernels(model_obj, spec_ir, cache=cache)
    domain, initial = build_sets(spec_ir, model_obj, kernels)
    probe_definitions(kernels, domain, model_obj)
    return Task(spec_ir, model_obj, kernels, domain, initial, source, load_s=time.perf_counter() - t_start)


def cached_kernels(model, spec: ir.Spec | None, *, cache: bool = True):
    """:func:`stlc.symbolic.compile_kernels` of ``(model, spec)``, through the cache on disk
    (:mod:`stlc.cache`) when ``cache`` is True: the entry is keyed by everything the compiler
    reads (:func:`~stlc.symbolic.emit.kernel_inputs`, never a file name) and stlc's code, holds
    the generated numpy source and the IR forms, and is rebuilt by compiling that source
    (:func:`~stlc.symbolic.emit.kernels_from_record`; its SHA-256 is checked).  An entry that
    does not fit is recompiled and rewritten."""
    from .symbolic import emit

    store = None
    if cache:
        from . import cache as disk

        store = disk.open_store()
    if store is None:
        return emit.compile_kernels(model, spec)
    from . import cache as disk

    k = disk.key("kernels", emit.kernel_inputs(model, spec))
    rec = store.get_json("kernels", k)
    if rec is not None:
        try:
            return emit.kernels_from_record(rec, model, spec)
        except emit.StaleRecord:
            pass
    kernels = emit.compile_kernels(model, spec)
    store.put_json("kernels", k, emit.kernels_record(kernels))
    return kernels


def probe_points(domain: Box) -> NDArray[np.float64]:
    """A deterministic probe of the domain: its centre, face centres and vertices (up to 2¹⁰),
    and a grid of 3 to 5 points per state (up to about 4,000 points)."""
    import itertools

    lo, hi = domain.lo, domain.hi
    n = lo.size
    c = 0.5 * (lo + hi)
    pts = [c[None, :]]
    for i in range(n):
        for v in (lo[i], hi[i]):
            f = c.copy()
            f[i] = v
            pts.append(f[None, :])
    if n <= 10:
        pts.append(box_vertices(lo, hi))
    r = 5 if n <= 5 else 3 if n <= 7 else 0
    if r:
        axes = [np.linspace(a, b, r) for a, b in zip(lo, hi)]
        pts.append(np.array(list(itertools.product(*axes)), float))
    return np.concatenate(pts)


def probe_definitions(kernels, domain: Box, model) -> None:
    """Every predicate, initial constraint and the closed loop must be a finite number at every
    probe point of the domain X: a spec or model that divides by zero, or takes the log or square
    root of a negative number, somewhere in X is an input error that names the expression and the
    state (a value that is not a finite number would otherwise satisfy or fail a task silently)."""
    from .errors import ModelError

    X = probe_points(domain)

    def where(row) -> str:
        return "(" + ", ".join(f"{n} = {v:.4g}" for n, v in zip(domain.names, row)) + ")"

    hint = ("narrow the domain with `domain NAME in [lo, hi]` lines, or rewrite the expression so "
            "that it is defined on the whole domain")
    for pk in kernels.predicates:
        v = np.asarray(pk.h(X), float)
        bad = ~np.isfinite(v)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            what = "undefined (NaN)" if np.isnan(v[k]) else f"infinite ({v[k]:+g})"
            raise SpecError(f"predicate '{pk.name}' is {what} at {where(X[k])}, a point of the domain X",
                            span=pk.pred.span, hint=hint)
    for ik in kernels.initial:
        v = np.asarray(ik.g(X), float)
        bad = ~np.isfinite(v)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise SpecError(f"the initial constraint is not a finite number at {where(X[k])}",
                            span=ik.constraint.span, hint=hint)
    if getattr(model, "kind", "yaml") == "yaml":
        F = np.asarray(kernels.f_cl(X), float)
        bad = ~np.all(np.isfinite(F), axis=1)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise ModelError(f"the closed loop f(x, sat(k(x))) is not finite at {where(X[k])}, a point "
                             "of the domain X", where=str(getattr(model, "origin", "")),
                             hint="narrow the states' min/max in the model, or fix the expression")


_REBUILT = None   # WorkerCache of tasks rebuilt in worker processes (made on first use)


def task_recipe(task: Task) -> bytes:
    """The task as worker processes rebuild it: ``pickle((spec IR, model reference, kernel
    record))``.

    Compiled kernels are code objects made at run time and do not pickle; what travels is their
    generated numpy source and IR forms (:func:`stlc.symbolic.emit.kernels_record`), our own
    text, which each worker compiles in a namespace holding only numpy, as this process did
    (:func:`task_from_recipe`): no worker runs sympy, and every worker computes exactly what
    this process computes.  A YAML model travels as its (immutable) value; a Python model
    travels as where it came from (``file.py:NAME`` or an entry point), and each worker imports
    it again, since its functions live in a module only this process has loaded.
    """
    import pickle

    from .errors import UsageError
    from .symbolic.emit import kernels_record

    model = task.model
    ref: Any = ("value", model)
    if getattr(model, "kind", "yaml") == "python":
        origin = str(getattr(model, "origin", ""))
        m = _PY_ORIGIN.match(origin)
        if m:
            ref = ("python-file", os.path.abspath(m.group("path")), m.group("name"))
        elif origin.startswith("entry-point:"):
            ref = ("entry-point", origin.split(":", 1)[1])
    try:
        return pickle.dumps((task.spec, ref, kernels_record(task.kernels)), protocol=pickle.HIGHEST_PROTOCOL)
    except Exception as exc:  # noqa: BLE001 - any pickling failure means the same thing
        raise UsageError(f"this model cannot be sent to worker processes ({type(exc).__name__}: {exc})",
                         hint="run without --workers/--scheduler, or define the model in YAML "
                              "or in a Python file given as file.py:NAME") from None


_PY_ORIGIN = re.compile(r"^(?P<path>.+\.py):(?P<name>[A-Za-z_][A-Za-z0-9_]*)$")


def _model_from_ref(ref) -> Any:
    kind = ref[0]
    if kind == "value":
        return ref[1]
    from .model.registry import load_model, load_python_model

    if kind == "python-file":
        return load_python_model(ref[1], ref[2])
    return load_model(ref[1])


def task_from_recipe(recipe: bytes) -> Task:
    """The :class:`Task` of :func:`task_recipe`, rebuilt once per process and cached: kernels
    compiled from the shipped source (:func:`stlc.symbolic.emit.kernels_from_record`), domain
    and X₀ by :func:`build_sets`."""
    import hashlib
    import pickle

    from .parallel import WorkerCache

    global _REBUILT
    if _REBUILT is None:
        _REBUILT = WorkerCache()

    def build() -> Task:
        from .symbolic.emit import kernels_from_record

        spec, ref, record = pickle.loads(recipe)
        model = _model_from_ref(ref)
        kernels = kernels_from_record(record, model, spec)
        domain, initial = build_sets(spec, model, kernels)
        return Task(spec, model, kernels, domain, initial, spec.source)

    return _REBUILT.get(hashlib.sha256(recipe).digest(), build)


def task_fingerprint(task: Task) -> dict[str, Any] | None:
    """Everything a certification of ``task`` reads from it, as plain data (the task's part of a
    cache key; never a file name): the kernels' SHA-256, the canonical spec text, the model's
    content (:func:`model_content`), the domain and the initial set.  None for a Python model:
    its ``f_cl`` is code whose behaviour no hash of ours can see."""
    from .spec import print_spec

    if getattr(task.model, "kind", "yaml") != "yaml":
        return None
    return {"kernels": task.kernels.sha256, "spec": print_spec(task.spec),
            "model": model_content(task.model),
            "domain": [task.domain.lo, task.domain.hi],
            "initial": [task.initial.box.lo, task.initial.box.hi, list(task.initial.texts),
                        list(task.initial.strict)]}


#: Model fields that are description and provenance, not mathematics (a file name is never a key)
_NOT_CONTENT = frozenset({"origin", "description", "source", "python"})


def model_content(model) -> Any:
    """A YAML model as plain data: every field of the model, its states, inputs and controller
    (found by :func:`dataclasses.fields`, so a new field joins the key by itself), expressions
    as canonical text, matrices and numbers exactly; provenance (origin, description, source)
    left out."""
    import dataclasses

    from .spec import print_expr

    def data(x):
        if isinstance(x, ir.EXPR_TYPES):
            return ["expr", print_expr(x)]
        if isinstance(x, complex):
            return ["complex", x.real, x.imag]
        if isinstance(x, np.ndarray):
            return x if x.dtype.kind != "c" else ["complex-array", x.real, x.imag]
        if isinstance(x, (list, tuple)):
            return [data(v) for v in x]
        if isinstance(x, dict):
            return {str(k): data(v) for k, v in x.items()}
        if dataclasses.is_dataclass(x) and not isinstance(x, type):
            return {f.name: data(getattr(x, f.name)) for f in dataclasses.fields(x)
                    if f.name not in _NOT_CONTENT}
        if x is None or isinstance(x, (bool, int, float, str, np.generic)):
            return x
        raise TypeError(f"model_content: a {type(x).__name__} field")

    return data(model)
