"""Model files (YAML) → :class:`Model`, with errors that name the file, the key path and the column.

A model file describes the closed loop ``ẋ = f(x, sat(k(x)))``::

    name: segway
    description: ...
    source: the paper or book the equations come from
    states:     [{name: x, min: -1, max: 1, unit: m}, ...]   # the domain X, one box per state
    inputs:     [{name: u, min: -20, max: 20, unit: N}]      # optional bounds saturate the controller
    parameters: {g: 9.81}                                # usable in every expression
    dynamics:   {x: "v", v: "...", ...}                  # one expression per state
    controller: {type: lqr, Q: [...], R: [...], equilibrium: {...}}
             or {type: linear, K: [[...]], equilibrium: {...}}
             or {type: pd, position: [...], velocity: [...], Kp: [...], Kd: [...], equilibrium: {...}}
             or {type: expression, <input>: "<expression in states and parameters>", ...}
    disturbance: {matrix: [[0], [1]], norm: 2}           # optional: ẋ = f_cl(x) + B_d d, ‖d‖_p ≤ δ

``docs/models.md`` documents every key; ``stlc/schema/model-1.json`` is its JSON Schema.

Loading never runs code: the text is read by :func:`stlc.model.yaml_safe.load` (PyYAML's safe
loader behind checks of size, depth, aliases, long numbers and duplicate keys, with node
positions collected without expanding aliases), and every expression is parsed by the spec
grammar (:func:`stlc.spec.parse_expression`) into the IR.
"""

from __future__ import annotations

import keyword
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import ModelError, Span, SpecError, did_you_mean
from ..numerics.channel import MAX_INPUTS, Channel, identity_channel
from ..spec import ir
from .memo import memo

TOP_KEYS = ("name", "description", "source", "states", "inputs", "parameters", "dynamics", "controller",
            "disturbance")
DISTURBANCE_KEYS = ("matrix", "norm")
STATE_KEYS = ("name", "min", "max", "unit")
INPUT_KEYS = ("name", "min", "max", "unit")
CONTROLLER_TYPES = ("lqr", "linear", "pd", "expression")
PD_KEYS = ("type", "position", "velocity", "Kp", "Kd", "equilibrium")
#: a unit is free text for labels (``rad``, ``m/s``, ``N m``): one short line, no control characters
UNIT_MAX_LEN = 32
_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_NUMBER_RE = re.compile(r"^[+-]?([0-9]+(\.[0-9]*)?|\.[0-9]+)([eE][+-]?[0-9]+)?$")   # ASCII digits only
#: names an expression may not use for a state/input/parameter
#: the spec language's unary formula words: a state called `F` could not start a predicate
#: (`predicate p = F >= 0` is a syntax error); `and`, `or`, `not` are Python keywords, refused as
#: well.  `U`, `until` and `implies` are binary operators, which the parser tells from names by
#: position, so they stay usable (an input called `U` is common).
SPEC_WORDS = frozenset({"G", "F", "always", "eventually", "true", "false"})
RESERVED = frozenset(ir.FUNCTIONS) | frozenset(ir.CONSTANTS) | {"h", "t"} | SPEC_WORDS
#: tolerance for "f(x_eq, u_eq) = 0"
EQUILIBRIUM_TOL = 1e-8


# --------------------------------------------------------------------------- the model


@dataclass(frozen=True, slots=True)
class State:
    """One state, its domain interval ``[lo, hi]`` and its unit (free text such as ``rad/s``,
    or None when the model does not say)."""

    name: str
    lo: float
    hi: float
    unit: str | None = None


@dataclass(frozen=True, slots=True)
class Input:
    """One input; ``lo``/``hi`` (either may be None) saturate the controller's output;
    ``unit`` is free text (``N``, ``V``) or None."""

    name: str
    lo: float | None = None
    hi: float | None = None
    unit: str | None = None

    @property
    def saturated(self) -> bool:
        return self.lo is not None or self.hi is not None


Matrix = tuple[tuple[float, ...], ...]


def _mat(a: np.ndarray | None) -> Matrix | None:
    if a is None:
        return None
    return tuple(tuple(float(v) for v in row) for row in np.atleast_2d(a))


@dataclass(frozen=True, slots=True)
class Controller:
    """The feedback law and what was learned from linearising the closed loop.

    ``type`` is ``lqr``, ``linear``, ``pd``, ``expression``, ``none`` (autonomous) or ``python``.
    A ``pd`` controller keeps its ``position``/``velocity`` states and gains ``Kp``/``Kd``;
    its ``K`` is the equivalent full gain (``K[:, p_j] = Kp[:, j]``, ``K[:, v_j] = Kd[:, j]``).
    ``law`` is the unsaturated ``u_i = k_i(x)`` per input (IR in states and parameters).
    ``A``/``B`` linearise the open loop at the equilibrium, ``A_cl`` the unsaturated closed
    loop; ``eigenvalues`` are those of ``A_cl``; ``P`` is the Riccati matrix (``P_kind ==
    "riccati"``) or a Lyapunov matrix with ``A_clᵀP + PA_cl = -I`` (``"lyapunov"``), or None.
    """

    type: str
    law: tuple[tuple[str, ir.Expr], ...] = ()
    K: Matrix | None = None
    Q: Matrix | None = None
    R: Matrix | None = None
    equilibrium: tuple[tuple[str, float], ...] | None = None
    A: Matrix | None = None
    B: Matrix | None = None
    A_cl: Matrix | None = None
    eigenvalues: tuple[complex, ...] | None = None
    P: Matrix | None = None
    P_kind: str | None = None
    note: str = ""
    position: tuple[str, ...] = ()
    velocity: tuple[str, ...] = ()
    Kp: Matrix | None = None
    Kd: Matrix | None = None

    def matrix(self, name: str) -> np.ndarray | None:
        """One of K, Q, R, A, B, A_cl, P, Kp, Kd as a float array (None when absent)."""
        m = getattr(self, name)
        return None if m is None else np.array(m, dtype=float)


