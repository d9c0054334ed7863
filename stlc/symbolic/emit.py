"""Kernels: symbolic differentiation, CSE, numpy source, compiled and kept as text.

:func:`compile_kernels` turns a :class:`~stlc.model.Model` and (optionally) a spec into a frozen
:class:`Kernels` bundle of numpy callables, each batched over the first axis:

* ``f_cl(X) -> (N, n)``: the closed loop ``f_cl(x) = f(x, sat(k(x)))``;
* ``jac_f_cl(X) -> (N, n, n)``: ``Df_cl(x) = f_x + f_u · S(x) · k_x`` evaluated at
  ``u = sat(k(x))``;
* per predicate μ (``h_μ(x) ≥ 0``): ``h(X) -> (N,)``, ``grad_h(X) -> (N, n)`` and
  ``alpha(h) -> h.shape`` (the class-K function of the δ⁰ bound, Akella & Ames, Thm. 1:
  δ⁰ = min over C_ω of (∇h·f_cl + α(h)) / ‖∇h‖);
* per initial-set constraint ``g(x) ≥ 0``: ``g(X) -> (N,)``.

**Non-smooth points.**  Saturation ``sat(u) = clip(u, lo, hi)`` is not differentiable at
``u = lo`` and ``u = hi``.  The Jacobian follows the active branch, with
``S(x) = diag(s_i)``, ``s_i = 1`` if ``lo_i ≤ k_i(x) ≤ hi_i`` and 0 otherwise: at a kink the
*unsaturated* side is taken, consistently.  That value is one of the two one-sided derivatives
(an element of Clarke's generalised Jacobian), and the larger one in norm, so Lipschitz
estimates built from it are not optimistic.  In the IR form of the Jacobian
(:attr:`Kernels.jac_f_cl_expr`) each ``s_i`` is a free variable (:attr:`SaturationSlope.var`)
whose range is [0, 1], which is what interval arithmetic should substitute.
Other kinks come from sympy's conventions: d|x|/dx = sign(x) (0 at 0), d max(a, b) =
H(a-b)·da + H(b-a)·db with H(0) = 1/2 (the average at a tie); the gradient of ``norm`` is
``x/‖x‖``, which is NaN at the origin.

**Generated code.**  Everything is emitted as one Python module (``Kernels.source``) that needs
only numpy.  It is compiled with :func:`compile` and executed in a fresh namespace that holds
only ``numpy``, and registered in :mod:`linecache`, so tracebacks and ``inspect.getsource`` show
it.  ``stlc compile`` writes the same text to a file.

**No user text in the source.**  The module is built from our printer's output of IR that our
grammar parsed, and from names that pass :func:`safe_identifier` (ASCII letters, digits and
``_``, checked here, not trusted from the loader).  Model names, descriptions, origins, file
names and any other user text never enter it: they travel beside the module as data
(:class:`Kernels` fields).  The only literal text is ``STATES`` and ``PREDICATES``, written with
``repr()`` of tuples of plain ``str`` built from safe identifiers.  Docstrings name predicates
by their index into ``PREDICATES`` — a ``repr()`` inside a triple-quoted docstring would not
be safe.  ``tests/test_security.py`` runs every known injection vector through ``check``,
``compile``, ``certify`` and worker processes.
"""

from __future__ import annotations

import hashlib
import keyword
import linecache
import re
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Sequence

import numpy as np
from ._sympy import sympy

from ..errors import InternalError, ModelError, SpecError, did_you_mean
from ..spec import ir
from .expr import NotRepresentable, from_sympy, make_symbols, number, to_sympy

ArrayFn = Callable[[np.ndarray], np.ndarray]


# --------------------------------------------------------------------------- the bundle


@dataclass(frozen=True)
class SaturationSlope:
    """The saturation slope ``s = d sat/du`` of one input, a free variable of the IR Jacobian.

    ``var`` is its name in :attr:`Kernels.jac_f_cl_expr`; its value is 1 where
    ``lo ≤ law ≤ hi`` (the unsaturated branch, kinks included) and 0 elsewhere, so an interval
    evaluation should give it the range [0, 1].
    """

    var: str
    input: str
    lo: float | None
    hi: float | None
    law: ir.Expr


@dataclass(frozen=True)
class PredicateKernel:
    """h, ∇h and α for one predicate ``h(x) ≥ 0``.

    ``name`` is the spec's name, or a generated ``p1, p2, ...`` for an inline comparison
    (``generated`` is then True).  ``alpha_auto`` is True when the spec asked for ``alpha
    auto``: the callable is then the linear default α(h) = h and the certification stage makes
    the choice.  ``grad_h_expr`` is None when the gradient has no IR form.
    """

    name: str
    pred: ir.Pred
    generated: bool
    h: ArrayFn = field(compare=False, repr=False)
    grad_h: ArrayFn = field(compare=False, repr=False)
    alpha: ArrayFn = field(compare=False, repr=False)
    h_expr: ir.Expr = field(compare=False, repr=False)
    grad_h_expr: tuple[ir.Expr, ...] | None = field(compare=False, repr=False)
    alpha_expr: ir.Expr = field(compare=False, repr=False)
    alpha_auto: bool = False


@dataclass(frozen=True)
class InitialKernel:
    """One initial-set constraint ``g(x) ≥ 0`` (``> 0`` when strict) and its function."""

    name: str
    constraint: ir.Constraint
    g: ArrayFn = field(compare=False, repr=False)


