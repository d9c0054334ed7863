"""``stlc check SPEC``: the whole pipeline — bounds, Monte Carlo, falsification, certificate.

Exit codes: 0 certified (and the bar, if any, met); 1 not certified, below the bar, or unsound;
2 input error; 3 internal error.
"""

from __future__ import annotations

import sys

NAME = "check"
HELP = "certify a spec end to end and write the certificate (JSON/HTML/PDF/JUnit)"


def add_arguments(p) -> None:
    from ._options import add_cache_flag, count, nonnegative, positive, seed, step, workers

    p.add_argument("spec", metavar="SPEC", help="the spec file (.stl)")
    p.add_argument("--model", metavar="NAME|PATH", help="model name or path (default: the spec's `model` line)")
    p.add_argument("--json", metavar="FILE", help="write the certificate as JSON to FILE, or - for stdout")
    p.add_argument("--report", metavar="FILE.html", help="write the HTML report")
    p.add_argument("--pdf", metavar="FILE.pdf", help="write the PDF report (needs stlc[pdf])")
    p.add_argument("--junit", metavar="FILE.xml", help="write JUnit XML for CI dashboards")
    p.add_argument("--figures", metavar="DIR", help="also save the report's figures in DIR")
    p.add_argument("--require", metavar="DELTA", type=nonnegative,
                   help="the bar: exit 1 unless the certified δ is at least DELTA (overrides `require`)")
    p.add_argument("--trials", metavar="N", type=count, default=1000,
                   help="Monte Carlo trials at the certified δ (default 1000; 0 skips)")
    p.add_argument("--delta", metavar="D", type=nonnegative, help="run Monte Carlo at D instead of the certified δ")
    p.add_argument("--seed", metavar="S", type=seed, default=0, help="random seed (default 0)")
    p.add_argument("--resolution", metavar="N", type=count, default=0,
                   help="δ⁰ grid points per dimension (default: automatic)")
    p.add_argument("--cells", metavar="N", type=count, default=0,
                   help="δ¹ cells per dimension over the initial set (default: automatic)")
    p.add_argument("--cells-budget", metavar="N", type=count, default=0,
                   help="tube searches for the paving of X₀ that refines the linearised tube (default 12; 1: no paving)")
    p.add_argument("--at-delta", metavar="D", type=nonnegative, default=None,
                   help="also report the region of X₀ certified at radius D: cells of X₀, each proved by a tube")
    p.add_argument("--dt", metavar="DT", type=step, help="time step of the certification (default automatic)")
    p.add_argument("--falsify", dest="falsify", action="store_true", default=True,
                   help="search for counterexamples (default)")
    p.add_argument("--no-falsify", dest="falsify", action="store_false", help="skip falsification")
    p.add_argument("--falsify-evaluations", metavar="N", type=count, default=None,
                   help="the falsifier's budget in simulations (default 30,000: the same result on any "
                        "machine)")
    p.add_argument("--falsify-budget", metavar="SECONDS", type=positive, default=None,
                   help="a wall-clock cap on the falsifier (default 120 s); hitting it is reported as "
                        "'stopped early', and the result then depends on the machine")
    p.add_argument("--time-budget", metavar="SECONDS", type=positive, default=TIME_BUDGET,
                   help="refuse, before it starts, a stage estimated to take longer "
                        f"(default {TIME_BUDGET:g} s)")
    p.add_argument("--metric", choices=("lyapunov", "optimised"), default="lyapunov",
                   help="the contraction variant's metric: the best Lyapunov ellipsoid (default) or one "
                        "optimised on a sampled surrogate (a few seconds more; μ_P is proved either way)")
    p.add_argument("--workers", metavar="N", type=workers, default=1,
                   help="run the δ⁰ grid, the Δ_d simulations and the Monte Carlo chunks in N worker "
                        "processes (results are identical)")
    p.add_argument("--scheduler", metavar="ADDR",
                   help="run the same stages on a Dask cluster: tcp://host:port, or `local` "
                        "(needs stlc[dask])")
    add_cache_flag(p)
    p.add_argument("--thorough", action="store_true",
                   help="run every bounds method on every conjunct, also those that cannot change "
                        "the certified δ (for the report's comparison of methods; slower)")
    p.add_argument("--quiet", action="store_true",
                   help="print nothing but errors (no progress on stderr, no summary)")
    p.add_argument("--verbose", action="store_true",
                   help="list every reason a conjunct is not certified and every conjunct's limit")


