"""Score recorded traces against a spec: ``stlc.monitor(spec, trace) -> MonitorResult``.

The spec's names resolve against the trace's columns (``time`` excluded), with "did you mean"
on a miss.  Each predicate ``h ≥ 0`` is evaluated on the columns
(:func:`stlc.numerics.evaluate.evaluate_pred`) and the formula's robustness signal is computed by
:func:`stlc.numerics.robustness.robustness` with the semantics written there: Donzé–Maler,
closed-interval until, windows by sample times, cut at the trace end.

**Verdict.** ``satisfied`` is ``ρ(φ, t_0) > 0``, or, when ``ρ = 0`` exactly, the Boolean
semantics (where the strictness of ``h > 0`` decides).  The Boolean value is computed by the
same min/max code on the signals ``σ(h) = +1`` if the predicate holds, ``−1`` otherwise: on
±1 values min/max/negation *are* ∧/∨/¬, and the empty-window identities ±∞ agree.

**Horizon.** ``hrz(φ)`` (:func:`stlc.spec.ir.horizon`) is how far φ looks ahead of t_0.  When
it exceeds the trace's duration ``t_{T−1} − t_0``, some window is cut at the trace end; the
result carries a warning that names the operator whose window reaches furthest past the end
and the missing seconds.  The value is still the one defined by the semantics (windows cut).

**Binding time.** The time of the predicate sample whose value *is* ``ρ(φ, t_0)``, found by
following the min/max choices down the formula (None when the value is ±∞ from a constant or
an empty window, and under a continuous time model).

**Time models** (``interpolation``): ``samples`` (the default) evaluates on the samples;
``hold`` holds each predicate value until the next sample and ``linear`` interpolates it, and
the robustness is then the exact continuous-time value (:mod:`stlc.numerics.dense`), reported at
the sample times.  At ρ = 0 exactly the Boolean semantics decides: for ``hold`` on the held
Boolean signals, for ``linear`` on the samples together with the zero crossings of every
interpolated predicate (where its value is exactly 0).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any, Mapping, Union

import numpy as np
from numpy.typing import NDArray

from .errors import SpecError, TraceError, did_you_mean
from .spec import ir
from .trace import TIME, Trace, load_trace

__all__ = ["MonitorResult", "monitor", "json_number"]

SpecLike = Union[str, "os.PathLike[str]", ir.Spec]
TraceLike = Union[str, "os.PathLike[str]", Trace, Mapping[str, Any]]


@dataclass(frozen=True, eq=False)
class MonitorResult:
    """The score of one trace.

    ``robustness`` ρ(φ, t_0); ``satisfied`` the verdict; ``horizon`` hrz(φ) in seconds;
    ``binding_time`` the time the binding value came from (None if none) and
    ``binding_predicate`` its predicate (the spec's name, or the comparison's text);
    ``times`` (T,) and ``signal`` (T,) the whole robustness signal; ``warnings`` plain
    messages; ``trace`` the trace's path (or ``"<arrays>"``).
    """

    robustness: float
    satisfied: bool
    horizon: float
    binding_time: float | None
    binding_predicate: str | None
    times: NDArray[np.float64]
    signal: NDArray[np.float64]
    warnings: tuple[str, ...]
    trace: str

    def to_json(self, *, signal: bool = False) -> dict[str, Any]:
        """``{"robustness", "satisfied", "horizon", "binding_time", "binding_predicate",
        "warnings"}``, plus ``"times"`` and ``"signal"`` with ``signal=True``.  ±∞ (from
        ``true``/``false`` or an empty window) is written as the string ``"inf"`` / ``"-inf"``,
        since JSON has no infinity."""
        out: dict[str, Any] = {
            "robustness": json_number(self.robustness),
            "satisfied": self.satisfied,
            "horizon": json_number(self.horizon),
            "binding_time": self.binding_time,
            "binding_predicate": self.binding_predicate,
            "warnings": list(self.warnings),
        }
        if signal:
            out["times"] = [float(t) for t in self.times]
            out["signal"] = [json_number(v) for v in self.signal]
        return out


def json_number(v: float) -> float | str:
    """A float for JSON: finite as is, ±∞ as ``"inf"`` / ``"-inf"``."""
    v = float(v)
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return v


# --------------------------------------------------------------------------- inputs


def _as_trace(trace_or_arrays: TraceLike) -> Trace:
    if isinstance(trace_or_arrays, Trace):
        return trace_or_arrays
    if isinstance(trace_or_arrays, Mapping):
        return Trace.from_arrays(trace_or_arrays)
    if isinstance(trace_or_arrays, (str, os.PathLike)):
        return load_trace(trace_or_arrays)
    raise TraceError(f"cannot read a trace from a {type(trace_or_arrays).__name__}",
                     hint="pass a path, a Trace, or a dict with 'time' and one array per column")


def _formula_names(formula: ir.Formula) -> list[tuple[str, Any]]:
    """(name, span) of every variable the formula's predicates use, first use first."""
    out: dict[str, Any] = {}
    for pred in _distinct_preds(formula):
        stack: list[ir.Expr] = [pred.expr]
        while stack:
            e = stack.pop()
            if isinstance(e, ir.Var):
                out.setdefault(e.name, e.span)
            else:
                stack.extend(reversed(ir.expr_children(e)))
    return list(out.items())


