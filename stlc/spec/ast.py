"""Frozen surface-syntax nodes, each with a span.

The AST mirrors the grammar (``grammar/stl.lark``) one to one and keeps everything the user wrote
(parentheses, ``->``, unresolved names), so diagnostics can point at the exact text.  Lowering to
the IR (:mod:`stlc.spec.lower`) resolves names and normalises.

``Node.kind`` is the grammar rule alias: ``number name call paren true false neg pos add sub mul
div pow ge gt le lt not_ and_ or_ implies always eventually until range``.  ``value`` holds the
token text for ``number``, ``name`` and ``call`` (the function name).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..errors import Span


@dataclass(frozen=True, slots=True)
class Node:
    kind: str
    children: tuple["Node", ...] = ()
    value: str | None = None
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Stmt:
    """One statement line: ``kind`` is the grammar rule (``let_stmt``, ``spec_stmt``, ...)."""

    kind: str
    name: str | None
    body: tuple[Node, ...]
    span: Span | None = field(default=None, compare=False, repr=False)
    name_span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class File:
    statements: tuple[Stmt, ...]
    source: str = "<string>"
    text: str = field(default="", repr=False, compare=False)