@dataclass(frozen=True)
class Kernels:
    """The compiled numpy kernels of one (model, spec) pair, with the source they came from.

    Shapes: ``X`` is ``(N, n)`` with columns in ``state_names`` order.  ``jacobian_source`` is
    ``"symbolic"``, ``"user"`` or ``"finite-difference"`` (a Python model without a Jacobian:
    central differences, step ``ε^(1/3)·max(1, |x_j|)``).  ``f_cl_expr`` and ``jac_f_cl_expr``
    are the symbolic closed loop and its Jacobian as IR (None for Python models, or when the
    Jacobian uses a function the IR lacks; see ``notes``).
    """

    model_name: str
    state_names: tuple[str, ...]
    f_cl: ArrayFn = field(compare=False, repr=False)
    jac_f_cl: ArrayFn = field(compare=False, repr=False)
    predicates: tuple[PredicateKernel, ...] = ()
    initial: tuple[InitialKernel, ...] = ()
    f_cl_expr: tuple[ir.Expr, ...] | None = field(default=None, compare=False, repr=False)
    jac_f_cl_expr: tuple[tuple[ir.Expr, ...], ...] | None = field(default=None, compare=False, repr=False)
    saturation: tuple[SaturationSlope, ...] = ()
    jacobian_source: str = "symbolic"
    source: str = field(default="", repr=False)
    sha256: str = ""
    filename: str = ""
    notes: tuple[str, ...] = ()

    @property
    def n(self) -> int:
        return len(self.state_names)

    def predicate(self, name: str) -> PredicateKernel:
        for p in self.predicates:
            if p.name == name:
                return p
        raise KeyError(name)

    def for_pred(self, pred: ir.Pred) -> PredicateKernel:
        """The kernel of a predicate of the spec (matched by IR equality, spans ignored)."""
        for p in self.predicates:
            if p.pred == pred or (pred.name is not None and p.name == pred.name):
                return p
        raise KeyError(pred)


# --------------------------------------------------------------------------- the printer


class _NotReal(Exception):
    """The printer met the imaginary unit: the expression is not a real function."""


_RESERVED = {"numpy", "X", "out", "h", "N", "ValueError", "None", "True", "False", "STATES",
             "PREDICATES"}
_CSE_NAME = re.compile(r"_t[0-9]+")
_SAFE_IDENT = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,63}")


_PRINTER: Any = None


def _Printer(names):
    """The numpy printer of our kernels (its class is built on first use: it subclasses
    sympy's NumPyPrinter)."""
    global _PRINTER
    if _PRINTER is None:
        from sympy.printing.numpy import NumPyPrinter

        class _Printer(NumPyPrinter):
            """NumPy printer with our local names, exact floats, fast small powers and 2-ary min/max."""

            def __init__(self, names: dict[sympy.Symbol, str]) -> None:
                super().__init__({"fully_qualified_modules": True, "inline": True, "allow_unknown_functions": False})
                self._names = names

            def _print_Symbol(self, expr):
                name = self._names.get(expr)
                if name is not None:
                    return name
                if _CSE_NAME.fullmatch(expr.name):   # our CSE temporaries
                    return expr.name
                # every other symbol must have been given a safe local name: never print a user's name
                raise InternalError("a symbol without a local name reached the code printer")

            def _print_Float(self, expr):
                return repr(float(expr))

            def _print_Rational(self, expr):
                return repr(float(expr))

            def _print_Integer(self, expr):
                return repr(float(int(expr)))

            def _print_Pow(self, expr, rational=False):
                base, exp = expr.args
                b = self.parenthesize(base, 1000)  # atom or parenthesised
                if exp.is_Integer:
                    k = int(exp)
                    if 2 <= k <= 4:
                        return "(" + "*".join([b] * k) + ")"
                    if -4 <= k <= -1:
                        return "(1.0/(" + "*".join([b] * (-k)) + "))"
                if exp == sympy.Rational(1, 2):
                    return f"numpy.sqrt({self._print(base)})"
                if exp == sympy.Rational(-1, 2):
                    return f"(1.0/numpy.sqrt({self._print(base)}))"
                return f"{b}**{self.parenthesize(exp, 1000)}"

            def _nested(self, fn, args):
                out = self._print(args[0])
                for a in args[1:]:
                    out = f"{fn}({out}, {self._print(a)})"
                return out

            def _print_Min(self, expr):
                return self._nested("numpy.minimum", expr.args)

            def _print_Max(self, expr):
                return self._nested("numpy.maximum", expr.args)

            def _print_Heaviside(self, expr):
                return f"numpy.heaviside({self._print(expr.args[0])}, 0.5)"

            def _print_ImaginaryUnit(self, expr):
                # sympy rewrites e.g. sqrt(-x^2 - 1) as I*sqrt(x^2 + 1): a function that is never real.
                # numpy would compute it in complex and the float output would drop the imaginary part.
                raise _NotReal()

            def _print_Abs(self, expr):
                return f"numpy.abs({self._print(expr.args[0])})"


        _PRINTER = _Printer
    return _PRINTER(names)


def safe_identifier(name: object) -> bool:
    """True for a name that may appear in generated source as an identifier: a plain ``str`` of
    ASCII letters, digits and ``_`` (starting with a letter, at most 64 characters), not a Python
    keyword and not one of the module's own names.  Non-ASCII identifiers are refused too:
    Python NFKC-normalises them, so two different names could become one variable."""
    return (type(name) is str and _SAFE_IDENT.fullmatch(name) is not None
            and not keyword.iskeyword(name) and name not in _RESERVED)


def _local_names(names: Sequence[str], prefix: str) -> list[str]:
    """Python-safe local variable names: the name itself when safe, else ``_<prefix><i>``."""
    return [n if safe_identifier(n) else f"_{prefix}{i}" for i, n in enumerate(names)]


def _plain(name: object) -> str:
    """An exact ``str`` copy (a ``str`` subclass could override ``__repr__``)."""
    return str.__str__(str(name))


# --------------------------------------------------------------------------- closed loop


@dataclass
class _ClosedLoop:
    """The symbolic pieces of ``f(x, sat(k(x)))``."""

    xs: list[sympy.Symbol]
    us: list[sympy.Symbol]             # the saturated inputs, as symbols in f
    raw: list[sympy.Symbol]            # the raw law values k_i(x)
    slope: list[sympy.Symbol]          # s_i = d sat / d k_i on the active branch
    law: list[sympy.Expr]              # k_i(x)
    bounds: list[tuple[float | None, float | None]]
    f: list[sympy.Expr]                # f(x, u), u symbolic
    values: dict[str, float]
    sym: dict[str, sympy.Symbol]


