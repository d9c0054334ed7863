"""``stlc simulate SPEC [--model M] --delta D [--trials N] [--seed S] [--family F] [--dt DT]
[--integrator rk4|scipy] [--workers N] [--scheduler ADDR|local] [--json FILE|-]``: Monte Carlo
validation at a disturbance radius.

Runs N seeded trials from X₀ with ``‖d(t)‖₂ ≤ δ`` (:func:`stlc.validate.validate`), prints the
summary (trials satisfied — met the spec and stayed in the model's domain —, trials that left the
domain, violations inside it, the minimum robustness overall and per conjunct, the
Clopper–Pearson 95 % bound on the failure probability) and, with ``--json``, writes
``{"spec", "model", "validation": {...}}``.  Without ``--delta`` it certifies first (the bounds
stage of ``stlc check``) and simulates at the certified δ, and says so on stderr.  Progress goes
to stderr (:mod:`stlc.progress`: a live line on a terminal, a line per stage otherwise;
``--quiet`` silences it).

``--workers N`` simulates the chunks of trials in N worker processes, ``--scheduler
tcp://host:port`` on a Dask cluster (``--scheduler local``: a LocalCluster of ``--workers``
workers, at least 2; ``--scheduler`` needs ``pip install "stlc[dask]"``).  The results are the same, bit
for bit, as the serial run's (:mod:`stlc.parallel`).

Exit code 0 if every trial satisfies the spec (and stays in the domain), 1 otherwise, 2 for an
input error.
"""

from __future__ import annotations

NAME = "simulate"
HELP = "Monte Carlo validation: N seeded disturbed runs at radius --delta, scored by robustness"

FAMILIES = ("mixed", "constant", "piecewise", "smooth", "adversarial")


def add_arguments(p) -> None:
    from . import _options as _o

    p.add_argument("spec", metavar="SPEC", help="the spec file (.stl)")
    p.add_argument("--model", metavar="M", help="model name or path (default: the spec's `model` line)")
    p.add_argument("--delta", metavar="D", type=_o.nonnegative,
                   help="disturbance radius: every run has ‖d(t)‖₂ ≤ D (default: the certified δ)")
    p.add_argument("--trials", metavar="N", type=_o.count, default=1000, help="number of runs (default 1000)")
    p.add_argument("--seed", metavar="S", type=_o.seed, default=0, help="random seed (default 0)")
    p.add_argument("--family", choices=FAMILIES, default="mixed",
                   help="disturbance family (default mixed: constant, piecewise, smooth, adversarial in turn)")
    p.add_argument("--dt", metavar="DT", type=_o.step,
                   help="time step (default: from the fastest closed-loop eigenvalue, else 0.01)")
    p.add_argument("--integrator", choices=("rk4", "scipy"), default="rk4",
                   help="batched RK4 (default) or per-trial solve_ivp")
    p.add_argument("--workers", metavar="N", type=_o.workers, default=1,
                   help="worker processes for the trials (default 1: this process); same results")
    p.add_argument("--scheduler", metavar="ADDR",
                   help="run the trials on a Dask cluster at ADDR (tcp://host:port), or `local` "
                        "for a LocalCluster of --workers workers (needs stlc[dask])")
    p.add_argument("--json", metavar="FILE", help="write the results as JSON to FILE, or - for stdout")
    _o.add_cache_flag(p)
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")


def _fmt(v) -> str:
    return "n/a" if v is None else f"{v:+.6g}"


def run(args) -> int:
    from contextlib import nullcontext

    from ..errors import EXIT_FAIL, EXIT_OK, UsageError
    from ..io import write_json
    from ..parallel import get_executor
    from ..progress import reporter
    from ..task import load_task
    from ..validate import validate

    progress = reporter("stlc simulate", quiet=args.quiet)
    with progress or nullcontext():
        if progress:
            progress.stage("parse and compile")
        task = load_task(args.spec, args.model, cache=args.cache, need_horizon="stlc simulate")
        if args.delta is None:
            # the default radius is the certified δ: the bounds stage of `stlc check` runs first
            import numpy as np

            from ..certify import CertifyOptions, certify_task
            if progress:
                progress.stage("bounds")
                progress.note("no --delta given: certifying first (the bounds of `stlc check`), "
                              "to simulate at the certified δ; pass --delta D to skip this")
            with np.errstate(all="ignore"):
                cres = certify_task(task, CertifyOptions(cache=args.cache, thorough=False), progress=progress)
            if cres.delta is None and not cres.unbounded:
                raise UsageError("no certified δ to simulate at: " + (cres.reason or "not certified"),
                                 hint="pass --delta D to test a radius of your choice")
            args.delta = cres.delta if cres.delta is not None else 1.0
            if progress:
                progress.stage(f"Monte Carlo: {args.trials} trials at δ = {args.delta:.6g}")
                progress.note(f"simulating at the certified δ = {args.delta:.6g}"
                              + (" (certified for every δ)" if cres.delta is None else ""))
        elif progress:
            progress.stage(f"Monte Carlo: {args.trials} trials at δ = {args.delta:.6g}")
        with get_executor(args.workers, args.scheduler) as executor:
            res = validate(task, delta=args.delta, trials=args.trials, seed=args.seed,
                           family=args.family, dt=args.dt, integrator=args.integrator,
                           progress=progress.counter("trials") if progress else None, executor=executor)
    if args.json:
        doc = {"spec": str(args.spec), "model": getattr(task.model, "name", None), "validation": res}
        from ..results import _clean
        write_json(args.json, _clean(doc), inputs=[args.spec] + ([args.model] if args.model else []))
    if args.json != "-":
        n, k = res["trials"], res["satisfied"]
        print(f"{args.spec}: δ = {res['delta']:g}, {n} trials ({res['family']}), dt = {res['dt']:g}, "
              f"horizon {res['horizon']:g} s, {res['integrator']}")
        print(f"  satisfied        {k}/{n}  (met the spec and stayed in the domain)")
        print(f"  left the domain  {res['left_domain_count']} ({100.0 * res['left_domain']:.3g} %; the model "
              "is not trusted there: neither satisfied nor a counterexample)")
        print(f"  violated inside  {res['in_domain_violations']}")
        print(f"  min robustness   {_fmt(res['min_robustness'])}")
        if len(res["conjuncts"]) > 1:
            for c in res["conjuncts"]:
                print(f"    {c['formula']:<24} min ρ {_fmt(c['min_robustness'])}, {c['satisfied']}/{n} satisfied")
        print(f"  failure ≤        {res['violation_upper95']:.4g}  (one-sided Clopper–Pearson 95 %)")
        if res["blew_up"]:
            print(f"  blew up          {res['blew_up']} (counted as violations)")
        print(f"  inter-sample margin {res['intersample_margin']:.3g} (sampled estimate)")
        for v in res["violations"][:3]:
            x0 = ", ".join(f"{a}={b:.4g}" for a, b in v["x0"].items())
            where = "left the domain" if v["left_domain"] else "violation"
            print(f"  {where}: trial {v['trial']} ({v['family']}) ρ = {_fmt(v['robustness'])} from {x0}")
    return EXIT_OK if res["satisfied"] == res["trials"] else EXIT_FAIL
