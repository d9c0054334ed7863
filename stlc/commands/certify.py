"""``stlc certify SPEC``: the bounds alone (no Monte Carlo, no falsification)."""

from __future__ import annotations

NAME = "certify"
HELP = "compute the paper's and the certified disturbance bounds only"


def add_arguments(p) -> None:
    from ._options import add_cache_flag, count, nonnegative, positive, step, workers
    from .check import TIME_BUDGET

    p.add_argument("spec", metavar="SPEC", help="the spec file (.stl)")
    p.add_argument("--model", metavar="NAME|PATH", help="model name or path (default: the spec's `model` line)")
    p.add_argument("--json", metavar="FILE", help="write the certificate as JSON to FILE, or - for stdout")
    p.add_argument("--resolution", metavar="N", type=count, default=0, help="δ⁰ grid points per dimension")
    p.add_argument("--cells", metavar="N", type=count, default=0, help="δ¹ cells per dimension over X₀")
    p.add_argument("--cells-budget", metavar="N", type=count, default=0,
                   help="tube searches for the paving of X₀ that refines the linearised tube (default 12; 1: no paving)")
    p.add_argument("--at-delta", metavar="D", type=nonnegative, default=None,
                   help="also report the region of X₀ certified at radius D: cells of X₀, each proved by a tube")
    p.add_argument("--dt", metavar="DT", type=step, help="time step of the certification")
    p.add_argument("--require", metavar="DELTA", type=nonnegative, help="the bar (overrides `require`)")
    p.add_argument("--time-budget", metavar="SECONDS", type=positive, default=TIME_BUDGET,
                   help=f"refuse, before it starts, a stage estimated to take longer (default {TIME_BUDGET:g} s)")
    p.add_argument("--metric", choices=("lyapunov", "optimised"), default="lyapunov",
                   help="the contraction variant's metric: the best Lyapunov ellipsoid (default) or one "
                        "optimised on a sampled surrogate (a few seconds more; μ_P is proved either way)")
    p.add_argument("--workers", metavar="N", type=workers, default=1,
                   help="run the δ⁰ grid and the Δ_d simulations in N worker processes (results are identical)")
    p.add_argument("--scheduler", metavar="ADDR",
                   help="run them on a Dask cluster: tcp://host:port, or `local` (needs stlc[dask])")
    add_cache_flag(p)
    p.add_argument("--thorough", action="store_true",
                   help="run every bounds method on every conjunct, also those that cannot change "
                        "the certified δ (for the report's comparison of methods; slower)")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p.add_argument("--verbose", action="store_true",
                   help="list every reason a conjunct is not certified and every conjunct's limit")


def run(args) -> int:
    import sys

    from ..errors import EXIT_FAIL, EXIT_OK
    from ..io import OutputPlan, dumps_json
    from ..parallel import get_executor
    from ..pipeline import CheckOptions, command_line, run_check
    from ..report import format_summary
    from ..task import load_task
    from .check import announcer

    from contextlib import nullcontext

    from ..progress import reporter

    plan = OutputPlan([args.spec], announce=announcer(args))
    plan.add("json", args.json)
    progress = reporter("stlc certify", quiet=args.quiet)
    with progress or nullcontext(), get_executor(args.workers, args.scheduler) as executor:
        if progress:
            progress("parse and compile")
        task = load_task(args.spec, args.model, cache=args.cache)
        plan.add_inputs(task.input_files())
        if not args.quiet:
            from ..task import initial_warnings

            for w in initial_warnings(task):
                sys.stderr.write(f"stlc certify: warning: {w}\n")
        opts = CheckOptions(require=args.require, trials=0, falsify=False, resolution=args.resolution,
                            cells=args.cells, cells_budget=args.cells_budget, at_delta=args.at_delta, dt=args.dt, command=command_line(), executor=executor,
                            metric=args.metric, time_budget=args.time_budget, cache=args.cache, thorough=args.thorough)
        cert = run_check(task, None, opts, progress=progress)
    doc = cert.to_json()
    if args.json:
        plan.commit({"json": dumps_json(doc)})
    if not args.quiet and not plan.to_stdout:
        sys.stdout.write(format_summary(doc, verbose=args.verbose) + "\n")
    return EXIT_OK if cert.passed else EXIT_FAIL