#: default of --time-budget: a stage estimated to take longer than an hour is refused up front
TIME_BUDGET = 3600.0

#: the output options of `stlc check` (and `stlc certify`, which has --json only)
OUTPUTS = ("json", "report", "pdf", "junit")


def plan_outputs(args, *, announce=None):
    """Every output of the command, checked before the long computation (see stlc.io)."""
    from ..io import OutputPlan

    # the model's file joins the inputs once the task is loaded (Task.input_files)
    plan = OutputPlan([args.spec], announce=announce)
    for opt in OUTPUTS:
        plan.add(opt, getattr(args, opt, None))
    figures = getattr(args, "figures", None)
    if figures:
        check_figures_folder(figures)
    if getattr(args, "pdf", None):
        from ..report.pdf import _weasyprint
        _weasyprint()
    return plan


def check_figures_folder(folder: str) -> None:
    from pathlib import Path

    from ..errors import UsageError

    p = Path(folder)
    if p.exists() and not p.is_dir():
        raise UsageError(f"--figures '{folder}' is a file, not a folder", hint="give a folder name")
    parent = p if p.exists() else p.parent
    import os
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"cannot write --figures '{folder}': '{parent}' is not a writable folder")


def render_outputs(doc: dict, args, plan) -> dict:
    """Every output's content, rendered in memory (nothing is written if one fails)."""
    from ..io import dumps_json

    out: dict = {}
    if args.json:
        out["json"] = dumps_json(doc)
    src = args.json if args.json and args.json != "-" else None
    if getattr(args, "report", None):
        from ..report.html import html_text
        # name the saved certificate as `stlc report` would, so both render the same page
        out["report"] = html_text(doc, source_name=src)
    if getattr(args, "pdf", None):
        from ..report.pdf import pdf_bytes
        out["pdf"] = pdf_bytes(doc, source_name=src)
    if getattr(args, "junit", None):
        from ..report.junit import render_junit
        out["junit"] = render_junit(doc)
    if getattr(args, "figures", None):
        from pathlib import Path

        from ..report.html import figure_files
        folder = Path(args.figures)
        files = figure_files(doc)
        folder.mkdir(parents=True, exist_ok=True)
        for name, data in files.items():
            key = f"figure:{name}"
            plan.add(key, folder / name)
            out[key] = data
    return out


def announcer(args):
    if getattr(args, "quiet", False):
        return None

    def say(line: str) -> None:
        sys.stderr.write(f"stlc: {line}\n")

    return say


def run(args) -> int:
    from contextlib import nullcontext

    from ..errors import EXIT_FAIL, EXIT_OK
    from ..parallel import get_executor
    from ..pipeline import CheckOptions, command_line, run_check
    from ..progress import reporter
    from ..task import load_task

    plan = plan_outputs(args, announce=announcer(args))
    progress = reporter("stlc check", quiet=args.quiet)
    with progress or nullcontext(), get_executor(args.workers, args.scheduler) as executor:
        if progress:
            progress("parse and compile")
        task = load_task(args.spec, args.model, cache=args.cache, need_horizon="stlc check")
        plan.add_inputs(task.input_files())
        if not args.quiet:
            from ..task import initial_warnings

            for w in initial_warnings(task):
                sys.stderr.write(f"stlc check: warning: {w}\n")
        opts = CheckOptions(require=args.require, trials=args.trials, delta=args.delta, seed=args.seed,
                            resolution=args.resolution, cells=args.cells, cells_budget=args.cells_budget, at_delta=args.at_delta, dt=args.dt, falsify=args.falsify,
                            metric=args.metric, time_budget=args.time_budget,
                            falsify_budget=args.falsify_budget, falsify_evaluations=args.falsify_evaluations,
                            command=command_line(), executor=executor, cache=args.cache, thorough=args.thorough)
        cert = run_check(task, None, opts, progress=progress)
    doc = cert.to_json()
    plan.commit(render_outputs(doc, args, plan))
    if not args.quiet and not plan.to_stdout:
        from ..report import format_summary
        sys.stdout.write(format_summary(doc, verbose=args.verbose) + "\n")
    return EXIT_OK if cert.passed else EXIT_FAIL
