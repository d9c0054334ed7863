"""The Python API: thin functions over the pipeline stages.

:func:`resolve_spec` lives in :mod:`stlc.task` (the stages below the pipeline resolve specs
too) and is re-exported here.
"""

from __future__ import annotations

import os
from typing import Any

from .spec import Signature, parse_spec as _parse_spec
from .spec import ir
from .task import resolve_spec

__all__ = ["parse_spec", "resolve_spec", "check", "certify", "validate", "falsify"]


def parse_spec(text_or_path: str | os.PathLike, signature: Signature | None = None) -> ir.Spec:
    """Parse and resolve a spec.  With ``signature=None``, names resolve against the model the
    spec names in its ``model`` line (if any); a spec without a model line then accepts no free
    names, and each one is an error listing what is known."""
    if signature is not None:
        return _parse_spec(text_or_path, signature)
    spec, _ = resolve_spec(text_or_path)
    return spec


def check(spec, model: Any = None, **options: Any):
    """Run the whole pipeline (``stlc check``) and return the :class:`~stlc.results.Certificate`.

    Options are those of ``stlc check`` (:class:`stlc.pipeline.CheckOptions`): ``require``,
    ``trials``, ``delta``, ``seed``, ``resolution``, ``cells``, ``dt``, ``falsify``,
    ``falsify_budget``, ``family``, ``executor`` (an executor of
    :func:`stlc.parallel.get_executor`, for the δ⁰ grid, the Δ_d simulations and Monte Carlo; the
    results are identical on any executor), ``cache`` (default True: the kernels and the bounds'
    shared results come from, and go to, the cache on disk of :mod:`stlc.cache`; False neither
    reads nor writes it), ``thorough`` (default False: a bounds method that cannot change the
    certified δ is not computed and is marked so; True computes every method on every conjunct,
    as ``--thorough`` does; δ and the verdict are the same either way); an unknown option is a
    :class:`~stlc.errors.UsageError`.
    """
    from .pipeline import options_from, run_check

    return run_check(spec, model, options_from(options))


def certify(spec, model: Any = None, **options: Any):
    """The bounds alone (no Monte Carlo, no falsification): a Certificate without validation.

    Takes the options of :func:`check`, ``executor=`` included (the bounds run on it)."""
    options.setdefault("trials", 0)
    options.setdefault("falsify", False)
    return check(spec, model, **options)


def validate(spec, model: Any = None, *, cache: bool = True, **options: Any) -> dict:
    """Monte Carlo validation (see :func:`stlc.validate.validate`) of a spec path/text
    (``cache=False``: compile the kernels without the cache on disk)."""
    from .task import load_task
    from .validate import validate as _validate

    return _validate(load_task(spec, model, cache=_flag(cache)), **options)


def falsify(spec, model: Any = None, *, cache: bool = True, **options: Any) -> dict:
    """Falsification (see :func:`stlc.validate.falsify`) of a spec path/text
    (``cache=False``: compile the kernels without the cache on disk)."""
    from .task import load_task
    from .validate import falsify as _falsify

    return _falsify(load_task(spec, model, cache=_flag(cache)), **options)


def _flag(cache: Any) -> bool:
    if not isinstance(cache, bool):
        from .errors import UsageError

        raise UsageError(f"option cache must be True or False, got {cache!r}")
    return cache
