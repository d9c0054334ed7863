"""Spec text → checked formula: parse (lark) → AST → lower (names, intervals) → IR.

Public entry points: :func:`parse_spec`, :func:`parse_expression`, :class:`Signature`,
:func:`print_spec`, :func:`classify`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable

from ..errors import SpecError
from . import ir
from .fragments import Conjunct, classify, certifiable
from .lower import Signature, lower_expression, lower_file
from .parse import parse_expression_ast, parse_file
from .printer import print_expr, print_formula, print_spec

#: the largest spec file read (a spec is text a person writes; a 10,000-line spec is ~300 KB)
MAX_SPEC_BYTES = 2 << 20

__all__ = ["parse_spec", "parse_expression", "read_spec_text", "Signature", "classify", "certifiable",
           "Conjunct", "print_spec", "print_formula", "print_expr", "ir"]


def read_spec_text(text_or_path: str | os.PathLike) -> tuple[str, str]:
    """(text, source name).  A ``Path``, or a string without a newline that names an existing
    file or ends in ``.stl``, is read as a file; anything else is spec text."""
    if isinstance(text_or_path, os.PathLike) or (
        isinstance(text_or_path, str) and "\n" not in text_or_path
        and (text_or_path.endswith(".stl") or Path(text_or_path).is_file())
    ):
        path = Path(text_or_path)
        try:
            if path.exists() and not path.is_file() and not path.is_dir():
                raise SpecError(f"'{path}' is not a regular file", where=str(path),
                                hint="give the path of a .stl spec file")
            size = path.stat().st_size
            if size > MAX_SPEC_BYTES:
                raise SpecError(f"the spec file has {size:,} bytes; a spec may have at most "
                                f"{MAX_SPEC_BYTES:,}", where=str(path), hint="is this really a spec file?")
            data = path.read_bytes()
        except FileNotFoundError:
            raise SpecError(f"spec file '{path}' does not exist", where=str(path),
                            hint="check the path") from None
        except IsADirectoryError:
            raise SpecError(f"'{path}' is a folder, not a spec file", where=str(path)) from None
        except OSError as exc:
            raise SpecError(f"cannot read '{path}': {exc.strerror}", where=str(path)) from None
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            line = data[: exc.start].count(b"\n") + 1
            raise SpecError("the spec file is not valid UTF-8 text", where=f"{path}:{line}",
                            hint="save the file as UTF-8") from None
        return text.removeprefix("\ufeff"), str(path)   # a UTF-8 byte-order mark is accepted, as in CSV and YAML
    text = str(text_or_path).removeprefix("\ufeff")
    if len(text) > MAX_SPEC_BYTES:
        raise SpecError(f"the spec has {len(text):,} characters; a spec may have at most "
                        f"{MAX_SPEC_BYTES:,}", where="<string>", hint="split the task into smaller specs")
    return text, "<string>"


def parse_spec(text_or_path: str | os.PathLike, signature: Signature | None = None, *,
               source: str | None = None) -> ir.Spec:
    """Parse and resolve one spec.  ``signature=None`` accepts no free names."""
    text, src = read_spec_text(text_or_path)
    if source is not None:
        src = source

    if "\x00" in text:
        raise SpecError("the spec contains a NUL byte", where=src, hint="is this a binary file?")
    return lower_file(parse_file(text, src), signature)


def parse_expression(text: str, *, names: Iterable[str] | None, source: str = "<string>",
                     line: int = 1, column: int = 1) -> ir.Expr:
    """Parse one arithmetic expression of the spec grammar (used by model files)."""
    node = parse_expression_ast(text, source=source, line=line, column=column)
    return lower_expression(node, None if names is None else list(names), source)
