"""Comparisons and sweeps: many checks of one task, run with one set of options, as typed results.

* :func:`compare` runs the whole check (``stlc check``) for several models on one spec, or for
  several specs on one model, with the same seed and settings for every row, and returns a
  :class:`Comparison`: per row the controller's gains, the certified δ, the falsifier's δ_upper,
  their ratio, the method that certified, the Monte Carlo margin and the time; the rankings by
  certificate and by counterexample, and whether they agree.
* :func:`sweep` runs the check over a grid of model parameters (controller gains and LQR
  weights included, when the model names them as parameters: ``Q: [q, 1]``), by default the
  bounds and a short falsification, and returns a :class:`Sweep` that names the best point and
  why its bound binds there.

Both follow python-control's split: they compute and return data; ``.plot(ax=None)`` draws it
(through :mod:`stlc.report.figures`) and returns the matplotlib figure; ``.to_json()`` is the
document the HTML page and ``stlc diff``-style tooling read (see :mod:`stlc.report.comparison`).

**Reproducible.**  Every row runs :func:`stlc.pipeline.run_check` with the same
:class:`~stlc.pipeline.CheckOptions` (seed included); the falsifier is budgeted in
simulations, so a row's result is the one ``stlc check`` gives for that model and options.
Rows (points) run in parallel through the execution seam :mod:`stlc.parallel` (``executor=``,
``--workers``, ``--scheduler``): each row is one chunk, computed by a pure module-level
function of its payload, and the results are collected in row order, so a parallel run equals
the serial one (``==``; wall times are measurements, not results, and take no part in it).
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Callable, Mapping, Sequence

from .errors import ModelError, StlcError, UsageError, did_you_mean
from .report.comparison import (COMPARISON_SCHEMA, SWEEP_SCHEMA, best_point, error_summary, format_comparison,
                                format_sweep, point_label, rankings, row_summary)

#: the falsifier's budget at each sweep point (simulations): a short, deterministic search
SWEEP_FALSIFY_EVALUATIONS = 2000
#: the largest grid a sweep accepts (points)
MAX_SWEEP_POINTS = 10_000
SCALES = ("linear", "log")

_SUMMARY_KEYS = ("verdict", "passed", "delta", "unbounded", "delta_upper", "cap", "ratio", "method", "method_key",
                 "binding", "reason", "monte_carlo", "falsifier", "meets_requirement", "error")


# --------------------------------------------------------------------------- result types


@dataclass(frozen=True)
class Row:
    """One check of a comparison or one point of a sweep (the numbers of its certificate:
    :func:`stlc.report.comparison.row_summary`).

    ``time_s`` (wall time of the row) and ``certificate`` (the full
    :class:`~stlc.results.Certificate`, which records timings) take no part in ``==``."""

    label: str
    spec_file: str
    model: str
    parameters: Mapping[str, float]
    controller: Mapping[str, Any]
    verdict: str | None
    passed: bool
    delta: float | None
    unbounded: bool
    delta_upper: float | None
    cap: float | None
    ratio: float | None
    method: str
    method_key: str
    binding: Mapping[str, Any] | None
    reason: str | None
    monte_carlo: Mapping[str, Any] | None
    falsifier: Mapping[str, Any] | None
    meets_requirement: bool | None
    error: str | None
    time_s: float = field(default=0.0, compare=False)
    certificate: Any = field(default=None, compare=False, repr=False)

    def to_json(self) -> dict:
        return {f.name: _plain(getattr(self, f.name)) for f in fields(self) if f.name != "certificate"}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "Row":
        names = {f.name for f in fields(cls)} - {"certificate"}
        return cls(**{k: d.get(k) for k in names if k != "time_s"}, time_s=float(d.get("time_s") or 0.0))


@dataclass(frozen=True)
class Comparison:
    """The result of :func:`compare`: one :class:`Row` per model (``kind == "models"``) or per
    spec (``"specs"``), in the order given, all run with ``settings``."""

    kind: str
    rows: tuple[Row, ...]
    settings: Mapping[str, Any]
    ranking: Mapping[str, Any]
    spec_file: str | None = None
    model: str | None = None
    run: Mapping[str, Any] = field(default_factory=dict, compare=False)

    @property
    def passed(self) -> bool:
        """Every row certified (and meeting the bar, if any)."""
        return all(r.passed for r in self.rows)

    def row(self, label: str) -> Row:
        for r in self.rows:
            if r.label == label:
                return r
        raise KeyError(label)

    def to_json(self) -> dict:
        return {"schema": COMPARISON_SCHEMA, "kind": self.kind, "spec_file": self.spec_file, "model": self.model,
                "settings": _plain(self.settings), "rows": [r.to_json() for r in self.rows],
                "ranking": _plain(self.ranking), "run": _plain(self.run)}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "Comparison":
        if d.get("schema") != COMPARISON_SCHEMA:
            raise UsageError(f"not a {COMPARISON_SCHEMA} document (schema: {d.get('schema')!r})")
        return cls(kind=d["kind"], rows=tuple(Row.from_json(r) for r in d["rows"]), settings=d.get("settings") or {},
                   ranking=d.get("ranking") or {}, spec_file=d.get("spec_file"), model=d.get("model"),
                   run=d.get("run") or {})

    def table(self) -> str:
        """The terminal table, the bracket chart in text and the rankings."""
        return format_comparison(self.to_json())

    def plot(self, ax=None):
        """The bracket chart (certified … falsified per row, one shared axis) as a matplotlib
        figure; ``ax`` draws into existing axes."""
        from .report import figdata, figures

        with figures.style("bracket"):
            return figures.bracket_plot(figdata.bracket_data(self.to_json()), ax=ax).figure


@dataclass(frozen=True)
class SweepAxis:
    """One swept parameter and its values (``scale``: how they were spaced)."""

    name: str
    values: tuple[float, ...]
    scale: str = "linear"

    def to_json(self) -> dict:
        return {"name": self.name, "values": list(self.values), "scale": self.scale}


@dataclass(frozen=True)
class Sweep:
    """The result of :func:`sweep`: one :class:`Row` per grid point (the last axis varies
    fastest), the best point and why its bound binds there (``best``, see
    :func:`stlc.report.comparison.best_point`)."""

    spec_file: str
    model: str
    axes: tuple[SweepAxis, ...]
    points: tuple[Row, ...]
    best: Mapping[str, Any] | None
    settings: Mapping[str, Any]
    run: Mapping[str, Any] = field(default_factory=dict, compare=False)

    @property
    def best_point(self) -> Row | None:
        return None if self.best is None else self.points[self.best["index"]]

    @property
    def why(self) -> list[str]:
        """Why the best point is best and what binds there, in sentences."""
        return list(self.best["why"]) if self.best else ["no point of the sweep is certified"]

    def grid(self, key: str = "delta") -> list:
        """A row field over the grid as nested lists (axis 0 outermost): ``grid("delta")[i][j]``
        is the certified δ at ``axes[0].values[i]``, ``axes[1].values[j]``."""
        vals = [getattr(p, key) for p in self.points]
        for n in reversed([len(a.values) for a in self.axes[1:]]):
            vals = [vals[k:k + n] for k in range(0, len(vals), n)]
        return vals

    def to_json(self) -> dict:
        return {"schema": SWEEP_SCHEMA, "spec_file": self.spec_file, "model": self.model,
                "settings": _plain(self.settings), "axes": [a.to_json() for a in self.axes],
                "points": [p.to_json() for p in self.points], "best": _plain(self.best), "run": _plain(self.run)}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "Sweep":
        if d.get("schema") != SWEEP_SCHEMA:
            raise UsageError(f"not a {SWEEP_SCHEMA} document (schema: {d.get('schema')!r})")
        return cls(spec_file=d["spec_file"], model=d["model"],
                   axes=tuple(SweepAxis(a["name"], tuple(a["values"]), a.get("scale", "linear")) for a in d["axes"]),
                   points=tuple(Row.from_json(p) for p in d["points"]), best=d.get("best"),
                   settings=d.get("settings") or {}, run=d.get("run") or {})

    def table(self) -> str:
        return format_sweep(self.to_json())

    def plot(self, ax=None):
        """Certified δ and δ_upper against the parameter, the bracket shaded and the best point
        marked (one parameter), or a heat map of the certified δ with contour lines (two), as
        a matplotlib figure."""
        from .report import figdata, figures

        doc = self.to_json()
        with figures.style("sweep"):
            if len(self.axes) == 1:
                return figures.sweep_plot(figdata.sweep_data(doc), ax=ax).figure
            if len(self.axes) == 2:
                return figures.sweep_map_plot(figdata.sweep_map_data(doc), ax=ax).figure
        raise UsageError(f"a sweep plot shows one or two parameters; this sweep has {len(self.axes)}",
                         hint="use .grid() or .to_json() for the values")


def _plain(x: Any) -> Any:
    """JSON-safe copies: tuples to lists, non-finite floats to None."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


