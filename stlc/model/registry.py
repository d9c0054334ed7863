"""Finding models: built-ins, YAML files, Python files and the ``stlc.models`` entry points.

:func:`load_model` resolves, in this order:

1. ``path/to/file.py:NAME`` — a Python model (loading a Python file runs it: the user's
   explicit choice; a YAML model never runs code);
2. a path ending in ``.yaml``/``.yml`` (or any existing file) — a YAML model;
3. the name of a built-in model (``stlc models`` lists them), read from the packaged
   ``models`` folder through :mod:`stlc._resources`;
4. the name of an entry point in the group ``stlc.models``; it may load to a
   :class:`~stlc.model.schema.Model`, a path to a YAML file, or a Python model object.

A spec's ``model`` line is resolved by :func:`load_spec_model`: a bare name is (3) or (4), a
``.yaml``/``.yml`` path is read relative to the spec file's folder, and a Python model is
refused (a spec is data; only the command line's ``--model`` may run a Python file).

A **Python model** is any object (or a dict, or a zero-argument factory/class returning one) with

* ``states``: names, with ``bounds = [(lo, hi), ...]`` (and optionally ``units = [...]``); or
  ``[{name, min, max, unit}, ...]`` (``unit`` optional); or ``[(name, lo, hi), ...]`` /
  ``[(name, lo, hi, unit), ...]``;
* ``f_cl(X)``: vectorised, ``(N, n) -> (N, n)``;
* optionally ``jacobian(X)``: ``(N, n) -> (N, n, n)``; without it later stages use central
  finite differences (``Model.jacobian_source == "finite-difference"``) and say so;
* optionally ``name``, ``description``, ``source``, ``parameters``.
"""

from __future__ import annotations

import functools
import importlib.util
import math
import os
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

from .. import _resources
from ..errors import ModelError, did_you_mean
from .schema import UNIT_MAX_LEN, Controller, Model, State, load_yaml_model, model_from_text, unit_ok

ENTRY_POINT_GROUP = "stlc.models"
_PY_RE = re.compile(r"^(?P<path>.+\.py):(?P<name>[A-Za-z_][A-Za-z0-9_]*)$")


def builtin_names() -> list[str]:
    """Names of the packaged models (the ``models/*.yaml`` files)."""
    return [n[: -len(".yaml")] for n in _resources.list_names("models", ".yaml")]


def builtin_summaries() -> list[tuple[str, str]]:
    """(name, description) of every built-in model, read without building controllers."""
    from . import yaml_safe

    out = []
    for n in builtin_names():
        try:
            data = yaml_safe.safe_values(_resources.read_text("models", n + ".yaml")) or {}
            desc = str(data.get("description", "")).strip() if isinstance(data, dict) else ""
        except (yaml_safe.YAMLError, yaml_safe.YamlInputError):
            desc = "(unreadable)"
        out.append((n, desc))
    return out


@functools.lru_cache(maxsize=None)
def load_builtin(name: str) -> Model:
    """A packaged model by name (cached: models are immutable)."""
    if name not in builtin_names():
        raise ModelError(f"no built-in model named '{name}'", where=name,
                         hint=did_you_mean(name, builtin_names(), what="built-in models"))
    text = _resources.read_text("models", name + ".yaml")
    return model_from_text(text, source=f"{name}.yaml", origin=f"builtin:{name}")


def _entry_points() -> dict[str, Any]:
    from importlib.metadata import entry_points

    try:
        eps = entry_points(group=ENTRY_POINT_GROUP)
    except TypeError:  # pragma: no cover - Python < 3.10 API
        eps = entry_points().get(ENTRY_POINT_GROUP, [])
    return {ep.name: ep for ep in eps}


def entry_point_names() -> list[str]:
    return sorted(_entry_points())


def load_model(name_or_path: str | os.PathLike | Model) -> Model:
    """Resolve a model reference (see the module docstring).  Errors are :class:`ModelError`."""
    if isinstance(name_or_path, Model):
        return name_or_path
    s = os.fspath(name_or_path)
    m = _PY_RE.match(s)
    if m:
        return load_python_model(m.group("path"), m.group("name"))
    if s.endswith(".py"):
        raise ModelError(f"'{s}' is a Python file; name the model object inside it", where=s,
                         hint=f"use '{s}:NAME', where NAME is the model object defined in the file")
    if s.endswith((".yaml", ".yml")) or "/" in s or os.sep in s:
        return load_yaml_model(s)
    if s in builtin_names():
        return load_builtin(s)
    eps = _entry_points()
    if s in eps:
        return _from_entry_point(s, eps[s])
    if Path(s).is_file():
        return load_yaml_model(s)
    raise ModelError(f"unknown model '{s}'", where=s,
                     hint=did_you_mean(s, builtin_names() + sorted(eps), what="models")
                     + "; or give a path to a .yaml file, or file.py:NAME")