@dataclass(frozen=True)
class Model:
    """A closed-loop model ``ẋ = f_cl(x)`` on the box domain ``X = Π [lo_i, hi_i]``.

    ``kind`` is ``"yaml"`` (symbolic dynamics and controller) or ``"python"`` (a user object
    with a vectorised ``f_cl`` and maybe a ``jacobian``).  ``jacobian_source`` says where later
    stages get ``Df_cl``: ``"symbolic"``, ``"user"`` or ``"finite-difference"``.
    ``origin`` is where the model came from (``builtin:segway``, a path, ``file.py:NAME``,
    ``entry-point:NAME``).
    """

    name: str
    description: str
    source: str
    origin: str
    states: tuple[State, ...]
    inputs: tuple[Input, ...] = ()
    parameters: tuple[tuple[str, float], ...] = ()
    dynamics: tuple[tuple[str, ir.Expr], ...] = ()
    controller: Controller = field(default_factory=lambda: Controller("none"))
    kind: str = "yaml"
    jacobian_source: str = "symbolic"
    python: Any = field(default=None, compare=False, repr=False)
    #: the declared disturbance channel B_d (None: the paper's, d enters every state, 2-norm)
    disturbance: Channel | None = None

    @property
    def channel(self) -> Channel:
        """The disturbance channel: the declared one, or the identity with the 2-norm."""
        return self.disturbance if self.disturbance is not None else identity_channel(self.n)

    @property
    def n(self) -> int:
        return len(self.states)

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.states)

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(u.name for u in self.inputs)

    @property
    def parameter_values(self) -> dict[str, float]:
        return dict(self.parameters)

    @property
    def lo(self) -> np.ndarray:
        return np.array([s.lo for s in self.states], dtype=float)

    @property
    def hi(self) -> np.ndarray:
        return np.array([s.hi for s in self.states], dtype=float)

    @property
    def saturated(self) -> bool:
        return any(u.saturated for u in self.inputs)

    def kinds(self) -> dict[str, str]:
        """name → kind for every name an expression over this model may use."""
        out = {s.name: "state" for s in self.states}
        out.update({u.name: "input" for u in self.inputs})
        out.update({p: "parameter" for p, _ in self.parameters})
        return out

    def signature(self):
        """A :class:`stlc.spec.Signature` for parsing specs against this model."""
        from ..spec import Signature

        return Signature(self.kinds())


# --------------------------------------------------------------------------- locations


KeyPath = tuple[Any, ...]


def format_path(path: KeyPath) -> str:
    """``('states', 2, 'min')`` → ``states[2].min``."""
    out = ""
    for p in path:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + str(p)
    return out or "<top>"


class _Marks:
    """Positions of YAML nodes by key path, collected by :func:`stlc.model.yaml_safe.load` from
    the node graph without expanding aliases and without constructing objects."""

    def __init__(self, pos: dict | None = None, key_pos: dict | None = None) -> None:
        self.pos: dict[KeyPath, tuple[int, int, str | None]] = pos or {}
        self.key_pos: dict[KeyPath, tuple[int, int]] = key_pos or {}

    def span(self, path: KeyPath, source: str, text: str) -> Span | None:
        p = self.pos.get(path) or self.key_pos.get(path)
        if p is None:
            return None
        return Span(p[0], p[1], source=source, text=text)


class _Ctx:
    def __init__(self, source: str, text: str, marks: _Marks | None = None) -> None:
        self.source = source
        self.text = text
        self.marks = marks or _Marks()

    def error(self, path: KeyPath, message: str, hint: str | None = None, *, at_key: bool = False) -> ModelError:
        kp = format_path(path)
        span = None
        if at_key and path in self.marks.key_pos:
            line, col = self.marks.key_pos[path]
            span = Span(line, col, source=self.source, text=self.text)
        if span is None:
            # the deepest ancestor we have a position for
            for k in range(len(path), -1, -1):
                span = self.marks.span(path[:k], self.source, self.text)
                if span is not None:
                    break
        return ModelError(f"{kp}: {message}", span=span, hint=hint, where=f"{self.source}: {kp}")

    def expr_origin(self, path: KeyPath) -> tuple[int, int]:
        """1-based line and column where the expression text at ``path`` starts."""
        p = self.marks.pos.get(path)
        if p is None:
            return 1, 1
        line, col, style = p
        if style in ('"', "'"):
            return line, col + 1
        if style in ("|", ">"):
            return line + 1, 1
        return line, col


# --------------------------------------------------------------------------- value checks


