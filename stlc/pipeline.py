"""The ordered stages of ``stlc check``: the only module that knows the whole sequence.

    parse + compile (task) → bounds (certify) → Monte Carlo (validate) → falsification → Certificate

Each stage takes the previous stage's output.  The CLI and the Python API (:func:`check`) both
call :func:`run_check`, so anything the CLI does, a test in someone else's CI can do too.

Verdict:

* ``certified`` — every conjunct certified (or unbounded), no assumption violated, and neither
  Monte Carlo nor the falsifier found a violation at or below the certified δ;
* ``unsound`` — a violation was found at or below the certified δ: the certificate is wrong,
  and the counterexample is in the report.  For Monte Carlo only a trial that *stayed in the
  model's domain* and violated the spec counts (``in_domain_violations``): outside the domain
  the model is not trusted, so such a trial neither satisfies nor refutes anything; it is
  counted in ``left_domain_count`` and reported;
* ``not_certified`` — otherwise, with the reason.

Monte Carlo runs at ``--delta`` if given, else at the certified δ (δ = 1 when every δ is
certified).  With nothing certified it runs at δ = 0, as a diagnostic of the task itself ("the
task fails without disturbance from 12 % of X₀"), never at the paper's δ, which can be a grid
artefact; ``validation.radius_source`` says which.
"""

from __future__ import annotations

import platform
import sys
import time
from dataclasses import dataclass, fields
from typing import Any, Callable

from .errors import UsageError
from .results import Certificate


@dataclass
class CheckOptions:
    """Every option of ``stlc check`` / :func:`stlc.check` (unknown keywords are an error)."""

    require: float | None = None
    trials: int = 1000
    delta: float | None = None          # Monte Carlo radius (default: the certified δ)
    seed: int = 0
    resolution: int = 0                 # δ⁰ grid points per dimension (0: automatic)
    cells: int = 0                      # δ¹ cells per dimension over X₀ (0: automatic)
    cells_budget: int = 0               # tube searches of the paving of X₀ (0: default; 1: no paving)
    metric: str = "lyapunov"            # the contraction variant's metric: lyapunov or optimised
    dt: float | None = None             # certification time step (0/None: automatic)
    falsify: bool = True
    falsify_budget: float | None = None  # seconds: a cap only (None: the falsifier's default)
    falsify_evaluations: int | None = None  # simulations (None: the falsifier's default)
    family: str = "mixed"
    command: str | None = None
    executor: Any = None                # stlc.parallel executor: δ⁰ grid, Δ_d, Monte Carlo chunks
    time_budget: float | None = None    # refuse a stage estimated to take longer (seconds)
    cache: bool = True                  # kernels and bounds from/to the cache on disk (stlc.cache)
    thorough: bool = False              # every bounds method, even those that cannot change δᵀ
    at_delta: float | None = None       # also report the region of X₀ certified at this radius


def options_from(kwargs: dict) -> CheckOptions:
    known = {f.name for f in fields(CheckOptions)}
    bad = sorted(set(kwargs) - known)
    if bad:
        from .errors import did_you_mean
        raise UsageError(f"unknown option{'s' if len(bad) > 1 else ''}: {', '.join(bad)}",
                         hint=did_you_mean(bad[0], known, what="options"))
    opts = CheckOptions(**kwargs)
    check_options(opts)
    return opts


def check_options(opts: CheckOptions) -> None:
    """The API's options, checked as the command line checks its arguments (a UsageError)."""
    import math

    def finite(name, v, *, lo=None, strict=False, allow_none=True):
        if v is None and allow_none:
            return
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
            raise UsageError(f"option {name} must be a finite number, got {v!r}")
        if lo is not None and (float(v) <= lo if strict else float(v) < lo):
            raise UsageError(f"option {name} must be {'>' if strict else '>='} {lo:g}, got {v!r}")

    finite("require", opts.require, lo=0.0)
    finite("delta", opts.delta, lo=0.0)
    finite("at_delta", opts.at_delta, lo=0.0)
    finite("dt", opts.dt, lo=1e-9)
    finite("falsify_budget", opts.falsify_budget, lo=0.0, strict=True)
    finite("time_budget", opts.time_budget, lo=0.0, strict=True)
    for name in ("trials", "resolution", "cells", "cells_budget", "seed"):
        v = getattr(opts, name)
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise UsageError(f"option {name} must be a whole number >= 0, got {v!r}")
    for name in ("cache", "thorough"):
        if not isinstance(getattr(opts, name), bool):
            raise UsageError(f"option {name} must be True or False, got {getattr(opts, name)!r}")
    if opts.falsify_evaluations is not None and (not isinstance(opts.falsify_evaluations, int)
                                                 or opts.falsify_evaluations < 1):
        raise UsageError(f"option falsify_evaluations must be a whole number >= 1, got {opts.falsify_evaluations!r}")


