"""Errors and the one diagnostic renderer (stdlib only).

Every input error in stlc is a :class:`StlcError` (or a subclass).  It carries an optional
:class:`Span` into a source text, a message and a hint, and renders as::

    spec.stl:3:17: error: unknown name 'thta'
        predicate mu2 = thta >= 0
                        ^^^^
    hint: did you mean 'theta'? known names: x, v, theta, dtheta

Exit codes (see :mod:`stlc.cli`): 2 for an input error, 3 for an internal error.
"""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass, field
from typing import Iterable, Sequence

EXIT_OK = 0
EXIT_FAIL = 1
EXIT_INPUT = 2
EXIT_INTERNAL = 3


@dataclass(frozen=True, slots=True)
class Span:
    """A region of a source text: 1-based line/column of the start, and the end (exclusive).

    ``end_line``/``end_column`` default to one character past the start.  ``source`` is the
    display name (a path or ``<string>``); ``text`` is the whole source so the offending line
    can be shown.  Spans never take part in equality of IR nodes.
    """

    line: int
    column: int
    end_line: int | None = None
    end_column: int | None = None
    source: str = "<string>"
    text: str | None = field(default=None, repr=False, compare=False)

    def with_source(self, source: str, text: str | None) -> "Span":
        return Span(self.line, self.column, self.end_line, self.end_column, source, text)


class StlcError(Exception):
    """An error in user input: a spec, a model, a trace, a command-line value.

    ``where`` is a plain location prefix used when there is no span (e.g. ``model.yaml:
    dynamics.v``); ``span`` points into a source text and gets a caret.
    """

    exit_code = EXIT_INPUT

    def __init__(
        self,
        message: str,
        *,
        span: Span | None = None,
        hint: str | None = None,
        where: str | None = None,
    ) -> None:
        super().__init__(message)
        self.message = message
        self.span = span
        self.hint = hint
        self.where = where

    def render(self) -> str:
        return render_diagnostic(self.message, span=self.span, hint=self.hint, where=self.where)

    def __str__(self) -> str:  # so that pytest and logs show the full diagnostic
        return self.render()


class SpecError(StlcError):
    """An error in a spec file: syntax, names, intervals, statements."""


class ModelError(StlcError):
    """An error in a model file or Python model."""


class TraceError(StlcError):
    """An error in a recorded trace (CSV or .npz)."""


class UsageError(StlcError):
    """A bad command-line value or API option."""


class InternalError(StlcError):
    """A bug in stlc itself (exit code 3)."""

    exit_code = EXIT_INTERNAL


def render_diagnostic(
    message: str,
    *,
    span: Span | None = None,
    hint: str | None = None,
    where: str | None = None,
    severity: str = "error",
) -> str:
    """``file:line:col: error: message``, the source line, a caret under the span, a hint."""
    lines: list[str] = []
    if span is not None:
        prefix = f"{span.source}:{span.line}:{span.column}: "
    elif where:
        prefix = f"{where}: "
    else:
        prefix = ""
    lines.append(f"{prefix}{severity}: {message}")
    if span is not None and span.text is not None:
        src_lines = span.text.splitlines()
        if 1 <= span.line <= len(src_lines):
            src = src_lines[span.line - 1].expandtabs(1)
            shown = src if len(src) <= 200 else src[: 200] + " ..."
            lines.append(f"    {shown}")
            start = max(span.column, 1)
            if span.end_line in (None, span.line) and span.end_column and span.end_column > start:
                width = span.end_column - start
            else:
                width = 1
            width = max(1, min(width, max(1, len(shown) - start + 1)))
            lines.append("    " + " " * (start - 1) + "^" * width)
    if hint:
        lines.append(f"hint: {hint}")
    return printable("\n".join(lines))


#: C0 and C1 controls (but newline and tab), DEL, and the bidirectional overrides and isolates
#: (text that reorders what a reviewer sees): shown escaped, never sent to a terminal or an XML file
_UNPRINTABLE = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u200e\u200f\u202a-\u202e\u2066-\u2069\ufffe\uffff"
                          "\ud800-\udfff]")


def printable(text: str) -> str:
    """``text`` with control characters (ANSI escapes, NUL, bidi overrides, lone surrogates) as
    visible escapes (``\\x1b``, ``\\u202e``): user text (a file name, a model's name) reaches the
    terminal and the JUnit XML only this way.  Newlines and tabs stay."""
    if not _UNPRINTABLE.search(text):
        return text
    return _UNPRINTABLE.sub(lambda m: f"\\x{ord(m.group()):02x}" if ord(m.group()) < 0x100
                            else f"\\u{ord(m.group()):04x}", text)


def printable_doc(obj):
    """A copy of a JSON-like document with :func:`printable` applied to every string (keys too)."""
    if isinstance(obj, str):
        return printable(obj)
    if isinstance(obj, dict):
        return {printable(k) if isinstance(k, str) else k: printable_doc(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [printable_doc(v) for v in obj]
    return obj


def did_you_mean(name: str, known: Iterable[str], *, what: str = "names") -> str:
    """A hint: close matches first, then the list of valid names."""
    known_list = sorted(set(known))
    close = difflib.get_close_matches(name, known_list, n=3, cutoff=0.6)
    parts: list[str] = []
    if close:
        parts.append("did you mean " + " or ".join(f"'{c}'" for c in close) + "?")
    if known_list:
        shown: Sequence[str] = known_list if len(known_list) <= 40 else known_list[:40] + ["..."]
        parts.append(f"known {what}: " + ", ".join(shown))
    else:
        parts.append(f"no {what} are known here")
    return " ".join(parts)
