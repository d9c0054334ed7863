"""The report's figures (the only matplotlib importer of stlc).

Each ``*_plot(data, ax=None)`` draws one figure from its data object (python-control style):
the dicts built by :mod:`stlc.report.figdata` carry every range, series, label and colour limit,
so the drawing here is thin and the data object is what the tests check.  A plot returns the
axes it drew on: one ``Axes`` or, for multi-panel figures, a list.  With ``ax=None`` a new
:class:`matplotlib.figure.Figure` is made; pyplot is never imported, so no global figure state
exists or leaks.  Legends sit below the axes, never over data.

:func:`render_svg` turns a figure request of :func:`stlc.report.view.figure_requests` into SVG
text with the SVG backend; the output is deterministic (``svg.hashsalt`` fixed, no date or
creator metadata, glyphs as paths), so the same certificate gives the same bytes.
:func:`inline_svg` makes that text fit for embedding in HTML (no XML prolog, no comments, ids
prefixed so that several figures can share a page).

Figures (Akella & Ames):
* :func:`histogram_plot`: Monte Carlo robustness per conjunct with the zero line (Fig. 3);
* :func:`trajectories_plot`: nominal against disturbed trajectories, and h_μ(x(t)) with the
  threshold h = 0 (Fig. 4);
* :func:`landscape_plot`: the δ⁰ inner objective min over μ of (∂h/∂x·f_cl + α(h)) / ‖∂h/∂x‖
  (eq. (8)) on 2-D slices through the argmin, with the safe-set boundary h = 0;
* :func:`robustness_map_plot`: nominal robustness over a slice of the initial set (Δ of Thm. 2);
* :func:`delta0_gamma_plot`: δ⁰ for α(h) = γ h against γ (log axis), with the boundary value;
* :func:`tube_plot`: the linearised reach tube proved at the certified δ;
* :func:`counterexample_plot`: the falsifying run, ‖d(t)‖ against δᵀ and h(t) against time;
* :func:`interval_plot`: certified δᵀ ≤ true bound ≤ δ_upper, with the paper's value;
* :func:`region_plot`: the cells of X₀ (a paving's, coloured by δ; the certified region's at a
  radius) on 2-D slices through the binding cell, with the counterexample x₀;
* :func:`phase_plane_plot`: the proven tube projected on a plane against the safe set, with
  Monte Carlo runs at δᵀ.
"""

from __future__ import annotations

import io
import math
import re
from contextlib import contextmanager
from typing import Any, Iterator, Mapping, Sequence

import matplotlib
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

C_NOMINAL = "#222222"
C_WORST = "#c0392b"
C_TYPICAL = "#2c7fb8"
C_OTHER = ("#7b3294", "#008837", "#e66101", "#5e3c99")
C_OK = "#1a7f37"
C_BAD = "#c0392b"
C_PAPER = "#777777"

_STYLE = {
    "font.size": 9.0,
    "axes.titlesize": 9.5,
    "axes.labelsize": 9.0,
    "legend.fontsize": 8.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "figure.dpi": 100.0,
    "savefig.dpi": 100.0,
    "svg.fonttype": "path",
    "svg.image_inline": True,
    "path.simplify": True,
    "font.family": ["DejaVu Sans"],
}


@contextmanager
def style(salt: str = "stlc") -> Iterator[None]:
    """The report's matplotlib settings, and a fixed ``svg.hashsalt`` (deterministic ids)."""
    with matplotlib.rc_context({**_STYLE, "svg.hashsalt": f"stlc-{salt}"}):
        yield


def _label(s: Any) -> str:
    """User text as a literal matplotlib label (``$`` would start mathtext)."""
    return str(s).replace("\\", "\\\\").replace("$", r"\$")


def _new_axes(ax: Any, nrows: int = 1, ncols: int = 1, *, figsize: tuple[float, float]) -> tuple[Figure, Any]:
    if ax is not None:
        return (ax.figure if hasattr(ax, "figure") else ax[0].figure), ax
    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, (axes[0, 0] if nrows * ncols == 1 else list(axes.ravel()))


# ---------------------------------------------------------------------------------------------


def _nan(xs: Sequence[Any]) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in xs], dtype=float)


def _grid_arr(rows: Sequence[Sequence[Any]]) -> np.ndarray:
    return np.array([[np.nan if v is None else v for v in r] for r in rows], dtype=float)


def _legend_below(fig: Figure, handles: list, labels: list, ncols: int = 3) -> None:
    """One figure legend under the axes (never over data), with no more columns than the
    figure's width holds for its longest label (a legend wider than the figure is clipped)."""
    if handles:
        size = matplotlib.rcParams["legend.fontsize"]
        size = size if isinstance(size, (int, float)) else 8.0
        per_char = 0.55 * size / 72.0                       # inches per character, DejaVu Sans
        longest = max(len(str(lb)) for lb in labels) + 5    # the handle and the column gap
        fit = max(1, int(fig.get_figwidth() / (per_char * longest)))
        fig.legend(handles, labels, loc="outside lower center", ncols=max(1, min(ncols, len(handles), fit)),
                   frameon=False)


