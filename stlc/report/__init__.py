"""Render a certificate: HTML (Jinja), PDF (WeasyPrint), JUnit XML and the terminal summary.

A report is a pure function of a ``stlc.certificate/1`` document (see :mod:`stlc.results`):
the same JSON re-renders the same HTML.  The heavy libraries load on first use:

* :func:`render_html` — :mod:`stlc.report.html` (jinja2; figures through matplotlib)
* :func:`render_pdf` — :mod:`stlc.report.pdf` (WeasyPrint, the ``[pdf]`` extra)
* :func:`render_junit` — :mod:`stlc.report.junit` (stdlib)
* :func:`format_summary` / :func:`print_summary` — :mod:`stlc.report.terminal` (stdlib)
"""

from __future__ import annotations

from typing import Any

from .view import build_view, check_certificate, load_certificate


def render_html(cert: Any, path=None, **options: Any) -> str:
    from .html import render_html as _render

    return _render(cert, path, **options)


def render_pdf(cert: Any, path, **options: Any) -> bytes:
    from .pdf import render_pdf as _render

    return _render(cert, path, **options)


def render_junit(cert: Any, path=None, **options: Any) -> str:
    from .junit import render_junit as _render

    return _render(cert, path, **options)


def format_summary(cert: Any, **options: Any) -> str:
    from .terminal import format_summary as _format

    return _format(cert, **options)


def print_summary(cert: Any, stream=None, **options: Any) -> None:
    from .terminal import print_summary as _print

    _print(cert, stream, **options)


__all__ = ["render_html", "render_pdf", "render_junit", "format_summary", "print_summary",
           "build_view", "load_certificate", "check_certificate"]
