"""The report's figures (the only matplotlib importer of stlc).

Each ``*_plot(data, ax=None)`` takes the certificate's data for one figure (python-control
style) and returns the axes it drew on: one ``Axes`` or, for multi-panel figures, a list.  With
``ax=None`` a new :class:`matplotlib.figure.Figure` is made; pyplot is never imported, so no
global figure state exists or leaks.  :func:`render_svg` turns a figure request of
:func:`stlc.report.view.figure_requests` into SVG text with the SVG backend; the output is
deterministic (``svg.hashsalt`` fixed, no date or creator metadata, glyphs as paths), so the
same certificate gives the same bytes.  :func:`inline_svg` makes that text fit for embedding in
HTML (no XML prolog, no comments, ids prefixed so that several figures can share a page).

Figures (Akella & Ames):
* :func:`histogram_plot`: Monte Carlo robustness ρ(ψ, x, 0) with the zero line (Fig. 3);
* :func:`trajectories_plot`: nominal against disturbed trajectories, and h_μ(x(t)) with the
  threshold h = 0 (Fig. 4);
* :func:`landscape_plot`: the δ⁰ inner objective min over μ of (∂h/∂x·f_cl + α(h)) / ‖∂h/∂x‖
  (eq. (8)) on 2-D slices through the argmin, with the safe-set boundary h = 0;
* :func:`robustness_map_plot`: nominal robustness over a slice of the initial set (Δ of Thm. 2);
* :func:`delta0_gamma_plot`: δ⁰ for α(h) = γ h against γ (log axis);
* :func:`counterexample_plot`: the falsifying run and ‖d(t)‖ against δᵀ;
* :func:`interval_plot`: certified δᵀ ≤ true bound ≤ δ_upper, with the paper's value.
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


def _arr(x: Any) -> np.ndarray:
    """A JSON list (with nulls) as a float array (NaN for null)."""
    if x is None:
        raise ValueError("missing data")
    a = np.array(x, dtype=object)
    a = np.where(a == None, np.nan, a)  # noqa: E711 (elementwise)
    return a.astype(float)


def _new_axes(ax: Any, nrows: int = 1, ncols: int = 1, *, figsize: tuple[float, float]) -> tuple[Figure, Any]:
    if ax is not None:
        return (ax.figure if hasattr(ax, "figure") else ax[0].figure), ax
    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, (axes[0, 0] if nrows * ncols == 1 else list(axes.ravel()))


# ---------------------------------------------------------------------------------------------


def histogram_plot(data: Mapping, ax=None):
    """Monte Carlo robustness histogram: bars from ``data["histogram"]`` (``edges``, ``counts``),
    red on the violating side ρ < 0, and the zero line (the paper's Fig. 3)."""
    hist = data["histogram"]
    edges, counts = _arr(hist["edges"]), _arr(hist["counts"])
    if len(edges) != len(counts) + 1 or len(counts) == 0:
        raise ValueError("histogram needs len(edges) == len(counts) + 1")
    _, ax = _new_axes(ax, figsize=(10.0, 3.3))
    left, width = edges[:-1], np.diff(edges)
    colors = [C_BAD if r <= 0 else C_TYPICAL for r in edges[1:]]
    ax.bar(left, counts, width=width, align="edge", color=colors, edgecolor="white", linewidth=0.4)
    ax.axvline(0.0, color=C_BAD, linestyle="--", linewidth=1.2, label="ρ = 0")
    mr = data.get("min_robustness")
    if isinstance(mr, (int, float)) and math.isfinite(mr):
        ax.axvline(mr, color=C_NOMINAL, linewidth=0.9, linestyle=":", label=f"min ρ = {mr:.4g}")
    lo, hi = min(edges[0], 0.0), max(edges[-1], 0.0)
    pad = 0.04 * (hi - lo if hi > lo else 1.0)
    ax.set_xlim(lo - pad, hi + pad)
    ax.set_xlabel("robustness ρ(ψ, x, 0)")
    ax.set_ylabel("trials")
    trials, sat = data.get("trials"), data.get("satisfied")
    if isinstance(trials, int) and isinstance(sat, int):
        ax.set_title(f"{sat} of {trials} trials satisfied")
    ax.legend(loc="upper left", frameon=False)
    return ax


def _traj_color(label: str, k: int) -> tuple[str, str, float]:
    if label == "nominal":
        return C_NOMINAL, "-", 1.6
    if label == "worst":
        return C_WORST, "-", 1.2
    if label == "typical":
        return C_TYPICAL, "-", 1.2
    return C_OTHER[k % len(C_OTHER)], "--", 1.0


def trajectories_plot(data: Mapping, ax=None):
    """Nominal against disturbed runs: one panel per state, then one per predicate h_μ(x(t))
    with the threshold h = 0 (the paper's Fig. 4).  Returns the list of axes."""
    trajs = [t for t in data["trajectories"] if isinstance(t, Mapping)]
    if not trajs:
        raise ValueError("no trajectories")
    n_states = max(_arr(t["states"]).shape[1] for t in trajs)
    names = list(data.get("state_names") or [])
    names += [f"x{j}" for j in range(len(names), n_states)]
    preds: list[str] = []
    for t in trajs:
        for p in (t.get("predicates") or {}):
            if p not in preds:
                preds.append(str(p))
    panels = n_states + len(preds)
    ncols = 3 if panels > 4 else 2 if panels > 1 else 1
    nrows = -(-panels // ncols)
    if ax is None:
        fig, axes = _new_axes(None, nrows, ncols, figsize=(10.0, 2.5 * nrows + 0.5))
        axes = axes if isinstance(axes, list) else [axes]
    else:
        axes = list(ax)
        fig = axes[0].figure
    if len(axes) < panels:
        raise ValueError(f"trajectories_plot needs {panels} axes, got {len(axes)}")
    for k, t in enumerate(trajs):
        label = str(t.get("label", f"trial {k}"))
        color, ls, lw = _traj_color(label, k)
        times = _arr(t["times"])
        states = _arr(t["states"])
        rho = t.get("robustness")
        legend = _label(label) + (f" (ρ = {rho:.3g})" if isinstance(rho, (int, float)) else "")
        for j in range(states.shape[1]):
            axes[j].plot(times, states[:, j], color=color, linestyle=ls, linewidth=lw, label=legend)
        for p, vals in (t.get("predicates") or {}).items():
            axes[n_states + preds.index(str(p))].plot(times, _arr(vals), color=color, linestyle=ls, linewidth=lw)
    for j in range(n_states):
        axes[j].set_title(_label(names[j]))
    for q, p in enumerate(preds):
        a = axes[n_states + q]
        a.axhline(0.0, color=C_BAD, linestyle="--", linewidth=1.0)
        a.set_title(f"h of {_label(p)} (threshold h = 0)")
    for a in axes[:panels]:
        a.set_xlabel("t (s)")
    for a in axes[panels:]:
        a.set_visible(False)
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncols=min(4, len(handles)), frameon=False)
    return axes[:panels]


def _grid(data: Mapping, key: str = "values") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x, y, v = _arr(data["x"]), _arr(data["y"]), _arr(data[key])
    if v.shape != (len(y), len(x)):
        raise ValueError(f"'{key}' must be len(y) × len(x) = {len(y)} × {len(x)}, got {v.shape}")
    return x, y, v


def landscape_plot(data: Sequence[Mapping], ax=None):
    """δ⁰ landscape: for each slice, the inner objective (NaN outside the safe set) as a colour
    map, the contour h = 0 (boundary of C_ω) in black and the argmin as a star.  One panel per
    slice, a shared colour bar.  Returns the list of axes."""
    slices = [s for s in data if isinstance(s, Mapping)]
    if not slices:
        raise ValueError("no landscape slices")
    n = len(slices)
    ncols = min(3, n)
    nrows = -(-n // ncols)
    if ax is None:
        fig, axes = _new_axes(None, nrows, ncols, figsize=(10.0, 3.2 * nrows + 0.3))
        axes = axes if isinstance(axes, list) else [axes]
    else:
        axes = list(ax)
        fig = axes[0].figure
    grids = [_grid(s) for s in slices]
    finite = np.concatenate([g[2][np.isfinite(g[2])] for g in grids] or [np.array([])])
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if vmax <= vmin:
        vmax = vmin + 1.0
    mesh = None
    for a, s, (x, y, v) in zip(axes, slices, grids):
        mesh = a.pcolormesh(x, y, np.ma.masked_invalid(v), shading="nearest", cmap="viridis", vmin=vmin, vmax=vmax,
                             rasterized=True)
        if not np.isfinite(v).any():
            a.text(0.5, 0.5, "no point of this slice\nlies in the safe set", transform=a.transAxes,
                   ha="center", va="center", color=C_PAPER)
        if s.get("h") is not None:
            _, _, h = _grid(s, "h")
            if np.nanmin(h) < 0 < np.nanmax(h):
                a.contour(x, y, h, levels=[0.0], colors="black", linewidths=1.2)
        am = s.get("argmin")
        if isinstance(am, Sequence) and len(am) == 2 and all(isinstance(q, (int, float)) for q in am):
            a.plot([am[0]], [am[1]], marker="*", markersize=12, color="#ff4136", markeredgecolor="white",
                   linestyle="none")
        axes_names = list(s.get("axes") or ["", ""])
        a.set_xlabel(_label(axes_names[0]))
        a.set_ylabel(_label(axes_names[1]))
        a.grid(False)
    for a in axes[n:]:
        a.set_visible(False)
    if mesh is not None:
        fig.colorbar(mesh, ax=axes[:n], label="δ⁰ inner objective", shrink=0.9)
    return axes[:n]


def robustness_map_plot(data: Mapping, ax=None):
    """Nominal robustness over a 2-D slice of the initial set (its minimum is Δ, Theorem 2),
    with the ρ = 0 contour when it crosses the slice and the minimum marked."""
    x, y, v = _grid(data)
    fig, ax = _new_axes(ax, figsize=(5.2, 3.9))
    mesh = ax.pcolormesh(x, y, np.ma.masked_invalid(v), shading="nearest", cmap="RdYlBu", rasterized=True)
    if np.isfinite(v).any() and np.nanmin(v) < 0 < np.nanmax(v):
        ax.contour(x, y, v, levels=[0.0], colors="white", linewidths=1.2)
    if np.isfinite(v).any():
        k = int(np.nanargmin(v))
        iy, ix = divmod(k, v.shape[1])
        ax.plot([x[ix]], [y[iy]], marker="v", color="black", markersize=7, linestyle="none",
                label=f"min ρ = {v[iy, ix]:.4g}")
        ax.legend(loc="upper right", frameon=True, framealpha=0.8)
    names = list(data.get("axes") or ["", ""])
    ax.set_xlabel(_label(names[0]))
    ax.set_ylabel(_label(names[1]))
    ax.grid(False)
    fig.colorbar(mesh, ax=ax, label="nominal robustness ρ")
    return ax


def tube_plot(data: Mapping, ax=None):
    """The linearised reach tube proved at the certified δ: per state the band [lower, upper](t)
    that contains every disturbed trajectory from X₀, and the domain's bounds (dashed)."""
    names = list(_map_keys(data.get("upper")))
    n = max(1, len(names))
    ncols = 2 if n > 1 else 1
    nrows = math.ceil(n / ncols)
    fig, axes = _new_axes(ax, nrows, ncols, figsize=(7.2, 1.9 * nrows + 0.6))
    flat = list(np.atleast_1d(axes).ravel())
    t = _arr(data.get("t"))
    step = float(data.get("step") or 0.0)
    for k, nm in enumerate(names):
        a = flat[k]
        lo = _arr(data["lower"][nm])
        hi = _arr(data["upper"][nm])
        c = _map_get(data.get("centre"), nm, None)
        # each sample holds on [t_k, t_k + step]: draw it as steps
        tt = np.repeat(np.append(t, t[-1] + step), 2)[1:-1] if t.size else t
        a.fill_between(tt, np.repeat(lo, 2), np.repeat(hi, 2), color="#4c72b0", alpha=0.35,
                       linewidth=0, label="tube")
        if c is not None:
            a.axhline(float(c), color="#4c72b0", linewidth=0.8, linestyle=":")
        dom = data.get("domain", {}).get(nm) if isinstance(data.get("domain"), Mapping) else None
        if dom:
            for v in dom:
                a.axhline(float(v), color="#c44e52", linestyle="--", linewidth=1.0)
        a.set_ylabel(_label(nm))
        a.set_xlabel("t")
    for a in flat[len(names):]:
        a.set_visible(False)
    if flat:
        flat[0].legend(loc="upper right", frameon=True, framealpha=0.8)
    return flat if len(flat) > 1 else flat[0]


def _map_keys(m: Any) -> list:
    return list(m.keys()) if isinstance(m, Mapping) else []


def _map_get(m: Any, k: str, default: Any) -> Any:
    return m.get(k, default) if isinstance(m, Mapping) else default


def delta0_gamma_plot(data: Sequence[Sequence[float | None]], ax=None, *, chosen: float | None = None):
    """δ⁰(γ) for α(h) = γ h, γ on a log axis; infeasible points (null) leave gaps; the δ = 0
    line and (optionally) the γ used are marked."""
    pts = _arr([list(p)[:2] for p in data])
    if pts.ndim != 2 or pts.shape[1] != 2 or not len(pts):
        raise ValueError("delta0_by_gamma must be [[gamma, value], ...]")
    pts = pts[np.argsort(pts[:, 0])]
    g, val = pts[:, 0], pts[:, 1]
    if not (g > 0).all():
        raise ValueError("γ must be positive for a log axis")
    _, ax = _new_axes(ax, figsize=(5.2, 3.9))
    ax.plot(g, val, marker="o", markersize=3.5, color=C_TYPICAL, linewidth=1.4)
    ax.set_xscale("log")
    ax.axhline(0.0, color=C_BAD, linestyle="--", linewidth=1.0, label="δ⁰ = 0")
    if np.isfinite(val).any():
        k = int(np.nanargmax(val))
        ax.plot([g[k]], [val[k]], marker="*", markersize=11, color="#ff4136", linestyle="none",
                label=f"best: γ = {g[k]:.3g}, δ⁰ = {val[k]:.4g}")
    if chosen is not None:
        ax.axvline(chosen, color=C_NOMINAL, linestyle=":", linewidth=1.0, label=f"γ used = {chosen:.3g}")
    ax.set_xlabel("γ in α(h) = γ h")
    ax.set_ylabel("δ⁰(γ)")
    ax.legend(loc="lower right", frameon=False)
    return ax


def counterexample_plot(data: Mapping, ax=None):
    """The falsifying run: states against time, and ‖d(t)‖₂ against the certified δᵀ and the
    counterexample's δ.  ``data = {"falsification": {...}, "certified": δᵀ, "state_names": [...]}``.
    Returns the two axes."""
    ce = data["falsification"]["counterexample"]
    times = _arr(ce["times"])
    states = _arr(ce["states"])
    if ax is None:
        fig, axes = _new_axes(None, 1, 2, figsize=(10.0, 3.4))
    else:
        axes = list(ax)
        fig = axes[0].figure
    names = list(data.get("state_names") or [])
    names += [f"x{j}" for j in range(len(names), states.shape[1])]
    for j in range(states.shape[1]):
        axes[0].plot(times, states[:, j], color=C_OTHER[j % len(C_OTHER)] if j else C_WORST, linewidth=1.2,
                     label=_label(names[j]))
    axes[0].set_xlabel("t (s)")
    axes[0].set_title("states of the counterexample" + (f" (ρ = {ce['robustness']:.3g})"
                                                         if isinstance(ce.get("robustness"), (int, float)) else ""))
    axes[0].legend(loc="best", frameon=False, ncols=2)
    d = ce.get("disturbance")
    if d is not None:
        D = _arr(d)
        norm = np.linalg.norm(D.reshape(len(D), -1), axis=1)
        tt = times if len(times) == len(norm) else np.arange(len(norm))
        axes[1].step(tt, norm, where="post", color=C_WORST, linewidth=1.3, label="‖d(t)‖₂")
    dce = ce.get("delta")
    if isinstance(dce, (int, float)):
        axes[1].axhline(dce, color=C_WORST, linestyle=":", linewidth=1.0, label=f"counterexample δ = {dce:.4g}")
    cert = data.get("certified")
    if isinstance(cert, (int, float)):
        axes[1].axhline(cert, color=C_OK, linestyle="--", linewidth=1.2, label=f"certified δᵀ = {cert:.4g}")
    axes[1].set_xlabel("t (s)")
    axes[1].set_title("disturbance norm")
    axes[1].set_ylim(bottom=0.0)
    axes[1].legend(loc="lower right", frameon=False)
    return axes


def interval_plot(data: Mapping, ax=None):
    """The verdict chart: a band from the certified δᵀ to the falsified δ_upper (where the true
    largest safe bound lies), the paper's value and the Monte Carlo δ as markers.  Log axis when
    the values span more than a decade."""
    vals = {k: data.get(k) for k in ("certified", "paper", "upper", "validated", "cap")}
    pos = [v for v in vals.values() if isinstance(v, (int, float)) and v > 0 and math.isfinite(v)]
    if not pos:
        raise ValueError("no positive δ to show")
    fig, ax = _new_axes(ax, figsize=(5.0, 2.1))
    lo, hi = min(pos), max(pos)
    log = hi / lo > 10.0
    cert, upper = vals["certified"], vals["upper"]
    unsound = data.get("verdict") == "unsound" or (isinstance(cert, (int, float)) and isinstance(upper, (int, float))
                                                   and upper < cert)
    if isinstance(cert, (int, float)) and isinstance(upper, (int, float)) and not unsound:
        ax.axvspan(cert, upper, ymin=0.3, ymax=0.7, color="#cfe8d4", label="true bound lies here")
    elif isinstance(cert, (int, float)) and upper is None and isinstance(vals["cap"], (int, float)):
        ax.axvspan(cert, vals["cap"], ymin=0.3, ymax=0.7, color="#eeeeee", label="not falsified up to the cap")
    if unsound and isinstance(cert, (int, float)) and isinstance(upper, (int, float)):
        ax.axvspan(upper, cert, ymin=0.3, ymax=0.7, color="#f5b7b1", label="contradiction: violated below δᵀ")
    marks = [("certified", "certified δᵀ", C_OK, "D"), ("upper", "falsified δ_upper", C_BAD, "X"),
             ("paper", "paper", C_PAPER, "o"), ("validated", "Monte Carlo δ", C_TYPICAL, "|")]
    for key, label, color, marker in marks:
        v = vals[key]
        if isinstance(v, (int, float)) and v > 0:
            ax.plot([v], [0.5], marker=marker, markersize=9 if marker != "|" else 16, color=color,
                    linestyle="none", label=f"{label} = {v:.4g}", markeredgewidth=2 if marker == "|" else 1)
    if log:
        ax.set_xscale("log")
        ax.set_xlim(lo / 2.0, hi * 2.0)
    else:
        span = hi - lo if hi > lo else hi
        ax.set_xlim(max(0.0, lo - 0.25 * span), hi + 0.25 * span)
    ax.set_ylim(0, 1)
    ax.set_yticks([])
    ax.spines["left"].set_visible(False)
    ax.set_xlabel("disturbance bound δ = sup ‖d(t)‖₂")
    ax.grid(True, axis="x")
    ax.grid(False, axis="y")
    fig.legend(loc="outside lower center", ncols=2, frameon=False)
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
    body = _ID.sub(lambda m: f'id="{prefix}-{m.group(1)}"', body)
    body = _REF.sub(lambda m: f"{m.group(1)}{prefix}-{m.group(2)}", body)
    body = re.sub(r"\n\s*\n", "\n", body)
    return body.strip() + "\n"


__all__ = ["histogram_plot", "trajectories_plot", "landscape_plot", "robustness_map_plot",
           "delta0_gamma_plot", "counterexample_plot", "interval_plot", "PLOTS", "style",
           "figure_svg", "render_svg", "render_file", "inline_svg", "tube_plot"]
