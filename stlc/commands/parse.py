"""``stlc parse SPEC [--model NAME] [--json FILE|-]``: canonical spec and fragment table.

Names resolve against ``--model`` or the spec's ``model`` line.  A spec that names no model at
all is checked for syntax, statements and intervals with its names accepted unchecked, and the
output says so and lists them.
"""

from __future__ import annotations

NAME = "parse"
HELP = "parse a spec, print its canonical form and the fragment of each conjunct"


def add_arguments(p) -> None:
    p.add_argument("spec", help="the spec file (.stl)")
    p.add_argument("--model", help="model name or path; overrides the spec's `model` line "
                   "and resolves names against its states, inputs and parameters "
                   "(without any model, names are not checked)")
    p.add_argument("--json", metavar="FILE", help="write the result as JSON to FILE, or - for stdout")


def unchecked_names(spec) -> list[str]:
    """Every name a spec uses as a value (in predicates, inline comparisons, initial
    constraints, domain and initial lines), sorted: what a model would have to provide."""
    from ..spec import ir

    names: set[str] = set()
    exprs = [p.expr for _, p in spec.predicates] + [p.expr for p in ir.predicates(spec.formula)]
    exprs += [c.expr for c in spec.initial_constraints]
    for e in exprs:
        names.update(ir.free_names(e))
    names.update(n for n, _ in spec.domain)
    names.update(n for n, _ in spec.initial_box)
    return sorted(names)


def run(args) -> int:
    from ..api import resolve_spec
    from ..io import write_json
    from ..spec import certifiable, classify, print_spec

    spec, model = resolve_spec(args.spec, model=args.model, free_names=True)
    conjuncts = classify(spec.formula)
    result = {
        "spec": print_spec(spec),
        "conjuncts": [c.to_json() for c in conjuncts],
        "certifiable": certifiable(conjuncts),
        "model": None if model is None else model.name,
        "names_checked": model is not None,
        "unchecked_names": [] if model is not None else unchecked_names(spec),
    }
    if args.json:
        write_json(args.json, result, inputs=[args.spec])
        if args.json == "-":
            return 0
    print(result["spec"], end="")
    print()
    width = max([len(c.text) for c in conjuncts] + [7])
    print(f"{'conjunct':<{width}}  {'fragment':<12}  reason")
    for c in conjuncts:
        print(f"{c.text:<{width}}  {c.fragment:<12}  {c.reason or '-'}")
    print(f"certifiable: {'yes' if result['certifiable'] else 'no'}")
    if model is None:
        shown = ", ".join(result["unchecked_names"]) or "(none)"
        print("names: not checked: no model (no `model` line in the spec, no --model); the syntax, "
              "statements and intervals were checked")
        print(f"  names used: {shown}")
    else:
        print(f"names: resolved against model '{model.name}'")
    return 0