def _number(ctx: _Ctx, path: KeyPath, v: Any, what: str = "a number") -> float:
    if isinstance(v, bool) or v is None:
        raise ctx.error(path, f"expected {what}, got {_show(v)}")
    if isinstance(v, (int, float)):
        x = float(v)
    elif isinstance(v, str) and _NUMBER_RE.match(v.strip()):
        x = float(v)  # PyYAML reads 1e-3 (no dot) as a string; accept plain numerals
    else:
        raise ctx.error(path, f"expected {what}, got {_show(v)}",
                        hint="write a plain number such as 1.5 or -0.4")
    if not math.isfinite(x):
        raise ctx.error(path, f"expected a finite number, got {_show(v)}")
    return x


def _show(v: Any) -> str:
    if isinstance(v, str):
        return repr(v if len(v) < 60 else v[:57] + "...")
    if isinstance(v, (list, tuple)):
        return "a list"
    if isinstance(v, dict):
        return "a mapping"
    if v is None:
        return "nothing (null)"
    return repr(v)


def _unit(ctx: _Ctx, path: KeyPath, v: Any) -> str | None:
    """An optional unit: None when absent, else a short single-line string (free text)."""
    if v is None:
        return None
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        raise ctx.error(path, f"expected a unit such as 'm' or 'rad/s', got the number {_show(v)}",
                        hint="a unit is text; quote it if YAML reads it as a number: unit: \"1\"")
    u = _string(ctx, path, v).strip()
    if not u:
        raise ctx.error(path, "the unit is empty", hint="write e.g. 'unit: rad', or leave the key out")
    if not unit_ok(u):
        raise ctx.error(path, f"a unit is one short line of text (at most {UNIT_MAX_LEN} characters)",
                        hint="write e.g. 'unit: m/s' or 'unit: N m'")
    return u


def unit_ok(u: str) -> bool:
    """A unit label is 1..UNIT_MAX_LEN characters of one line, without control characters."""
    return 0 < len(u) <= UNIT_MAX_LEN and not any(ord(c) < 32 or ord(c) == 127 for c in u)


def _mapping(ctx: _Ctx, path: KeyPath, v: Any) -> Mapping:
    if not isinstance(v, dict):
        raise ctx.error(path, f"expected a mapping (key: value), got {_show(v)}")
    return v


def _list(ctx: _Ctx, path: KeyPath, v: Any) -> list:
    if not isinstance(v, list):
        raise ctx.error(path, f"expected a list, got {_show(v)}")
    return v


def _string(ctx: _Ctx, path: KeyPath, v: Any) -> str:
    if not isinstance(v, str):
        raise ctx.error(path, f"expected a string, got {_show(v)}")
    return v


def _check_keys(ctx: _Ctx, path: KeyPath, m: Mapping, allowed: Sequence[str], what: str) -> None:
    for k in m:
        if not isinstance(k, str) or k not in allowed:
            raise ctx.error(path + (str(k),), f"unknown key '{k}' in {what}",
                            hint=did_you_mean(str(k), allowed, what="keys"), at_key=True)


def _name(ctx: _Ctx, path: KeyPath, v: Any, taken: Mapping[str, str]) -> str:
    n = _string(ctx, path, v)
    if not _NAME_RE.match(n):
        raise ctx.error(path, f"'{n}' is not a valid name",
                        hint="names are letters, digits and underscores, not starting with a digit")
    if n in RESERVED or keyword.iskeyword(n):
        raise ctx.error(path, f"'{n}' is reserved and cannot name a {path[0][:-1] if path else 'value'}",
                        hint="reserved: " + ", ".join(sorted(RESERVED)))
    if n in taken:
        raise ctx.error(path, f"'{n}' is already used as a {taken[n]} name")
    return n


def _expression(ctx: _Ctx, path: KeyPath, v: Any, names: Sequence[str]) -> ir.Expr:
    """Parse the expression at ``path`` with the spec grammar; errors carry file/line/column."""
    if isinstance(v, bool) or v is None:
        raise ctx.error(path, f"expected an expression, got {_show(v)}")
    if isinstance(v, (int, float)):
        if not math.isfinite(float(v)):
            raise ctx.error(path, "expected a finite number")
        return ir.Num(float(v))
    if not isinstance(v, str):
        raise ctx.error(path, f"expected an expression (a string), got {_show(v)}")
    if not v.strip():
        raise ctx.error(path, "the expression is empty")
    from ..spec import parse_expression

    line, col = ctx.expr_origin(path)
    try:
        return parse_expression(v, names=list(names), source=ctx.source, line=line, column=col)
    except SpecError as exc:
        span = exc.span.with_source(ctx.source, ctx.text) if exc.span is not None else None
        raise ModelError(f"{format_path(path)}: {exc.message}", span=span, hint=exc.hint,
                         where=f"{ctx.source}: {format_path(path)}") from None


def _entry(ctx: _Ctx, path: KeyPath, v: Any, params: Mapping[str, float] | None) -> float:
    """A gain or weight: a number, or (with ``params``) the name of a model parameter, which
    stands for its value (``Q: [q, 1]`` with ``parameters: {q: 10}``), so that a sweep over the
    parameter (``stlc sweep --param q=...``) sweeps the weight."""
    if params is None:
        return _number(ctx, path, v)
    if isinstance(v, str) and _NAME_RE.match(v.strip()):
        name = v.strip()
        if name in params:
            return float(params[name])
        raise ctx.error(path, f"'{name}' is not a parameter of the model",
                        hint=did_you_mean(name, params, what="parameters")
                        + "; a gain or weight is a number or the name of a parameter "
                          "(e.g. parameters: {q: 10} and Q: [q, 1])")
    if isinstance(v, bool):
        raise ctx.error(path, f"expected a number or the name of a parameter, got {_show(v)}",
                        hint="YAML 1.1 reads on, off, yes, no, true and false as booleans: rename the parameter")
    if isinstance(v, str) and not _NUMBER_RE.match(v.strip()):
        raise ctx.error(path, f"expected a number or the name of a parameter, got {_show(v)}",
                        hint="an entry is a plain number or one parameter's name; for a derived value, "
                             "declare it as a parameter of its own")
    return _number(ctx, path, v, "a number or the name of a parameter")


