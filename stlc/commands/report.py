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
    from ..report.view import load_certificate

    doc = load_certificate(args.certificate)
    inputs = [args.certificate]
    outs = [p for p in (args.report, args.pdf, args.junit) if p]
    if len(set(outs)) != len(outs):
        raise UsageError("two outputs name the same file", hint="give --report, --pdf and --junit different paths")
    formats = [f.strip() for f in str(args.figure_format).split(",") if f.strip()]
    if args.figures:
        from ..report.html import FIGURE_FORMATS

        bad = [f for f in formats if f not in FIGURE_FORMATS] if formats else [""]
        if bad:
            raise UsageError(f"unknown figure format '{bad[0]}'", hint=f"--figure-format takes a comma-separated "
                                                                       f"list of {', '.join(FIGURE_FORMATS)}")
    if args.pdf:
        from ..report.pdf import _weasyprint

        _weasyprint()  # fail early, before any other file is written
    name = args.certificate
    if args.report or args.figures:
        from ..report.html import render_html, save_figures

        if args.report:
            render_html(doc, args.report, source_name=name, inputs=inputs)
        if args.figures:
            save_figures(doc, args.figures, formats=formats, inputs=inputs)
    if args.pdf:
        from ..report.pdf import render_pdf

        render_pdf(doc, args.pdf, source_name=name, inputs=inputs)
    if args.junit:
        from ..report.junit import render_junit

        render_junit(doc, args.junit, suite=args.suite, inputs=inputs)
    if not args.quiet:
        from ..report.terminal import print_summary

        print_summary(doc, source_name=name, verbose=args.verbose)
    return 0
