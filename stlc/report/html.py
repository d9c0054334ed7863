"""Certificate → one self-contained HTML file (the only jinja2 importer of stlc).

The templates live in the packaged ``templates`` folder (``reports/templates/`` in a checkout,
see :mod:`stlc._resources`) and are read through a small loader over that Traversable.  The
environment autoescapes every value and uses :class:`jinja2.StrictUndefined`, so a missing
view key is an error, never an empty string.  CSS is inlined and figures are inline SVG, so the
file can be mailed or archived as a CI artifact; nothing is fetched over the network.
"""

from __future__ import annotations

import json
import os
import posixpath
from collections import OrderedDict
from pathlib import Path
from typing import Any, Iterable, Sequence

import jinja2
from markupsafe import Markup

from .. import _resources
from ..errors import UsageError
from ..io import write_atomic
from . import view as _view

TEMPLATE = "report.html.j2"
FIGURE_FORMATS = ("svg", "png", "pdf")


class _TraversableLoader(jinja2.BaseLoader):
    """Load templates from an :mod:`importlib.resources` Traversable (or a Path)."""

    def __init__(self, root: Any) -> None:
        self.root = root

    def get_source(self, environment: jinja2.Environment, template: str):
        parts = [p for p in template.split("/") if p]
        if not parts or any(p in (".", "..") or "\\" in p for p in parts) or posixpath.isabs(template):
            raise jinja2.TemplateNotFound(template)
        node = self.root
        for p in parts:
            node = node.joinpath(p)
        if not node.is_file():
            raise jinja2.TemplateNotFound(template)
        source = node.read_text(encoding="utf-8")
        return source, None, lambda: True

    def list_templates(self) -> list[str]:
        return sorted(p.name for p in self.root.iterdir() if p.is_file())


def environment() -> jinja2.Environment:
    """The report's Jinja environment: autoescape on, StrictUndefined, packaged templates."""
    return jinja2.Environment(
        loader=_TraversableLoader(_resources.data_dir("templates")),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )


_SVG_CACHE: "OrderedDict[tuple[str, str, str], str]" = OrderedDict()
_SVG_CACHE_SIZE = 32


def _svg(plot: str, data: Any, salt: str) -> str:
    """:func:`figures.render_svg`, memoised on the data's JSON text: a figure is a pure function
    of its data, and ``--report`` with ``--pdf`` (or a test) would otherwise draw it twice."""
    from . import figures

    key = (plot, salt, json.dumps(data, sort_keys=True, allow_nan=True))
    hit = _SVG_CACHE.get(key)
    if hit is not None:
        _SVG_CACHE.move_to_end(key)
        return hit
    svg = figures.render_svg(plot, data, salt=salt)
    _SVG_CACHE[key] = svg
    while len(_SVG_CACHE) > _SVG_CACHE_SIZE:
        _SVG_CACHE.popitem(last=False)
    return svg


def _draw(fig: dict) -> None:
    """Fill ``fig["svg"]`` (trusted markup from matplotlib) or ``fig["why"]``."""
    from . import figures

    if fig["why"]:
        return
    try:
        svg = _svg(fig["plot"], fig["data"], fig["key"])
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        fig["why"] = f"not available: the figure data is malformed ({type(exc).__name__}: {exc})"
        return
    fig["svg"] = Markup(figures.inline_svg(svg, fig["anchor"]))


def render_view(cert: Any, *, source_name: str | None = None) -> dict:
    """The view model with every figure drawn (``svg`` filled, or ``why`` set)."""
    v = _view.build_view(cert, source_name=source_name)
    for fig in v["figures"]:
        _draw(fig)
    interval = {"key": "interval", "anchor": "fig-interval", "title": "certified ≤ true ≤ falsified",
                "caption": "", "plot": "interval_plot", "data": v["verdict"]["interval"], "svg": "", "css": "fig",
                "alt": "the certified δ, the smallest violating ‖d‖ found and the Monte Carlo δ on one axis",
                "why": v["verdict"]["interval_why"]}
    _draw(interval)
    v["verdict"]["chart"] = interval
    return v


def html_text(cert: Any, *, source_name: str | None = None) -> str:
    """The report as HTML text (no file written)."""
    v = render_view(cert, source_name=source_name)
    return environment().get_template(TEMPLATE).render(v=v)