# --------------------------------------------------------------------------- running rows


def _one_line(err: StlcError) -> str:
    where = err.where or (err.span.source if err.span is not None else "")
    return (f"{where}: " if where else "") + err.message


def run_row(index: int, payload: tuple, say: Callable[[str], None] | None = None) -> dict:
    """One row: ``payload = (kind, what, options, catch)`` with ``kind`` ``task`` (a Task),
    ``recipe`` (:func:`stlc.task.task_recipe` bytes) or ``point`` (``(spec IR, Model)``, compiled
    here).  Returns ``{"certificate": JSON, "time_s"}``, or ``{"error", "time_s"}`` when
    ``catch`` and the row's input is bad (a sweep point whose model does not build).

    A pure module-level function of its payload (the execution seam's contract): a worker
    process computes exactly what this process would."""
    from .pipeline import run_check
    from .task import load_task, task_from_recipe

    kind, what, opts, catch = payload
    t0 = time.perf_counter()
    try:
        if kind == "task":
            task = what
        elif kind == "recipe":
            task = task_from_recipe(what)
        else:
            task = load_task(*what)
        cert = run_check(task, None, opts, progress=say)
    except StlcError as err:
        if not catch or err.exit_code != 2:
            raise
        return {"error": _one_line(err), "time_s": time.perf_counter() - t0}
    return {"certificate": cert.to_json(), "time_s": time.perf_counter() - t0}


