"""``stlc falsify SPEC [--model M] [--seed S] [--falsify-budget SECONDS] [--cap DELTA]
[--certified DELTA] [--json FILE|-]``: search the smallest disturbance that breaks the task.

Runs :func:`stlc.validate.falsify` (greedy feedback, the optimal-control adversary and
differential evolution inside a bisection on δ), prints ``δ_upper`` with the method that found
it and the counterexample's initial state, and with ``--json`` writes
``{"spec", "model", "falsification": {...}}`` (the counterexample carries the exact held
disturbance table and its trajectory).  Progress goes to stderr (:mod:`stlc.progress`; a live
line on a terminal, a line per stage otherwise; ``--quiet`` silences it).

Exit code 0 when the search completed, 1 when ``--certified`` is given and a violation was
found at or below it (the certificate is contradicted), 2 for an input error.
"""

from __future__ import annotations


NAME = "falsify"
HELP = "search the smallest disturbance radius that violates the spec (an empirical upper bound)"


def add_arguments(p) -> None:
    p.add_argument("spec", metavar="SPEC", help="the spec file (.stl)")
    p.add_argument("--model", metavar="M", help="model name or path (default: the spec's `model` line)")
    p.add_argument("--seed", metavar="S", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--falsify-budget", metavar="SECONDS", type=float, default=20.0,
                   dest="budget", help="wall-clock budget of the search (default 20 s)")
    p.add_argument("--cap", metavar="DELTA", type=float,
                   help="largest δ tried (default 10 × max ‖f_cl‖ over the domain)")
    p.add_argument("--certified", metavar="DELTA", type=float,
                   help="a claimed radius: exit 1 if a violation is found at or below it")
    p.add_argument("--dt", metavar="DT", type=float,
                   help="time step (default: from the fastest closed-loop eigenvalue, else 0.01)")
    p.add_argument("--json", metavar="FILE", help="write the results as JSON to FILE, or - for stdout")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")


def run(args) -> int:
    from ..errors import EXIT_FAIL, EXIT_OK
    from ..io import write_json
    from ..results import _clean
    from ..task import load_task
    from ..validate import falsify

    from contextlib import nullcontext

    from ..progress import reporter

    progress = reporter("stlc falsify", quiet=args.quiet, budget_s=args.budget)
    with progress or nullcontext():
        if progress:
            progress.stage("parse and compile")
        task = load_task(args.spec, args.model)
        res = falsify(task, seed=args.seed, budget_s=args.budget, cap=args.cap,
                      certified=args.certified, dt=args.dt, progress=progress)
    if args.json:
        doc = {"spec": str(args.spec), "model": getattr(task.model, "name", None), "falsification": res}
        write_json(args.json, _clean(doc), inputs=[args.spec] + ([args.model] if args.model else []))
    if args.json != "-":
        c = res["counterexample"]
        if res["delta_upper"] is None:
            print(f"{args.spec}: no violation found up to the cap δ = {res['cap']:g} "
                  f"({res['evaluations']} simulations, {res['elapsed_s']:.1f} s, stopped: {res['stopped']})")
        else:
            x0 = ", ".join(f"{a}={b:.4g}" for a, b in c["x0"].items())
            print(f"{args.spec}: δ_upper = {res['delta_upper']:.6g} ({c['method']}), ρ = {c['robustness']:+.4g} "
                  f"from {x0}")
            print(f"  {res['evaluations']} simulations in {res['elapsed_s']:.1f} s (budget "
                  f"{res['budget_s']:g} s, stopped: {res['stopped']}); cap {res['cap']:g}")
            per = ", ".join(f"{m} {('%.6g' % v) if v is not None else '-'}" for m, v in res["methods"].items())
            print(f"  by method: {per}")
        if res["contradicts_certificate"]:
            print(f"  UNSOUND: violation at δ = {res['delta_upper']:.6g} ≤ certified {res['certified']:g}")
    return EXIT_FAIL if res["contradicts_certificate"] else EXIT_OK