def _distinct_preds(formula: ir.Formula) -> list[ir.Pred]:
    seen: set[int] = set()
    out: list[ir.Pred] = []
    stack = [formula]
    while stack:
        node = stack.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        if isinstance(node, ir.Pred):
            out.append(node)
        else:
            stack.extend(reversed(ir.formula_children(node)))
    return out


def _missing_column(formula: ir.Formula, trace: Trace) -> TraceError | None:
    for name, span in _formula_names(formula):
        if name not in trace.columns:
            msg = f"'{name}' is not a column of the trace '{trace.path}'"
            if name == TIME:
                msg = f"'{TIME}' is the trace's clock, not a signal a predicate may use"
            return TraceError(msg, span=span, where=trace.path,
                              hint=did_you_mean(name, trace.columns, what="columns"))
    return None


def _resolve_spec(spec: SpecLike, trace: Trace) -> ir.Spec:
    if isinstance(spec, ir.Spec):
        err = _missing_column(spec.formula, trace)
        if err is not None:
            raise err
        return spec
    from .spec import Signature, parse_spec, read_spec_text

    text, source = read_spec_text(spec)
    signature = Signature({c: "column" for c in trace.columns})
    try:
        return parse_spec(text, signature, source=source)
    except SpecError as first:
        # A name the trace lacks, or a domain/initial line about a state the trace does not
        # record (irrelevant to monitoring)?  Parse with free names to tell them apart.
        try:
            loose = parse_spec(text, Signature.free(), source=source)
        except SpecError:
            raise first from None
        err = _missing_column(loose.formula, trace)
        if err is not None:
            raise err from None
        return loose


# --------------------------------------------------------------------------- horizon warning


def _cut_windows(formula: ir.Formula, duration: float) -> list[tuple[float, ir.Formula]]:
    """Temporal operators whose window, evaluated from t_0, ends past the trace:
    (seconds past the end, operator), furthest first.

    An operator nested under ancestors with upper bounds b₁..b_m is evaluated up to
    ``b₁ + ... + b_m``; its own window then ends at that plus its b.
    """
    out: list[tuple[float, ir.Formula]] = []
    stack: list[tuple[ir.Formula, float]] = [(formula, 0.0)]
    seen: set[tuple[int, float]] = set()
    while stack:
        node, reach = stack.pop()
        key = (id(node), reach)
        if key in seen:
            continue
        seen.add(key)
        child_reach = reach
        if isinstance(node, ir.TEMPORAL_TYPES) and not math.isinf(node.b):
            # an unbounded G, F, U means "to the end of the trace": never cut
            end = reach + node.b
            if end > duration * (1 + 1e-12) + 1e-12:
                out.append((end - duration, node))
            child_reach = end
        for ch in ir.formula_children(node):
            stack.append((ch, child_reach))
    out.sort(key=lambda x: -x[0])
    return out


def _describe(node: ir.Formula) -> str:
    from .spec.printer import print_formula

    text = print_formula(node)
    if len(text) > 60:
        text = text[:57] + "..."
    where = ""
    if node.span is not None:
        where = f" at {node.span.source}:{node.span.line}:{node.span.column}"
    return f"`{text}`{where}"


def _horizon_warning(formula: ir.Formula, trace: Trace, horizon: float) -> str | None:
    duration = trace.duration
    if not horizon > duration:
        return None
    cut = _cut_windows(formula, duration)
    if not cut:
        return None
    missing, node = cut[0]
    if math.isinf(horizon):
        horizon = duration + missing
    others = f" (and {len(cut) - 1} more operator{'s' if len(cut) > 2 else ''})" if len(cut) > 1 else ""
    return (f"the spec looks {horizon:g} s ahead but the trace '{trace.path}' covers {duration:g} s: "
            f"the window of {_describe(node)} runs {missing:g} s past the end{others}; "
            "windows are cut at the trace end")


def _pred_label(pred: ir.Pred) -> str:
    from .spec.printer import pred_label

    return pred_label(pred)


# --------------------------------------------------------------------------- the monitor


INTERPOLATIONS = ("samples", "hold", "linear")