def _run_all(payloads: list[tuple], labels: Sequence[str], executor, progress, unit: str) -> list[dict]:
    """Every row through the execution seam, in row order, with progress (``done/total`` and
    the time left) and, when serial, each row's stages as the detail of the live line."""
    from .parallel import is_serial, map_chunks

    n = len(payloads)
    count = progress.counter(unit) if progress is not None and hasattr(progress, "counter") else None
    if count:
        count(0, n)

    def tick(i: int, part: Any) -> None:
        if count:
            count(i + 1, n)

    if is_serial(executor):
        out = []
        for i, p in enumerate(payloads):
            say = None
            if progress is not None:
                say = (lambda label: (lambda msg: progress(f"now: {label}: {msg}")))(labels[i])
                progress(f"now: {labels[i]}")
            out.append(run_row(i, p, say))
            tick(i, out[-1])
        return out
    return map_chunks(run_row, payloads, executor, on_result=tick)


def _options(options: Mapping[str, Any], defaults: Mapping[str, Any]):
    """The rows' CheckOptions (checked as ``stlc.check`` checks them); the executor runs rows,
    not the stages inside a row."""
    from .pipeline import options_from

    kw = {**defaults, **options}
    if "executor" in kw:
        raise UsageError("pass executor= to compare()/sweep() directly: it runs the rows in parallel")
    return options_from(kw)


def _settings(opts) -> dict:
    d = asdict(opts)
    d.pop("executor", None)
    d.pop("command", None)
    return d


def controller_summary(model) -> dict:
    """The controller's type and gains as the comparison shows them: K, and Q, R for LQR."""
    c = getattr(model, "controller", None)
    if c is None:
        return {"type": "none", "K": None, "Q": None, "R": None}

    def mat(m):
        return None if m is None else [[float(v) for v in r] for r in m]

    return {"type": c.type, "K": mat(c.K), "Q": mat(c.Q), "R": mat(c.R)}


def _describe(executor) -> dict:
    d = getattr(executor, "describe", None)
    return d() if callable(d) else {"kind": "serial", "workers": 1}


def _run_info(executor, t0: float, parts: Sequence[Mapping], command: str | None) -> dict:
    from . import _version

    versions = next((p["certificate"].get("versions") for p in parts if "certificate" in p), None) or \
        {"stlc": _version.__version__}
    return {"executor": _describe(executor), "time_s": time.perf_counter() - t0, "versions": versions,
            "command": command}


