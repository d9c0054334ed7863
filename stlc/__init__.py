"""stlc: certified disturbance bounds for Signal Temporal Logic tasks.

Public API (imported lazily so that ``import stlc`` and ``stlc --help`` stay light):
``parse_spec``, ``Signature``, ``load_model``, ``monitor``, ``OnlineMonitor``, ``check``,
``certify``, ``validate``, ``falsify``, ``Certificate``.
"""

from __future__ import annotations

__version__ = "0.1.0"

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
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        mod, attr = _LAZY[name]
        value = getattr(importlib.import_module(mod), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'stlc' has no attribute {name!r}")