def _closed_loop(model) -> _ClosedLoop:
    names = list(model.state_names) + list(model.input_names)
    sym = make_symbols(names)
    values = model.parameter_values
    xs = [sym[n] for n in model.state_names]
    us = [sym[n] for n in model.input_names]
    raw = [sympy.Symbol(f"_raw_{u}", real=True) for u in model.input_names]
    slope = [sympy.Symbol(f"_slope_{u}", real=True) for u in model.input_names]
    law_map = dict(model.controller.law)
    law = [to_sympy(law_map[u], sym, values) for u in model.input_names]
    f = [to_sympy(e, sym, values) for _, e in model.dynamics]
    for (name, e), fs in zip(model.dynamics, f):
        _check_real(fs, f"dynamics.{name}", getattr(e, "span", None), model.origin, ModelError)
    for u, ks in zip(model.input_names, law):
        _check_real(ks, f"the control law of {u}", getattr(law_map[u], "span", None), model.origin, ModelError)
    bounds = [(u.lo, u.hi) for u in model.inputs]
    return _ClosedLoop(xs, us, raw, slope, law, bounds, f, values, sym)


def _sat_sym(k: sympy.Expr, lo: float | None, hi: float | None) -> sympy.Expr:
    out = k
    if lo is not None:
        out = sympy.Max(out, number(lo))
    if hi is not None:
        out = sympy.Min(out, number(hi))
    return out


def closed_loop_sympy(model) -> list[sympy.Expr]:
    """f_cl(x) = f(x, sat(k(x))) as sympy expressions in the state symbols (a reference)."""
    cl = _closed_loop(model)
    sub = {u: _sat_sym(k, lo, hi) for u, k, (lo, hi) in zip(cl.us, cl.law, cl.bounds)}
    return [fi.xreplace(sub) for fi in cl.f]


def _total_gradient(cl: _ClosedLoop, e: sympy.Expr) -> list[sympy.Expr]:
    """d/dx e(x, u) at u = sat(k(x)): ``e_x + e_u · S · k_x`` in symbols x, u, slope."""
    out = [sympy.diff(e, x) for x in cl.xs]
    for i, u in enumerate(cl.us):
        eu = sympy.diff(e, u)
        if eu == 0:
            continue
        lo, hi = cl.bounds[i]
        s = cl.slope[i] if (lo is not None or hi is not None) else sympy.Integer(1)
        for j, x in enumerate(cl.xs):
            kx = sympy.diff(cl.law[i], x)
            if kx != 0:
                out[j] = out[j] + eu * s * kx
    return out


# --------------------------------------------------------------------------- emission


class _Emitter:
    def __init__(self, model, cl: _ClosedLoop | None) -> None:
        self.model = model
        self.cl = cl
        self.state_locals = _local_names(model.state_names, "s")
        names: dict[sympy.Symbol, str] = {}
        if cl is not None:
            self.input_locals = _local_names(model.input_names, "u")
            names.update(zip(cl.xs, self.state_locals))
            names.update(zip(cl.us, self.input_locals))
            names.update((r, f"_r{i}") for i, r in enumerate(cl.raw))
            names.update((s, f"_d{i}") for i, s in enumerate(cl.slope))
        else:
            self.input_locals = []
            sym = make_symbols(model.state_names)
            names.update((sym[n], loc) for n, loc in zip(model.state_names, self.state_locals))
        self.h_sym = sympy.Symbol("h", real=True)
        names[self.h_sym] = "h"
        self.printer = _Printer(names)

    def p(self, e: sympy.Expr) -> str:
        return self.printer.doprint(e)

    def _unpack(self, used: set[sympy.Symbol], xs: Sequence[sympy.Symbol]) -> list[str]:
        n = len(self.model.state_names)
        lines = [
            "    X = numpy.asarray(X, dtype=numpy.float64)",
            f"    if X.ndim != 2 or X.shape[1] != {n}:",
            f"        raise ValueError(f'expected X of shape (N, {n}), got {{X.shape}}')",
        ]
        for j, (x, loc) in enumerate(zip(xs, self.state_locals)):
            if x in used:
                lines.append(f"    {loc} = X[:, {j}]")
        return lines

    def _controller_lines(self, used: set[sympy.Symbol], with_slope: bool, tmp) -> list[str]:
        """u = sat(k(x)) (and the slopes) for the inputs that ``used`` needs."""
        cl = self.cl
        if cl is None or not cl.us:
            return []
        need = [i for i, u in enumerate(cl.us) if u in used or (with_slope and cl.slope[i] in used)]
        if not need:
            return []
        sat = any(cl.bounds[i] != (None, None) for i in need)
        lines = ["    # controller: u = sat(k(x)), sat = clip to the input bounds" if sat
                 else "    # controller: u = k(x) (no input bounds)"]
        reps, reduced = sympy.cse([cl.law[i] for i in need], symbols=tmp, optimizations="basic")
        for s, e in reps:
            lines.append(f"    {self.p(s)} = {self.p(e)}")
        for i, e in zip(need, reduced):
            lo, hi = cl.bounds[i]
            u = self.input_locals[i]
            if lo is None and hi is None:
                lines.append(f"    {u} = {self.p(e)}")
                continue
            r = f"_r{i}"
            lines.append(f"    {r} = {self.p(e)}")
            lines.append(f"    {u} = numpy.clip({r}, {_bound(lo, '-numpy.inf')}, {_bound(hi, 'numpy.inf')})")
            if with_slope and cl.slope[i] in used:
                cond = " & ".join(c for c in (
                    f"({r} >= {float(lo)!r})" if lo is not None else "",
                    f"({r} <= {float(hi)!r})" if hi is not None else "") if c)
                lines.append(f"    _d{i} = ({cond}).astype(numpy.float64)  # unsaturated branch, kinks included")
        return lines

    def function(self, name: str, doc: str, outputs: list[tuple[str, sympy.Expr]], alloc: str,
                 *, arg: str = "X", with_slope: bool = False) -> str:
        """One batched function: unpack columns, controller, CSE'd body, scatter into ``out``."""
        tmp = sympy.numbered_symbols("_t")
        exprs = [e for _, e in outputs]
        reps, reduced = sympy.cse(exprs, symbols=tmp, optimizations="basic") if exprs else ([], [])
        used: set[sympy.Symbol] = set()
        for _, e in reps:
            used |= e.free_symbols
        for e in reduced:
            used |= e.free_symbols
        lines = [f"def {name}({arg}):", f'    """{doc}"""']
        if arg == "X":
            xs = self.cl.xs if self.cl is not None else [s for s in make_symbols(self.model.state_names).values()]
            ctrl = self._controller_lines(used, with_slope, tmp) if self.cl is not None else []
            # the law may need states that the body does not
            used_all = set(used)
            if self.cl is not None:
                for i, u in enumerate(self.cl.us):
                    if u in used or self.cl.slope[i] in used:
                        used_all |= self.cl.law[i].free_symbols
            lines += self._unpack(used_all, xs)
            inner = [c[4:] for c in ctrl]
        else:
            lines.append("    h = numpy.asarray(h, dtype=numpy.float64)")
            inner = []
        inner.append(f"out = {alloc}")
        inner += [f"{self.p(s)} = {self.p(e)}" for s, e in reps]
        inner += [f"{target} = {self.p(e)}" for (target, _), e in zip(outputs, reduced)]
        # singular points (∇‖x‖ at 0, a pole, a law's division) give inf/NaN by design and every
        # caller handles non-finite values: no floating-point warning reaches the user
        lines.append("    with numpy.errstate(all='ignore'):")
        lines += [f"        {b}" for b in inner]
        lines.append("    return out")
        return "\n".join(lines) + "\n"