def _matrix(ctx: _Ctx, path: KeyPath, v: Any, rows: int, cols: int, *, diag_ok: bool,
            params: Mapping[str, float] | None = None) -> np.ndarray:
    """A rows×cols matrix from a full nested list, or a diagonal list / scalar when ``diag_ok``.
    With ``params``, an entry may name a parameter (:func:`_entry`)."""
    if diag_ok and not isinstance(v, list):
        if rows != cols:
            raise ctx.error(path, f"expected a {rows}×{cols} matrix")
        return _entry(ctx, path, v, params) * np.eye(rows)
    lst = _list(ctx, path, v)
    if diag_ok and all(not isinstance(r, list) for r in lst):
        if rows != cols or len(lst) != rows:
            raise ctx.error(path, f"expected {rows} diagonal entries (one per "
                            f"{'state' if path[-1] == 'Q' else 'input'}), got {len(lst)}")
        return np.diag([_entry(ctx, path + (i,), r, params) for i, r in enumerate(lst)])
    if len(lst) != rows:
        raise ctx.error(path, f"expected {rows} rows, got {len(lst)}")
    out = np.zeros((rows, cols))
    for i, r in enumerate(lst):
        row = _list(ctx, path + (i,), r)
        if len(row) != cols:
            raise ctx.error(path + (i,), f"expected {cols} columns, got {len(row)}")
        for j, x in enumerate(row):
            out[i, j] = _entry(ctx, path + (i, j), x, params)
    return out


# --------------------------------------------------------------------------- loading


def load_yaml_model(path: str | Path, *, origin: str | None = None, text: str | None = None,
                    parameters: Mapping[str, float] | None = None) -> Model:
    """Read and validate a YAML model file.  Every problem is a :class:`ModelError`.
    ``parameters`` replace values of the file's parameters (see :func:`model_from_text`)."""
    source = str(path)
    if text is None:
        from .yaml_safe import MAX_BYTES

        p = Path(path)
        try:
            if p.exists() and not p.is_file():
                raise ModelError(f"'{source}' is not a regular file", where=source,
                                 hint="give the path of a .yaml model file")
            size = p.stat().st_size
        except FileNotFoundError:
            raise ModelError(f"model file '{source}' does not exist", where=source) from None
        except OSError as exc:
            raise ModelError(f"cannot read model file '{source}': {exc.strerror}", where=source) from None
        if size > MAX_BYTES:
            raise ModelError(f"the model file has {size:,} bytes; a model file may have at most "
                             f"{MAX_BYTES:,}", where=source, hint="is this really a model file?")
        try:
            text = p.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ModelError(f"model file '{source}' does not exist", where=source) from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ModelError(f"cannot read model file '{source}': {exc}", where=source) from None
    return model_from_text(text, source=source, origin=origin or source, parameters=parameters)


