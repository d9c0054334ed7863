"""``stlc report CERT.json --report X.html [--pdf X.pdf] [--junit X.xml] [--figures DIR]``:
re-render a saved certificate without recomputing anything."""

from __future__ import annotations

NAME = "report"
HELP = "re-render a saved certificate (JSON) as HTML, PDF, JUnit XML and a terminal summary"


def add_arguments(p) -> None:
    p.add_argument("certificate", metavar="CERT.json", help="a certificate written by `stlc check --json`")
    p.add_argument("--report", metavar="FILE.html", help="write the self-contained HTML report")
    p.add_argument("--pdf", metavar="FILE.pdf", help='write the report as PDF (needs: pip install "stlc[pdf]")')
    p.add_argument("--junit", metavar="FILE.xml", help="write JUnit XML (one test case per conjunct, "
                                                        "validation and falsification)")
    p.add_argument("--figures", metavar="DIR", help="also save every figure as a file in DIR")
    p.add_argument("--figure-format", metavar="FMT", default="svg",
                   help="formats for --figures, comma-separated: svg, png, pdf (default: svg)")
    p.add_argument("--suite", metavar="NAME", help="the <spec-stem> of the JUnit test names "
                                                   "(default: the spec file's stem)")
    p.add_argument("--quiet", action="store_true", help="do not print the summary")
    p.add_argument("--verbose", action="store_true",
                   help="list every reason a conjunct is not certified and every conjunct's limit")


def run(args) -> int:
    from ..errors import UsageError
    from ..io import OutputPlan
    from ..report.view import load_certificate
    from .check import announcer, check_figures_folder

    plan = OutputPlan([args.certificate], announce=announcer(args))
    for opt in ("report", "pdf", "junit"):
        plan.add(opt, getattr(args, opt))
    formats = [f.strip() for f in str(args.figure_format).split(",") if f.strip()]
    if args.figures:
        from ..report.html import FIGURE_FORMATS

        bad = [f for f in formats if f not in FIGURE_FORMATS] if formats else [""]
        if bad:
            raise UsageError(f"unknown figure format '{bad[0]}'", hint=f"--figure-format takes a comma-separated "
                                                                       f"list of {', '.join(FIGURE_FORMATS)}")
        check_figures_folder(args.figures)
    if args.pdf:
        from ..report.pdf import _weasyprint

        _weasyprint()  # fail early, before anything is rendered
    doc = load_certificate(args.certificate)
    name = args.certificate
    out: dict = {}
    if args.report:
        from ..report.html import html_text

        out["report"] = html_text(doc, source_name=name)
    if args.pdf:
        from ..report.pdf import pdf_bytes

        out["pdf"] = pdf_bytes(doc, source_name=name)
    if args.junit:
        from ..report.junit import render_junit

        out["junit"] = render_junit(doc, suite=args.suite)
    if args.figures:
        from pathlib import Path

        from ..report.html import figure_files

        folder = Path(args.figures)
        folder.mkdir(parents=True, exist_ok=True)
        for fname, data in figure_files(doc, formats=formats).items():
            plan.add(f"figure:{fname}", folder / fname)
            out[f"figure:{fname}"] = data
    plan.commit(out)
    if not args.quiet:
        from ..report.terminal import print_summary

        print_summary(doc, source_name=name, verbose=args.verbose)
    return 0
