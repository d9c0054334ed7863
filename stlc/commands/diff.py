"""``stlc diff OLD.json NEW.json [--max-drop 10%] [--junit F.xml] [--json F]``: the regression
gate for CI.  Certify on main, certify on the branch, and diff: the certified δ, the verdict,
the method per conjunct and the assumptions whose status changed.

Exit codes: 0 the certified δ did not drop by more than allowed and the verdict is not worse;
1 otherwise; 2 input error (a file that is not a certificate); 3 internal error.
"""

from __future__ import annotations

import sys

NAME = "diff"
HELP = "compare two certificates of one task: exit 1 if the certified δ dropped too far or the verdict got worse"


def add_arguments(p) -> None:
    from ._options import fraction

    p.add_argument("old", metavar="OLD.json", help="the certificate to compare against (e.g. from main)")
    p.add_argument("new", metavar="NEW.json", help="the new certificate (e.g. from the branch)")
    p.add_argument("--max-drop", metavar="FRACTION", type=fraction, default=0.0,
                   help="the largest allowed relative drop of the certified δ, e.g. 10%% or 0.1 (default 0: any "
                        "drop fails)")
    p.add_argument("--junit", metavar="FILE.xml", help="write the gate as JUnit XML for CI dashboards")
    p.add_argument("--json", metavar="FILE", help="write the comparison as JSON (stlc.diff/1), or - for stdout")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")


def run(args) -> int:
    from ..errors import EXIT_FAIL, EXIT_OK
    from ..io import OutputPlan, dumps_json
    from ..report.diff import diff_certificates, diff_junit, format_diff
    from ..report.view import load_certificate
    from .check import announcer

    plan = OutputPlan([args.old, args.new], announce=announcer(args))
    plan.add("junit", args.junit)
    plan.add("json", args.json)
    old, new = load_certificate(args.old), load_certificate(args.new)
    d = diff_certificates(old, new, max_drop=args.max_drop, old_name=args.old, new_name=args.new)
    out: dict = {}
    if args.junit:
        out["junit"] = diff_junit(d, new)
    if args.json:
        out["json"] = dumps_json(d)
    plan.commit(out)
    if not args.quiet and not plan.to_stdout:
        sys.stdout.write(format_diff(d) + "\n")
    return EXIT_FAIL if d["failed"] else EXIT_OK