def _bound(v: float | None, default: str) -> str:
    return default if v is None else repr(float(v))


# --------------------------------------------------------------------------- predicates


def _spec_predicates(spec: ir.Spec | None) -> list[tuple[str, ir.Pred, bool]]:
    """(name, predicate, generated?) for the named predicates in definition order, then every
    inline one in order of appearance in the formula, named p1, p2, ... (skipping used names)."""
    if spec is None:
        return []
    out: list[tuple[str, ir.Pred, bool]] = []
    taken = {n for n, _ in spec.predicates}
    seen: list[ir.Pred] = []
    for n, p in spec.predicates:
        out.append((n, p, False))
    k = 0
    for p in ir.predicates(spec.formula):
        if p.name is not None:
            if p.name not in {o[0] for o in out}:
                out.append((p.name, p, False))
            continue
        if p in seen:
            continue
        seen.append(p)
        k += 1
        while f"p{k}" in taken:
            k += 1
        taken.add(f"p{k}")
        out.append((f"p{k}", p, True))
    return out


def _check_names(e: ir.Expr, allowed: Iterable[str], what: str, source: str) -> None:
    allowed = set(allowed)
    stack = [e]
    while stack:
        node = stack.pop()
        if isinstance(node, ir.Var):
            if node.name not in allowed:
                raise SpecError(f"{what} uses '{node.name}', which is not a state, input or parameter of the model",
                                span=node.span, where=source, hint=did_you_mean(node.name, allowed))
        else:
            stack.extend(ir.expr_children(node))


def _check_real(e: sympy.Expr, what: str, span, source: str, error=SpecError) -> None:
    """A spec expression must be a real function of the state: sympy turns e.g.
    ``sqrt(-x^2 - 1)`` into ``I*sqrt(x^2 + 1)``, and numpy would drop the imaginary part."""
    bad = None
    if e.has(sympy.I) or any(a.is_number and a.is_real is False for a in e.atoms(sympy.Number)):
        bad = "it is complex (not real) wherever it is defined"
    elif e.has(sympy.zoo) or e.has(sympy.oo) or e.has(-sympy.oo) or e.has(sympy.nan):
        bad = "it is infinite or undefined everywhere"
    if bad:
        raise error(f"{what} is not a real-valued function: {bad}", span=span,
                        where=None if span is not None else source,
                        hint="check square roots, logarithms and fractional powers of "
                             "expressions that are never positive")


def closed_expression(e: ir.Expr, model) -> ir.Expr:
    """``e`` as a function of the states alone (parameters by value, inputs by their saturated
    control law), for interval arithmetic over state boxes."""
    return _closed_ir(e, model, model.parameter_values)


def _closed_ir(e: ir.Expr, model, values: dict[str, float]) -> ir.Expr:
    """``e`` over the states only: parameters replaced by their values and every input by its
    saturated law ``sat(k(x))``, by substitution in the IR (so no sympy rewrite can leave a
    function the IR lacks)."""
    inputs: dict[str, ir.Expr] = {}
    if model.kind == "yaml":
        law = dict(model.controller.law)
        for u in model.inputs:
            if u.name not in law:
                continue
            k = _subst_ir(law[u.name], values, {})
            if u.lo is not None:
                k = ir.Call("max", (k, ir.Num(float(u.lo))))
            if u.hi is not None:
                k = ir.Call("min", (k, ir.Num(float(u.hi))))
            inputs[u.name] = k
    return _subst_ir(e, values, inputs)


def _subst_ir(e: ir.Expr, values: dict[str, float], inputs: dict[str, ir.Expr]) -> ir.Expr:
    def one(n, kids):
        if isinstance(n, ir.Var):
            if n.name in inputs:
                return inputs[n.name]
            if n.name in values:
                return ir.Num(float(values[n.name]))
            return n
        return ir.rebuild(n, kids)

    return ir.fold_expr(e, one)


def _ir_or_none(e: sympy.Expr, names, notes: list[str], what: str) -> ir.Expr | None:
    try:
        return from_sympy(e, names)
    except NotRepresentable as exc:
        notes.append(f"{what} has no IR form ({exc})")
        return None


# --------------------------------------------------------------------------- entry point


def _stlc_version() -> str:
    try:
        from .._version import __version__

        return str(__version__)
    except ImportError:
        pass
    try:
        from importlib.metadata import version

        return version("stlc")
    except Exception:  # noqa: BLE001 - metadata absent in a bare checkout
        return "unknown"


