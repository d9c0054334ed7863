"""The version of stlc, in a module of its own so that any layer may read it without importing
the public API of ``stlc/__init__.py`` (which sits above everything)."""

from __future__ import annotations

__version__ = "0.1.0"
