"""``stlc compile SPEC --model M [-o FILE.py]``: write the generated kernels as a numpy-only module.

The module defines ``f_cl(X)``, ``jac_f_cl(X)`` and, per predicate ``p``, ``h_p(X)``,
``grad_h_p(X)`` and ``alpha_p(h)``; every ``X`` is a batch of shape ``(N, n)`` with the states in
the model's order.  Its header names the spec, the model and the stlc version.
"""

from __future__ import annotations

from ..errors import printable

NAME = "compile"
HELP = "write the generated numpy kernels (f_cl, jac_f_cl, h_p, grad_h_p, alpha_p) as a Python module"


def add_arguments(p) -> None:
    p.add_argument("spec", help="the spec file (.stl)")
    p.add_argument("--model", help="model name, .yaml path or file.py:NAME; default: the spec's `model` line")
    p.add_argument("-o", "--output", metavar="FILE.py", help="write the module to FILE.py (default: stdout)")


def run(args) -> int:
    import sys

    from ..api import resolve_spec
    from ..errors import UsageError
    from ..io import write_atomic
    from ..symbolic import compile_kernels

    # the spec's own `model` line (a name, or a YAML path relative to the spec) unless --model
    spec, model = resolve_spec(args.spec, model=args.model)
    if model is None:
        raise UsageError("no model: the spec has no `model` line and --model was not given",
                         hint="pass --model NAME (see `stlc models`) or add `model NAME` to the spec")
    if model.kind != "yaml":
        raise UsageError(f"model '{model.name}' is a Python model: its f_cl is not symbolic, so no "
                         "standalone module can be written", where="--model",
                         hint="write the model as YAML to get generated f_cl/jac_f_cl code")
    kernels = compile_kernels(model, spec)
    if args.output:
        inputs = [args.spec]
        if not model.origin.startswith(("builtin:", "entry-point:")):
            inputs.append(model.origin)
        write_atomic(args.output, kernels.source, inputs=inputs)
        print(printable(f"wrote {args.output} (sha256 {kernels.sha256[:16]}...)"), file=sys.stderr)
    else:
        sys.stdout.write(kernels.source)
    return 0