def _function_ids(names: Sequence[str]) -> list[str]:
    """The suffix of each predicate's functions (``h_<id>``): the name when it is a safe
    identifier, else its index, made unique."""
    out: list[str] = []
    for i, n in enumerate(names):
        fid = n if safe_identifier(n) else str(i)
        while fid in out:
            fid = f"{fid}_{i}"
        out.append(fid)
    return out


def compile_kernels(model, spec: ir.Spec | None = None) -> Kernels:
    """Generate, compile and bundle the numpy kernels of ``model`` and the predicates, ``alpha``
    lines and initial constraints of ``spec`` (see the module docstring for the math)."""
    symbolic = model.kind == "yaml"
    cl = _closed_loop(model) if symbolic else None
    em = _Emitter(model, cl)
    n = model.n
    spec_src = spec.source if spec is not None else "<none>"
    notes: list[str] = []
    chunks: list[str] = []
    sym_names: dict[sympy.Symbol, str] = {}

    # symbols predicates may use: states, and (for YAML models) inputs through the law
    if cl is not None:
        ns = dict(cl.sym)
        xs = cl.xs
    else:
        ns = make_symbols(model.state_names)
        xs = [ns[s] for s in model.state_names]
    sym_names.update({v: k for k, v in ns.items()})
    allowed = list(model.state_names) + (list(model.input_names) if cl is not None else []) + [
        p for p, _ in model.parameters]
    values = model.parameter_values

    f_cl_expr = jac_expr = None
    saturation: list[SaturationSlope] = []
    if cl is not None:
        try:
            f_out = [(f"out[:, {i}]", fi) for i, fi in enumerate(cl.f)]
            chunks.append(em.function(
                "f_cl", f"Closed loop f_cl(X) = f(x, sat(k(x))): (N, {n}) -> (N, {n}).", f_out,
                f"numpy.empty((X.shape[0], {n}))"))
            jac = [_total_gradient(cl, fi) for fi in cl.f]
            j_out = [(f"out[:, {i}, {j}]", jac[i][j]) for i in range(n) for j in range(n) if jac[i][j] != 0]
            chunks.append(em.function(
                "jac_f_cl",
                f"Jacobian Df_cl(X)[k, i, j] = d f_cl_i / d x_j at X[k]: (N, {n}) -> (N, {n}, {n}).\n\n"
                "    Saturated inputs follow the active branch; at a kink the unsaturated side is used.\n    ",
                j_out, f"numpy.zeros((X.shape[0], {n}, {n}))", with_slope=True))
        except _NotReal:
            raise ModelError("the closed loop f(x, sat(k(x))) or its Jacobian is not real-valued: a "
                             "square root, logarithm or fractional power of an expression that is "
                             "never positive", where=model.origin) from None
        # IR forms for interval arithmetic elsewhere
        sat_sub: dict[sympy.Symbol, sympy.Expr] = {}
        slope_names: dict[sympy.Symbol, str] = {}
        taken = set(model.kinds())
        for i, (u, k, (lo, hi)) in enumerate(zip(cl.us, cl.law, cl.bounds)):
            sat_sub[u] = _sat_sym(k, lo, hi)
            if lo is not None or hi is not None:
                var = f"dsat_{u.name}"
                while var in taken:
                    var = "_" + var
                taken.add(var)
                slope_names[cl.slope[i]] = var
                law_ir = dict(model.controller.law)[u.name]
                saturation.append(SaturationSlope(var, u.name, lo, hi, law_ir))
        ir_names = dict(sym_names)
        ir_names.update(slope_names)
        f_cl_expr = tuple(_ir_or_none(fi.xreplace(sat_sub), ir_names, notes, "f_cl") for fi in cl.f)
        if any(e is None for e in f_cl_expr):
            f_cl_expr = None
        rows = []
        for i in range(n):
            row = tuple(_ir_or_none(jac[i][j].xreplace(sat_sub), ir_names, notes, f"Df_cl[{i}][{j}]")
                        for j in range(n))
            rows.append(row)
        jac_expr = None if any(e is None for r in rows for e in r) else tuple(rows)

    # predicates
    pred_meta = []
    spec_preds = _spec_predicates(spec)
    fids = _function_ids([pn for pn, _, _ in spec_preds])
    for k_pred, ((pname, pred, generated), fid) in enumerate(zip(spec_preds, fids)):
        what = f"predicate '{pname}'"
        _check_names(pred.expr, allowed, what, spec_src)
        h_s = to_sympy(pred.expr, ns, values)
        _check_real(h_s, f"predicate '{pname}'", pred.span, spec_src)
        if cl is not None:
            grad = _total_gradient(cl, h_s)
        else:
            grad = [sympy.diff(h_s, x) for x in xs]
        a = spec.alpha_for(pname) if (spec is not None and not generated) else None
        auto = isinstance(a, str)
        if a is None or auto:
            a_ir: ir.Expr = ir.Var("h")
        else:
            _check_names(a, ["h"] + [p for p, _ in model.parameters], f"alpha for '{pname}'", spec_src)
            a_ir = a
        a_s = to_sympy(a_ir, {"h": em.h_sym}, values)
        _check_real(a_s, f"the alpha of '{pname}'", getattr(a_ir, "span", None) or pred.span, spec_src)
        ref = f"PREDICATES[{k_pred}]"
        g_out = [(f"out[:, {j}]", g) for j, g in enumerate(grad) if g != 0]
        alpha_doc = f"Class-K function alpha(h) for {ref}" + (
            " (the linear default; the spec asked for 'auto')" if auto else
            " (the default alpha(h) = h)" if a is None else "") + "."
        try:
            chunks.append(em.function(
                f"h_{fid}", f"Predicate {ref}: h(X) (N,); the predicate holds where h >= 0.",
                [("out[:]", h_s)], "numpy.empty(X.shape[0])"))
            chunks.append(em.function(
                f"grad_h_{fid}", f"Gradient of h_{fid}: (N, {n}) -> (N, {n}).", g_out,
                f"numpy.zeros((X.shape[0], {n}))", with_slope=True))
            chunks.append(em.function(f"alpha_{fid}", alpha_doc, [("out[...]", a_s)],
                                      "numpy.empty(h.shape)", arg="h"))
        except _NotReal:
            raise SpecError(f"predicate '{pname}' is not a real-valued function: it is complex "
                            "(not real) wherever it is defined", span=pred.span,
                            hint="check square roots, logarithms and fractional powers of "
                                 "expressions that are never positive") from None
        h_ir = _closed_ir(pred.expr, model, values)
        g_ir = None
        if cl is None or not any(cl.slope[i] in g.free_symbols for g in grad for i in range(len(cl.us))):
            try:
                sub = {u: _sat_sym(k, lo, hi) for u, k, (lo, hi) in zip(cl.us, cl.law, cl.bounds)} if cl else {}
                g_ir = tuple(from_sympy(g.xreplace(sub), sym_names) for g in grad)
            except NotRepresentable as exc:
                notes.append(f"the gradient of {pname} has no IR form ({exc})")
        pred_meta.append((pname, pred, generated, fid, h_ir, g_ir, a_ir, auto))

    init_meta = []
    if spec is not None:
        for k, c in enumerate(spec.initial_constraints, start=1):
            _check_names(c.expr, allowed, f"initial constraint {k}", spec_src)
            g_s = to_sympy(c.expr, ns, values)
            _check_real(g_s, f"initial constraint {k}", c.span, spec_src)
            try:
                chunks.append(em.function(
                    f"initial_{k}", f"Initial-set constraint {k}: g(X) (N,); X0 requires g >= 0"
                    + (" (strictly)" if c.strict else "") + ".",
                    [("out[:]", g_s)], "numpy.empty(X.shape[0])"))
            except _NotReal:
                raise SpecError(f"initial constraint {k} is not a real-valued function", span=c.span,
                                hint="check square roots, logarithms and fractional powers") from None
            init_meta.append((f"initial_{k}", c))

    # no user text in the header (module docstring): the same model and predicates give the
    # same source, whatever the model, spec or file is called and wherever it lives
    header = _header(model, _stlc_version(), pred_meta, init_meta, cl is not None, em.state_locals)
    source = header + "\n\n" + "\n\n".join(chunks)
    digest = hashlib.sha256(source.encode("utf-8")).hexdigest()
    filename = f"<stlc-kernels {digest[:12]}>"
    namespace = _compile(source, filename)

    if cl is not None:
        f_cl = namespace["f_cl"]
        jac_f_cl = namespace["jac_f_cl"]
        jsrc = "symbolic"
    else:
        f_cl, jac_f_cl, jsrc = _python_kernels(model)
    preds = tuple(
        PredicateKernel(name=pn, pred=pr, generated=gen, h=namespace[f"h_{fid}"], grad_h=namespace[f"grad_h_{fid}"],
                        alpha=namespace[f"alpha_{fid}"], h_expr=h_ir, grad_h_expr=g_ir, alpha_expr=a_ir,
                        alpha_auto=auto)
        for pn, pr, gen, fid, h_ir, g_ir, a_ir, auto in pred_meta)
    inits = tuple(InitialKernel(nm, c, namespace[nm]) for nm, c in init_meta)
    return Kernels(
        model_name=model.name,
        state_names=tuple(model.state_names),
        f_cl=f_cl,
        jac_f_cl=jac_f_cl,
        predicates=preds,
        initial=inits,
        f_cl_expr=f_cl_expr,
        jac_f_cl_expr=jac_expr,
        saturation=tuple(saturation),
        jacobian_source=jsrc,
        source=source,
        sha256=digest,
        filename=filename,
        notes=tuple(notes),
    )


