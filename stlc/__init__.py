"""stlc: certified disturbance bounds for Signal Temporal Logic tasks.

Public API (imported lazily so that ``import stlc`` and ``stlc --help`` stay light):
``parse_spec``, ``Signature``, ``load_model``, ``monitor``, ``OnlineMonitor``, ``check``,
``certify``, ``validate``, ``falsify``, ``Certificate``, ``compare``, ``sweep``.
"""

from __future__ import annotations

from ._version import __version__

_LAZY = {
    "parse_spec": ("stlc.api", "parse_spec"),
    "Signature": ("stlc.spec.lower", "Signature"),
    "StlcError": ("stlc.errors", "StlcError"),
    "load_model": ("stlc.model.registry", "load_model"),
    "monitor": ("stlc.monitor", "monitor"),
    "OnlineMonitor": ("stlc.online", "OnlineMonitor"),
    "check": ("stlc.api", "check"),
    "certify": ("stlc.api", "certify"),
    "validate": ("stlc.api", "validate"),
    "falsify": ("stlc.api", "falsify"),
    "Certificate": ("stlc.results", "Certificate"),
    "compare": ("stlc.comparison", "compare"),
    "sweep": ("stlc.comparison", "sweep"),
}

__all__ = ["__version__", *_LAZY]


_Module = type(__import__("sys"))


class _CallableModule(_Module):
    """A subpackage whose name is also an API function (``stlc.certify``, ``stlc.monitor``): once
    it is imported, the import system binds the module to that name on ``stlc``, so the module
    forwards calls to the function, and ``stlc.certify(spec, ...)`` works in any order."""

    def __call__(self, *args, **kwargs):
        import importlib

        mod, attr = _LAZY[self.__name__.rpartition(".")[2]]
        return getattr(importlib.import_module(mod), attr)(*args, **kwargs)


class _Root(_Module):
    def __setattr__(self, name, value):
        if name in ("certify", "monitor") and isinstance(value, _Module) and not callable(value):
            value.__class__ = _CallableModule
        super().__setattr__(name, value)


__import__("sys").modules[__name__].__class__ = _Root


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        mod, attr = _LAZY[name]
        value = getattr(importlib.import_module(mod), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'stlc' has no attribute {name!r}")