def load_named_model(name: str) -> Model:
    """A built-in model or an ``stlc.models`` entry point by name (never a file)."""
    if name in builtin_names():
        return load_builtin(name)
    eps = _entry_points()
    if name in eps:
        return _from_entry_point(name, eps[name])
    raise ModelError(f"unknown model '{name}'", where=name,
                     hint=did_you_mean(name, builtin_names() + sorted(eps), what="models")
                     + "; or give a path to a .yaml file next to the spec, e.g. `model ./my_model.yaml`")


def spec_model_path(ref: str, spec_source: str) -> Path:
    """Where a spec's ``model ./p.yaml`` points: ``ref`` relative to the spec file's folder
    (to the current folder for spec text that has no file)."""
    p = Path(ref)
    if p.is_absolute():
        return p
    src = Path(spec_source)
    base = src.parent if spec_source and not spec_source.startswith("<") else Path(".")
    return base / p


def load_spec_model(ref: str, spec_source: str, *, span=None) -> Model:
    """The model named by a spec's ``model`` line (see :func:`stlc.spec.lower.model_ref_kind`):
    a bare name is a built-in model or an entry point; a ``.yaml``/``.yml`` path is read relative
    to the spec's folder.  Python is refused: a spec is data.  Errors of finding the model carry
    ``span`` (the model line); errors inside a YAML file point into that file."""
    from ..spec.lower import check_model_ref

    kind = check_model_ref(ref, span)
    if kind == "name":
        try:
            return load_named_model(ref)
        except ModelError as err:
            raise ModelError(err.message, span=span, hint=err.hint, where=err.where) from None
    path = spec_model_path(ref, spec_source)
    if not path.is_file():
        where = "the spec file's folder" if not spec_source.startswith("<") else "the current folder"
        what = "is a folder, not a model file" if path.is_dir() else "does not exist"
        raise ModelError(f"model file '{ref}' {what} (looked for {path})", span=span, where=spec_source,
                         hint=f"a model path in a spec is relative to {where}; check the name, or pass "
                              "--model PATH (relative to the current folder) on the command line")
    return load_yaml_model(path)


def _from_entry_point(name: str, ep) -> Model:
    origin = f"entry-point:{name}"
    try:
        obj = ep.load()
    except BaseException as exc:  # noqa: BLE001 - user code: report, don't crash
        _reraise_interrupt(exc)
        raise ModelError(f"loading entry point '{name}' ({ep.value}) failed: {type(exc).__name__}: {exc}",
                         where=origin) from None
    if isinstance(obj, Model):
        return obj
    if isinstance(obj, (str, os.PathLike)):
        return load_yaml_model(os.fspath(obj), origin=origin)
    return python_model(obj, origin=origin)


