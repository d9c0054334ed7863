"""``stlc compare SPEC --model A.yaml --model B.yaml`` (or ``--spec a.stl --spec b.stl``): the
whole check for several models on one spec, or several specs on one model, with the same seed
and settings; a table, a bracket chart, the rankings by certificate and by counterexample.

Exit codes: 0 every row certified (and meeting the bar, if any); 1 otherwise; 2 input error;
3 internal error.
"""

from __future__ import annotations


NAME = "compare"
HELP = "check several models on one spec (or several specs on one model) with the same settings, side by side"


def add_check_options(p, *, trials: int, evaluations: int | None, what: str) -> None:
    """The options of ``stlc check`` that a comparison or a sweep applies to every row."""
    from ._options import count, nonnegative, positive, seed, step, workers
    from .check import TIME_BUDGET

    p.add_argument("--require", metavar="DELTA", type=nonnegative,
                   help="the bar: a row passes only if its certified δ is at least DELTA")
    p.add_argument("--trials", metavar="N", type=count, default=trials,
                   help=f"Monte Carlo trials at each row's certified δ (default {trials}; 0 skips)")
    p.add_argument("--seed", metavar="S", type=seed, default=0, help="random seed, the same for every row (default 0)")
    p.add_argument("--resolution", metavar="N", type=count, default=0,
                   help="δ⁰ grid points per dimension (default: automatic)")
    p.add_argument("--cells", metavar="N", type=count, default=0,
                   help="δ¹ cells per dimension over the initial set (default: automatic)")
    p.add_argument("--dt", metavar="DT", type=step, help="time step of the certification (default automatic)")
    p.add_argument("--falsify", dest="falsify", action="store_true", default=True,
                   help="search for counterexamples (default)")
    p.add_argument("--no-falsify", dest="falsify", action="store_false", help="skip falsification")
    default = f"{evaluations:,}" if evaluations else "30,000"
    p.add_argument("--falsify-evaluations", metavar="N", type=count, default=evaluations,
                   help=f"the falsifier's budget in simulations per {what} (default {default}: the same result "
                        "on any machine)")
    p.add_argument("--falsify-budget", metavar="SECONDS", type=positive, default=None,
                   help="a wall-clock cap on each falsification (default 120 s); hitting it makes the result "
                        "depend on the machine")
    p.add_argument("--time-budget", metavar="SECONDS", type=positive, default=TIME_BUDGET,
                   help=f"refuse a stage estimated to take longer (default {TIME_BUDGET:g} s)")
    p.add_argument("--metric", choices=("lyapunov", "optimised"), default="lyapunov",
                   help="the contraction variant's metric (see stlc check --help)")
    p.add_argument("--workers", metavar="N", type=workers, default=1,
                   help=f"check N {what}s at once in worker processes (results are identical)")
    p.add_argument("--scheduler", metavar="ADDR",
                   help=f"check the {what}s on a Dask cluster: tcp://host:port, or `local` (needs stlc[dask])")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")


def check_options(args) -> dict:
    """The rows' options, as :func:`stlc.check` takes them."""
    return {"require": args.require, "trials": args.trials, "seed": args.seed, "resolution": args.resolution,
            "cells": args.cells, "dt": args.dt, "falsify": args.falsify, "metric": args.metric,
            "time_budget": args.time_budget, "falsify_budget": args.falsify_budget,
            "falsify_evaluations": args.falsify_evaluations or None}


def add_arguments(p) -> None:
    p.add_argument("spec", metavar="SPEC", nargs="?", help="the spec file (.stl) every model is checked on")
    p.add_argument("--spec", dest="specs", metavar="SPEC", action="append", default=[],
                   help="a spec to check (repeat: several specs on one model)")
    p.add_argument("--model", dest="models", metavar="NAME|PATH", action="append", default=[],
                   help="a model to check (repeat: several models on one spec; one model for several specs)")
    p.add_argument("--label", dest="labels", metavar="NAME", action="append", default=None,
                   help="a row's name in the table (repeat, one per row; default: the model names or spec files)")
    p.add_argument("--json", metavar="FILE", help="write the comparison as JSON (stlc.comparison/1), or - for stdout")
    p.add_argument("--report", metavar="FILE.html", help="write the comparison as a self-contained HTML page")
    p.add_argument("--plot", metavar="FILE.svg|png|pdf",
                   help="write the bracket chart (certified … falsified per row; the format from the suffix)")
    add_check_options(p, trials=1000, evaluations=None, what="row")


def rows_from(args) -> dict:
    """``compare()``'s arguments from the command line: one spec and several models, or
    several specs and at most one model."""
    from ..errors import UsageError

    specs = ([args.spec] if args.spec else []) + list(args.specs)
    hint = "stlc compare SPEC --model A.yaml --model B.yaml, or stlc compare --spec a.stl --spec b.stl [--model M]"
    if not specs:
        raise UsageError("no spec given", hint=hint)
    if len(specs) == 1:
        if len(args.models) < 2:
            raise UsageError(f"a comparison needs at least two models for one spec, got {len(args.models)}", hint=hint)
        return {"spec": specs[0], "models": list(args.models)}
    if len(args.models) > 1:
        raise UsageError(f"{len(specs)} specs and {len(args.models)} models: compare several models on one spec, or "
                         "several specs on one model", hint="run one comparison per spec")
    return {"specs": specs, "model": args.models[0] if args.models else None}


def announcer(args):
    from .check import announcer as _announcer

    return _announcer(args)


def run(args) -> int:
    from contextlib import nullcontext

    from ..comparison import compare_job
    from ..errors import EXIT_FAIL, EXIT_OK
    from ..io import OutputPlan
    from ..parallel import get_executor
    from ..pipeline import command_line
    from ..progress import reporter

    from ._options import commit_job_outputs, plot_format

    rows = rows_from(args)
    # the model files join the inputs once loaded (CompareJob.input_files)
    plan = OutputPlan(rows.get("specs") or [rows["spec"]], announce=announcer(args))
    plan.add("json", args.json)
    plan.add("report", args.report)
    fmt = plot_format(args.plot) if args.plot else None
    plan.add("plot", args.plot)
    progress = reporter("stlc compare", quiet=args.quiet)
    with progress or nullcontext(), get_executor(args.workers, args.scheduler) as executor:
        job = compare_job(**rows, labels=args.labels, progress=progress, command=command_line(),
                          **check_options(args))
        plan.add_inputs(job.input_files())
        result = job.run(executor, progress)
    commit_job_outputs(args, plan, result, page="comparison_html", plot="comparison_plot_file", fmt=fmt)
    return EXIT_OK if result.passed else EXIT_FAIL
