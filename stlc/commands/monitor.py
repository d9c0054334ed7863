"""``stlc monitor SPEC TRACE... [--json FILE|-] [--signal] [--interpolation MODE]``, and
``stlc monitor SPEC --follow FILE|-``: score recorded or streaming traces.

One line per trace: the robustness at t = 0, the verdict, and the time the binding value came
from.  ``--signal`` adds the whole robustness signal.  ``--json`` writes, for one trace,
``{"robustness", "satisfied", "horizon", ...}`` (with ``"times"`` and ``"signal"`` under
``--signal``), and for several ``{"traces": [{"file", "robustness", "satisfied", ...}, ...]}``.
``--interpolation samples|hold|linear`` chooses the time model (stlc.monitor).

``--follow FILE`` (``-`` for stdin) reads CSV lines as they come (header first) through
:class:`stlc.OnlineMonitor` and prints each time point's robustness as soon as it is final; at
the end of the input the remaining windows are closed as offline.

Exit code 0 if every trace satisfies the spec, 1 if any violates it, 2 for an input error.
"""

from __future__ import annotations

import sys

NAME = "monitor"
HELP = "score recorded traces (CSV or .npz) against a spec: robustness, verdict, binding time"


def add_arguments(p) -> None:
    p.add_argument("spec", metavar="SPEC", help="the spec file (.stl); its names resolve against the trace columns")
    p.add_argument("traces", nargs="*", metavar="TRACE",
                   help="trace files: CSV with a header and a strictly increasing `time` column, "
                   "or .npz with the same keys")
    p.add_argument("--json", metavar="FILE", help="write the results as JSON to FILE, or - for stdout")
    p.add_argument("--signal", action="store_true",
                   help="include the whole robustness signal (text and JSON)")
    p.add_argument("--interpolation", choices=("samples", "hold", "linear"), default="samples",
                   help="time model: on the samples (default), values held until the next sample, "
                   "or interpolated linearly (exact continuous-time robustness)")
    p.add_argument("--follow", metavar="FILE",
                   help="stream CSV lines from FILE (or - for stdin) through the online monitor and "
                   "print each time point's robustness as soon as it is final")


def _fmt(v: float) -> str:
    return f"{v:+.6g}" if v == v and abs(v) != float("inf") else ("+inf" if v > 0 else "-inf")


def run(args) -> int:
    from ..errors import EXIT_FAIL, EXIT_OK, UsageError, render_diagnostic
    from ..io import write_json
    from ..monitor import monitor
    from pathlib import Path

    if args.follow is not None:
        if args.traces or args.json or args.signal or args.interpolation != "samples":
            raise UsageError("--follow streams one trace: give no TRACE, --json, --signal or "
                             "--interpolation with it")
        return _follow(Path(args.spec), args.follow)
    if not args.traces:
        raise UsageError("give at least one TRACE, or --follow FILE", hint="stlc monitor SPEC TRACE...")

    # SPEC is always a file here; each trace resolves the spec's names against its own columns
    spec_path = Path(args.spec)
    results = [monitor(spec_path, path, interpolation=args.interpolation) for path in args.traces]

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
            elif args.interpolation != "samples":
                why = f"continuous time ({args.interpolation})"
            else:
                why = "no binding sample (the value comes from a constant or an empty window)"
            print(f"{r.trace:<{width}}  robustness {_fmt(r.robustness)}  {verdict:<9}  {why}")
            if args.signal:
                print(f"    {'time':>12}  robustness")
                for t, v in zip(r.times, r.signal):
                    print(f"    {t:>12.6g}  {_fmt(float(v))}")
    return EXIT_OK if all(r.satisfied for r in results) else EXIT_FAIL


def _follow(spec_path, source: str) -> int:
    """The online monitor over CSV lines from a file or stdin."""
    import csv

    from ..errors import EXIT_FAIL, EXIT_OK, TraceError
    from ..online import OnlineMonitor
    from ..spec import read_spec_text

    name = "<stdin>" if source == "-" else source
    if source == "-":
        stream = sys.stdin
    else:
        try:
            stream = open(source, encoding="utf-8", newline="")
        except FileNotFoundError:
            raise TraceError(f"trace file '{source}' does not exist", where=source, hint="check the path") from None
        except OSError as exc:
            raise TraceError(f"cannot read '{source}': {exc.strerror}", where=source) from None
    text, src = read_spec_text(spec_path)
    header: list[str] | None = None
    monitor = None
    verdict = None

    def show(v) -> None:
        for t, r in v.decided:
            print(f"t = {t:<12g} robustness {_fmt(r)}  {'satisfied' if r > 0 else 'violated' if r < 0 else 'zero'}",
                  flush=True)

    with stream:
        for line_no, row in enumerate(csv.reader(stream), start=1):
            if not row or (len(row) == 1 and not row[0].strip()) or row[0].lstrip().startswith("#"):
                continue
            if header is None:
                header = [c.strip() for c in row]
                if "time" not in header:
                    raise TraceError("the header has no 'time' column", where=f"{name}:{line_no}")
                monitor = OnlineMonitor(text, columns=[c for c in header if c != "time"], source=name,
                                        bounds=False)
                continue
            if len(row) != len(header):
                raise TraceError(f"ragged row: {len(row)} cells, but the header has {len(header)} columns",
                                 where=f"{name}:{line_no}")
            cells = {}
            for col, cell in zip(header, row):
                try:
                    cells[col] = float(cell)
                except ValueError:
                    raise TraceError(f"non-numeric cell '{cell.strip()}' in column '{col}'",
                                     where=f"{name}:{line_no}") from None
            t = cells.pop("time")
            try:
                verdict = monitor.update(t, **cells)
            except TraceError as err:
                raise TraceError(err.message, where=f"{name}:{line_no}", hint=err.hint) from None
            show(verdict)
    if monitor is None or verdict is None:
        raise TraceError("the stream has no samples", where=name,
                         hint="a trace needs a header line (e.g. time,x,v) and one line per sample")
    verdict = monitor.finish()
    show(verdict)
    rho = verdict.robustness
    print(f"{name}  robustness {_fmt(rho)}  {'satisfied' if verdict.satisfied else 'violated'}")
    return EXIT_OK if verdict.satisfied else EXIT_FAIL
