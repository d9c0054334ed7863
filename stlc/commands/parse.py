"""``stlc parse SPEC [--model NAME] [--json FILE|-]``: canonical spec and fragment table."""

from __future__ import annotations

NAME = "parse"
HELP = "parse a spec, print its canonical form and the fragment of each conjunct"


def add_arguments(p) -> None:
    p.add_argument("spec", help="the spec file (.stl)")
    p.add_argument("--model", help="model name or path; overrides the spec's `model` line "
                   "and resolves names against its states, inputs and parameters")
    p.add_argument("--json", metavar="FILE", help="write the result as JSON to FILE, or - for stdout")


def run(args) -> int:
    from ..api import resolve_spec
    from ..io import write_json
    from ..spec import certifiable, classify, print_spec

    spec, _model = resolve_spec(args.spec, model=args.model)
    conjuncts = classify(spec.formula)
    result = {
        "spec": print_spec(spec),
        "conjuncts": [c.to_json() for c in conjuncts],
        "certifiable": certifiable(conjuncts),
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
    return 0