def histogram_plot(data: Mapping, ax=None):
    """Monte Carlo robustness (the paper's Fig. 3) from :func:`~stlc.report.figdata.histogram_data`:
    one panel per conjunct (or one for ψ), bars red on the violating side ρ < 0, the zero line
    when it is near the data and the minimum ρ."""
    panels = data["panels"]
    if not panels:
        raise ValueError("no histogram panels")
    fig, axes = _new_axes(ax, 1, len(panels), figsize=(10.0, 3.0))
    axes = axes if isinstance(axes, list) else [axes]
    handles: dict[str, Any] = {}
    for a, p in zip(axes, panels):
        edges, counts = _nan(p["edges"]), _nan(p["counts"])
        if len(edges) != len(counts) + 1 or not len(counts):
            raise ValueError("histogram needs len(edges) == len(counts) + 1")
        colors = [C_BAD if r <= 0 else C_TYPICAL for r in edges[1:]]
        a.bar(edges[:-1], counts, width=np.diff(edges), align="edge", color=colors, edgecolor="white",
              linewidth=0.4)
        if p["zero_shown"]:
            handles["ρ = 0 (violation to the left)"] = a.axvline(0.0, color=C_BAD, linestyle="--", linewidth=1.2)
        mr = p.get("min_robustness")
        if mr is not None:
            handles["minimum ρ"] = a.axvline(mr, color=C_NOMINAL, linewidth=0.9, linestyle=":")
        a.set_xlim(*p["xlim"])
        a.set_xlabel("robustness ρ")
        a.set_ylabel("trials")
        title = _label(p["title"]) + (f"\nmin ρ = {mr:.4g}" if mr is not None else "")
        if p.get("note"):
            title += f"; {_label(p['note'])}"
        a.set_title(title, fontsize=8.5)
    if data.get("title"):
        fig.suptitle(_label(data["title"]), fontsize=9.5)
    _legend_below(fig, list(handles.values()), list(handles.keys()))
    return axes if len(axes) > 1 else axes[0]


_ROLE = {"nominal": (C_NOMINAL, "--", 1.5), "worst": (C_WORST, "-", 1.4), "typical": (C_TYPICAL, "-", 0.9)}


