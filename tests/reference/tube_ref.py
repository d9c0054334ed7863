"""The obvious check of a proved tube against simulated runs."""

from __future__ import annotations

import numpy as np


def runs_inside(S: np.ndarray, lo: np.ndarray, hi: np.ndarray, h: float, N: int, dt: float,
                tol: float = 1e-9) -> bool:
    """Every sample of the runs ``S`` (runs, samples at times k·dt, states) lies in the box of
    its tube step ``[lo[k], hi[k]]`` (step k covers [k h, (k + 1) h]; a sample on a step boundary
    may belong to the step before), up to ``tol`` for the integrator's error."""
    t = np.arange(S.shape[1]) * dt
    k = np.minimum((t / h).astype(int), N)
    inside = (S >= lo[k][None] - tol) & (S <= hi[k][None] + tol)
    prev = np.maximum(k - 1, 0)
    inside_prev = (S >= lo[prev][None] - tol) & (S <= hi[prev][None] + tol)
    return bool(np.all(inside.all(axis=-1) | inside_prev.all(axis=-1)))
