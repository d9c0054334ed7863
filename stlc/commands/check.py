"""``stlc check SPEC``: the whole pipeline — bounds, Monte Carlo, falsification, certificate.

Exit codes: 0 certified (and the bar, if any, met); 1 not certified, below the bar, or unsound;
2 input error; 3 internal error.
"""

from __future__ import annotations

import sys

NAME = "check"
HELP = "certify a spec end to end and write the certificate (JSON/HTML/PDF/JUnit)"


def add_arguments(p) -> None:
    p.add_argument("spec", metavar="SPEC", help="the spec file (.stl)")
    p.add_argument("--model", metavar="NAME|PATH", help="model name or path (default: the spec's `model` line)")
    p.add_argument("--json", metavar="FILE", help="write the certificate as JSON to FILE, or - for stdout")
    p.add_argument("--report", metavar="FILE.html", help="write the HTML report")
    p.add_argument("--pdf", metavar="FILE.pdf", help="write the PDF report (needs stlc[pdf])")
    p.add_argument("--junit", metavar="FILE.xml", help="write JUnit XML for CI dashboards")
    p.add_argument("--figures", metavar="DIR", help="also save the report's figures in DIR")
    p.add_argument("--require", metavar="DELTA", type=float,
                   help="the bar: exit 1 unless the certified δ is at least DELTA (overrides `require`)")
    p.add_argument("--trials", metavar="N", type=int, default=1000,
                   help="Monte Carlo trials at the certified δ (default 1000; 0 skips)")
    p.add_argument("--delta", metavar="D", type=float, help="run Monte Carlo at D instead of the certified δ")
    p.add_argument("--seed", metavar="S", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--resolution", metavar="N", type=int, default=0,
                   help="δ⁰ grid points per dimension (default: automatic)")
    p.add_argument("--cells", metavar="N", type=int, default=0,
                   help="δ¹ cells per dimension over the initial set (default: automatic)")
    p.add_argument("--dt", metavar="DT", type=float, help="time step of the certification (default automatic)")
    p.add_argument("--falsify", dest="falsify", action="store_true", default=True,
                   help="search for counterexamples (default)")
    p.add_argument("--no-falsify", dest="falsify", action="store_false", help="skip falsification")
    p.add_argument("--falsify-budget", metavar="SECONDS", type=float, default=10.0,
                   help="time budget of the falsifier (default 10 s)")
    p.add_argument("--metric", choices=("lyapunov", "optimised"), default="lyapunov",
                   help="the contraction variant's metric: the best Lyapunov ellipsoid (default) or one "
                        "optimised on a sampled surrogate (a few seconds more; μ_P is proved either way)")
    p.add_argument("--workers", metavar="N", type=int, default=1,
                   help="run the δ⁰ grid, the Δ_d simulations and the Monte Carlo chunks in N worker "
                        "processes (results are identical)")
    p.add_argument("--scheduler", metavar="ADDR",
                   help="run the same stages on a Dask cluster: tcp://host:port, or `local` "
                        "(needs stlc[dask])")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p.add_argument("--verbose", action="store_true",
                   help="list every reason a conjunct is not certified and every conjunct's limit")


def check_outputs(args) -> None:
    """Fail fast on outputs that cannot be written, before the long computation."""
    from pathlib import Path

    from ..errors import UsageError

    for opt in ("json", "report", "pdf", "junit"):
        dest = getattr(args, opt, None)
        if not dest or dest == "-":
            continue
        if Path(dest).resolve() == Path(args.spec).resolve():
            raise UsageError(f"--{opt} would overwrite the spec '{args.spec}'", hint="choose another path")
        folder = Path(dest).parent
        if str(folder) and not folder.is_dir():
            raise UsageError(f"cannot write --{opt} '{dest}': folder '{folder}' does not exist")
    if args.pdf:
        from ..report.pdf import _weasyprint
        _weasyprint()
    for opt in ("trials", "resolution", "cells"):
        if getattr(args, opt) < 0:
            raise UsageError(f"--{opt} must be >= 0")
    if args.delta is not None and args.delta < 0:
        raise UsageError("--delta must be >= 0")
    if args.require is not None and args.require < 0:
        raise UsageError("--require must be >= 0")


def write_outputs(cert, args) -> None:
    from ..io import write_json

    doc = cert.to_json()
    inputs = [args.spec]
    if args.json:
        write_json(args.json, doc, inputs=inputs)
    if args.report or args.figures:
        from ..report import render_html
        from ..report.html import save_figures
        # name the saved certificate as `stlc report` would, so both render the same page
        src = args.json if args.json and args.json != "-" else None
        if args.report:
            render_html(doc, args.report, figures_dir=args.figures, inputs=inputs, source_name=src)
        elif args.figures:
            save_figures(doc, args.figures, inputs=inputs)
    if args.pdf:
        from ..report import render_pdf
        render_pdf(doc, args.pdf, inputs=inputs)
    if args.junit:
        from ..report import render_junit
        render_junit(doc, args.junit, inputs=inputs)


def run(args) -> int:
    from ..errors import EXIT_FAIL, EXIT_OK
    from ..pipeline import CheckOptions, command_line, run_check

    check_outputs(args)
    progress = None
    if sys.stderr.isatty() and not args.quiet:
        def progress(msg: str) -> None:
            sys.stderr.write(f"stlc check: {msg}\n")
            sys.stderr.flush()
    from ..parallel import get_executor

    if args.workers < 1:
        from ..errors import UsageError
        raise UsageError("--workers must be >= 1")
    with get_executor(args.workers, args.scheduler) as executor:
        opts = CheckOptions(require=args.require, trials=args.trials, delta=args.delta, seed=args.seed,
                            resolution=args.resolution, cells=args.cells, dt=args.dt, falsify=args.falsify,
                            metric=args.metric,
                            falsify_budget=args.falsify_budget, command=command_line(), executor=executor)
        cert = run_check(args.spec, args.model, opts, progress=progress)
    write_outputs(cert, args)
    if not args.quiet and args.json != "-":
        from ..report import format_summary
        sys.stdout.write(format_summary(cert.to_json(), verbose=args.verbose) + "\n")
    return EXIT_OK if cert.passed else EXIT_FAIL
