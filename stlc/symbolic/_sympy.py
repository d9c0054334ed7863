"""sympy, imported on first use.

Loading kernels from the cache (or in a worker, from their recipe) needs no sympy: only
compiling them does.  The modules of this package name ``sympy`` through this proxy, so that
importing them costs nothing until an expression is built or differentiated."""

from __future__ import annotations

from typing import Any


class _Sympy:
    def __getattr__(self, name: str) -> Any:
        import sympy as _real

        return getattr(_real, name)

    def __repr__(self) -> str:
        return "<sympy, imported on first use>"


sympy: Any = _Sympy()

__all__ = ["sympy"]
