"""The controller design of a model (Jacobians at the equilibrium by sympy, the Riccati and
Lyapunov solutions by scipy), kept in the cache on disk (:mod:`stlc.cache`) while a caller that
allows the cache builds a model (:func:`enabled`; ``stlc check`` without ``--no-cache``).

Each value is keyed by its inputs as data (the expressions as canonical text, the point, the
parameters, the matrices) and the code fingerprint, so a changed model never reads a stale
value; a warm run then needs neither sympy nor scipy to load a model."""

from __future__ import annotations

import contextvars
from contextlib import contextmanager
from typing import Any, Callable, Iterator

_ENABLED: contextvars.ContextVar[bool] = contextvars.ContextVar("stlc_model_memo", default=False)


@contextmanager
def enabled(flag: bool) -> Iterator[None]:
    """Within the block, models built in this context read and write the cache (if ``flag``)."""
    token = _ENABLED.set(bool(flag))
    try:
        yield
    finally:
        _ENABLED.reset(token)


def memo(what: str, parts: Any, build: Callable[[], Any]) -> Any:
    """``build()``, or its value from the cache when enabled (``parts``: its inputs as data)."""
    if not _ENABLED.get():
        return build()
    from ..cache import key, open_store

    store = open_store()
    if store is None:
        return build()
    try:
        k = key("model", what, parts)
    except TypeError:
        return build()
    hit = store.get_pickle("model", k)
    if isinstance(hit, tuple) and len(hit) == 1:
        return hit[0]
    value = build()
    store.put_pickle("model", k, (value,))
    return value


__all__ = ["enabled", "memo"]