def _row(label, spec_file, model_name, params, controller, part) -> Row:
    from .results import Certificate

    if "error" in part:
        summary = error_summary(part["error"])
        cert = None
    else:
        summary = row_summary(part["certificate"])
        cert = Certificate.from_json(part["certificate"])
    return Row(label=label, spec_file=spec_file, model=model_name, parameters=dict(params), controller=controller,
               **{k: summary[k] for k in _SUMMARY_KEYS}, time_s=float(part["time_s"]), certificate=cert)


def _unique_labels(names: Sequence[str], fallbacks: Sequence[str]) -> list[str]:
    """``names``, with the fallback (the reference as given) where a name repeats, and a
    ``(2)``, ``(3)`` suffix where even those repeat."""
    out = [n if names.count(n) == 1 else f for n, f in zip(names, fallbacks)]
    seen: dict[str, int] = {}
    final = []
    for lb in out:
        seen[lb] = seen.get(lb, 0) + 1
        final.append(lb if out.count(lb) == 1 else f"{lb} ({seen[lb]})")
    return final


# --------------------------------------------------------------------------- compare


@dataclass
class CompareJob:
    """A comparison loaded and ready to run (:func:`compare_job`): every row's task is built,
    so a bad input has stopped it before any long work, and :meth:`input_files` lists the files
    read (outputs must never replace one).  :meth:`run` checks the rows."""

    kind: str
    tasks: list
    labels: list[str]
    opts: Any
    load_s: list[float]
    command: str | None = None
    t0: float = field(default_factory=time.perf_counter)

    def input_files(self) -> list[str]:
        return [f for t in self.tasks for f in t.input_files()]

    def run(self, executor: Any = None, progress: Any = None) -> Comparison:
        from .parallel import is_serial
        from .task import task_recipe

        serial = is_serial(executor)
        payloads = [("task", t, self.opts, False) if serial else ("recipe", task_recipe(t), self.opts, False)
                    for t in self.tasks]
        if progress is not None:
            progress(f"checking {len(self.tasks)} {self.kind}")
        parts = _run_all(payloads, self.labels, executor, progress, self.kind)
        rows = tuple(_row(lb, t.source, t.model.name, {}, controller_summary(t.model),
                          {**p, "time_s": p["time_s"] + ls})
                     for lb, t, p, ls in zip(self.labels, self.tasks, parts, self.load_s))
        one_model = len({t.model.name for t in self.tasks}) == 1
        return Comparison(kind=self.kind, rows=rows, settings=_settings(self.opts),
                          ranking=rankings([r.to_json() for r in rows], self.labels),
                          spec_file=self.tasks[0].source if self.kind == "models" else None,
                          model=self.tasks[0].model.name if self.kind == "specs" and one_model else None,
                          run=_run_info(executor, self.t0, parts, self.command))


def compare_job(spec: Any = None, models: Sequence[Any] | None = None, *, specs: Sequence[Any] | None = None,
                model: Any = None, labels: Sequence[str] | None = None, progress: Any = None,
                command: str | None = None, **options: Any) -> CompareJob:
    """The loading half of :func:`compare` (same arguments but ``executor``)."""
    import os

    from .task import load_task

    t0 = time.perf_counter()
    opts = _options(options, {})
    if specs is not None and spec is not None:
        raise UsageError("give the spec once: compare(spec, models=[...]) or compare(specs=[...], model=...)")
    if specs is not None:
        if models:
            raise UsageError("compare several models on one spec, or several specs on one model, not both",
                             hint="run one comparison per spec")
        pairs = [(s, model) for s in specs]
        kind = "specs"
    else:
        if spec is None:
            raise UsageError("compare needs a spec", hint="compare(spec, models=[a, b]) or compare(specs=[s1, s2])")
        models = list(models or ([model] if model is not None else []))
        if model is not None and len(models) > 1:
            raise UsageError("give the models as models=[...]")
        pairs = [(spec, m) for m in models]
        kind = "models"
    if len(pairs) < 2:
        raise UsageError(f"a comparison needs at least two {kind}, got {len(pairs)}",
                         hint="compare SPEC --model A.yaml --model B.yaml, or --spec a.stl --spec b.stl")
    if progress is not None:
        progress("parse and compile")
    tasks, load_s = [], []
    for s, m in pairs:
        t1 = time.perf_counter()
        tasks.append(load_task(s, m))
        load_s.append(time.perf_counter() - t1)
    if kind == "models":
        names = [t.model.name for t in tasks]
        refs = [os.fspath(m) if isinstance(m, (str, os.PathLike)) else t.model.origin
                for (_, m), t in zip(pairs, tasks)]
    else:
        names = [os.path.splitext(os.path.basename(t.source))[0] or t.source for t in tasks]
        refs = [t.source for t in tasks]
    if labels is not None:
        labels = [str(x) for x in labels]
        if len(labels) != len(tasks):
            raise UsageError(f"{len(labels)} labels for {len(tasks)} rows", hint="give one label per row")
        if len(set(labels)) != len(labels):
            raise UsageError("two rows have the same label", hint="give each row its own label")
    else:
        labels = _unique_labels(names, refs)
    return CompareJob(kind, tasks, list(labels), opts, load_s, command, t0)