def trajectories_plot(data: Mapping, ax=None):
    """Nominal against disturbed runs (the paper's Fig. 4) from
    :func:`~stlc.report.figdata.trajectories_data`: one panel per state and per predicate
    h_μ(x(t)) with its threshold.  Returns the list of axes."""
    panels, runs = data["panels"], data["runs"]
    if not runs or not panels:
        raise ValueError("no trajectories")
    n = len(panels)
    ncols = 3 if n > 4 else 2 if n > 1 else 1
    nrows = -(-n // ncols)
    if ax is None:
        fig, axes = _new_axes(None, nrows, ncols, figsize=(10.0, 2.3 * nrows + 0.7))
        axes = axes if isinstance(axes, list) else [axes]
    else:
        axes = list(ax)
        fig = axes[0].figure
    if len(axes) < n:
        raise ValueError(f"trajectories_plot needs {n} axes, got {len(axes)}")
    index = {p["key"]: k for k, p in enumerate(panels)}
    handles: dict[str, Any] = {}
    others = 0
    # disturbed runs first, the nominal run on top of them
    for r in sorted(runs, key=lambda r: r["role"] == "nominal"):
        color, ls, lw = _ROLE.get(r["role"], (C_OTHER[others % len(C_OTHER)], "-.", 1.0))
        others += r["role"] == "other"
        t = _nan(r["times"])
        for key, vals in r["values"].items():
            if key in index:
                line, = axes[index[key]].plot(t, _nan(vals), color=color, linestyle=ls, linewidth=lw)
                handles.setdefault(_label(r["legend"]), line)
    for a, p in zip(axes, panels):
        a.set_title(_label(p["title"]))
        if p["threshold"] is not None:
            a.axhline(p["threshold"], color=C_BAD, linestyle=":", linewidth=1.0)
        a.set_xlim(*data["xlim"])
        a.set_xlabel(data["xlabel"])
    for a in axes[n:]:
        a.set_visible(False)
    _legend_below(fig, list(handles.values()), list(handles.keys()), ncols=2)
    return axes[:n]


def landscape_plot(data: Mapping, ax=None):
    """δ⁰ landscape from :func:`~stlc.report.figdata.landscape_data`: per slice the inner
    objective on a diverging map centred at 0 (its own clipped scale and colour bar), the safe
    set's boundary h = 0 (black), the objective's zero level (dashed) and the argmin (★)."""
    from matplotlib.colors import TwoSlopeNorm

    slices = data["slices"]
    if not slices:
        raise ValueError("no landscape slices")
    n = len(slices)
    ncols = min(3, n)
    nrows = -(-n // ncols)
    if ax is None:
        # about 5 in per slice: one slice of a planar system should not be stretched to the full width
        fig, axes = _new_axes(None, nrows, ncols, figsize=(min(10.0, 5.0 * ncols + 0.6), 3.3 * nrows + 0.4))
        axes = axes if isinstance(axes, list) else [axes]
    else:
        axes = list(ax)
        fig = axes[0].figure
    handles: dict[str, Any] = {}
    for a, s in zip(axes, slices):
        x, y, v = _nan(s["x"]), _nan(s["y"]), _grid_arr(s["values"])
        if v.shape != (len(y), len(x)):
            raise ValueError("landscape values must be len(y) × len(x)")
        nm = s["norm"]
        norm = TwoSlopeNorm(vmin=nm["vmin"], vcenter=nm["vcenter"], vmax=nm["vmax"])
        a.set_facecolor("#e8e8e8")  # outside the safe set: grey, not the colour of 0
        mesh = a.pcolormesh(x, y, np.ma.masked_invalid(v), shading="nearest", cmap=data["cmap"], norm=norm,
                            rasterized=True)
        if s["empty"]:
            a.text(0.5, 0.5, "no point of this slice\nlies in the safe set", transform=a.transAxes,
                   ha="center", va="center", color=C_PAPER)
        if s.get("h") is not None:
            h = _grid_arr(s["h"])
            if np.nanmin(h) < 0 < np.nanmax(h):
                a.contour(x, y, h, levels=[0.0], colors="black", linewidths=1.2)
                handles["boundary h = 0 of the safe set"] = Line2D([], [], color="black", linewidth=1.2)
        if s["negative"] and np.nanmax(v) > 0:
            a.contour(x, y, np.ma.masked_invalid(v), levels=[0.0], colors=C_NOMINAL, linewidths=0.9,
                      linestyles="--")
            handles["objective = 0"] = Line2D([], [], color=C_NOMINAL, linewidth=0.9, linestyle="--")
        if s.get("argmin"):
            handles["argmin"], = a.plot([s["argmin"][0]], [s["argmin"][1]], marker="*", markersize=12,
                                        color="#ffb000", markeredgecolor="black", linestyle="none",
                                        clip_on=False, zorder=5)  # argmins often lie on the domain's corner
        a.set_xlabel(_label(s["xlabel"]))
        a.set_ylabel(_label(s["ylabel"]))
        a.grid(False)
        fig.colorbar(mesh, ax=a, label=_label(data["cbar_label"]), shrink=0.9, extend="both")
    for a in axes[n:]:
        a.set_visible(False)
    _legend_below(fig, list(handles.values()), list(handles.keys()))
    return axes[:n]


def robustness_map_plot(data: Mapping, ax=None):
    """Nominal robustness over a slice of the initial set (Δ of Theorem 2) from
    :func:`~stlc.report.figdata.robustness_map_data`: colour limits from the data object
    (a minimum span; diverging at 0 when ρ changes sign), the ρ = 0 contour and the minimum."""
    from matplotlib.colors import Normalize, TwoSlopeNorm

    x, y, v = _nan(data["x"]), _nan(data["y"]), _grid_arr(data["values"])
    if v.shape != (len(y), len(x)):
        raise ValueError("robustness map values must be len(y) × len(x)")
    fig, ax = _new_axes(ax, figsize=(5.2, 4.2))
    if data["diverging"]:
        norm, cmap = TwoSlopeNorm(vmin=data["vmin"], vcenter=0.0, vmax=data["vmax"]), "RdBu"
    else:
        norm, cmap = Normalize(vmin=data["vmin"], vmax=data["vmax"]), "viridis"
    mesh = ax.pcolormesh(x, y, np.ma.masked_invalid(v), shading="nearest", cmap=cmap, norm=norm, rasterized=True)
    handles = []
    if data["zero_contour"]:
        ax.contour(x, y, v, levels=[0.0], colors="black", linewidths=1.2)
        handles.append(Line2D([], [], color="black", linewidth=1.2, label="ρ = 0"))
    m = data["min"]
    handles.append(ax.plot([m["x"]], [m["y"]], marker="v", color="#ffb000", markeredgecolor="black",
                           markersize=8, linestyle="none", clip_on=False, zorder=5,
                           label=f"minimum ρ = Δ = {m['value']:.4g}")[0])
    ax.set_xlabel(_label(data["xlabel"]))
    ax.set_ylabel(_label(data["ylabel"]))
    ax.grid(False)
    fig.colorbar(mesh, ax=ax, label="nominal robustness ρ" + (" (span widened)" if data["widened"] else ""))
    _legend_below(fig, handles, [h.get_label() for h in handles])
    return ax


def tube_plot(data: Mapping, ax=None):
    """The linearised reach tube proved at the certified δ, from
    :func:`~stlc.report.figdata.tube_data`: per state the band [lower, upper](t) that contains
    every disturbed trajectory from X₀, the equilibrium (dotted) and the domain (dashed)."""
    states = data["states"]
    n = max(1, len(states))
    ncols = 2 if n > 1 else 1
    nrows = math.ceil(n / ncols)
    fig, axes = _new_axes(ax, nrows, ncols, figsize=(10.0, 2.0 * nrows + 0.7))
    flat = list(np.atleast_1d(axes).ravel())
    t = _nan(data["t"])                   # box j on [t_j, t_{j+1}]: a step curve
    tt = np.repeat(t, 2)[1:-1] if t.size else t
    handles: dict[str, Any] = {}
    for a, s in zip(flat, states):
        lo, hi = _nan(s["lower"]), _nan(s["upper"])
        handles["tube at the certified δ"] = a.fill_between(tt, np.repeat(lo, 2), np.repeat(hi, 2),
                                                            color="#4c72b0", alpha=0.35, linewidth=0)
        if s["centre"] is not None:
            handles["equilibrium x*"] = a.axhline(s["centre"], color="#4c72b0", linewidth=0.8, linestyle=":")
        if s["domain"]:
            for v in s["domain"]:
                handles["domain X"] = a.axhline(v, color="#c44e52", linestyle="--", linewidth=1.0)
        a.set_ylabel(_label(s["label"]))
        a.set_xlabel(data["xlabel"])
        a.set_xlim(*data["xlim"])
    for a in flat[len(states):]:
        a.set_visible(False)
    _legend_below(fig, list(handles.values()), list(handles.keys()))
    return flat[:len(states)] if len(states) > 1 else flat[0]


def delta0_gamma_plot(data: Mapping, ax=None):
    """δ⁰(γ) for α(h) = γh from :func:`~stlc.report.figdata.delta0_gamma_data`: the
    certificate's values on a log γ axis (nulls leave gaps), δ = 0, the γ used, the largest
    value over γ and, when recorded, the boundary value (the γ → ∞ asymptote)."""
    g, val = _nan(data["gamma"]), _nan(data["value"])
    if not len(g) or not (g > 0).all():
        raise ValueError("γ must be positive for a log axis")
    fig, ax = _new_axes(ax, figsize=(5.2, 4.0))
    handles = [ax.plot(g, val, marker="o", markersize=3.5, color=C_TYPICAL, linewidth=1.4,
                       label="δ⁰(γ), the certificate's values")[0]]
    ax.set_xscale("log")
    handles.append(ax.axhline(0.0, color=C_BAD, linestyle="--", linewidth=1.0, label="δ⁰ = 0"))
    if data.get("boundary_value") is not None:
        bv = data["boundary_value"]
        handles.append(ax.axhline(bv, color=C_NOMINAL, linestyle=":", linewidth=1.2,
                                  label=f"γ → ∞ limit (boundary value) = {bv:.4g}"))
    top = data.get("largest")
    if top:
        handles.append(ax.plot([top["gamma"]], [top["value"]], marker="*", markersize=11, color="#ffb000",
                               markeredgecolor="black", linestyle="none",
                               label=top.get("label") or f"largest: δ⁰ = {top['value']:.4g}")[0])
    if data.get("gamma_used") is not None:
        handles.append(ax.axvline(data["gamma_used"], color=C_PAPER, linestyle="-.", linewidth=1.0,
                                  label=f"γ used = {data['gamma_used']:.3g}"))
    ax.set_ylim(*data["ylim"])
    ax.set_xlabel(data["xlabel"])
    ax.set_ylabel(data["ylabel"])
    _legend_below(fig, handles, [h.get_label() for h in handles], ncols=1)
    return ax


def counterexample_plot(data: Mapping, ax=None):
    """The falsifier's counterexample against time from
    :func:`~stlc.report.figdata.counterexample_data`: the states, ‖d(t)‖₂ (held between
    samples) against δᵀ, and h(t) of each predicate with the threshold 0 and the failing point.
    Returns the three axes (two without predicates)."""
    with_h = bool(data["predicates"])
    k = 3 if with_h else 2
    axes = _new_axes(None, 1, k, figsize=(10.0, 3.6))[1] if ax is None else list(ax)
    t = _nan(data["times"])
    a0 = axes[0]
    for j, s in enumerate(data["states"]):
        a0.plot(t, _nan(s["values"]), color=(C_WORST, *C_OTHER)[j % (1 + len(C_OTHER))], linewidth=1.2,
                label=_label(s["label"]))
    a0.set_title("states of the counterexample")
    a1 = axes[1]
    if data["d_times"]:
        a1.step(_nan(data["d_times"]), _nan(data["d_norm"]), where="post", color=C_WORST, linewidth=1.3,
                label="‖d(t)‖₂")
    if data["delta"] is not None:
        a1.axhline(data["delta"], color=C_WORST, linestyle=":", linewidth=1.0,
                   label=f"counterexample δ = {data['delta']:.4g}")
    if data["certified"] is not None:
        a1.axhline(data["certified"], color=C_OK, linestyle="--", linewidth=1.2,
                   label=f"certified δᵀ = {data['certified']:.4g}")
    a1.set_ylim(bottom=0.0)
    a1.set_title(data["d_title"])
    if with_h:
        a2 = axes[2]
        b = data.get("binding")
        for j, p in enumerate(data["predicates"]):
            main = b is not None and p["name"] == b["predicate"]
            a2.plot(t, _nan(p["values"]), color=C_WORST if main else C_OTHER[j % len(C_OTHER)],
                    linewidth=1.5 if main else 1.0, label=_label(p["label"]))
        a2.axhline(0.0, color=C_BAD, linestyle="--", linewidth=1.0, label="threshold h = 0")
        if b is not None and b.get("value") is not None:
            a2.plot([b["time"]], [b["value"]], marker="X", markersize=9, color=C_BAD, markeredgecolor="black",
                    linestyle="none", label=_label(b["label"]))
        a2.set_title("predicates h(x(t))" + (f" (ρ = {data['robustness']:.3g})" if data["robustness"] is not None
                                             else ""))
    for a in axes[:k]:
        a.set_xlim(*data["xlim"])
        a.set_xlabel(data["xlabel"])
        a.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), frameon=False, ncols=2, fontsize=7.5)
    return axes[:k]


