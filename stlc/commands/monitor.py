"""``stlc monitor SPEC TRACE... [--json FILE|-] [--signal]``: score recorded traces.

One line per trace: the robustness at t = 0, the verdict, and the time the binding value came
from.  ``--signal`` adds the whole robustness signal.  ``--json`` writes, for one trace,
``{"robustness", "satisfied", "horizon", ...}`` (with ``"times"`` and ``"signal"`` under
``--signal``), and for several ``{"traces": [{"file", "robustness", "satisfied", ...}, ...]}``.

Exit code 0 if every trace satisfies the spec, 1 if any violates it, 2 for an input error.
"""

from __future__ import annotations

import sys

NAME = "monitor"
HELP = "score recorded traces (CSV or .npz) against a spec: robustness, verdict, binding time"


def add_arguments(p) -> None:
    p.add_argument("spec", metavar="SPEC", help="the spec file (.stl); its names resolve against the trace columns")
    p.add_argument("traces", nargs="+", metavar="TRACE",
                   help="trace files: CSV with a header and a strictly increasing `time` column, "
                   "or .npz with the same keys")
    p.add_argument("--json", metavar="FILE", help="write the results as JSON to FILE, or - for stdout")
    p.add_argument("--signal", action="store_true",
                   help="include the whole robustness signal (text and JSON)")


def _fmt(v: float) -> str:
    return f"{v:+.6g}" if v == v and abs(v) != float("inf") else ("+inf" if v > 0 else "-inf")


def run(args) -> int:
    from ..errors import EXIT_FAIL, EXIT_OK, render_diagnostic
    from ..io import write_json
    from ..monitor import monitor
    from pathlib import Path

    # SPEC is always a file here; each trace resolves the spec's names against its own columns
    spec_path = Path(args.spec)
    results = [monitor(spec_path, path) for path in args.traces]

    for r in results:
        for w in r.warnings:
            sys.stderr.write(render_diagnostic(w, where=r.trace, severity="warning") + "\n")

    if args.json:
        if len(results) == 1:
            doc = results[0].to_json(signal=args.signal)
        else:
            doc = {"traces": [{"file": r.trace, **r.to_json(signal=args.signal)} for r in results]}
        write_json(args.json, doc, inputs=[args.spec, *args.traces])

    if args.json != "-":
        width = max(len(r.trace) for r in results)
        for r in results:
            verdict = "satisfied" if r.satisfied else "violated"
            if r.binding_time is not None:
                why = f"binding at t = {r.binding_time:g} s ({r.binding_predicate})"
            else:
                why = "no binding sample (the value comes from a constant or an empty window)"
            print(f"{r.trace:<{width}}  robustness {_fmt(r.robustness)}  {verdict:<9}  {why}")
            if args.signal:
                print(f"    {'time':>12}  robustness")
                for t, v in zip(r.times, r.signal):
                    print(f"    {t:>12.6g}  {_fmt(float(v))}")
    return EXIT_OK if all(r.satisfied for r in results) else EXIT_FAIL
