"""``stlc falsify SPEC [--model M] [--seed S] [--evaluations N] [--falsify-budget SECONDS]
[--cap DELTA] [--certified DELTA] [--dt DT] [--json FILE|-]``: search the smallest disturbance
that breaks the task.

Runs :func:`stlc.validate.falsify` (the optimal-control adversary, greedy feedback and a
piecewise-constant search, with a bisection on δ), prints ``δ_upper`` with the method that found
it, the counterexample's initial state and the predicate sample that decides its robustness,
and with ``--json`` writes ``{"spec", "model", "falsification": {...}}`` (the counterexample
carries the exact held disturbance table and its trajectory).  The search is bounded by
``--evaluations`` simulations (default the same as ``stlc check``'s), so the same seed gives the
same result on any machine; ``--falsify-budget`` is only a wall-clock cap, and hitting it is
reported as "stopped early".  ``--certified X`` says whether the claim "every ‖d‖ ≤ X is
rejected" survived the search.  Progress goes to stderr (:mod:`stlc.progress`; a live
line on a terminal, a line per stage otherwise; ``--quiet`` silences it).

Exit code 0 when the search completed, 1 when ``--certified`` is given and a violation was
found at or below it (the certificate is contradicted), 2 for an input error.
"""

from __future__ import annotations


NAME = "falsify"
HELP = "search the smallest disturbance radius that violates the spec (an empirical upper bound)"


def add_arguments(p) -> None:
    from . import _options as _o

    p.add_argument("spec", metavar="SPEC", help="the spec file (.stl)")
    p.add_argument("--model", metavar="M", help="model name or path (default: the spec's `model` line)")
    p.add_argument("--seed", metavar="S", type=_o.seed, default=0, help="random seed (default 0)")
    p.add_argument("--evaluations", metavar="N", type=_o.count, default=None,
                   help="simulations the search may run: the reproducible budget (default: the "
                        "same as stlc check, stlc.validate.falsify.DEFAULT_EVALUATIONS)")
    p.add_argument("--falsify-budget", metavar="SECONDS", type=_o.positive, default=None, dest="budget",
                   help="wall-clock cap of the search (default: DEFAULT_TIME_CAP, as in stlc check); "
                        "hitting it stops the search early and says so")
    p.add_argument("--cap", metavar="DELTA", type=_o.positive,
                   help="largest δ tried (default 10 × max ‖f_cl‖ over the domain)")
    p.add_argument("--certified", metavar="DELTA", type=_o.nonnegative,
                   help="a claimed radius: exit 1 if a violation is found at or below it")
    p.add_argument("--dt", metavar="DT", type=_o.step,
                   help="time step (default: from the fastest closed-loop eigenvalue, else 0.01)")
    p.add_argument("--json", metavar="FILE", help="write the results as JSON to FILE, or - for stdout")
    _o.add_cache_flag(p)
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")


def run(args) -> int:
    from ..errors import EXIT_FAIL, EXIT_OK
    from ..io import write_json
    from ..results import _clean
    from ..task import load_task
    from ..validate import falsify

    from contextlib import nullcontext

    from ..progress import reporter

    kw = {}
    if args.evaluations is not None:
        kw["evaluations"] = args.evaluations
    if args.budget is not None:
        kw["budget_s"] = args.budget
    progress = reporter("stlc falsify", quiet=args.quiet, budget_s=args.budget)
    with progress or nullcontext():
        if progress:
            progress.stage("parse and compile")
        task = load_task(args.spec, args.model, cache=args.cache, need_horizon="stlc falsify")
        res = falsify(task, seed=args.seed, cap=args.cap, certified=args.certified, dt=args.dt,
                      progress=progress, **kw)
    if args.json:
        doc = {"spec": str(args.spec), "model": getattr(task.model, "name", None), "falsification": res}
        write_json(args.json, _clean(doc), inputs=[args.spec] + ([args.model] if args.model else []))
    if args.json != "-":
        for line in summary_lines(str(args.spec), res):
            print(line)
    return EXIT_FAIL if res["contradicts_certificate"] else EXIT_OK


def summary_lines(spec: str, res: dict) -> list[str]:
    """The terminal summary of a falsification block."""
    c = res["counterexample"]
    how = (f"{res['evaluations']:,} of {res['evaluations_budget']:,} simulations, "
           f"{res['elapsed_s']:.1f} s")
    if res["stopped"] == "budget":
        how += f"; stopped early at the time cap of {res['budget_s']:g} s (the result depends on the machine)"
    elif res["stopped"] == "evaluations":
        how += "; stopped early: the evaluation budget ran out"
    out = []
    if res["delta_upper"] is None:
        out.append(f"{spec}: no violating disturbance found with ‖d‖ ≤ {res['cap']:g} ({how})")
    else:
        x0 = ", ".join(f"{a}={b:.4g}" for a, b in c["x0"].items())
        out.append(f"{spec}: a violating disturbance exists at ‖d‖ = {res['delta_upper']:.6g} "
                   f"({c['method']}), ρ = {c['robustness']:+.4g}, from {x0}")
        b = c.get("binding")
        if b:
            out.append(f"  decided by {b['predicate']} = {b['value']:+.4g} at t = {b['time']:g} s")
        out.append(f"  {how}; cap {res['cap']:g}")
        per = ", ".join(f"{m} {('%.6g' % v) if v is not None else '-'}" for m, v in res["methods"].items())
        out.append(f"  by method: {per}")
    if res.get("certified") is not None:
        X = res["certified"]
        if res["contradicts_certificate"]:
            out.append(f"  the claim δ = {X:g} does NOT hold: a violation at ‖d‖ = {res['delta_upper']:.6g} ≤ {X:g}")
        elif res["stopped"] != "converged":
            out.append(f"  the claim δ = {X:g} was not refuted, but the search stopped early: "
                       "rerun with a larger budget before relying on it")
        elif res["delta_upper"] is None:
            out.append(f"  the claim δ = {X:g} held: no violation found at any ‖d‖ ≤ {res['cap']:g}")
        else:
            out.append(f"  the claim δ = {X:g} held against this search: the smallest violation found "
                       f"is at ‖d‖ = {res['delta_upper']:.6g} > {X:g}")
    return out