def interval_plot(data: Mapping, ax=None):
    """The verdict chart from :func:`~stlc.report.figdata.interval_data`: the band where the
    true largest safe δ lies, the markers, the ticks and range of the data object (scaled to
    the values, never to the search cap), off-scale values at the left edge."""
    fig, ax = _new_axes(ax, figsize=(5.0, 2.4))
    band = data.get("band")
    handles = []
    colors = {"true": "#cfe8d4", "open": "#eeeeee", "contradiction": "#f5b7b1"}
    if band:
        handles.append(ax.axvspan(band["lo"], band["hi"], ymin=0.3, ymax=0.7, color=colors[band["kind"]],
                                  label=band["label"]))
    style_ = {"certified": (C_OK, "D", 9), "upper": (C_BAD, "X", 9), "paper": (C_PAPER, "o", 8),
              "validated": (C_TYPICAL, "|", 16)}
    for m in data["markers"]:
        color, marker, size = style_[m["key"]]
        handles.append(ax.plot([m["value"]], [0.5], marker=marker, markersize=size, color=color, linestyle="none",
                               markeredgewidth=2 if marker == "|" else 1, label=m["label"])[0])
    for o in data.get("off_scale", []):
        if o["value"] > 0:  # a positive value far left: a mark on the edge
            handles.append(ax.plot([data["xlim"][0]], [0.5], marker="<", markersize=8, color=C_PAPER,
                                   linestyle="none", clip_on=False, label=o["label"])[0])
        else:  # no bound at all: named in the legend only
            handles.append(Line2D([], [], color="none", marker="none", label=o["label"]))
    if data["log"]:
        ax.set_xscale("log")
    ax.set_xlim(*data["xlim"])
    ax.set_xticks(data["ticks"], data["tick_labels"])
    ax.minorticks_off()
    ax.set_ylim(0, 1)
    ax.set_yticks([])
    ax.spines["left"].set_visible(False)
    ax.set_xlabel(data["xlabel"])
    ax.grid(True, axis="x")
    ax.grid(False, axis="y")
    _legend_below(fig, handles, [h.get_label() for h in handles], ncols=2)
    return ax