def figure_files(cert: Any, *, formats: Sequence[str] = ("svg",)) -> dict[str, bytes | str]:
    """Every available figure as ``{"<key>.<fmt>": data}``, drawn in memory."""
    from . import figures

    bad = [f for f in formats if f not in FIGURE_FORMATS]
    if bad:
        raise UsageError(f"unknown figure format '{bad[0]}'", hint=f"choose from {', '.join(FIGURE_FORMATS)}")
    v = _view.build_view(cert)
    reqs = list(v["figures"]) + [{"key": "interval", "plot": "interval_plot", "data": v["verdict"]["interval"],
                                  "why": v["verdict"]["interval_why"]}]
    out: dict[str, bytes | str] = {}
    for fig in reqs:
        if fig["why"]:
            continue
        for fmt in formats:
            try:
                data = figures.render_file(fig["plot"], fig["data"], salt=fig["key"], fmt=fmt)
            except (KeyError, IndexError, TypeError, ValueError):
                break  # the HTML says why; a file that cannot be drawn is simply not written
            out[f"{fig['key']}.{fmt}"] = data
    return out


def save_figures(cert: Any, folder: str | os.PathLike, *, formats: Sequence[str] = ("svg",),
                 inputs: Iterable[str | os.PathLike] = ()) -> list[Path]:
    """Write every available figure as ``<folder>/<key>.<fmt>``; returns the paths written."""
    from ..io import OutputPlan

    files = figure_files(cert, formats=formats)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    plan = OutputPlan(inputs)
    for name in files:
        plan.add(name, folder / name)
    plan.commit(files)
    return [folder / name for name in files]


def render_html(cert: Any, path: str | os.PathLike | None = None, *, source_name: str | None = None,
                figures_dir: str | os.PathLike | None = None, figure_formats: Sequence[str] = ("svg",),
                inputs: Iterable[str | os.PathLike] = ()) -> str:
    """Render ``cert`` (a ``stlc.certificate/1`` dict or a Certificate) as one self-contained
    HTML page and return it; write it atomically to ``path`` when given, and the figures into
    ``figures_dir`` when given.  ``inputs`` are files this run read (never overwritten).
    The same certificate always gives the same bytes."""
    inputs = list(inputs)
    text = html_text(cert, source_name=source_name)
    if path is not None:
        write_atomic(path, text, inputs=inputs)
    if figures_dir is not None:
        save_figures(cert, figures_dir, formats=figure_formats, inputs=inputs)
    return text


# ---------------------------------------------------------------------------------------------
# comparison and sweep pages (views: stlc.report.comparison)

COMPARISON_TEMPLATE = "comparison.html.j2"
SWEEP_TEMPLATE = "sweep.html.j2"


def _page(view: dict, template: str) -> str:
    _draw(view["chart"])
    return environment().get_template(template).render(v=view, stlc_version=view["stlc_version"])


def comparison_html(doc: Any) -> str:
    """A comparison (``stlc.comparison/1``) as one self-contained HTML page: the table, the
    bracket chart and the rankings.  A pure function of the document."""
    from .comparison import comparison_view

    return _page(comparison_view(doc), COMPARISON_TEMPLATE)


def sweep_html(doc: Any) -> str:
    """A sweep (``stlc.sweep/1``) as one self-contained HTML page: the plot, the best point and
    why, the table of points.  A pure function of the document."""
    from .comparison import sweep_view

    return _page(sweep_view(doc), SWEEP_TEMPLATE)


def comparison_plot_file(doc: Any, *, fmt: str = "svg") -> bytes:
    """The comparison's bracket chart as file bytes (``svg``, ``png`` or ``pdf``); a
    :class:`UsageError` when no row has a value to show."""
    from . import figures
    from .comparison import comparison_view

    fig = comparison_view(doc)["chart"]
    if fig["why"]:
        raise UsageError(f"--plot: {fig['why']}")
    return figures.render_file(fig["plot"], fig["data"], salt=fig["key"], fmt=fmt)


def sweep_plot_file(doc: Any, *, fmt: str = "svg") -> bytes:
    """The sweep's plot as file bytes (``svg``, ``png`` or ``pdf``); a :class:`UsageError`
    when the sweep cannot be plotted (three parameters or more, nothing to show)."""
    from . import figures
    from .comparison import sweep_view

    fig = sweep_view(doc)["chart"]
    if fig["why"]:
        raise UsageError(f"--plot: {fig['why']}")
    return figures.render_file(fig["plot"], fig["data"], salt=fig["key"], fmt=fmt)


__all__ = ["render_html", "html_text", "render_view", "save_figures", "figure_files", "environment", "TEMPLATE",
           "comparison_html", "sweep_html", "sweep_plot_file", "comparison_plot_file"]
