"""The ordered stages of ``stlc check``: the only module that knows the whole sequence.

    parse + compile (task) → bounds (certify) → Monte Carlo (validate) → falsification → Certificate

Each stage takes the previous stage's output.  The CLI and the Python API (:func:`check`) both
call :func:`run_check`, so anything the CLI does, a test in someone else's CI can do too.

Verdict:

* ``certified`` — every conjunct certified (or unbounded), no assumption violated, and neither
  Monte Carlo nor the falsifier found a violation at or below the certified δ;
* ``unsound`` — a violation was found at or below the certified δ: the certificate is wrong,
  and the counterexample is in the report;
* ``not_certified`` — otherwise, with the reason.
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
    metric: str = "lyapunov"            # the contraction variant's metric: lyapunov or optimised
    dt: float | None = None             # certification time step (0/None: automatic)
    falsify: bool = True
    falsify_budget: float = 10.0        # seconds
    family: str = "mixed"
    command: str | None = None
    executor: Any = None                # stlc.parallel executor: δ⁰ grid, Δ_d, Monte Carlo chunks
    time_budget: float | None = None    # refuse a stage estimated to take longer (seconds)


def options_from(kwargs: dict) -> CheckOptions:
    known = {f.name for f in fields(CheckOptions)}
    bad = sorted(set(kwargs) - known)
    if bad:
        from .errors import did_you_mean
        raise UsageError(f"unknown option{'s' if len(bad) > 1 else ''}: {', '.join(bad)}",
                         hint=did_you_mean(bad[0], known, what="options"))
    return CheckOptions(**kwargs)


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
    else:
        say("parse and compile")
        task = load_task(spec, model)
    timings["parse+compile"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    say("bounds")
    cres = certify_task(task, CertifyOptions(resolution=opts.resolution, dt=opts.dt, cells=opts.cells,
                                             metric=opts.metric, time_budget_s=opts.time_budget,
                                             executor=opts.executor), progress=say)
    timings["bounds"] = time.perf_counter() - t0
    conjuncts = list(cres.conjuncts)
    require = opts.require if opts.require is not None else task.spec.require

    # ------------------------------------------------------------------ Monte Carlo
    validation = None
    mc_delta = opts.delta
    if mc_delta is None:
        mc_delta = cres.delta if cres.delta is not None else (
            cres.paper_delta if (cres.paper_delta is not None and cres.paper_delta > 0) else None)
        if mc_delta is None and cres.unbounded:
            mc_delta = 1.0
    if opts.trials > 0 and mc_delta is not None:
        t0 = time.perf_counter()
        say(f"Monte Carlo: {opts.trials} trials at δ = {mc_delta:.4g}")
        validation = run_validate(task, delta=float(mc_delta), trials=opts.trials, seed=opts.seed,
                                  family=opts.family, dt=default_dt(task), executor=opts.executor)
        validation = dict(validation)
        validation["radius_source"] = ("--delta" if opts.delta is not None else
                                       "certified δ" if cres.delta is not None else
                                       "paper δ (not certified)" if not cres.unbounded else
                                       "δ = 1 (certified for every δ)")
        timings["validation"] = time.perf_counter() - t0
    elif opts.trials > 0:
        validation = {"trials": 0, "satisfied": 0, "min_robustness": None, "violation_upper95": None,
                      "left_domain": None, "delta": None, "disturbances": {},
                      "skipped": "no certified or paper δ to validate at; pass --delta D"}

    # ------------------------------------------------------------------ falsification
    falsification = None
    if opts.falsify:
        t0 = time.perf_counter()
        say(f"falsification (budget {opts.falsify_budget:g} s)")
        hints = []
        for r in conjuncts:
            if r.argmin:
                hints.append([r.argmin[n] for n in task.state_names])
        falsification = run_falsify(task, seed=opts.seed, budget_s=opts.falsify_budget,
                                    certified=cres.delta, hints=hints or None, dt=default_dt(task))
        timings["falsification"] = time.perf_counter() - t0

    # ------------------------------------------------------------------ verdict
    verdict = "certified" if cres.certified else "not_certified"
    reason = cres.reason
    if cres.certified and cres.delta is not None:
        contradictions = []
        if validation and validation.get("trials") and validation.get("delta") is not None \
                and validation["delta"] <= cres.delta and validation["satisfied"] < validation["trials"]:
            contradictions.append(f"Monte Carlo found {validation['trials'] - validation['satisfied']} "
                                  f"violating trials at δ = {validation['delta']:.4g} <= certified {cres.delta:.4g}")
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

    settings = {
        "spec_file": task.source, "resolution": opts.resolution or None, "cells": opts.cells or None, "metric": opts.metric,
        "dt_certification": opts.dt, "dt_simulation": default_dt(task), "trials": opts.trials,
        "family": opts.family, "falsify": opts.falsify, "falsify_budget_s": opts.falsify_budget,
        "seed": opts.seed, "bounds_timings": cres.timings,
    }
    return Certificate(
        verdict=verdict, delta=cres.delta, paper_delta=cres.paper_delta, spec=print_spec(task.spec),
        model=model_summary(task.model), certified_set=cres.certified_set,
        conjuncts=tuple(conjuncts), unbounded=cres.unbounded, reason=reason, require=require,
        meets_requirement=meets, validation=validation, falsification=falsification,
        settings=settings, timings=timings, versions=_versions(), seed=opts.seed,
        kernel={"sha256": task.kernels.sha256, "source": task.kernels.source},
        command=opts.command)


def command_line() -> str:
    import shlex

    return "stlc " + " ".join(shlex.quote(a) for a in sys.argv[1:])