def monitor(spec: SpecLike, trace_or_arrays: TraceLike, *, interpolation: str = "samples") -> MonitorResult:
    """Robustness of one trace against a spec.

    ``spec``: a path to a ``.stl`` file, spec text, or a parsed :class:`~stlc.spec.ir.Spec`.
    ``trace_or_arrays``: a path (CSV or ``.npz``), a :class:`~stlc.trace.Trace`, or a mapping
    with ``"time"`` and one 1-D array per column.  ``interpolation``: the time model,
    ``samples`` (default), ``hold`` or ``linear`` (module docstring).  Input problems raise
    :class:`~stlc.errors.StlcError` subclasses (TraceError, SpecError, UsageError).
    """
    if interpolation not in INTERPOLATIONS:
        from .errors import UsageError

        raise UsageError(f"unknown interpolation '{interpolation}'",
                         hint="use one of: " + ", ".join(INTERPOLATIONS))
    from .numerics.evaluate import evaluate_pred
    from .numerics.robustness import robustness

    trace = _as_trace(trace_or_arrays)
    resolved = _resolve_spec(spec, trace)
    formula = resolved.formula
    times = trace.times
    T = times.size
    env = trace.columns

    values: dict[int, NDArray] = {}
    for pred in _distinct_preds(formula):
        v = np.broadcast_to(np.asarray(evaluate_pred(pred, env), dtype=np.float64), (T,))
        bad = ~np.isfinite(v)
        if bad.any():
            # a value that is not a finite number never satisfies anything: it is an input error
            k = int(np.flatnonzero(bad)[0])
            what = "undefined (NaN)" if np.isnan(v[k]) else f"infinite ({v[k]:+g})"
            raise TraceError(f"the predicate '{_pred_label(pred)}' is {what} at "
                             f"t = {times[k]:g} (sample {k} of '{trace.path}')",
                             span=pred.span, where=trace.path,
                             hint="a function is used outside its domain there: a division by "
                                  "zero, sqrt or log of a negative value, or an overflow")
        values[id(pred)] = v

    def signal_of(pred: ir.Pred) -> NDArray:
        return values[id(pred)]

    horizon = float(ir.horizon(formula))
    warnings: list[str] = []
    w = _horizon_warning(formula, trace, horizon)
    if w:
        warnings.append(w)
    if interpolation != "samples":
        return _dense_result(formula, trace, values, interpolation, horizon, tuple(warnings))

    r = robustness(formula, times, signal_of, binding=True)
    rho = float(r.value[0])
    if rho > 0:
        satisfied = True
    elif rho < 0:
        satisfied = False
    else:
        def boolean(pred: ir.Pred) -> NDArray:
            h = values[id(pred)]
            return np.where(h > 0 if pred.strict else h >= 0, 1.0, -1.0)

        satisfied = bool(robustness(formula, times, boolean).value[0] > 0)

    pred = r.binding_predicate[0] if r.binding_predicate else None
    idx = int(r.binding_index[0]) if r.binding_index is not None else -1
    binding_time = float(times[idx]) if pred is not None and idx >= 0 else None
    signal = np.array(r.signal[0])
    signal.setflags(write=False)
    return MonitorResult(
        robustness=rho,
        satisfied=satisfied,
        horizon=horizon,
        binding_time=binding_time,
        binding_predicate=_pred_label(pred) if pred is not None else None,
        times=times,
        signal=signal,
        warnings=tuple(warnings),
        trace=trace.path,
    )


def _dense_result(formula: ir.Formula, trace: Trace, values: dict[int, NDArray], mode: str,
                  horizon: float, warnings: tuple[str, ...]) -> MonitorResult:
    """The monitor under a continuous time model (``hold`` or ``linear``)."""
    from .numerics.dense import dense_robustness, value_at
    from .numerics.robustness import robustness

    times = trace.times
    sig = dense_robustness(formula, times, lambda p: values[id(p)], mode)
    signal = np.array(value_at(sig, times, mode == "linear", 0.0))
    rho = float(signal[0])
    if rho != 0:
        satisfied = rho > 0
    elif mode == "hold":
        def held(pred: ir.Pred) -> NDArray:
            h = values[id(pred)]
            return np.where(h > 0 if pred.strict else h >= 0, 1.0, -1.0)

        satisfied = bool(dense_robustness(formula, times, held, "hold")[1][0] > 0)
    else:
        # the samples and every zero crossing of an interpolated predicate, where it is 0
        cross = [times[:-1][m] + (times[1:] - times[:-1])[m] * h[:-1][m] / (h[:-1][m] - h[1:][m])
                 for h in values.values() for m in [(h[:-1] * h[1:]) < 0]]
        grid = np.unique(np.concatenate([times, *cross]))
        fine = {k: np.interp(grid, times, h) for k, h in values.items()}

        def sign(pred: ir.Pred) -> NDArray:
            h = fine[id(pred)]
            return np.where(h > 0 if pred.strict else h >= 0, 1.0, -1.0)

        satisfied = bool(robustness(formula, grid, sign).value[0] > 0)
    signal.setflags(write=False)
    return MonitorResult(robustness=rho, satisfied=satisfied, horizon=horizon, binding_time=None,
                         binding_predicate=None, times=times, signal=signal, warnings=warnings,
                         trace=trace.path)