def compare(spec: Any = None, models: Sequence[Any] | None = None, *, specs: Sequence[Any] | None = None,
            model: Any = None, labels: Sequence[str] | None = None, executor: Any = None, progress: Any = None,
            command: str | None = None, **options: Any) -> Comparison:
    """Run the whole check for several models on one spec (``compare(spec, models=[a, b])``)
    or for several specs on one model (``compare(specs=[s1, s2], model=m)``; without ``model``
    each spec uses its own ``model`` line), with the same options for every row.

    Options are those of :func:`stlc.check` (``trials``, ``seed``, ``falsify_evaluations``, ...).
    ``executor`` (:func:`stlc.parallel.get_executor`) runs the rows in parallel, with results
    equal to a serial run; ``labels`` name the rows (default: the model names, or the spec
    files).  Every row is loaded before any runs, so a bad input stops the comparison at once.
    """
    job = compare_job(spec, models, specs=specs, model=model, labels=labels, progress=progress, command=command,
                      **options)
    return job.run(executor, progress)


# --------------------------------------------------------------------------- sweep


def parse_range(text: str, *, name: str = "") -> tuple[tuple[float, ...], str]:
    """``START:STOP:N`` (N values evenly spaced, both ends included) or ``START:STOP:N:log``
    (geometrically spaced, START and STOP > 0) → (values, scale).  A :class:`UsageError`
    otherwise, naming the parameter."""
    what = f"--param {name}={text}" if name else repr(text)
    parts = [p.strip() for p in str(text).split(":")]
    hint = "write NAME=START:STOP:N, e.g. q=1:100:12 (N evenly spaced values), or q=1:100:12:log"
    if len(parts) not in (3, 4):
        raise UsageError(f"{what}: expected START:STOP:N or START:STOP:N:log", hint=hint)
    try:
        start, stop = float(parts[0]), float(parts[1])
    except ValueError:
        raise UsageError(f"{what}: START and STOP must be numbers", hint=hint) from None
    if not (math.isfinite(start) and math.isfinite(stop)):
        raise UsageError(f"{what}: START and STOP must be finite numbers", hint=hint)
    try:
        n = int(parts[2].replace("_", ""))
    except ValueError:
        raise UsageError(f"{what}: N must be a whole number", hint=hint) from None
    scale = parts[3] if len(parts) == 4 else "linear"
    if scale not in SCALES:
        raise UsageError(f"{what}: unknown spacing '{scale}'", hint=did_you_mean(scale, SCALES, what="spacings"))
    return _values(start, stop, n, scale, what), scale


def _values(start: float, stop: float, n: int, scale: str, what: str) -> tuple[float, ...]:
    import numpy as np

    if not 1 <= n <= MAX_SWEEP_POINTS:
        raise UsageError(f"{what}: N must be between 1 and {MAX_SWEEP_POINTS:,}, got {n}")
    if n == 1 and start != stop:
        raise UsageError(f"{what}: one value (N = 1) needs START = STOP",
                         hint="give N >= 2 to sweep from START to STOP")
    if n > 1 and start == stop:
        raise UsageError(f"{what}: START = STOP gives {n} equal values", hint="give N = 1, or a range")
    if scale == "log":
        if start <= 0 or stop <= 0:
            raise UsageError(f"{what}: a log spacing needs START and STOP > 0")
        vals = np.geomspace(start, stop, n)
    else:
        vals = np.linspace(start, stop, n)
    # the ends exactly as written (geomspace may round them)
    out = [float(v) for v in vals]
    out[0], out[-1] = float(start), float(stop)
    return tuple(out)


