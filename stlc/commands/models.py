"""``stlc models`` lists the built-in models; ``stlc models show NAME`` describes one;
``stlc models new NAME [-o PATH]`` writes a commented template model file (never overwriting)."""

from __future__ import annotations

from ..errors import printable

NAME = "models"
HELP = "list the built-in models, or show one (states, bounds, equations, controller, P)"


def add_arguments(p) -> None:
    sub = p.add_subparsers(dest="models_action", metavar="ACTION")
    sub.add_parser("list", help="list the built-in models (the default)")
    show = sub.add_parser("show", help="describe a model: a built-in name, a .yaml path or file.py:NAME")
    show.add_argument("model", help="built-in name, path to a .yaml model, or file.py:NAME")
    show.add_argument("--debug", action="store_true", help="show tracebacks for internal errors")
    new = sub.add_parser("new", help="write a commented template model file NAME.yaml (never overwrites)")
    new.add_argument("name", metavar="NAME", help="the model's name (letters, digits, _ and -)")
    new.add_argument("-o", "--output", metavar="PATH", help="write to PATH instead of ./NAME.yaml")
    new.add_argument("--debug", action="store_true", help="show tracebacks for internal errors")


def run(args) -> int:
    action = getattr(args, "models_action", None) or "list"
    if action == "list":
        return _list()
    if action == "new":
        return _new(args.name, args.output)
    return _show(args.model)


def _new(name: str, output: str | None) -> int:
    """Write the template with exclusive creation: an existing file is never replaced."""
    from pathlib import Path

    from ..errors import UsageError
    from ..model.template import template_text

    path = Path(output) if output else Path(f"{name}.yaml")
    text = template_text(name, path.name)
    if path.is_dir():
        raise UsageError(f"'{path}' is a folder", hint=f"give a file name, e.g. -o {path / (name + '.yaml')}")
    if not path.parent.is_dir():
        raise UsageError(f"cannot write '{path}': folder '{path.parent}' does not exist")
    try:
        with open(path, "x", encoding="utf-8") as f:
            f.write(text)
    except FileExistsError:
        raise UsageError(f"'{path}' already exists; stlc models new never overwrites a file",
                         hint="choose another NAME or -o PATH, or move the existing file away") from None
    except OSError as exc:
        raise UsageError(f"cannot write '{path}': {exc.strerror}") from None
    print(printable(f"wrote {path}: a commented template model '{name}'"))
    print(f"  see it with `stlc models show {path}`; its comments hold an example spec for `stlc check`")
    return 0


def _list() -> int:
    from ..model import builtin_summaries, entry_point_names

    rows = builtin_summaries()
    width = max([len(n) for n, _ in rows] + [4])
    print("built-in models:")
    for n, d in rows:
        print(f"  {n:<{width}}  {d}")
    eps = entry_point_names()
    if eps:
        print("from the 'stlc.models' entry points:")
        for n in eps:
            print(f"  {n}")
    print("\nshow one with: stlc models show NAME")
    return 0


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def _fmt_c(z: complex) -> str:
    if abs(z.imag) < 1e-12 * max(1.0, abs(z.real)):
        return _fmt(z.real)
    return f"{_fmt(z.real)}{'+' if z.imag >= 0 else '-'}{_fmt(abs(z.imag))}j"


def _matrix(name: str, m) -> list[str]:
    rows = [[_fmt(v) for v in r] for r in m]
    w = max(len(c) for r in rows for c in r) if rows and rows[0] else 1
    out = [f"{name} ="]
    for r in rows:
        out.append("  [" + "  ".join(c.rjust(w) for c in r) + "]")
    return out


def _show(ref: str) -> int:
    from ..model import load_model
    from ..spec.printer import print_expr

    m = load_model(ref)
    lines = [f"model: {m.name}  ({m.origin})"]
    if m.description:
        lines.append(f"description: {m.description}")
    if m.source:
        lines.append(f"source: {m.source}")
    lines.append("")
    lines.append("states (the domain X):")
    w = max(len(s.name) for s in m.states)
    boxes = [f"[{_fmt(s.lo)}, {_fmt(s.hi)}]" for s in m.states]
    bw = max(len(b) for b in boxes)
    for s, box in zip(m.states, boxes):
        lines.append((f"  {s.name:<{w}}  in {box:<{bw}}  {s.unit}" if s.unit else f"  {s.name:<{w}}  in {box}"))
    if m.inputs:
        lines.append("inputs:")
        for u in m.inputs:
            sat = (f"  saturated to [{_fmt(u.lo) if u.lo is not None else '-inf'}, "
                   f"{_fmt(u.hi) if u.hi is not None else 'inf'}]") if u.saturated else "  (not saturated)"
            lines.append(f"  {u.name}" + (f" [{u.unit}]" if u.unit else "") + sat)
    if m.parameters:
        lines.append("parameters:")
        for p, v in m.parameters:
            lines.append(f"  {p} = {_fmt(v)}")
    if m.kind == "yaml":
        lines.append("dynamics:")
        for s, e in m.dynamics:
            lines.append(f"  d{s}/dt = {print_expr(e)}")
    else:
        lines.append(f"dynamics: a Python callable f_cl(X); Jacobian: {m.jacobian_source}")
    if m.disturbance is not None:
        lines.append("disturbance: " + m.channel.describe())
    c = m.controller
    lines.append("")
    lines.append(f"controller: {c.type}")
    for u, law in c.law:
        lines.append(f"  {u} = {print_expr(law)}" + ("   (then saturated)" if any(
            i.name == u and i.saturated for i in m.inputs) else ""))
    if c.type in ("lqr", "linear"):
        lines.append("  convention: u = u_eq - K (x - x_eq)")
    if c.type == "pd":
        lines.append("  convention: u = u_eq - Kp (p - p_eq) - Kd (v - v_eq), "
                     f"p = ({', '.join(c.position)}), v = ({', '.join(c.velocity)})")
        lines += ["  " + ln for ln in _matrix("Kp", c.Kp)]
        lines += ["  " + ln for ln in _matrix("Kd", c.Kd)]
    if c.equilibrium:
        lines.append("  equilibrium: " + ", ".join(f"{k} = {_fmt(v)}" for k, v in c.equilibrium))
    if c.Q is not None:
        lines += ["  " + ln for ln in _matrix("Q", c.Q)]
    if c.R is not None:
        lines += ["  " + ln for ln in _matrix("R", c.R)]
    if c.K is not None:
        lines += ["  " + ln for ln in _matrix({"expression": "K = -dk/dx at x_eq",
                                                "pd": "K (the equivalent full gain)"}.get(c.type, "K"), c.K)]
    if c.eigenvalues is not None:
        lines.append("  closed-loop eigenvalues (linearisation at the equilibrium): "
                     + ", ".join(_fmt_c(z) for z in sorted(c.eigenvalues, key=lambda z: (z.real, z.imag))))
    if c.P is not None:
        what = ("Riccati solution of A'P + PA - PBR^-1B'P + Q = 0" if c.P_kind == "riccati"
                else "Lyapunov matrix, A_cl'P + P A_cl = -I")
        lines += ["  " + ln for ln in _matrix(f"P ({what})", c.P)]
    if c.note:
        lines.append(f"  note: {c.note}")
    print("\n".join(lines))
    return 0