def bracket_plot(data: Mapping, ax=None):
    """The comparison's bracket chart from :func:`~stlc.report.figdata.bracket_data`: per row
    the bar from the certified δ (◆) to the smallest violating ‖d‖ found (✕), on one shared
    axis; an open bar (no violation found) runs to the right edge, a contradiction is red."""
    rows = data["rows"]
    fig, ax = _new_axes(ax, figsize=(10.0, 0.5 * len(rows) + 1.6))
    x0, x1 = data["xlim"]
    colors = {"bracket": "#9fd4ab", "open": "#dddddd", "every": "#9fd4ab", "contradiction": "#f5b7b1"}
    handles: dict[str, Any] = {}
    for r in rows:
        y, c, u, kind = r["y"], r["certified"], r["upper"], r["kind"]
        if kind in ("bracket", "contradiction"):
            lo, hi = sorted((c, u))
        elif kind == "open":
            lo, hi = c, x1
        elif kind == "every":
            lo, hi = x0, x1
        else:
            lo = hi = None
        if lo is not None:
            label = {"bracket": "the true largest safe δ lies here", "open": "no violation found",
                     "every": "certified for every δ", "contradiction": "contradiction: violated below δ"}[kind]
            handles[label] = ax.barh([y], [hi - lo], left=[lo], height=0.42, color=colors[kind], edgecolor="none")
        if c is not None and kind in ("contradiction", "unsound"):
            handles["claimed δ, contradicted"], = ax.plot([c], [y], marker="D", markersize=8, color=C_BAD,
                                                          markerfacecolor="none", linestyle="none")
        elif c is not None:
            handles["certified δ (proof)"], = ax.plot([c], [y], marker="D", markersize=8, color=C_OK,
                                                      linestyle="none")
        if u is not None:
            handles["violation found at ‖d‖ (attack)"], = ax.plot([u], [y], marker="X", markersize=9,
                                                                  color=C_BAD, linestyle="none")
        if kind == "none":
            ax.text(x0, y, "  " + _label(r["text"]), va="center", ha="left", color=C_PAPER, fontsize=8)
    if data["log"]:
        ax.set_xscale("log")
    ax.set_xlim(x0, x1)
    ax.set_xticks(data["ticks"], data["tick_labels"])
    ax.minorticks_off()
    ax.set_ylim(*data["ylim"])
    ax.set_yticks([r["y"] for r in rows], [_label(r["label"]) for r in rows])
    ax.set_xlabel(data["xlabel"])
    ax.grid(True, axis="x")
    ax.grid(False, axis="y")
    _legend_below(fig, list(handles.values()), list(handles.keys()), ncols=2)
    return ax


def sweep_plot(data: Mapping, ax=None):
    """A one-parameter sweep from :func:`~stlc.report.figdata.sweep_data`: certified δ and
    δ_upper against the parameter, the bracket between them shaded, the best point (★),
    points certified for every δ (▲ at the top), not certified (○ on the axis) and model
    errors (grey ×)."""
    fig, ax = _new_axes(ax, figsize=(8.0, 4.4))
    x = _nan(data["x"])
    cert, upper = _nan(data["certified"]), _nan(data["upper"])
    lo, hi = _nan(data["band_lo"]), _nan(data["band_hi"])
    handles = []
    if np.isfinite(lo).any():
        handles.append(ax.fill_between(x, lo, hi, where=np.isfinite(lo) & np.isfinite(hi), color="#cfe8d4",
                                       linewidth=0, interpolate=False, label="bracket: the true largest safe δ"))
    handles.append(ax.plot(x, cert, marker="D", markersize=4, color=C_OK, linewidth=1.6,
                           label="certified δ (proof)")[0])
    if np.isfinite(upper).any():
        handles.append(ax.plot(x, upper, marker="X", markersize=5, color=C_BAD, linewidth=1.3, linestyle="--",
                               label="falsified δ_upper (attack)")[0])
    y0, y1 = data["ylim"]
    if data["every"]:
        handles.append(ax.plot(data["every"], [y1] * len(data["every"]), marker="^", color=C_OK, linestyle="none",
                               clip_on=False, label="certified for every δ")[0])
    if data["failed"]:
        handles.append(ax.plot(data["failed"], [0.0] * len(data["failed"]), marker="o", markerfacecolor="none",
                               color=C_BAD, linestyle="none", clip_on=False, label="not certified")[0])
    if data["errors"]:
        handles.append(ax.plot(data["errors"], [0.0] * len(data["errors"]), marker="x", color=C_PAPER,
                               linestyle="none", clip_on=False, label="model error at this value")[0])
    b = data.get("best")
    if b:
        handles.append(ax.plot([b["x"]], [b["y"]], marker="*", markersize=15, color="#ffb000",
                               markeredgecolor="black", linestyle="none", clip_on=False, zorder=5,
                               label=_label(b["label"]))[0])
    if data["log"]:
        ax.set_xscale("log")
    ax.set_xlim(*data["xlim"])
    ax.set_ylim(y0, y1)
    ax.set_xlabel(_label(data["xlabel"]))
    ax.set_ylabel(data["ylabel"])
    _legend_below(fig, handles, [h.get_label() for h in handles], ncols=2)
    return ax