def _stage_cached(task, opts: CheckOptions, kind: str, inputs: dict, build: Callable[[], Any], *,
                  keep: Callable[[Any], bool] | None = None) -> Any:
    """``build()``, or its value from the cache on disk (:mod:`stlc.cache`) when ``opts.cache``:
    Monte Carlo and the falsifier are deterministic functions of the task's content
    (:func:`stlc.task.task_fingerprint`, None for a Python model: never cached) and of
    ``inputs`` (the executor is not one: results are the same on every executor).  A value
    read back has ``elapsed_s`` set to the time it took to read it; ``keep(value)`` False
    leaves a value out of the cache."""
    if not opts.cache:
        return build()
    from .cache import key, open_store
    from .task import task_fingerprint

    fp = task_fingerprint(task)
    store = open_store() if fp is not None else None
    if store is None:
        return build()
    try:
        k = key(kind, fp, inputs)
    except TypeError:
        return build()
    t0 = time.perf_counter()
    hit = store.get_pickle(kind, k)
    if isinstance(hit, dict):
        if "elapsed_s" in hit:
            hit["elapsed_s"] = time.perf_counter() - t0
        return hit
    value = build()
    if isinstance(value, dict) and (keep is None or keep(value)):
        store.put_pickle(kind, k, value)
    return value


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    from ._version import __version__
    out = {"stlc": __version__, "python": platform.python_version()}
    for pkg in ("numpy", "scipy", "sympy", "lark"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "unknown"
    return out


def model_summary(model) -> dict[str, Any]:
    """The certificate's ``model`` block: states and inputs as ``{name, min, max, unit}`` (unit
    null when the model gives none), equations, and the controller's K, eigenvalues, P and law."""
    from .spec import print_expr

    ctrl = getattr(model, "controller", None)
    out: dict[str, Any] = {
        "name": model.name, "description": getattr(model, "description", "") or "",
        "source": getattr(model, "source", "") or "",
        "states": [{"name": s.name, "min": s.lo, "max": s.hi, "unit": getattr(s, "unit", None)}
                   for s in model.states],
        "inputs": [{"name": i.name, "min": i.lo, "max": i.hi, "unit": getattr(i, "unit", None)}
                   for i in getattr(model, "inputs", ())],
        "equations": {name: print_expr(e) for name, e in (getattr(model, "dynamics", None) or ())},
        "disturbance": model_channel(model).to_json(),
    }
    if ctrl is not None:
        eig = getattr(ctrl, "eigenvalues", None)
        out["controller"] = {
            "type": ctrl.type,
            "K": None if ctrl.K is None else [list(map(float, r)) for r in ctrl.K],
            "eigenvalues": None if eig is None else [[float(complex(e).real), float(complex(e).imag)] for e in eig],
            "P": None if ctrl.P is None else [list(map(float, r)) for r in ctrl.P],
            "law": {k: print_expr(v) for k, v in (ctrl.law or ())},
        }
    return out


def model_channel(model):
    """The model's disturbance channel (the paper's identity for an object without one)."""
    from .numerics.channel import identity_channel

    ch = getattr(model, "channel", None)
    return ch if ch is not None else identity_channel(len(model.states))


def default_dt(task) -> float:
    from .numerics.simulate import default_dt as ddt

    eig = getattr(getattr(task.model, "controller", None), "eigenvalues", None)
    try:
        return ddt(eig) if eig is not None else 0.01
    except Exception:
        return 0.01


def run_check(spec, model=None, opts: CheckOptions | None = None, *,
              progress: Callable[[str], None] | None = None) -> Certificate:
    import numpy as np

    # the stages handle non-finite values explicitly (∇‖x‖ at 0, empty windows, blow-ups)
    with np.errstate(all="ignore"):
        return _run_check(spec, model, opts, progress)


def _run_check(spec, model, opts, progress) -> Certificate:
    from .certify import CertifyOptions, certify_task
    from .spec import print_spec
    from .task import Task, load_task
    from .validate import falsify as run_falsify
    from .validate import validate as run_validate

    opts = opts or CheckOptions()
    say = progress or (lambda msg: None)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    if isinstance(spec, Task):
        task = spec
        from .task import require_horizon

        require_horizon(task.spec, "a check")
    else:
        say("parse and compile")
        task = load_task(spec, model, cache=opts.cache, need_horizon="a check")
    # a task loaded by the caller (the command line loads it to check the inputs before the
    # work) reports its own load time, not the nothing this function did with it
    timings["parse+compile"] = (task.load_s if isinstance(spec, Task) and task.load_s is not None
                                else time.perf_counter() - t0)

    t0 = time.perf_counter()
    say("bounds")
    from .certify.paving import PavingOptions

    paving = (None if not opts.cells_budget else False if opts.cells_budget == 1
              else PavingOptions(max_cells=opts.cells_budget))
    cres = certify_task(task, CertifyOptions(resolution=opts.resolution, dt=opts.dt, cells=opts.cells,
                                             metric=opts.metric, time_budget_s=opts.time_budget,
                                             executor=opts.executor, cache=opts.cache, thorough=opts.thorough,
                                             paving=paving),
                         progress=say)
    timings["bounds"] = time.perf_counter() - t0
    conjuncts = list(cres.conjuncts)
    require = opts.require if opts.require is not None else task.spec.require

    # ------------------------------------------------------------------ Monte Carlo
    validation = None
    if opts.delta is not None:
        mc_delta, source = float(opts.delta), "--delta"
    elif cres.delta is not None:
        mc_delta, source = float(cres.delta), "certified δ"
    elif cres.unbounded:
        mc_delta, source = 1.0, "δ = 1 (certified for every δ)"
    else:
        mc_delta, source = 0.0, "δ = 0 (diagnostic: nothing certified)"
    if opts.trials > 0:
        t0 = time.perf_counter()
        say(f"Monte Carlo: {opts.trials} trials at δ = {mc_delta:.4g}")
        mc = dict(delta=mc_delta, trials=opts.trials, seed=opts.seed, family=opts.family, dt=default_dt(task))
        validation = dict(_stage_cached(task, opts, "validation", mc,
                                        lambda: run_validate(task, executor=opts.executor, **mc)))
        validation["radius_source"] = source
        if source.startswith("δ = 0"):
            validation["diagnostic"] = _diagnostic(validation)
        timings["validation"] = time.perf_counter() - t0

    # ------------------------------------------------------------------ the phase-plane figure's data
    phase = None
    if opts.trials > 0 and cres.delta is not None:
        from .validate.phase import phase_plane, phase_plane_inputs

        t0 = time.perf_counter()
        cjson = [c.to_json() for c in conjuncts]
        inputs = phase_plane_inputs(cjson, float(cres.delta))
        if inputs is not None:
            # a deterministic function of the task, the binding tube, the seed and dt
            phase = _stage_cached(task, opts, "phase_plane", {**inputs, "seed": opts.seed, "dt": default_dt(task)},
                                  lambda: phase_plane(task, cjson, float(cres.delta), seed=opts.seed,
                                                      dt=default_dt(task)))
        timings["phase_plane"] = time.perf_counter() - t0

    # ------------------------------------------------------------------ falsification
    falsification = None
    if opts.falsify:
        from .validate.falsify import DEFAULT_EVALUATIONS, DEFAULT_TIME_CAP

        t0 = time.perf_counter()
        evaluations = opts.falsify_evaluations or DEFAULT_EVALUATIONS
        cap_s = opts.falsify_budget if opts.falsify_budget is not None else DEFAULT_TIME_CAP
        say(f"falsification ({evaluations:,} simulations at most, time cap {cap_s:g} s)")
        hints = []
        for r in conjuncts:
            if r.argmin:
                hints.append([r.argmin[n] for n in task.state_names])
        fa = dict(seed=opts.seed, evaluations=evaluations, budget_s=cap_s, certified=cres.delta,
                  hints=hints or None, dt=default_dt(task))
        # a run the time cap stopped depends on the machine's speed: never kept
        falsification = _stage_cached(task, opts, "falsification", fa, lambda: run_falsify(task, **fa),
                                      keep=lambda r: r.get("stopped") != "budget")
        timings["falsification"] = time.perf_counter() - t0

    # ------------------------------------------------------------------ verdict
    verdict = "certified" if cres.certified else "not_certified"
    reason = cres.reason
    if cres.certified and cres.delta is not None:
        contradictions = []
        if validation and validation.get("trials") and validation.get("delta") is not None \
                and validation["delta"] <= cres.delta and validation.get("in_domain_violations", 0) > 0:
            contradictions.append(f"Monte Carlo found {validation['in_domain_violations']} trials that "
                                  f"stayed in the domain and violated the spec at δ = "
                                  f"{validation['delta']:.4g} <= certified {cres.delta:.4g}")
        if falsification and falsification.get("delta_upper") is not None \
                and falsification["delta_upper"] <= cres.delta:
            contradictions.append(f"the falsifier found a violation at δ = {falsification['delta_upper']:.4g} "
                                  f"<= certified {cres.delta:.4g}")
        if contradictions:
            verdict = "unsound"
            reason = "the certificate is contradicted: " + "; ".join(contradictions)
    meets = None
    if require is not None:
        meets = verdict == "certified" and (cres.unbounded or (cres.delta is not None and cres.delta >= require))
        if verdict == "certified" and not meets:
            reason = f"certified δ = {cres.delta:.4g} is below the requirement {require:g}"

    region = None
    if opts.at_delta is not None:
        from .certify.region import certified_region

        say(f"certified region at δ = {opts.at_delta:g}")
        t0 = time.perf_counter()
        region = certified_region(task, float(opts.at_delta))
        timings["region"] = time.perf_counter() - t0
    settings = {
        "spec_file": task.source, "at_delta": opts.at_delta, "resolution": opts.resolution or None, "cells": opts.cells or None, "cells_budget": opts.cells_budget or None, "metric": opts.metric,
        "dt_certification": opts.dt, "dt_simulation": (validation or {}).get("dt", default_dt(task)), "trials": opts.trials,
        "family": opts.family, "falsify": opts.falsify,
        "falsify_budget_s": None if falsification is None else falsification.get("budget_s"),
        "falsify_evaluations": None if falsification is None else falsification.get("evaluations_budget"),
        "seed": opts.seed, "thorough": opts.thorough, "bounds_timings": cres.timings,
    }
    return Certificate(
        verdict=verdict, delta=cres.delta, paper_delta=cres.paper_delta, spec=print_spec(task.spec),
        model=model_summary(task.model), certified_set=cres.certified_set,
        conjuncts=tuple(conjuncts), unbounded=cres.unbounded, reason=reason, require=require,
        meets_requirement=meets, validation=validation, falsification=falsification,
        settings=settings, timings=timings, versions=_versions(), seed=opts.seed,
        kernel={"sha256": task.kernels.sha256, "source": task.kernels.source},
        command=opts.command, certified_region=region, phase_plane=phase)


def _diagnostic(val: dict) -> str:
    """The δ = 0 run in words: does the task hold without any disturbance?"""
    n = val.get("trials") or 0
    bad = int(val.get("in_domain_violations") or 0)
    out = int(val.get("left_domain_count") or 0)
    if not n:
        return "no trials"
    if bad == 0 and out == 0:
        return f"without disturbance the task holds from all {n} sampled initial states"
    parts = []
    if bad:
        parts.append(f"the task fails without disturbance from {100.0 * bad / n:.3g} % of X₀ "
                     f"({bad} of {n} sampled initial states)")
    if out:
        parts.append(f"{100.0 * out / n:.3g} % of the undisturbed runs leave the model's domain")
    return "; ".join(parts)


def command_line() -> str:
    import shlex

    return "stlc " + " ".join(shlex.quote(a) for a in sys.argv[1:])
