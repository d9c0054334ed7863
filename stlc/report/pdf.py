"""Certificate → PDF: the HTML report through WeasyPrint (the only weasyprint importer).

WeasyPrint is the optional ``[pdf]`` extra and is imported on first use.  When it is missing
(or its system libraries, Pango, are) the error is a :class:`~stlc.errors.UsageError`, exit 2,
with the install command.  The print style (A4, no navigation, the kernel source expanded)
comes from the ``@media print`` rules of ``report.css``.
"""

from __future__ import annotations

import logging
import os
from typing import Any, Iterable

from ..errors import UsageError
from ..io import write_atomic

INSTALL_HINT = 'pip install "stlc[pdf]"'


def _weasyprint():
    try:
        import weasyprint
    except ImportError as exc:
        raise UsageError("PDF output needs WeasyPrint, which is not installed",
                         hint=f"{INSTALL_HINT} (or drop --pdf)") from exc
    except OSError as exc:  # weasyprint is installed but cannot load Pango/GObject
        raise UsageError(f"WeasyPrint is installed but cannot load its system libraries: {exc}",
                         hint=f"install Pango (Debian: apt-get install libpango-1.0-0 libpangoft2-1.0-0), "
                              f"then {INSTALL_HINT}") from exc
    return weasyprint


def pdf_bytes(cert: Any, *, source_name: str | None = None) -> bytes:
    """The report as PDF bytes."""
    weasyprint = _weasyprint()
    from .html import html_text

    text = html_text(cert, source_name=source_name)
    # WeasyPrint logs every CSS property it ignores (e.g. the screen-only grid); not our user's concern
    log = logging.getLogger("weasyprint")
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        return weasyprint.HTML(string=text, base_url=None).write_pdf()
    finally:
        log.setLevel(level)


def render_pdf(cert: Any, path: str | os.PathLike, *, source_name: str | None = None,
               inputs: Iterable[str | os.PathLike] = ()) -> bytes:
    """Render ``cert`` as PDF, write it atomically to ``path`` and return the bytes."""
    data = pdf_bytes(cert, source_name=source_name)
    write_atomic(path, data, inputs=inputs)
    return data


__all__ = ["render_pdf", "pdf_bytes", "INSTALL_HINT"]