def model_from_text(text: str, *, source: str = "<string>", origin: str | None = None,
                    parameters: Mapping[str, float] | None = None) -> Model:
    """Validate the YAML text of a model (see the module docstring for the schema).

    ``parameters`` (name → finite number) replace the values the file gives its parameters
    before anything is built from them, dynamics and controller alike (the LQR gain of
    ``Q: [q, 1]`` is solved for the new ``q``): one point of ``stlc sweep``.  Each name must
    be a parameter of the file."""
    from . import yaml_safe

    try:
        loaded = yaml_safe.load(text)
    except yaml_safe.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        span = Span(mark.line + 1, mark.column + 1, source=source, text=text) if mark else None
        raise ModelError(f"invalid YAML: {problem}", span=span, where=source,
                         hint="check indentation and quoting; expressions containing ':' or '#' need quotes") from None
    except yaml_safe.YamlInputError as exc:
        span = Span(exc.line, exc.column, source=source, text=text) if exc.line else None
        raise ModelError(exc.message, span=span, where=source, hint=exc.hint) from None
    data = loaded.data
    ctx = _Ctx(source, text, _Marks(loaded.pos, loaded.key_pos))
    if not isinstance(data, dict):
        raise ctx.error((), f"a model file is a mapping with keys {', '.join(TOP_KEYS)}; got {_show(data)}")
    _check_keys(ctx, (), data, TOP_KEYS, "a model file")
    for req in ("name", "states", "dynamics"):
        if req not in data:
            raise ctx.error((req,), f"missing required key '{req}'")

    name = _string(ctx, ("name",), data["name"]).strip()
    if not name:
        raise ctx.error(("name",), "the model name is empty")
    description = _string(ctx, ("description",), data.get("description", "") or "")
    src = _string(ctx, ("source",), data.get("source", "") or "")

    taken: dict[str, str] = {}
    # states
    states: list[State] = []
    raw_states = _list(ctx, ("states",), data["states"])
    if not raw_states:
        raise ctx.error(("states",), "a model needs at least one state")
    for i, s in enumerate(raw_states):
        p = ("states", i)
        s = _mapping(ctx, p, s)
        _check_keys(ctx, p, s, STATE_KEYS, "a state")
        for req in ("name", "min", "max"):
            if req not in s:
                raise ctx.error(p + (req,), f"missing required key '{req}'",
                                hint="each state is {name: ..., min: ..., max: ...}: the domain X is a box")
        n = _name(ctx, p + ("name",), s["name"], taken)
        lo = _number(ctx, p + ("min",), s["min"])
        hi = _number(ctx, p + ("max",), s["max"])
        if not lo < hi:
            raise ctx.error(p + ("max",), f"min ({lo:g}) must be smaller than max ({hi:g}) for state '{n}'")
        taken[n] = "state"
        states.append(State(n, lo, hi, _unit(ctx, p + ("unit",), s.get("unit"))))

    # inputs
    inputs: list[Input] = []
    raw_inputs = data.get("inputs", None) or []
    for i, u in enumerate(_list(ctx, ("inputs",), raw_inputs)):
        p = ("inputs", i)
        u = _mapping(ctx, p, u)
        _check_keys(ctx, p, u, INPUT_KEYS, "an input")
        if "name" not in u:
            raise ctx.error(p + ("name",), "missing required key 'name'")
        n = _name(ctx, p + ("name",), u["name"], taken)
        lo = _number(ctx, p + ("min",), u["min"]) if u.get("min") is not None else None
        hi = _number(ctx, p + ("max",), u["max"]) if u.get("max") is not None else None
        if lo is not None and hi is not None and not lo < hi:
            raise ctx.error(p + ("max",), f"min ({lo:g}) must be smaller than max ({hi:g}) for input '{n}'")
        taken[n] = "input"
        inputs.append(Input(n, lo, hi, _unit(ctx, p + ("unit",), u.get("unit"))))

    # parameters
    params: list[tuple[str, float]] = []
    raw_params = data.get("parameters", None) or {}
    for k, v in _mapping(ctx, ("parameters",), raw_params).items():
        p = ("parameters", str(k))
        n = _name(ctx, p, k, taken) if isinstance(k, str) else _name(ctx, p, str(k), taken)
        params.append((n, _number(ctx, p, v)))
        taken[n] = "parameter"
    if parameters:
        declared = [n for n, _ in params]
        for k, v in parameters.items():
            if k not in declared:
                raise ctx.error(("parameters",), f"'{k}' is not a parameter of model '{name}'",
                                hint=did_you_mean(str(k), declared, what="parameters"))
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
                raise ctx.error(("parameters", k), f"the value of '{k}' must be a finite number, got {v!r}")
        params = [(n, float(parameters.get(n, v))) for n, v in params]

    state_names = [s.name for s in states]
    input_names = [u.name for u in inputs]
    param_names = [n for n, _ in params]

    # dynamics
    dyn_raw = _mapping(ctx, ("dynamics",), data["dynamics"])
    for k in dyn_raw:
        if k not in state_names:
            raise ctx.error(("dynamics", str(k)), f"'{k}' is not a state",
                            hint=did_you_mean(str(k), state_names, what="states"), at_key=True)
    dynamics: list[tuple[str, ir.Expr]] = []
    for sname in state_names:
        if sname not in dyn_raw:
            raise ctx.error(("dynamics", sname), f"missing the equation for state '{sname}'",
                            hint=f"add '{sname}: <expression>' giving d{sname}/dt")
        dynamics.append((sname, _expression(ctx, ("dynamics", sname), dyn_raw[sname],
                                            state_names + input_names + param_names)))

    controller = _controller(ctx, data.get("controller"), states, inputs, dict(params), dynamics)
    disturbance = _disturbance(ctx, data["disturbance"], len(states)) if "disturbance" in data else None
    return Model(
        name=name,
        description=description.strip(),
        source=src.strip(),
        origin=origin or source,
        states=tuple(states),
        inputs=tuple(inputs),
        parameters=tuple(params),
        dynamics=tuple(dynamics),
        controller=controller,
        kind="yaml",
        jacobian_source="symbolic",
        disturbance=disturbance,
    )


