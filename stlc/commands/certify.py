"""``stlc certify SPEC``: the bounds alone (no Monte Carlo, no falsification)."""

from __future__ import annotations

NAME = "certify"
HELP = "compute the paper's and the certified disturbance bounds only"


def add_arguments(p) -> None:
    p.add_argument("spec", metavar="SPEC", help="the spec file (.stl)")
    p.add_argument("--model", metavar="NAME|PATH", help="model name or path (default: the spec's `model` line)")
    p.add_argument("--json", metavar="FILE", help="write the certificate as JSON to FILE, or - for stdout")
    p.add_argument("--resolution", metavar="N", type=int, default=0, help="δ⁰ grid points per dimension")
    p.add_argument("--cells", metavar="N", type=int, default=0, help="δ¹ cells per dimension over X₀")
    p.add_argument("--dt", metavar="DT", type=float, help="time step of the certification")
    p.add_argument("--require", metavar="DELTA", type=float, help="the bar (overrides `require`)")
    p.add_argument("--metric", choices=("lyapunov", "optimised"), default="lyapunov",
                   help="the contraction variant's metric: the best Lyapunov ellipsoid (default) or one "
                        "optimised on a sampled surrogate (a few seconds more; μ_P is proved either way)")
    p.add_argument("--workers", metavar="N", type=int, default=1,
                   help="run the δ⁰ grid and the Δ_d simulations in N worker processes (results are identical)")
    p.add_argument("--scheduler", metavar="ADDR",
                   help="run them on a Dask cluster: tcp://host:port, or `local` (needs stlc[dask])")
    p.add_argument("--verbose", action="store_true",
                   help="list every reason a conjunct is not certified and every conjunct's limit")


def run(args) -> int:
    from ..errors import EXIT_FAIL, EXIT_OK
    from ..io import write_json
    from ..pipeline import CheckOptions, command_line, run_check
    from ..report import format_summary

    from ..parallel import get_executor

    with get_executor(args.workers, args.scheduler) as executor:
        opts = CheckOptions(require=args.require, trials=0, falsify=False, resolution=args.resolution,
                            cells=args.cells, dt=args.dt, command=command_line(), executor=executor,
                            metric=args.metric)
        cert = run_check(args.spec, args.model, opts)
    if args.json:
        write_json(args.json, cert.to_json(), inputs=[args.spec])
    if args.json != "-":
        print(format_summary(cert.to_json(), verbose=args.verbose))
    return EXIT_OK if cert.passed else EXIT_FAIL
