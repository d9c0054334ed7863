"""Chunked grids over boxes: bounded memory at any resolution, deterministic order.

A grid of ``r`` points per dimension over an n-box has ``r**n`` points, enumerated in C order of
their multi-index.  :func:`grid_chunks` yields ``(start, points)`` blocks of at most ``chunk``
points, so a 61⁴ grid (13.8 M points) never needs more than ``chunk × n`` floats at once.
Reductions over chunks (min, argmin, counts) are exact and do not depend on the chunk size:
ties in an argmin are broken by the smallest flat index.
"""

from __future__ import annotations

from typing import Iterator

import numpy as np
from numpy.typing import NDArray

DEFAULT_CHUNK = 65_536


def axes(lo: NDArray, hi: NDArray, r: int | NDArray, *, centred: bool = False) -> list[NDArray]:
    """Per-dimension sample coordinates: ``r`` points from lo to hi (endpoints included), or with
    ``centred=True`` the centres of ``r`` equal cells."""
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    rs = np.broadcast_to(np.asarray(r, int), lo.shape)
    out = []
    for a, b, k in zip(lo, hi, rs):
        k = int(k)
        if centred:
            w = (b - a) / k
            out.append(a + w * (np.arange(k) + 0.5))
        elif k == 1 or a == b:
            out.append(np.array([0.5 * (a + b)]))
        else:
            out.append(np.linspace(a, b, k))
    return out


def size(ax: list[NDArray]) -> int:
    n = 1
    for a in ax:
        n *= len(a)
    return n


def points(ax: list[NDArray], start: int, stop: int) -> NDArray[np.float64]:
    """The grid points with flat indices start..stop-1, shape (stop-start, n)."""
    shape = tuple(len(a) for a in ax)
    idx = np.unravel_index(np.arange(start, stop), shape)
    return np.stack([a[i] for a, i in zip(ax, idx)], axis=1)


def grid_chunks(ax: list[NDArray], chunk: int = DEFAULT_CHUNK) -> Iterator[tuple[int, NDArray]]:
    total = size(ax)
    for s in range(0, total, chunk):
        yield s, points(ax, s, min(total, s + chunk))