def _disturbance(ctx: _Ctx, raw: Any, n: int) -> Channel:
    """``disturbance: {matrix: [[...], ...], norm: 2 | inf}``: B_d with one row per state (n×m,
    1 ≤ m ≤ MAX_INPUTS, finite entries) and the norm of d.  Both keys are optional: the matrix
    defaults to the identity and the norm to 2; ``matrix`` may also be one list per row of a
    single column written flat (``[0, 1]`` for n = 2 means ``[[0], [1]]``)."""
    path = ("disturbance",)
    raw = _mapping(ctx, path, raw)
    _check_keys(ctx, path, raw, DISTURBANCE_KEYS, "the disturbance channel")
    if "matrix" in raw and raw["matrix"] is not None:
        v = raw["matrix"]
        lst = _list(ctx, path + ("matrix",), v)
        if len(lst) != n:
            raise ctx.error(path + ("matrix",), f"expected {n} rows (one per state), got {len(lst)}",
                            hint="B_d is n×m: row i says how each disturbance input enters state i, e.g. "
                                 "[[0], [1]] for a disturbance on the second of two states")
        rows = [r if isinstance(r, list) else [r] for r in lst]
        m = len(rows[0]) if isinstance(lst[0], list) else 1
        if m < 1:
            raise ctx.error(path + ("matrix", 0), "a row of the disturbance matrix is empty",
                            hint="each row has m ≥ 1 numbers, one per disturbance input")
        if m > MAX_INPUTS:
            raise ctx.error(path + ("matrix", 0), f"{m} disturbance inputs; at most {MAX_INPUTS} are allowed")
        B = np.zeros((n, m))
        for i, (r, orig) in enumerate(zip(rows, lst)):
            if isinstance(orig, list) != isinstance(lst[0], list):
                raise ctx.error(path + ("matrix", i), "mixed rows: write every row as a list, or every "
                                "row as one number", hint="e.g. [[0], [1]]")
            if len(r) != m:
                raise ctx.error(path + ("matrix", i), f"expected {m} columns (as in row 0), got {len(r)}",
                                hint="every row of B_d has one entry per disturbance input")
            for j, x in enumerate(r):
                p = path + ("matrix", i, j) if isinstance(orig, list) else path + ("matrix", i)
                if isinstance(x, float) and math.isnan(x):
                    raise ctx.error(p, "expected a finite number, got NaN",
                                    hint="every entry of B_d is a finite real number")
                B[i, j] = _number(ctx, p, x)
        matrix = tuple(tuple(float(x) for x in row) for row in B)
    else:
        matrix = identity_channel(n).matrix
    norm = raw.get("norm", 2)
    text = {2: "2", "2": "2", "inf": "inf", ".inf": "inf", "infinity": "inf"}.get(
        norm if isinstance(norm, (int, str)) and not isinstance(norm, bool) else None, None)
    if isinstance(norm, float) and math.isinf(norm) and norm > 0:
        text = "inf"
    elif isinstance(norm, float) and norm == 2.0:
        text = "2"
    if text is None:
        raise ctx.error(path + ("norm",), f"unknown disturbance norm {_show(norm)}",
                        hint="one of: 2 (‖d‖₂ ≤ δ, the default) or inf (|d_j| ≤ δ for every input j)")
    return Channel(matrix, text, default=False)


