"""``stlc sweep SPEC --param NAME=START:STOP:N [--param ...]``: the check over a grid of model
parameters (controller gains and LQR weights included, when the model names them as
parameters), by default the bounds and a short falsification at each point; a table, the best
point and why its bound binds there, and a plot (curves for one parameter, a heat map for two).

Exit codes: 0 some point is certified and none is unsound; 1 otherwise; 2 input error (also when
the model builds at no point); 3 internal error.
"""

from __future__ import annotations


NAME = "sweep"
HELP = "check a spec over a grid of model parameters (gains, LQR weights) and find the most robust point"


def add_arguments(p) -> None:
    from ..comparison import SWEEP_FALSIFY_EVALUATIONS
    from .compare import add_check_options

    p.add_argument("spec", metavar="SPEC", help="the spec file (.stl)")
    p.add_argument("--model", metavar="NAME|PATH", help="a YAML model (default: the spec's `model` line)")
    p.add_argument("--param", dest="params", metavar="NAME=START:STOP:N[:log]", action="append", default=[],
                   help="sweep the model parameter NAME over N values from START to STOP, evenly spaced or "
                        "(with :log) geometrically; repeat for a grid (the last varies fastest)")
    p.add_argument("--json", metavar="FILE", help="write the sweep as JSON (stlc.sweep/1), or - for stdout")
    p.add_argument("--report", metavar="FILE.html", help="write the sweep as a self-contained HTML page")
    p.add_argument("--plot", metavar="FILE.svg|png|pdf", help="write the sweep's plot (the format from the suffix)")
    add_check_options(p, trials=0, evaluations=SWEEP_FALSIFY_EVALUATIONS, what="point")


def parse_params(texts: list[str]) -> dict[str, str]:
    """``["q=1:10:4", ...]`` → ``{"q": "1:10:4"}`` (the ranges are parsed by the sweep)."""
    import re

    from ..errors import UsageError

    if not texts:
        raise UsageError("no parameter to sweep", hint="add --param NAME=START:STOP:N, e.g. --param q=1:100:12:log")
    out: dict[str, str] = {}
    for t in texts:
        m = re.fullmatch(r"\s*([A-Za-z_][A-Za-z0-9_]*)\s*=\s*(.+?)\s*", t)
        if not m:
            raise UsageError(f"--param {t}: expected NAME=START:STOP:N",
                             hint="e.g. --param q=1:100:12 or --param q=1:100:12:log")
        if m.group(1) in out:
            raise UsageError(f"--param {m.group(1)} is given twice", hint="give each parameter once")
        out[m.group(1)] = m.group(2)
    return out


def run(args) -> int:
    from contextlib import nullcontext

    from ..comparison import sweep_job
    from ..errors import EXIT_FAIL, EXIT_OK
    from ..io import OutputPlan
    from ..parallel import get_executor
    from ..pipeline import command_line
    from ..progress import reporter
    from ._options import commit_job_outputs, plot_format
    from .compare import announcer, check_options

    params = parse_params(args.params)
    plan = OutputPlan([args.spec], announce=announcer(args))
    plan.add("json", args.json)
    plan.add("report", args.report)
    fmt = plot_format(args.plot) if args.plot else None
    if args.plot and len(params) > 2:
        from ..errors import UsageError
        raise UsageError(f"--plot: a plot shows one or two parameters, this sweep has {len(params)}",
                         hint="drop --plot (the table, --json and --report still show every point)")
    plan.add("plot", args.plot)
    progress = reporter("stlc sweep", quiet=args.quiet)
    with progress or nullcontext(), get_executor(args.workers, args.scheduler) as executor:
        job = sweep_job(args.spec, args.model, params=params, progress=progress, command=command_line(),
                        **check_options(args))
        plan.add_inputs(job.input_files())
        result = job.run(executor, progress)
    commit_job_outputs(args, plan, result, page="sweep_html", plot="sweep_plot_file", fmt=fmt)
    unsound = any(p.verdict == "unsound" for p in result.points)
    return EXIT_OK if result.best is not None and not unsound else EXIT_FAIL