def _header(model, version, preds, inits, symbolic, state_locals) -> str:
    """The module docstring and data.  Only our own text, safe identifiers and ``repr()`` of
    plain strings (``STATES``, ``PREDICATES``) appear here; see the module docstring."""
    if not _SAFE_VERSION.fullmatch(version):
        version = "unknown"
    lines = [
        '"""Kernels generated by stlc; numpy only; do not edit (regenerate with `stlc compile`).',
        "",
        f"stlc version: {version}",
        "The columns of X are the states, in the order of STATES.",
        "",
        "Every function takes a batch X of shape (N, n) (alpha_* take h of any shape).",
    ]
    if symbolic:
        lines += ["  f_cl(X) -> (N, n), jac_f_cl(X) -> (N, n, n)"]
        if model.saturated:
            lines += [
                "Saturated inputs: u = clip(k(x), lo, hi); the Jacobian follows the active branch and",
                "takes the unsaturated side at a kink (lo <= k(x) <= hi counts as unsaturated).",
            ]
    else:
        lines += ["f_cl and its Jacobian come from the Python model and are not in this file."]
    for i, (_, _, gen, fid, *_rest) in enumerate(preds):
        lines.append(f"  predicate PREDICATES[{i}]{' (inline)' if gen else ''}: "
                     f"h_{fid}(X), grad_h_{fid}(X), alpha_{fid}(h)")
    for nm, _ in inits:
        lines.append(f"  initial constraint: {nm}(X)")
    lines.append('"""')
    lines.append("")
    lines.append("import numpy")
    lines.append("")
    lines.append(f"STATES = {tuple(_plain(s) for s in model.state_names)!r}")
    lines.append(f"PREDICATES = {tuple(_plain(p[0]) for p in preds)!r}")
    return "\n".join(lines)


_SAFE_VERSION = re.compile(r"[0-9A-Za-z.+_-]{1,40}")


def _compile(source: str, filename: str) -> dict[str, Any]:
    """Compile our generated module text and run it in a namespace holding only numpy."""
    try:
        code = compile(source, filename, "exec")
    except SyntaxError as exc:  # our printer produced bad Python: a bug, not a user error
        raise InternalError(f"generated kernel source does not compile: {exc}") from exc
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
    namespace: dict[str, Any] = {"numpy": np, "__name__": "stlc_kernels"}
    exec(code, namespace)  # noqa: S102 - our own generated code, see the module docstring
    return namespace