def _controller(ctx: _Ctx, raw: Any, states: list[State], inputs: list[Input],
                params: dict[str, float], dynamics: list[tuple[str, ir.Expr]]) -> Controller:
    from . import controllers as C

    state_names = [s.name for s in states]
    input_names = [u.name for u in inputs]
    if raw is None:
        if inputs:
            raise ctx.error(("controller",), "the model has inputs but no controller",
                            hint="add 'controller: {type: lqr, Q: [...], R: [...]}' (or linear, pd, expression)")
        return _autonomous(ctx, states, params, dynamics)
    raw = _mapping(ctx, ("controller",), raw)
    if not inputs:
        raise ctx.error(("controller",), "a controller needs inputs, and the model has none",
                        hint="declare 'inputs:' or remove 'controller:' for an autonomous model")
    if "type" not in raw:
        raise ctx.error(("controller", "type"), "missing required key 'type'",
                        hint="one of: " + ", ".join(CONTROLLER_TYPES))
    ctype = raw["type"]
    if ctype not in CONTROLLER_TYPES:
        raise ctx.error(("controller", "type"), f"unknown controller type {_show(ctype)}",
                        hint=did_you_mean(str(ctype), CONTROLLER_TYPES, what="controller types"))
    if ctype == "lqr":
        _check_keys(ctx, ("controller",), raw, ("type", "Q", "R", "equilibrium"), "an lqr controller")
    elif ctype == "linear":
        _check_keys(ctx, ("controller",), raw, ("type", "K", "equilibrium"), "a linear controller")
    elif ctype == "pd":
        _check_keys(ctx, ("controller",), raw, PD_KEYS, "a pd controller")
    else:
        _check_keys(ctx, ("controller",), raw, ["type", "equilibrium", *input_names],
                    "an expression controller (one key per input)")

    n, m = len(states), len(inputs)
    eq_given = "equilibrium" in raw and raw["equilibrium"] is not None
    eq = _equilibrium(ctx, raw.get("equilibrium"), state_names, input_names)
    x_eq = np.array([eq.get(s, 0.0) for s in state_names])
    where = f"{ctx.source}: controller"

    if ctype == "expression":
        law = []
        for u in input_names:
            if u not in raw:
                raise ctx.error(("controller", u), f"missing the control law for input '{u}'",
                                hint=f"add '{u}: <expression in the states and parameters>'")
            law.append(_expression(ctx, ("controller", u), raw[u], state_names + list(params)))
        law_t = tuple(law)
        # u_eq: the law at x_eq, unless the file fixes it
        u_law = _evaluate_at(law_t, dict(zip(state_names, map(float, x_eq))), params)
        u_eq = np.array([eq.get(u, u_law[i]) for i, u in enumerate(input_names)])
    else:
        u_eq = np.array([eq.get(u, 0.0) for u in input_names])

    A, B = _linearise(ctx, dynamics, state_names, input_names, params, x_eq, u_eq)
    fixed = _residual(dynamics, state_names, input_names, params, x_eq, u_eq)
    equilibrium = tuple(zip(state_names, map(float, x_eq))) + tuple(zip(input_names, map(float, u_eq)))
    is_fixed = bool(np.all(np.abs(fixed) <= EQUILIBRIUM_TOL * max(1.0, float(np.abs(x_eq).max(initial=0)))))
    note = ""
    if not is_fixed:
        bad = ", ".join(f"d{s}/dt = {r:.3g}" for s, r in zip(state_names, fixed) if abs(r) > EQUILIBRIUM_TOL)
        if ctype == "lqr" or eq_given:
            raise ctx.error(("controller", "equilibrium"),
                            f"the {'given' if eq_given else 'default (origin)'} equilibrium is not a fixed "
                            f"point of the dynamics: {bad}",
                            hint="give 'equilibrium: {state: value, input: value}' with f(x_eq, u_eq) = 0")
        note = f"no equilibrium: the closed loop at the origin has {bad}"

    Q = R = K = P = Kp = Kd = None
    P_kind = None
    position: Sequence[str] = ()
    velocity: Sequence[str] = ()
    if ctype == "lqr":
        for req in ("Q", "R"):
            if req not in raw:
                raise ctx.error(("controller", req), f"missing required key '{req}'",
                                hint=f"{req} is a diagonal list or a full matrix")
        Q = _matrix(ctx, ("controller", "Q"), raw["Q"], n, n, diag_ok=True, params=params)
        R = _matrix(ctx, ("controller", "R"), raw["R"], m, m, diag_ok=True, params=params)
        K, P, _ = memo("lqr", [A, B, Q, R], lambda: C.lqr(A, B, Q, R, where=where))
        P_kind = "riccati"
        law_t = C.linear_law(K, state_names, x_eq, u_eq)
    elif ctype == "linear":
        if "K" not in raw:
            raise ctx.error(("controller", "K"), "missing required key 'K'",
                            hint=f"K is a {m}×{n} matrix (one row per input): u = u_eq - K (x - x_eq)")
        K = _matrix(ctx, ("controller", "K"), raw["K"] if m > 1 or _nested(raw["K"]) else [raw["K"]],
                    m, n, diag_ok=False, params=params)
        law_t = C.linear_law(K, state_names, x_eq, u_eq)
    elif ctype == "pd":
        position, velocity, Kp, Kd, K = _pd(ctx, raw, state_names, m, params)
        pd_note = _pd_rate_note(dynamics, position, velocity)
        if pd_note:
            note = (note + " " if note else "") + pd_note
        law_t = C.linear_law(K, state_names, x_eq, u_eq)

    if ctype == "expression":
        Kx = -_jacobian_at(law_t, state_names, dict(zip(state_names, map(float, x_eq))), params) + 0.0
    else:
        Kx = K
    A_cl = A - B @ Kx
    eig = None
    if is_fixed and np.all(np.isfinite(A_cl)):
        eig = tuple(complex(v) for v in np.linalg.eigvals(A_cl))
        if P is None:
            P = memo("lyapunov_P", [A_cl], lambda: C.lyapunov_P(A_cl))
            P_kind = "lyapunov" if P is not None else None
    sat = [u.name for u, v in zip(inputs, u_eq)
           if (u.lo is not None and v <= u.lo) or (u.hi is not None and v >= u.hi)]
    if sat and is_fixed:
        note = (note + " " if note else "") + (
            f"u_eq is at or beyond the saturation bound of {', '.join(sat)}: the eigenvalues are "
            "those of the unsaturated law")
    return Controller(
        type=ctype,
        law=tuple(zip(input_names, law_t)),
        K=_mat(K) if K is not None else _mat(Kx) if ctype == "expression" and np.all(np.isfinite(Kx)) else None,
        Q=_mat(Q),
        R=_mat(R),
        equilibrium=equilibrium if is_fixed else None,
        A=_mat(A),
        B=_mat(B),
        A_cl=_mat(A_cl),
        eigenvalues=eig,
        P=_mat(P),
        P_kind=P_kind,
        note=note,
        position=tuple(position),
        velocity=tuple(velocity),
        Kp=_mat(Kp),
        Kd=_mat(Kd),
    )


def _pd(ctx: _Ctx, raw: Mapping, state_names: list[str], m: int, params: Mapping[str, float]):
    """Read a ``pd`` controller: the position and velocity states and the gains Kp, Kd (m×k).

    The law ``u = u_eq - Kp (x_p - x_p,eq) - Kd (x_v - x_v,eq)`` is the linear law with
    ``K[:, p_j] = Kp[:, j]`` and ``K[:, v_j] = Kd[:, j]`` (zero columns for the other states);
    returns ``(position, velocity, Kp, Kd, K)``.
    """
    n = len(state_names)
    for req in ("position", "velocity", "Kp", "Kd"):
        if req not in raw:
            raise ctx.error(("controller", req), f"missing required key '{req}'",
                            hint="a pd controller is {type: pd, position: [states], velocity: [their rates], "
                                 "Kp: [...], Kd: [...]}")
    taken: dict[str, str] = {}
    lists: dict[str, list[str]] = {}
    for key in ("position", "velocity"):
        v = raw[key]
        items = [v] if isinstance(v, str) else _list(ctx, ("controller", key), v)
        if not items:
            raise ctx.error(("controller", key), f"'{key}' names no state", hint="give at least one state")
        names = []
        for i, nm in enumerate(items):
            path = ("controller", key) if isinstance(v, str) else ("controller", key, i)
            nm = _string(ctx, path, nm)
            if nm not in state_names:
                raise ctx.error(path, f"'{nm}' is not a state", hint=did_you_mean(nm, state_names, what="states"))
            if nm in taken:
                raise ctx.error(path, f"state '{nm}' is already listed under '{taken[nm]}'",
                                hint="each state is a position, a velocity, or neither (zero gain)")
            taken[nm] = key
            names.append(nm)
        lists[key] = names
    position, velocity = lists["position"], lists["velocity"]
    k = len(position)
    if len(velocity) != k:
        raise ctx.error(("controller", "velocity"),
                        f"expected {k} velocity state{'s' if k != 1 else ''} (one per position state), "
                        f"got {len(velocity)}",
                        hint="list the rate of each position state, in the same order")

    def gains(key: str) -> np.ndarray:
        v = raw[key]
        if not isinstance(v, list):
            if m != 1 or k != 1:
                raise ctx.error(("controller", key), f"expected a {m}×{k} matrix (one row per input, one "
                                "column per position state), got a single number",
                                hint=f"write {key}: [[...], ...] with {m} rows of {k}")
            v = [[v]]
        elif m == 1 and not _nested(v):
            if len(v) != k:
                raise ctx.error(("controller", key), f"expected {k} gain{'s' if k != 1 else ''} (one per "
                                f"position state), got {len(v)}",
                                hint=f"{key}[j] multiplies the error of "
                                     + ("velocity[j]" if key == "Kd" else "position[j]"))
            v = [v]
        return _matrix(ctx, ("controller", key), v, m, k, diag_ok=False, params=params)

    Kp, Kd = gains("Kp"), gains("Kd")
    K = np.zeros((m, n))
    for j, (pname, vname) in enumerate(zip(position, velocity)):
        K[:, state_names.index(pname)] = Kp[:, j]
        K[:, state_names.index(vname)] = Kd[:, j]
    return position, velocity, Kp, Kd, K