def sweep_map_plot(data: Mapping, ax=None):
    """A two-parameter sweep from :func:`~stlc.report.figdata.sweep_map_data`: the certified δ
    as a heat map (grey where nothing is certified), contour lines at the data object's levels,
    and the best point (★)."""
    fig, ax = _new_axes(ax, figsize=(6.4, 4.8))
    v = _grid_arr(data["values"])
    xe, ye = _nan(data["x_edges"]), _nan(data["y_edges"])
    if v.shape != (len(ye) - 1, len(xe) - 1):
        raise ValueError("sweep map values must be len(y) × len(x)")
    ax.set_facecolor("#d9d9d9")
    mesh = ax.pcolormesh(xe, ye, np.ma.masked_invalid(v), shading="flat", cmap="viridis", vmin=data["vmin"],
                         vmax=data["vmax"] if data["vmax"] > data["vmin"] else data["vmin"] + 1e-12,
                         rasterized=True)
    handles = []
    if data["levels"]:
        cs = ax.contour(_nan(data["x"]), _nan(data["y"]), np.ma.masked_invalid(v), levels=data["levels"],
                        colors="white", linewidths=0.9)
        ax.clabel(cs, fmt=lambda t: f"{t:.3g}", fontsize=7)
        handles.append(Line2D([], [], color="white", linewidth=0.9, label="contours of certified δ"))
    if data["every"]:
        pts = np.array(data["every"], dtype=float)
        handles.append(ax.plot(pts[:, 0], pts[:, 1], marker="^", color="white", markeredgecolor="black",
                               linestyle="none", label="certified for every δ")[0])
    b = data.get("best")
    if b:
        handles.append(ax.plot([b["x"]], [b["y"]], marker="*", markersize=15, color="#ffb000",
                               markeredgecolor="black", linestyle="none", clip_on=False, zorder=5,
                               label=_label(b["label"]))[0])
    if data["log_x"]:
        ax.set_xscale("log")
    if data["log_y"]:
        ax.set_yscale("log")
    ax.set_xlim(xe[0], xe[-1])
    ax.set_ylim(ye[0], ye[-1])
    ax.set_xlabel(_label(data["xlabel"]))
    ax.set_ylabel(_label(data["ylabel"]))
    ax.grid(False)
    fig.colorbar(mesh, ax=ax, label=data["cbar_label"])
    _legend_below(fig, handles, [h.get_label() for h in handles], ncols=1)
    return ax


