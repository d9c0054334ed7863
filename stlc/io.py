"""Output helpers: every file stlc writes is written atomically, and inputs are never overwritten."""

from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Any, Iterable

from .errors import UsageError


def _check_not_input(path: Path, inputs: Iterable[str | os.PathLike] = ()) -> None:
    for p in inputs:
        try:
            if Path(p).resolve() == path.resolve():
                raise UsageError(f"refusing to overwrite the input file '{p}'",
                                 hint="choose a different output path")
        except OSError:
            continue


def write_atomic(path: str | os.PathLike, data: str | bytes, *, inputs: Iterable[str | os.PathLike] = ()) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and ``os.replace``.

    A reader never sees a half-written file, and a crash leaves the old file intact.
    ``inputs`` are paths this run read; writing over one of them is a :class:`UsageError`.
    """
    target = Path(path)
    _check_not_input(target, inputs)
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise UsageError(f"cannot write '{target}': folder '{folder}' does not exist")
    mode = "wb" if isinstance(data, bytes) else "w"
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, mode, **({} if mode == "wb" else {"encoding": "utf-8", "newline": "\n"})) as fh:
            fh.write(data)
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def dumps_json(obj: Any) -> str:
    """Deterministic JSON: sorted keys off (schema order matters to readers), NaN forbidden."""
    return json.dumps(obj, indent=2, allow_nan=False) + "\n"


def write_json(dest: str, obj: Any, *, inputs: Iterable[str | os.PathLike] = ()) -> None:
    """Write JSON to a path, or to stdout when ``dest`` is ``-``."""
    text = dumps_json(obj)
    if dest == "-":
        sys.stdout.write(text)
        sys.stdout.flush()
    else:
        write_atomic(dest, text, inputs=inputs)