# --------------------------------------------------------------------------- Python models


def _python_kernels(model) -> tuple[ArrayFn, ArrayFn, str]:
    """The user's f_cl (and Jacobian), checked on every call: whatever the user's code raises
    (SystemExit included) or a wrong shape is a :class:`ModelError` naming the model, never an
    internal error and never an exit of stlc.  Non-finite values are returned as they are: the
    stages treat a trajectory through them as blown up."""
    obj = model.python
    user_f = obj.f_cl
    n = model.n
    origin = model.origin

    def call(fn, what, X, shape):
        try:
            Y = np.asarray(fn(X), dtype=np.float64)
        except BaseException as exc:  # noqa: BLE001 - user code
            if isinstance(exc, KeyboardInterrupt):
                raise
            raise ModelError(f"{what}: the Python model raised {type(exc).__name__}: {exc}",
                             where=f"{origin}: {what}",
                             hint=f"{what} must work on every batch of states in the domain") from None
        if Y.size != int(np.prod(shape)):
            raise ModelError(f"{what}: returned shape {Y.shape} for X of shape {X.shape}; expected {shape}",
                             where=f"{origin}: {what}", hint=f"{what} must be vectorised over the first axis")
        return Y.reshape(shape)

    def f_cl(X):
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != n:
            raise ValueError(f"expected X of shape (N, {n}), got {X.shape}")
        return call(user_f, "f_cl", X.copy(), X.shape)

    user_j = getattr(obj, "jacobian", None)
    if callable(user_j):
        def jac_f_cl(X):
            X = np.asarray(X, dtype=np.float64)
            return call(user_j, "jacobian", X.copy(), (X.shape[0], n, n))

        return f_cl, jac_f_cl, "user"
    return f_cl, finite_difference_jacobian(f_cl), "finite-difference"


def finite_difference_jacobian(f: ArrayFn) -> ArrayFn:
    """Central differences: ``J[:, :, j] = (f(X + h_j e_j) - f(X - h_j e_j)) / (2 h_j)``,
    with ``h_j = ε^(1/3) · max(1, |x_j|)`` per sample (truncation error O(h²) ≈ ε^(2/3))."""
    eps3 = np.finfo(np.float64).eps ** (1.0 / 3.0)

    def jac(X):
        X = np.asarray(X, dtype=np.float64)
        N, n = X.shape
        out = np.empty((N, n, n))
        for j in range(n):
            h = eps3 * np.maximum(1.0, np.abs(X[:, j]))
            Xp = X.copy()
            Xm = X.copy()
            Xp[:, j] += h
            Xm[:, j] -= h
            out[:, :, j] = (f(Xp) - f(Xm)) / (Xp[:, j] - Xm[:, j])[:, None]  # the exact 2h
        return out

    return jac


# --------------------------------------------------------------------------- the cache record
#
# A :class:`Kernels` holds compiled callables, which neither pickle nor travel.  What it needs
# sympy for is the generated source and a few IR forms (the closed loop, its Jacobian and the
# predicates' gradients); everything else is read from the model and the spec again, cheaply and
# with the current file's spans.  :func:`kernels_record` keeps the former as JSON data and
# :func:`kernels_from_record` rebuilds the bundle from it by compiling the source as
# :func:`compile_kernels` does (:func:`_compile`: a namespace holding only numpy).

RECORD_FORMAT = 1


def kernel_inputs(model, spec: ir.Spec | None) -> dict[str, Any]:
    """Everything :func:`compile_kernels` reads from ``model`` and ``spec``, as plain data (the
    cache key of the kernels; never a file name).  Two (model, spec) pairs with equal inputs get
    equal kernels."""
    from ..spec.printer import print_expr

    def ex(e):
        # an alpha may be the word "auto": tagged, so that it never equals a printed expression
        return None if e is None else ["word", e] if isinstance(e, str) else print_expr(e)

    out: dict[str, Any] = {
        "kind": model.kind,
        "states": list(model.state_names),
        "parameters": [[p, float(v)] for p, v in model.parameters],
    }
    if model.kind == "yaml":
        out["inputs"] = [[u.name, u.lo, u.hi] for u in model.inputs]
        out["dynamics"] = [[nm, ex(e)] for nm, e in model.dynamics]
        out["law"] = [[nm, ex(e)] for nm, e in model.controller.law]
    preds = []
    for name, pred, generated in _spec_predicates(spec):
        a = spec.alpha_for(name) if (spec is not None and not generated) else None
        preds.append([name, ex(pred.expr), bool(pred.strict), bool(generated), ex(a)])
    out["predicates"] = preds
    out["initial"] = [[ex(c.expr), bool(c.strict)] for c in (spec.initial_constraints if spec else ())]
    return out


def kernels_record(K: Kernels) -> dict[str, Any]:
    """The JSON data :func:`kernels_from_record` rebuilds ``K`` from (see above)."""
    return {
        "format": RECORD_FORMAT,
        "source": K.source,
        "sha256": K.sha256,
        "jacobian_source": K.jacobian_source,
        "f_cl_expr": None if K.f_cl_expr is None else [expr_to_json(e) for e in K.f_cl_expr],
        "jac_f_cl_expr": None if K.jac_f_cl_expr is None else
        [[expr_to_json(e) for e in row] for row in K.jac_f_cl_expr],
        "saturation": [s.var for s in K.saturation],
        "predicates": [[p.name, None if p.grad_h_expr is None else [expr_to_json(g) for g in p.grad_h_expr]]
                       for p in K.predicates],
        "initial": [k.name for k in K.initial],
        "notes": list(K.notes),
    }


class StaleRecord(Exception):
    """A cached kernel record that does not fit the model and spec it is asked to serve."""