def region_plot(data: Mapping, ax=None):
    """The cells of X₀ on 2-D slices from :func:`~stlc.report.figdata.region_data`: one row per
    layer, one panel per pair of dimensions.  Paving cells are filled by their δ on the layer's
    colour scale (a colour bar per row; grey and hatched where not proved), the binding cell
    outlined; region cells green (certified) or red (not); X₀'s box dashed; the counterexample
    x₀ as ✕.  Returns the list of axes."""
    from matplotlib.collections import PatchCollection
    from matplotlib.colors import Normalize
    from matplotlib.patches import Rectangle

    panels, layers = data["panels"], data["layers"]
    if not panels:
        raise ValueError("no region panels")
    ncols = max(1, int(data["ncols"]))
    nrows = len(layers)
    if ax is None:
        fig, axes = _new_axes(None, nrows, ncols, figsize=(min(10.0, 4.4 * ncols + 1.2), 3.6 * nrows + 0.6))
        axes = axes if isinstance(axes, list) else [axes]
    else:
        axes = list(ax)
        fig = axes[0].figure
    if len(axes) < len(panels):
        raise ValueError(f"region_plot needs {len(panels)} axes, got {len(axes)}")
    handles: dict[str, Any] = {}
    for a, p in zip(axes, panels):
        L = layers[p["layer"]]
        rects = [Rectangle((c["x"][0], c["y"][0]), c["x"][1] - c["x"][0], c["y"][1] - c["y"][0]) for c in p["cells"]]
        if L["kind"] == "paving":
            norm = Normalize(vmin=L["vmin"], vmax=L["vmax"])
            vals = np.array([np.nan if c["value"] is None else c["value"] for c in p["cells"]], dtype=float)
            cmap = matplotlib.colormaps[L["cmap"]].with_extremes(bad="#bbbbbb")
            coll = PatchCollection(rects, cmap=cmap, norm=norm, edgecolor="white", linewidth=0.6)
            coll.set_array(np.ma.masked_invalid(vals))
            coll.set_gid("cells")
            a.add_collection(coll)
            if np.isnan(vals).any():
                for c in p["cells"]:
                    if c["value"] is None:
                        a.add_patch(Rectangle((c["x"][0], c["y"][0]), c["x"][1] - c["x"][0], c["y"][1] - c["y"][0],
                                              facecolor="none", edgecolor="#666666", hatch="//", linewidth=0.0))
                handles["not proved at δ = 0"] = Rectangle((0, 0), 1, 1, facecolor="#bbbbbb", hatch="//",
                                                           edgecolor="#666666")
            for c in p["cells"]:
                if c.get("binding"):
                    handles["binding cell (smallest δ)"] = a.add_patch(Rectangle(
                        (c["x"][0], c["y"][0]), c["x"][1] - c["x"][0], c["y"][1] - c["y"][0], facecolor="none",
                        edgecolor="#ff7f0e", linewidth=2.0, zorder=4))
            # one colour bar per row, beside its last panel
            if p is [q for q in panels if q["layer"] == p["layer"]][-1]:
                fig.colorbar(coll, ax=[axes[k] for k, q in enumerate(panels) if q["layer"] == p["layer"]],
                             label=_label(L["cbar_label"]), shrink=0.9)
        else:
            colors = [C_OK if c["certified"] else "#f1a9a0" for c in p["cells"]]
            coll = PatchCollection(rects, facecolor=colors, edgecolor="white", linewidth=0.6)
            coll.set_gid("cells")
            a.add_collection(coll)
            if any(c["certified"] for c in p["cells"]):
                handles[f"certified at δ = {L['delta']:.4g}"] = Rectangle((0, 0), 1, 1, facecolor=C_OK)
            if any(not c["certified"] for c in p["cells"]):
                handles["not certified"] = Rectangle((0, 0), 1, 1, facecolor="#f1a9a0")
        (bx0, bx1), (by0, by1) = p["x0_box"]
        handles["X₀"] = a.add_patch(Rectangle((bx0, by0), bx1 - bx0, by1 - by0, facecolor="none",
                                               edgecolor=C_NOMINAL, linestyle="--", linewidth=1.0, zorder=3))
        if p["x0"] is not None:
            handles[_label(data["x0_label"])], = a.plot([p["x0"][0]], [p["x0"][1]], marker="X", markersize=10,
                                                        color=C_BAD, markeredgecolor="black", linestyle="none",
                                                        clip_on=False, zorder=6)
        a.set_xlim(*p["xlim"])
        a.set_ylim(*p["ylim"])
        a.set_xlabel(_label(p["xlabel"]))
        a.set_ylabel(_label(p["ylabel"]))
        a.set_title(_label(L["title"]), fontsize=8.5)
        a.grid(False)
    for a in axes[len(panels):]:
        a.set_visible(False)
    _legend_below(fig, list(handles.values()), list(handles.keys()))
    return axes[:len(panels)]


def phase_plane_plot(data: Mapping, ax=None):
    """The proven tube against the safe set from :func:`~stlc.report.figdata.phase_plane_data`:
    each box of the tube projected on the plane (translucent blue), the region h < 0 of the
    binding predicate (light red) with its zero level set (black), the tube's initial box
    (dashed) and the Monte Carlo runs over them."""
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Rectangle

    fig, ax = _new_axes(ax, figsize=(6.4, 5.0))
    gx, gy, h = _nan(data["grid"]["x"]), _nan(data["grid"]["y"]), _grid_arr(data["grid"]["h"])
    if h.shape != (len(gy), len(gx)):
        raise ValueError("the grid's h must be len(y) × len(x)")
    handles = []
    if np.nanmin(h) < 0:
        ax.contourf(gx, gy, h, levels=[np.nanmin(h) - 1.0, 0.0], colors=["#f5b7b1"], alpha=0.7)
        handles.append(Rectangle((0, 0), 1, 1, facecolor="#f5b7b1", label=f"outside: h < 0"))
    if data["boundary"]:
        ax.contour(gx, gy, h, levels=[0.0], colors="black", linewidths=1.4)
        handles.append(Line2D([], [], color="black", linewidth=1.4,
                              label=_label(f"boundary h = 0 of {data['predicate_label']}")))
    from matplotlib.colors import LinearSegmentedColormap, Normalize

    # each box coloured by its time (dark early, light late), the largest drawn first: a tube
    # that grows (or shrinks) keeps its smaller boxes visible on top of the larger ones
    order = sorted(data["boxes"], key=lambda b: -(b["x"][1] - b["x"][0]) * (b["y"][1] - b["y"][0]))
    rects = [Rectangle((b["x"][0], b["y"][0]), b["x"][1] - b["x"][0], b["y"][1] - b["y"][0]) for b in order]
    cmap = LinearSegmentedColormap.from_list("tube", ["#1f4e8c", "#c6d7ee"])
    coll = PatchCollection(rects, cmap=cmap, norm=Normalize(*data["time_range"]), alpha=0.55, edgecolor="white",
                           linewidth=0.15)
    coll.set_array(np.array([0.5 * (b["t"][0] + b["t"][1]) for b in order], dtype=float))
    coll.set_gid("tube")
    ax.add_collection(coll)
    fig.colorbar(coll, ax=ax, label="time of the tube's box t (s)", shrink=0.85)
    handles.append(Rectangle((0, 0), 1, 1, facecolor="#6f93c7", alpha=0.7,
                             label=f"tube proved at δ = {data['tube_delta']:.4g}" if data["tube_delta"] is not None
                             else "tube"))
    if data["initial"]:
        (x0, x1), (y0, y1) = data["initial"]["x"], data["initial"]["y"]
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, facecolor="none", edgecolor=C_NOMINAL, linestyle="--",
                               linewidth=1.0, zorder=3))
        handles.append(Rectangle((0, 0), 1, 1, facecolor="none", edgecolor=C_NOMINAL, linestyle="--",
                                 label="the tube's initial box"))
    others: list = []
    for r in data["runs"]:
        line, = ax.plot(_nan(r["x"]), _nan(r["y"]), color=C_WORST if r["label"] == "worst" else C_NOMINAL,
                        linewidth=1.2 if r["label"] == "worst" else 0.7, alpha=0.9 if r["label"] == "worst" else 0.6,
                        zorder=4)
        if r["label"] == "worst":
            line.set_label("worst Monte Carlo run")
            handles.append(line)
        elif not others:
            others.append(line)
            line.set_label(f"Monte Carlo runs at δ = {data['delta']:.4g}" if data["delta"] is not None else "runs")
            handles.append(line)
    ax.set_xlim(*data["xlim"])
    ax.set_ylim(*data["ylim"])
    ax.set_xlabel(_label(data["xlabel"]))
    ax.set_ylabel(_label(data["ylabel"]))
    ax.grid(False)
    _legend_below(fig, handles, [hd.get_label() for hd in handles], ncols=2)
    return ax


