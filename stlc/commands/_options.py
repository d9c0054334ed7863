"""Argument types shared by the subcommands: every number on the command line is checked when it
is parsed (NaN, infinity, negative steps and absurd counts are usage errors, exit 2)."""

from __future__ import annotations

import argparse
import math

#: the most Monte Carlo trials, cells or grid points per dimension a command line may ask for;
#: the memory and time budgets refuse what a machine cannot do long before these
MAX_COUNT = 100_000_000


def _float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"'{text}' is not a finite number")
    return v


def finite(text: str) -> float:
    """A finite float."""
    return _float(text)


def nonnegative(text: str) -> float:
    """A finite float ≥ 0."""
    v = _float(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"'{text}' must be >= 0")
    return v


def positive(text: str) -> float:
    """A finite float > 0 (a time step, a budget)."""
    v = _float(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"'{text}' must be > 0")
    return v


#: the smallest time step a command line may ask for: below it, any horizon is more steps than
#: the budgets allow, and the arithmetic of step counts overflows
MIN_STEP = 1e-9


def step(text: str) -> float:
    """A time step in seconds: finite, ≥ 1e-9."""
    v = _float(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"'{text}' must be > 0")
    if v < MIN_STEP:
        raise argparse.ArgumentTypeError(f"'{text}' is below the smallest time step, {MIN_STEP:g} s")
    return v


def count(text: str) -> int:
    """An integer in [0, MAX_COUNT]."""
    try:
        v = int(text.strip().replace("_", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a whole number") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"'{text}' must be >= 0")
    if v > MAX_COUNT:
        raise argparse.ArgumentTypeError(f"'{text}' is more than {MAX_COUNT:,}")
    return v


def add_cache_flag(p) -> None:
    """``--no-cache``: neither read nor write the cache on disk (see :mod:`stlc.cache`)."""
    p.add_argument("--no-cache", dest="cache", action="store_false", default=True,
                   help="neither read nor write the cache of kernels and bounds "
                        "($STLC_CACHE_DIR, else the user's cache folder)")


def workers(text: str) -> int:
    """A number of worker processes, 1 to 1024."""
    v = count(text)
    if not 1 <= v <= 1024:
        raise argparse.ArgumentTypeError(f"'{text}' must be between 1 and 1024")
    return v


def seed(text: str) -> int:
    """A seed: an integer in [0, 2⁶⁴)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a whole number") from None
    if not 0 <= v < 2 ** 64:
        raise argparse.ArgumentTypeError(f"'{text}' must be in [0, 2^64)")
    return v


def fraction(text: str) -> float:
    """A fraction in [0, 1], written ``10%`` or ``0.1``."""
    t = text.strip()
    pct = t.endswith("%")
    v = _float(t[:-1].strip() if pct else t)
    if pct:
        v /= 100.0
    if not 0 <= v <= 1:
        raise argparse.ArgumentTypeError(f"'{text}' must be between 0 and 1 (or 0% and 100%)"
                                         + ("; write 10% for ten percent" if not pct and 1 < v <= 100 else ""))
    return v


def commit_job_outputs(args, plan, result, *, page: str, plot: str, fmt: str | None) -> None:
    """Render a compare or sweep ``result`` into the planned outputs (``--json``, ``--report``
    by ``stlc.report.html.<page>``, ``--plot`` by ``stlc.report.html.<plot>``), write them all
    at the end, and print the table unless quiet or an output went to stdout."""
    import sys

    from ..io import dumps_json
    from ..report import html

    doc = result.to_json()
    out: dict = {}
    if args.json:
        out["json"] = dumps_json(doc)
    if args.report:
        out["report"] = getattr(html, page)(doc)
    if args.plot:
        out["plot"] = getattr(html, plot)(doc, fmt=fmt)
    plan.commit(out)
    if not args.quiet and not plan.to_stdout:
        sys.stdout.write(result.table() + "\n")


def plot_format(path: str) -> str:
    """The figure format of ``--plot PATH`` from its suffix (``-`` is SVG on stdout); a
    :class:`~stlc.errors.UsageError` for another suffix."""
    from pathlib import Path

    from ..errors import UsageError
    from ..report.html import FIGURE_FORMATS

    fmt = Path(path).suffix.lower().lstrip(".")
    if path != "-" and fmt not in FIGURE_FORMATS:
        raise UsageError(f"--plot {path}: unknown format '{fmt}'",
                         hint=f"give a file name ending in {', '.join('.' + f for f in FIGURE_FORMATS)}")
    return fmt or "svg"