def load_python_model(path: str, name: str) -> Model:
    """Import ``path`` (a .py file) and build a Python model from its attribute ``name``."""
    origin = f"{path}:{name}"
    p = Path(path)
    if not p.is_file():
        raise ModelError(f"Python model file '{path}' does not exist", where=origin,
                         hint="check the path; it is relative to the current folder")
    mod_name = f"_stlc_user_model_{abs(hash(str(p.resolve())))}"
    spec = importlib.util.spec_from_file_location(mod_name, p)
    if spec is None or spec.loader is None:
        raise ModelError(f"cannot import '{path}' as a Python module", where=origin)
    module = importlib.util.module_from_spec(spec)
    sys.modules[mod_name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException as exc:  # noqa: BLE001 - user code: report, don't crash
        _reraise_interrupt(exc)
        sys.modules.pop(mod_name, None)
        raise ModelError(f"importing '{path}' failed: {type(exc).__name__}: {exc}", where=origin,
                         hint="run the file with python to see the full error") from None
    if not hasattr(module, name):
        public = [k for k in vars(module) if not k.startswith("_")]
        raise ModelError(f"'{path}' defines no '{name}'", where=origin,
                         hint=did_you_mean(name, public, what="names in the file"))
    return python_model(getattr(module, name), origin=origin, default_name=name)


def _reraise_interrupt(exc: BaseException) -> None:
    """User code may raise anything, SystemExit(0) included: that is an error in the model,
    reported as such (exit 2), and never an exit code of stlc.  Only Ctrl-C passes through."""
    if isinstance(exc, KeyboardInterrupt):
        raise exc


def _get(obj: Any, key: str, default: Any = None) -> Any:
    if isinstance(obj, dict):
        return obj.get(key, default)
    return getattr(obj, key, default)


def _float(v: Any, where: str, what: str) -> float:
    if isinstance(v, bool):
        raise ModelError(f"{what}: expected a number, got {v!r}", where=where)
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise ModelError(f"{what}: expected a number, got {v!r}", where=where) from None
    if not math.isfinite(x):
        raise ModelError(f"{what}: expected a finite number, got {v!r}", where=where)
    return x


def _unit(v: Any, where: str, what: str) -> str | None:
    """A state's unit in a Python model: None, or a short single-line string (as in YAML)."""
    if v is None:
        return None
    if not isinstance(v, str) or not v.strip():
        raise ModelError(f"{what}: expected a unit such as 'rad' or 'm/s' (a non-empty string), got {v!r}",
                         where=where)
    u = v.strip()
    if not unit_ok(u):
        raise ModelError(f"{what}: a unit is one short line of text (at most {UNIT_MAX_LEN} characters)",
                         where=where)
    return u


def python_model(obj: Any, *, origin: str, default_name: str = "python_model") -> Model:
    """Validate a Python model object (see the module docstring) and wrap it in a :class:`Model`."""
    if not isinstance(obj, dict) and _get(obj, "f_cl") is None and callable(obj):
        try:
            obj = obj()
        except BaseException as exc:  # noqa: BLE001 - user code
            _reraise_interrupt(exc)
            raise ModelError(f"calling the model factory failed: {type(exc).__name__}: {exc}",
                             where=origin) from None
    f = _get(obj, "f_cl")
    if not callable(f):
        raise ModelError("f_cl: the Python model has no callable f_cl(X)", where=f"{origin}: f_cl",
                         hint="define f_cl(X) mapping an (N, n) array of states to (N, n) derivatives")
    raw_states = _get(obj, "states")
    if raw_states is None:
        raw_states = _get(obj, "state_names")
    if raw_states is None or isinstance(raw_states, (str, bytes)):
        raise ModelError("states: the Python model has no list of states", where=f"{origin}: states",
                         hint="states = ['x', 'v'] with bounds = [(-1, 1), (-1, 1)], or [{name, min, max}]")
    raw_states = list(raw_states)
    bounds = _get(obj, "bounds")
    units = _get(obj, "units")
    if units is not None and (isinstance(units, (str, bytes)) or len(list(units)) != len(raw_states)):
        raise ModelError(f"units: expected one unit (or None) per state ({len(raw_states)})",
                         where=f"{origin}: units", hint="units = ['rad', 'rad/s'], parallel to states")
    units = list(units) if units is not None else [None] * len(raw_states)
    states: list[State] = []
    seen: set[str] = set()
    for i, s in enumerate(raw_states):
        w = f"{origin}: states[{i}]"
        unit = units[i]
        if isinstance(s, dict):
            nm, lo, hi = s.get("name"), s.get("min"), s.get("max")
            unit = s.get("unit", unit)
        elif isinstance(s, (tuple, list)) and len(s) in (3, 4):
            nm, lo, hi = s[:3]
            if len(s) == 4:
                unit = s[3]
        elif isinstance(s, str):
            if bounds is None or len(bounds) != len(raw_states):
                raise ModelError(f"bounds: expected one (lo, hi) pair per state ({len(raw_states)})",
                                 where=f"{origin}: bounds")
            nm = s
            try:
                lo, hi = bounds[i]
            except (TypeError, ValueError):
                raise ModelError(f"bounds[{i}]: expected a (lo, hi) pair, got {bounds[i]!r}",
                                 where=f"{origin}: bounds[{i}]") from None
        else:
            raise ModelError(f"states[{i}]: expected a name, {{name, min, max}} or (name, lo, hi); got {s!r}",
                             where=w)
        if not isinstance(nm, str) or not nm.isidentifier():
            raise ModelError(f"states[{i}].name: '{nm}' is not a valid name", where=w)
        if nm in seen:
            raise ModelError(f"states[{i}].name: '{nm}' appears twice", where=w)
        seen.add(nm)
        lo = _float(lo, w, f"states[{i}].min")
        hi = _float(hi, w, f"states[{i}].max")
        if not lo < hi:
            raise ModelError(f"states[{i}].max: min ({lo:g}) must be smaller than max ({hi:g})", where=w)
        states.append(State(nm, lo, hi, _unit(unit, w, f"states[{i}].unit")))
    if not states:
        raise ModelError("states: the Python model has no states", where=f"{origin}: states")
    params = _get(obj, "parameters") or {}
    try:
        params_t = tuple((str(k), _float(v, f"{origin}: parameters.{k}", f"parameters.{k}"))
                         for k, v in dict(params).items())
    except (TypeError, ValueError):
        raise ModelError("parameters: expected a mapping name -> number", where=f"{origin}: parameters") from None
    jac = _get(obj, "jacobian")
    if jac is not None and not callable(jac):
        raise ModelError("jacobian: expected a callable jacobian(X) or nothing", where=f"{origin}: jacobian")

    _probe(f, jac, states, origin)
    disturbance = _python_channel(_get(obj, "disturbance"), len(states), origin)
    name = _get(obj, "name") or default_name
    return Model(
        name=str(name),
        description=str(_get(obj, "description", "") or ""),
        source=str(_get(obj, "source", "") or ""),
        origin=origin,
        states=tuple(states),
        parameters=params_t,
        controller=Controller("python", note="closed loop given as a Python callable"),
        kind="python",
        jacobian_source="user" if jac is not None else "finite-difference",
        python=_PyCallables(f, jac),
        disturbance=disturbance,
    )


def _python_channel(raw: Any, n: int, origin: str):
    """A Python model's ``disturbance``: None (the paper's channel), or a mapping
    ``{"matrix": n×m nested sequence, "norm": 2 | "inf"}`` validated like the YAML key (the same
    code: the mapping is checked as the YAML key ``disturbance`` would be)."""
    if raw is None:
        return None
    from .schema import _Ctx, _disturbance

    if not isinstance(raw, dict):
        raise ModelError("disturbance: expected a mapping {'matrix': [[...], ...], 'norm': 2 or 'inf'}",
                         where=f"{origin}: disturbance")

    def plain(v):
        if hasattr(v, "tolist"):
            v = v.tolist()
        if isinstance(v, (list, tuple)):
            return [plain(x) for x in v]
        return v

    data = {k: plain(v) for k, v in raw.items()}
    if isinstance(data.get("norm"), float) and data["norm"] == float("inf"):
        data["norm"] = "inf"
    return _disturbance(_Ctx(origin, ""), data, n)


class _PyCallables:
    """The user's f_cl and jacobian, nothing else (what :mod:`stlc.symbolic.emit` reads)."""

    __slots__ = ("f_cl", "jacobian")

    def __init__(self, f_cl, jacobian) -> None:
        self.f_cl = f_cl
        self.jacobian = jacobian


def _probe(f, jac, states: list[State], origin: str) -> None:
    """Call f_cl (and jacobian) on three points of the domain and check shapes and finiteness."""
    lo = np.array([s.lo for s in states])
    hi = np.array([s.hi for s in states])
    X = np.stack([0.5 * (lo + hi), lo + 0.25 * (hi - lo), hi - 0.25 * (hi - lo)])
    n = len(states)
    for what, fn, shape in (("f_cl", f, (3, n)), ("jacobian", jac, (3, n, n))):
        if fn is None:
            continue
        try:
            Y = np.asarray(fn(X.copy()), dtype=float)
        except BaseException as exc:  # noqa: BLE001 - user code
            _reraise_interrupt(exc)
            raise ModelError(f"{what}: calling {what}(X) with X of shape {X.shape} failed: "
                             f"{type(exc).__name__}: {exc}", where=f"{origin}: {what}",
                             hint=f"{what} must be vectorised over the first axis") from None
        if Y.shape != shape:
            raise ModelError(f"{what}: returned shape {Y.shape} for X of shape {X.shape}; expected {shape}",
                             where=f"{origin}: {what}", hint=f"{what} must be vectorised over the first axis")
        if not np.all(np.isfinite(Y)):
            raise ModelError(f"{what}: returned non-finite values inside the domain", where=f"{origin}: {what}")