def _axes(params: Any) -> list[SweepAxis]:
    import numpy as np

    if isinstance(params, SweepAxis):
        params = [params]
    if isinstance(params, Mapping):
        items = list(params.items())
    elif isinstance(params, Sequence) and not isinstance(params, str):
        items = [(a.name, a) if isinstance(a, SweepAxis) else tuple(a) for a in params]
    else:
        raise UsageError("params must map parameter names to values, e.g. {'q': [1, 10, 100]}")
    if not items:
        raise UsageError("a sweep needs at least one parameter", hint="--param NAME=START:STOP:N")
    axes = []
    for name, spec in items:
        name = str(name)
        if any(a.name == name for a in axes):
            raise UsageError(f"parameter '{name}' is swept twice", hint="give each --param once")
        if isinstance(spec, SweepAxis):
            vals, scale = tuple(float(v) for v in spec.values), spec.scale
        elif isinstance(spec, str):
            vals, scale = parse_range(spec, name=name)
        else:
            try:
                vals = tuple(float(v) for v in np.asarray(spec, dtype=float).ravel())
            except (TypeError, ValueError):
                raise UsageError(f"the values of '{name}' must be numbers") from None
            scale = "linear"
            if not vals:
                raise UsageError(f"parameter '{name}' has no values")
            if len(vals) > 2 and all(v > 0 for v in vals):
                r = [b / a for a, b in zip(vals, vals[1:])]
                d = [b - a for a, b in zip(vals, vals[1:])]
                if max(r) - min(r) <= 1e-9 * max(r) and max(d) - min(d) > 1e-9 * max(abs(x) for x in d):
                    scale = "log"
        if not all(math.isfinite(v) for v in vals):
            raise UsageError(f"the values of '{name}' must be finite numbers")
        if len(set(vals)) != len(vals):
            raise UsageError(f"the values of '{name}' repeat", hint="give each value once")
        axes.append(SweepAxis(name, vals, scale))
    size = math.prod(len(a.values) for a in axes)
    if size > MAX_SWEEP_POINTS:
        raise UsageError(f"the sweep has {size:,} points, more than {MAX_SWEEP_POINTS:,}",
                         hint="use fewer values per parameter")
    return axes


def yaml_source(model) -> tuple[str, str, str]:
    """``(text, source, origin)`` of a YAML model, read again from where it came from (a sweep
    rebuilds the model at every point); a Python model is refused: its code reads its own
    parameters."""
    import os

    from . import _resources

    origin = str(getattr(model, "origin", "") or "")
    if getattr(model, "kind", "yaml") != "yaml":
        raise UsageError(f"cannot sweep the parameters of Python model '{model.name}': its own code reads them",
                         hint="sweep a YAML model, whose parameters stlc substitutes (see docs/models.md)")
    if origin.startswith("builtin:"):
        name = origin.split(":", 1)[1]
        return _resources.read_text("models", name + ".yaml"), f"{name}.yaml", origin
    if origin and os.path.isfile(origin):
        from .model.yaml_safe import MAX_BYTES

        if os.path.getsize(origin) > MAX_BYTES:
            raise ModelError(f"the model file has more than {MAX_BYTES:,} bytes", where=origin)
        with open(origin, encoding="utf-8") as fh:
            return fh.read(), origin, origin
    raise UsageError(f"cannot read model '{model.name}' again to sweep its parameters (from {origin or 'memory'})",
                     hint="give the model as a YAML file: --model PATH")