def kernels_from_record(rec: dict[str, Any], model, spec: ir.Spec | None) -> Kernels:
    """The :class:`Kernels` of :func:`compile_kernels(model, spec) <compile_kernels>` rebuilt
    from its :func:`kernels_record` without sympy: the source is checked against its SHA-256 and
    compiled in a namespace holding only numpy (:func:`_compile`); the IR forms come from the
    record, the predicates, α and initial constraints from ``spec`` and the saturation laws from
    ``model``.  :class:`StaleRecord` if the record does not fit (the caller compiles instead)."""
    try:
        if rec.get("format") != RECORD_FORMAT:
            raise StaleRecord("record format")
        source = rec["source"]
        digest = hashlib.sha256(source.encode("utf-8")).hexdigest()
        if digest != rec["sha256"]:
            raise StaleRecord("the source does not match its sha256")
        symbolic = model.kind == "yaml"
        values = model.parameter_values
        spec_preds = _spec_predicates(spec)
        fids = _function_ids([pn for pn, _, _ in spec_preds])
        if [p[0] for p in rec["predicates"]] != [pn for pn, _, _ in spec_preds]:
            raise StaleRecord("the predicates differ")
        inits = list(spec.initial_constraints) if spec is not None else []
        if rec["initial"] != [f"initial_{k}" for k in range(1, len(inits) + 1)]:
            raise StaleRecord("the initial constraints differ")
        filename = f"<stlc-kernels {digest[:12]}>"
        namespace = _compile(source, filename)
        saturation: list[SaturationSlope] = []
        if symbolic:
            f_cl, jac_f_cl, jsrc = namespace["f_cl"], namespace["jac_f_cl"], "symbolic"
            law = dict(model.controller.law)
            sat_inputs = [u for u in model.inputs if u.lo is not None or u.hi is not None]
            if len(sat_inputs) != len(rec["saturation"]):
                raise StaleRecord("the saturated inputs differ")
            saturation = [SaturationSlope(var, u.name, u.lo, u.hi, law[u.name])
                          for var, u in zip(rec["saturation"], sat_inputs)]
        else:
            f_cl, jac_f_cl, jsrc = _python_kernels(model)
        preds = []
        for (pname, pred, generated), fid, (_, g_rec) in zip(spec_preds, fids, rec["predicates"]):
            a = spec.alpha_for(pname) if (spec is not None and not generated) else None
            auto = isinstance(a, str)
            a_ir = ir.Var("h") if (a is None or auto) else a
            preds.append(PredicateKernel(
                name=pname, pred=pred, generated=generated, h=namespace[f"h_{fid}"],
                grad_h=namespace[f"grad_h_{fid}"], alpha=namespace[f"alpha_{fid}"],
                h_expr=_closed_ir(pred.expr, model, values),
                grad_h_expr=None if g_rec is None else tuple(expr_from_json(g) for g in g_rec),
                alpha_expr=a_ir, alpha_auto=auto))
        initial = tuple(InitialKernel(nm, c, namespace[nm]) for nm, c in zip(rec["initial"], inits))

        def exprs(x):
            return None if x is None else tuple(expr_from_json(e) for e in x)

        jac = rec["jac_f_cl_expr"]
        return Kernels(
            model_name=model.name, state_names=tuple(model.state_names), f_cl=f_cl, jac_f_cl=jac_f_cl,
            predicates=tuple(preds), initial=initial, f_cl_expr=exprs(rec["f_cl_expr"]),
            jac_f_cl_expr=None if jac is None else tuple(exprs(row) for row in jac),
            saturation=tuple(saturation), jacobian_source=jsrc,
            source=source, sha256=digest, filename=filename, notes=tuple(rec["notes"]))
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise StaleRecord(f"malformed record ({type(exc).__name__}: {exc})") from None


def expr_to_json(e: ir.Expr) -> Any:
    """An IR expression as nested lists (spans dropped): ``["n", value]``, ``["v", name]``,
    ``["-", arg]``, ``["b", op, left, right]``, ``["c", fn, [args]]``; numbers as
    :meth:`float.hex` strings, exact.  Explicit stack (expressions may be thousands deep)."""
    def one(n, kids):
        if isinstance(n, ir.Num):
            return ["n", float(n.value).hex()]
        if isinstance(n, ir.Var):
            return ["v", n.name]
        if isinstance(n, ir.Neg):
            return ["-", kids[0]]
        if isinstance(n, ir.BinOp):
            return ["b", n.op, kids[0], kids[1]]
        if isinstance(n, ir.Call):
            return ["c", n.fn, list(kids)]
        raise TypeError(f"not an IR expression: {type(n).__name__}")

    return ir.fold_expr(e, one)


def expr_from_json(data: Any) -> ir.Expr:
    """The inverse of :func:`expr_to_json` (a :class:`ValueError` on anything else)."""
    out: list[ir.Expr] = []
    stack: list[tuple[Any, bool]] = [(data, False)]
    while stack:
        node, done = stack.pop()
        if not isinstance(node, list) or not node or not isinstance(node[0], str):
            raise ValueError("not an encoded IR expression")
        tag = node[0]
        kids = {"-": node[1:2], "b": node[2:4], "c": node[2] if len(node) == 3 else None}.get(tag, [])
        if tag == "c" and not isinstance(kids, list):
            raise ValueError("bad call node")
        if not done and kids:
            stack.append((node, True))
            stack.extend((k, False) for k in reversed(kids))
            continue
        if tag == "n" and len(node) == 2:
            out.append(ir.Num(float.fromhex(node[1])))
        elif tag == "v" and len(node) == 2 and isinstance(node[1], str):
            out.append(ir.Var(node[1]))
        elif tag == "-" and len(node) == 2:
            out.append(ir.Neg(out.pop()))
        elif tag == "b" and len(node) == 4 and node[1] in ir.BINOPS:
            r, l_ = out.pop(), out.pop()
            out.append(ir.BinOp(node[1], l_, r))
        elif tag == "c" and len(node) == 3 and isinstance(node[1], str):
            args = tuple(out[len(out) - len(kids):]) if kids else ()
            del out[len(out) - len(kids):]
            out.append(ir.Call(node[1], args))
        else:
            raise ValueError(f"bad IR node {tag!r}")
    if len(out) != 1:
        raise ValueError("not one IR expression")
    return out[0]