def _pd_rate_note(dynamics, position, velocity) -> str:
    """A note when a velocity state is not literally the rate of its position (d p/dt = v)."""
    dyn = dict(dynamics)
    odd = [f"d{p}/dt is not {v}" for p, v in zip(position, velocity)
           if not (isinstance(dyn[p], ir.Var) and dyn[p].name == v)]
    if not odd:
        return ""
    return ("pd: " + ", ".join(odd) + "; the derivative gains act on the velocity states as given "
            "(the law is the same linear law either way)")


def _nested(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and isinstance(v[0], list)


def _autonomous(ctx, states, params, dynamics) -> Controller:
    from . import controllers as C

    names = [s.name for s in states]
    x_eq = np.zeros(len(names))
    A, _ = _linearise(ctx, dynamics, names, [], params, x_eq, np.zeros(0))
    fixed = _residual(dynamics, names, [], params, x_eq, np.zeros(0))
    if np.all(np.abs(fixed) <= EQUILIBRIUM_TOL) and np.all(np.isfinite(A)):
        P = memo("lyapunov_P", [A], lambda: C.lyapunov_P(A))
        return Controller("none", equilibrium=tuple((n, 0.0) for n in names), A=_mat(A), A_cl=_mat(A),
                          eigenvalues=tuple(complex(v) for v in np.linalg.eigvals(A)),
                          P=_mat(P), P_kind="lyapunov" if P is not None else None)
    return Controller("none", A=_mat(A), note="the origin is not an equilibrium")


def _equilibrium(ctx, raw, state_names, input_names) -> dict[str, float]:
    if raw is None:
        return {}
    m = _mapping(ctx, ("controller", "equilibrium"), raw)
    out: dict[str, float] = {}
    for k, v in m.items():
        p = ("controller", "equilibrium", str(k))
        if k not in state_names and k not in input_names:
            raise ctx.error(p, f"'{k}' is neither a state nor an input",
                            hint=did_you_mean(str(k), list(state_names) + list(input_names)), at_key=True)
        out[k] = _number(ctx, p, v)
    return out


def _jacobian_at(exprs, wrt, at, params):
    """:func:`stlc.symbolic.expr.jacobian_at`, through the model cache (:mod:`stlc.model.memo`)."""
    from ..spec.printer import print_expr

    def build():
        from ..symbolic.expr import jacobian_at

        return jacobian_at(exprs, wrt, at, params)

    return memo("jacobian_at", [[print_expr(e) for e in exprs], list(wrt), dict(at), dict(params or {})], build)


def _evaluate_at(exprs, at, params):
    """:func:`stlc.symbolic.expr.evaluate_at`, through the model cache."""
    from ..spec.printer import print_expr

    def build():
        from ..symbolic.expr import evaluate_at

        return evaluate_at(exprs, at, params)

    return memo("evaluate_at", [[print_expr(e) for e in exprs], dict(at), dict(params or {})], build)


def _linearise(ctx, dynamics, state_names, input_names, params, x_eq, u_eq):
    exprs = [e for _, e in dynamics]
    at = dict(zip(state_names, map(float, x_eq)))
    at.update(zip(input_names, map(float, u_eq)))
    J = _jacobian_at(exprs, list(state_names) + list(input_names), at, params)
    n = len(state_names)
    A, B = J[:, :n], J[:, n:]
    if not np.all(np.isfinite(J)):
        bad = [state_names[i] for i in range(n) if not np.all(np.isfinite(J[i]))]
        raise ctx.error(("dynamics", bad[0]),
                        "the dynamics are not differentiable (or not finite) at the equilibrium",
                        hint="choose another 'controller.equilibrium' or smooth the expression")
    return A, B


def _residual(dynamics, state_names, input_names, params, x_eq, u_eq) -> np.ndarray:
    at = dict(zip(state_names, map(float, x_eq)))
    at.update(zip(input_names, map(float, u_eq)))
    return _evaluate_at([e for _, e in dynamics], at, params)