PLOTS = {
    "histogram_plot": histogram_plot,
    "trajectories_plot": trajectories_plot,
    "landscape_plot": landscape_plot,
    "robustness_map_plot": robustness_map_plot,
    "delta0_gamma_plot": delta0_gamma_plot,
    "counterexample_plot": counterexample_plot,
    "tube_plot": tube_plot,
    "interval_plot": interval_plot,
    "bracket_plot": bracket_plot,
    "sweep_plot": sweep_plot,
    "sweep_map_plot": sweep_map_plot,
    "region_plot": region_plot,
    "phase_plane_plot": phase_plane_plot,
}


# ---------------------------------------------------------------------------------------------
# rendering


def figure_svg(fig: Figure) -> str:
    """A figure as standalone, deterministic SVG text (call inside :func:`style`)."""
    buf = io.StringIO()
    fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": None})
    return buf.getvalue()


def render_svg(plot: str, data: Any, *, salt: str) -> str:
    """Draw ``PLOTS[plot](data)`` in the report style and return standalone SVG text.
    Raises ValueError/KeyError/TypeError/IndexError on malformed data."""
    fn = PLOTS[plot]
    with style(salt):
        out = fn(data)
        fig = (out[0] if isinstance(out, list) else out).figure
        return figure_svg(fig)


def render_file(plot: str, data: Any, *, salt: str, fmt: str) -> bytes:
    """The figure as file bytes in ``fmt`` (``svg``, ``png`` or ``pdf``)."""
    if fmt == "svg":
        return render_svg(plot, data, salt=salt).encode("utf-8")
    with style(salt):
        out = PLOTS[plot](data)
        fig = (out[0] if isinstance(out, list) else out).figure
        buf = io.BytesIO()
        meta = {"Software": None} if fmt == "png" else {"Creator": None, "Producer": None, "CreationDate": None}
        fig.savefig(buf, format=fmt, dpi=150, metadata=meta)
        return buf.getvalue()


_ID = re.compile(r'\bid="([^"]+)"')
_REF = re.compile(r'(xlink:href="#|href="#|url\(#)([^")]+)')


def inline_svg(svg: str, prefix: str) -> str:
    """Standalone SVG → an ``<svg>`` element for inline HTML: the XML prolog, doctype,
    comments and metadata dropped, and every id (with its references) prefixed by ``prefix``
    so that figures never collide on one page."""
    start = svg.find("<svg")
    if start < 0:
        raise ValueError("not an SVG document")
    body = svg[start:]
    body = re.sub(r"<!--.*?-->", "", body, flags=re.S)
    body = re.sub(r"<metadata>.*?</metadata>", "", body, flags=re.S)
    seen: dict[str, int] = {}

    def _unique(m: re.Match) -> str:
        # matplotlib names an image by its content's hash: two identical rasters share an id
        n = seen[m.group(1)] = seen.get(m.group(1), 0) + 1
        return f'id="{prefix}-{m.group(1)}"' if n == 1 else f'id="{prefix}-{m.group(1)}-{n}"'

    body = _ID.sub(_unique, body)
    body = _REF.sub(lambda m: f"{m.group(1)}{prefix}-{m.group(2)}", body)
    body = re.sub(r"\n\s*\n", "\n", body)
    return body.strip() + "\n"


__all__ = ["histogram_plot", "trajectories_plot", "landscape_plot", "robustness_map_plot",
           "delta0_gamma_plot", "counterexample_plot", "interval_plot", "PLOTS", "style",
           "figure_svg", "render_svg", "render_file", "inline_svg", "tube_plot", "bracket_plot", "sweep_plot",
           "sweep_map_plot", "region_plot", "phase_plane_plot"]