@dataclass
class SweepJob:
    """A sweep loaded and ready to run (:func:`sweep_job`): the spec is checked against the
    model, the grid is built and the model rebuilt at every point; :meth:`run` checks them."""

    base: Any
    axes: list[SweepAxis]
    labels: list[str]
    built: list[tuple[dict, Any, str | None]]
    opts: Any
    command: str | None = None
    t0: float = field(default_factory=time.perf_counter)

    def input_files(self) -> list[str]:
        return self.base.input_files()

    def run(self, executor: Any = None, progress: Any = None) -> Sweep:
        from .parallel import is_serial

        payloads = [("point", (self.base.spec, m), self.opts, True) for _, m, _ in self.built if m is not None]
        run_labels = [lb for lb, (_, m, _) in zip(self.labels, self.built) if m is not None]
        if progress is not None:
            progress(f"checking {len(self.built)} points over {' × '.join(a.name for a in self.axes)}")
        parts = iter(_run_all(payloads, run_labels, None if is_serial(executor) else executor, progress, "points"))
        rows, all_parts = [], []
        for lb, (point, m, err) in zip(self.labels, self.built):
            if m is None:
                part = {"error": err, "time_s": 0.0}
                ctrl = {"type": None, "K": None, "Q": None, "R": None}
            else:
                part = next(parts)
                ctrl = controller_summary(m)
            all_parts.append(part)
            rows.append(_row(lb, self.base.source, self.base.model.name, point, ctrl, part))
        axes_json = [a.to_json() for a in self.axes]
        return Sweep(spec_file=self.base.source, model=self.base.model.name, axes=tuple(self.axes),
                     points=tuple(rows), best=best_point([r.to_json() for r in rows], axes_json),
                     settings=_settings(self.opts), run=_run_info(executor, self.t0, all_parts, self.command))


def sweep_job(spec: Any, model: Any = None, *, params: Any, progress: Any = None, command: str | None = None,
              **options: Any) -> SweepJob:
    """The loading half of :func:`sweep` (same arguments but ``executor``)."""
    from .model import model_from_text
    from .task import load_task

    t0 = time.perf_counter()
    opts = _options(options, {"trials": 0, "falsify_evaluations": SWEEP_FALSIFY_EVALUATIONS})
    axes = _axes(params)
    if progress is not None:
        progress("parse and compile")
    base = load_task(spec, model)
    declared = [n for n, _ in base.model.parameters]
    for a in axes:
        if a.name not in declared:
            hint = did_you_mean(a.name, declared, what="parameters of the model")
            raise UsageError(f"'{a.name}' is not a parameter of model '{base.model.name}'",
                             hint=hint + "; to sweep a controller gain or an LQR weight, name it as a parameter "
                                         "in the model file: parameters: {q: 10} and Q: [q, 1]")
    text, source, origin = yaml_source(base.model)
    axes_json = [a.to_json() for a in axes]
    labels, built = [], []
    for values in itertools.product(*(a.values for a in axes)):
        point = dict(zip((a.name for a in axes), values))
        labels.append(point_label(axes_json, point))
        try:
            built.append((point, model_from_text(text, source=source, origin=origin, parameters=point), None))
        except ModelError as err:
            built.append((point, None, _one_line(err)))
    if all(m is None for _, m, _ in built):
        raise UsageError(f"the model builds at no point of the sweep; at {labels[0]}: {built[0][2]}",
                         hint="choose a range where the model (its controller) is defined")
    return SweepJob(base, axes, labels, built, opts, command, t0)


def sweep(spec: Any, model: Any = None, *, params: Any, executor: Any = None, progress: Any = None,
          command: str | None = None, **options: Any) -> Sweep:
    """Check ``spec`` at every point of a grid of model parameters.

    ``params`` maps each parameter to its values: a sequence of numbers, a
    :class:`SweepAxis`, or the command line's ``"START:STOP:N"`` / ``"START:STOP:N:log"``.
    The grid is their Cartesian product (the last parameter varies fastest).  Each name must be
    a parameter of the model; a controller gain or LQR weight is one when the model names it
    (``Q: [q, 1]`` with ``parameters: {q: 10}``).  The model is rebuilt at every point (the
    Riccati gain solved again); a point where it does not build (an unstabilisable gain, a
    singular weight) is a row with its ``error``, and the sweep goes on.

    Options are those of :func:`stlc.check`, with sweep defaults: ``trials=0`` (no Monte
    Carlo) and ``falsify_evaluations=2000`` (a short search; ``falsify=False`` skips it).
    ``executor`` runs the points in parallel with results equal to a serial run.
    """
    job = sweep_job(spec, model, params=params, progress=progress, command=command, **options)
    return job.run(executor, progress)


__all__ = ["compare", "sweep", "compare_job", "sweep_job", "CompareJob", "SweepJob", "Comparison", "Sweep",
           "SweepAxis", "Row", "parse_range", "run_row",
           "controller_summary", "yaml_source", "SWEEP_FALSIFY_EVALUATIONS", "MAX_SWEEP_POINTS"]
